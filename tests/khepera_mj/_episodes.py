"""The episodes the golden-metrics guard checks, and a per-session cache of their results.

The 30 built-in runs (every built-in scenario x tracker x avoider) and a few runs with the
unexpected obstacles moved (``disturbances.obstacle_jitter``), IR noise or odometry on a
slippery floor, chosen so that replanning, the yield and the wall-follower's connector are all
exercised. ``test_navigation`` and ``test_golden_metrics`` share one run of each through
:func:`run_episode`, so the guard adds only the extra runs to the suite's time.

Regenerate the golden file only on purpose, and say why in the commit:

    KHEPERA_MJ_REGENERATE_GOLDEN=1 pytest tests/khepera_mj/test_golden_metrics.py
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
from pathlib import Path
from typing import Any

import numpy as np

GOLDEN_PATH = Path(__file__).with_name("golden_metrics.json")
BUILTIN_SCENARIOS = ("paper-s1", "paper-s2", "paper-s3", "paper-s4", "paper-tracking")
TRACKERS = ("smc", "fuzzy", "kanayama")
AVOIDERS = ("fuzzy", "wall-following")
PAIRS = tuple(itertools.product(TRACKERS, AVOIDERS))


@dataclasses.dataclass(frozen=True)
class Episode:
    """One guarded run: ``evaluate(scenario, tracker, avoider, seed, overrides)``."""

    scenario: str
    tracker: str
    avoider: str
    seed: int = 0
    overrides: tuple[tuple[str, Any], ...] = ()

    @property
    def key(self) -> str:
        extra = ",".join(f"{k}={v}" for k, v in self.overrides)
        return f"{self.scenario}/{self.tracker}+{self.avoider}/seed={self.seed}" + (
            f"/{extra}" if extra else ""
        )


BUILTIN_EPISODES = tuple(
    Episode(name, tracker, avoider) for name in BUILTIN_SCENARIOS for tracker, avoider in PAIRS
)
JITTER = (("disturbances.obstacle_jitter", 0.15),)
MOVED_EPISODES = (
    # paper-s3 with the crates moved: each of these replans at least once.
    Episode("paper-s3", "fuzzy", "fuzzy", seed=3, overrides=JITTER),
    Episode("paper-s3", "smc", "wall-following", seed=2, overrides=JITTER),
    Episode("paper-s3", "kanayama", "wall-following", seed=6, overrides=JITTER),
    Episode("paper-s2", "fuzzy", "fuzzy", seed=1, overrides=(("disturbances.ir_noise", 0.003),)),
    # Odometry on a slippery floor: the estimate drifts, the robot replans and misses the goal.
    Episode(
        "paper-s1",
        "smc",
        "fuzzy",
        seed=3,
        overrides=(("navigator.localization", "odometry"), ("physics.friction", 0.2)),
    ),
)
ALL_EPISODES = BUILTIN_EPISODES + MOVED_EPISODES

# Series whose every value is checked (as a digest): the robot's path and its wheel commands.
DIGEST_SERIES = ("pose", "wheel_command_mps")

_CACHE: dict[Episode, Any] = {}


def shared(episode: Episode):
    """``episode`` as a ``pytest.param`` for a test that reads its shared run.

    Under pytest-xdist (``--dist loadgroup``) every test of one episode goes to the same
    worker, so each episode still runs once per test session.
    """
    import pytest

    return pytest.param(episode, id=episode.key, marks=pytest.mark.xdist_group(episode.key))


def run_episode(episode: Episode):
    """``evaluate`` for ``episode``, run once per test session and shared between tests."""
    if episode not in _CACHE:
        from khepera_mj.evaluation import evaluate

        _CACHE[episode] = evaluate(
            episode.scenario,
            tracker=episode.tracker,
            avoider=episode.avoider,
            seed=episode.seed,
            overrides=dict(episode.overrides) or None,
        )
    return _CACHE[episode]


def fingerprint(result) -> dict[str, Any]:
    """What the golden file stores for one run: every metric but the wall time, and a digest
    of each series in :data:`DIGEST_SERIES` (its bytes, so one changed bit shows)."""
    metrics = {k: v for k, v in result.metrics.items() if k != "wall_time_s"}
    digests = {
        name: hashlib.sha256(np.ascontiguousarray(result.series[name]).tobytes()).hexdigest()[:16]
        for name in DIGEST_SERIES
    }
    return {"metrics": metrics, "series_sha256": digests}
