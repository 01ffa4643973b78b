"""Golden-metrics guard: the on-line phase's behaviour, to the last digit.

Every guarded episode (see ``_episodes.py``) must give exactly the metrics and series digests
stored in ``golden_metrics.json``. A change that is meant to alter behaviour regenerates the file
on purpose (``KHEPERA_MJ_REGENERATE_GOLDEN=1``) and says why in its commit; any other difference
is a regression.
"""

from __future__ import annotations

import json
import math
import os

import pytest

from tests.khepera_mj._episodes import ALL_EPISODES, GOLDEN_PATH, fingerprint, run_episode, shared

pytestmark = pytest.mark.sim

REGENERATE = os.environ.get("KHEPERA_MJ_REGENERATE_GOLDEN") == "1"


def _load_golden() -> dict:
    if not GOLDEN_PATH.exists():
        return {}
    return json.loads(GOLDEN_PATH.read_text(encoding="utf-8"))


def _store(key: str, found: dict) -> None:
    """Writes one run's fingerprint into the golden file. Under pytest-xdist several workers
    regenerate at once: the read-modify-write holds an exclusive lock, so none loses another's
    entry, and the file is replaced whole, so none reads it half-written."""
    import fcntl

    lock_path = GOLDEN_PATH.with_name(f".{GOLDEN_PATH.name}.lock")
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        golden = _load_golden()
        golden[key] = found
        partial = GOLDEN_PATH.with_name(f".{GOLDEN_PATH.name}.partial")
        partial.write_text(
            json.dumps(dict(sorted(golden.items())), indent=1, allow_nan=True) + "\n",
            encoding="utf-8",
        )
        partial.replace(GOLDEN_PATH)


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b and type(a) is type(b)


def test_golden_file_covers_every_guarded_episode():
    if REGENERATE:
        pytest.skip("regenerating")
    golden = _load_golden()
    assert sorted(golden) == sorted(e.key for e in ALL_EPISODES)


@pytest.mark.parametrize("episode", [shared(e) for e in ALL_EPISODES])
def test_episode_matches_golden(episode):
    found = fingerprint(run_episode(episode))
    if REGENERATE:
        _store(episode.key, found)
        return
    expected = _load_golden()[episode.key]
    diff = {
        k: (expected["metrics"].get(k, "<missing>"), v)
        for k, v in found["metrics"].items()
        if not _same(expected["metrics"].get(k, "<missing>"), v)
    }
    missing = sorted(set(expected["metrics"]) - set(found["metrics"]))
    assert not diff and not missing, f"{episode.key}: changed {diff}, missing {missing}"
    assert found["series_sha256"] == expected["series_sha256"], episode.key


def test_guard_covers_every_builtin_scenario_and_pair():
    from khepera_mj.scenario import AVOIDERS, TRACKERS, builtin_names
    from tests.khepera_mj._episodes import BUILTIN_SCENARIOS, PAIRS

    assert sorted(BUILTIN_SCENARIOS) == sorted(builtin_names())
    assert sorted(PAIRS) == sorted((t, a) for t in TRACKERS for a in AVOIDERS)
