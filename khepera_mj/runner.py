"""One episode of a study, in whichever process runs it: the results row and the code digest.

:func:`run_episode` never raises for a failed episode: the row says what went wrong. Rows are
deterministic (the same episode gives the same row in any process), except the wall-clock
fields in :data:`khepera_mj.jsonl.VOLATILE_FIELDS` (how long, when and where it ran).
"""

from __future__ import annotations

import datetime
import functools
import hashlib
import platform
import time
import warnings
from pathlib import Path
from typing import Any

from khepera_mj.output import plain
from khepera_mj.study import Episode


@functools.cache
def code_digest() -> str:
    """Digest of the code that runs episodes: the ``.py`` files of ``khepera_mj``, ``planners``
    and ``controllers`` and the MJCF models, as this process sees them.

    Every row carries the digest of the process that ran it (``code_sha``), so that rows run
    by different versions of the code, mixed in one results file by a rerun, can be told apart.
    """
    import controllers
    import khepera_mj
    import planners
    from khepera_mj.assets import models_dir

    digest = hashlib.sha256()
    for package in (khepera_mj, planners, controllers):
        root = Path(package.__file__).resolve().parent
        for path in sorted(root.rglob("*.py")):
            digest.update(f"{package.__name__}/{path.relative_to(root).as_posix()}".encode())
            digest.update(path.read_bytes())
    for path in sorted(models_dir().rglob("*.xml")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def episode_code_digest(episode: Episode) -> str:
    """:func:`code_digest`, extended by the source of the episode's plug-in controllers.

    A tracker or avoider that is not built in (a ``module:Name`` spec or an entry point) is
    code outside the package: its module's file (a package's ``.py`` files) joins the digest,
    so that rows run by an edited plug-in are told apart too.
    """
    navigator = episode.scenario_data["navigator"]
    files = _plugin_files(navigator["tracker"], navigator["avoider"])
    if not files:
        return code_digest()
    digest = hashlib.sha256(code_digest().encode())
    for path in files:
        digest.update(path.as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


@functools.cache
def _plugin_files(tracker: str, avoider: str) -> tuple[Path, ...]:
    import inspect

    from khepera_mj.plugins import AVOIDERS, TRACKERS

    files: set[Path] = set()
    for registry, spec in ((TRACKERS, tracker), (AVOIDERS, avoider)):
        if spec in registry.builtins:
            continue
        module = inspect.getmodule(registry.factory(spec))
        source = getattr(module, "__file__", None)
        if source is None:
            continue
        path = Path(source).resolve()
        if path.name == "__init__.py":
            files.update(path.parent.rglob("*.py"))
        else:
            files.add(path)
    return tuple(sorted(files))


def run_episode(episode: Episode) -> dict[str, Any]:
    """Runs one episode here and returns its complete results row; never raises for a failure.

    A failed episode (any exception, a planning failure say) gives a row whose ``error`` is
    ``"ExceptionType: message"``, whose ``error_where`` is the innermost frame
    (``khepera_mj/navigator.py:231 in hit_points``) and that has no metrics. An episode whose
    physics went unstable has ``error`` ``"PhysicsError: ..."`` and the metrics of the steps
    before (``physics_error`` among them). NaN metrics are
    written as ``None``. Python ``RuntimeWarning``s raised during the episode are listed under
    ``warnings``.
    """
    row = episode.header()
    row["code_sha"] = code_digest()
    start = time.perf_counter()
    caught: list[warnings.WarningMessage] = []
    metrics: dict[str, Any] = {}
    error = where = None
    try:
        row["code_sha"] = episode_code_digest(episode)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("ignore")
            warnings.simplefilter("always", RuntimeWarning)
            from khepera_mj.evaluation import evaluate
            from khepera_mj.suites import episode_scenario

            resolved = episode_scenario(episode)
            if resolved.meta:
                row["meta"] = dict(resolved.meta)
            metrics = evaluate(resolved, seed=episode.seed).metrics
        if metrics.get("physics_error"):
            # The episode ended early; its metrics (up to there) stay in the row.
            error, where = f"PhysicsError: {metrics['physics_error']}", ""
    except Exception as err:
        error = one_line_error(err)
        where = _innermost_frame(err)
    row["error"] = error
    if error is not None:
        row["error_where"] = where
    row["warnings"] = sorted({f"{w.category.__name__}: {w.message}" for w in caught})[:10]
    row.update(metrics)
    row["total_wall_time_s"] = time.perf_counter() - start
    # When and where it ran (leaderboards state both for the rows they summarise).
    row["finished_utc"] = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    row["host"] = platform.node() or "unknown host"
    return plain(row)


def one_line_error(err: BaseException) -> str:
    """``"ExceptionType: message"`` on one line (newlines folded), at most 500 characters."""
    text = " ".join(str(err).split())
    out = f"{type(err).__name__}: {text}" if text else type(err).__name__
    return out if len(out) <= 500 else out[:497] + "..."


def _innermost_frame(err: BaseException) -> str:
    """``khepera_mj/navigator.py:231 in hit_points``: where the exception was raised."""
    import traceback

    frames = traceback.extract_tb(err.__traceback__)
    if not frames:
        return ""
    frame = frames[-1]
    path = Path(frame.filename)
    root = Path(__file__).resolve().parents[1]
    shown = path.relative_to(root) if path.is_relative_to(root) else Path(*path.parts[-2:])
    return f"{shown.as_posix()}:{frame.lineno} in {frame.name}"


def error_row(episode: Episode, message: str) -> dict[str, Any]:
    """A row for an episode whose worker never returned one (it died, or Ray lost it)."""
    try:
        sha = episode_code_digest(episode)
    except Exception:
        sha = code_digest()
    row = {**episode.header(), "code_sha": sha, "error": message, "warnings": []}
    return plain(row)
