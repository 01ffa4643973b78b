"""Running a study: every episode that the results file does not hold yet, on a backend.

``khepera-mj sweep STUDY`` (see :mod:`khepera_mj.study_cli`) runs :func:`run_study`: the study
(:mod:`khepera_mj.study`) lists its episodes, a backend (:mod:`khepera_mj.backends`) runs them
with :func:`khepera_mj.runner.run_episode`, and each row is appended to the JSON Lines file
(:mod:`khepera_mj.jsonl`) as it arrives. An episode that fails (an exception in planning or
physics, or a worker process that dies) becomes a row with an ``error`` field; the study goes on.
Rows are deterministic: the same study and seed give the same row whatever the backend or the
worker count, except for the wall-clock fields in :data:`khepera_mj.jsonl.VOLATILE_FIELDS`.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from khepera_mj.backends import BACKENDS, EpisodeFn, make_backend
from khepera_mj.jsonl import (
    VOLATILE_FIELDS,
    ResultsWriter,
    compare_rows,
    prepare_results,
    read_results,
)
from khepera_mj.output import progress_bar
from khepera_mj.runner import code_digest, run_episode
from khepera_mj.study import Episode, Study, StudyError, builtin_studies, load_study, parse_study

__all__ = [
    "BACKENDS",
    "VOLATILE_FIELDS",
    "Episode",
    "Study",
    "StudyError",
    "SweepSummary",
    "builtin_studies",
    "code_digest",
    "compare_rows",
    "load_study",
    "parse_study",
    "read_results",
    "run_episode",
    "run_study",
]


@dataclasses.dataclass(frozen=True)
class SweepSummary:
    """What :func:`run_study` did.

    Attributes:
        total: Episodes in the study.
        skipped: Episodes already in the results file before this run.
        ran: Episodes finished (rows written) by this run.
        errors: Of those, rows with an ``error``.
        foreign_rows: Rows in the file that are not episodes of this study (left alone).
        other_code_rows: Rows of this study, skipped, that were run by other code (another
            ``code_sha``: the package changed between the runs).
        interrupted: True when Ctrl-C stopped the run before every episode finished.
        wall_time_s: Wall-clock time of this run (s).
        out: The results file.
    """

    total: int
    skipped: int
    ran: int
    errors: int
    foreign_rows: int
    other_code_rows: int
    interrupted: bool
    wall_time_s: float
    out: Path

    @property
    def complete(self) -> bool:
        """Every episode of the study has a row in the file."""
        return self.skipped + self.ran == self.total


def run_study(
    study: Study,
    out: str | Path,
    *,
    workers: int | None = None,
    backend: str = "process",
    ray_address: str | None = None,
    progress: bool = True,
    start_method: str = "spawn",
    episode_fn: EpisodeFn = run_episode,
) -> SweepSummary:
    """Runs every episode of ``study`` that ``out`` does not hold yet, appending its rows.

    Args:
        study: The study (see :func:`load_study`).
        out: The JSON Lines results file; created if missing, appended to otherwise.
        workers: Parallel episodes (default ``os.cpu_count()``); for Ray, the CPUs of a local
            Ray instance (the cluster's own when ``ray_address`` is given).
        backend: ``process`` (a local pool) or ``ray``.
        ray_address: Address of a running Ray cluster (``ray://host:10001``, ``auto``).
        progress: Show a progress bar with the ETA on stderr.
        start_method: ``spawn`` or ``forkserver`` (never ``fork``: MuJoCo and EGL contexts
            must not be forked).
        episode_fn: What runs one episode (a module-level function, so that it pickles).

    Returns:
        The summary; ``interrupted`` is true after Ctrl-C, with every finished row in ``out``.

    Raises:
        StudyError: A bad option, a damaged results file, or rows run with another
            configuration.
    """
    run = make_backend(backend, workers, ray_address=ray_address, start_method=start_method)
    out = Path(out)
    begin = time.perf_counter()
    episodes = study.episodes()
    done, foreign, other_code = prepare_results(out, episodes)
    pending = [e for e in episodes if e.key not in done]
    skipped = len(episodes) - len(pending)
    ran = errors = 0
    interrupted = False
    if pending:
        stream = run(pending, episode_fn)
        writer = ResultsWriter(out)
        bar = _progress_bar(len(episodes), skipped, study.name, not progress)
        try:
            for _, row in stream:
                writer.write(row)
                ran += 1
                if row.get("error"):
                    errors += 1
                    bar.set_postfix_str(f"{errors} failed", refresh=False)
                bar.update(1)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            stream.close()
            bar.close()
            writer.close()
    return SweepSummary(
        total=len(episodes),
        skipped=skipped,
        ran=ran,
        errors=errors,
        foreign_rows=foreign,
        other_code_rows=other_code,
        interrupted=interrupted,
        wall_time_s=time.perf_counter() - begin,
        out=out,
    )


def _progress_bar(total: int, initial: int, label: str, disable: bool):
    return progress_bar(
        total, label, "episode", disable, initial=initial, dynamic_ncols=True, smoothing=0.1
    )
