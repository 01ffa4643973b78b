"""Results files: one JSON object per finished episode (JSON Lines), appended as they finish.

Only the main process writes: each row is appended, flushed and fsync'ed as its episode
finishes, so a killed study loses at most the episodes in flight; :func:`prepare_results` cuts
a partial last line before a rerun appends, and tells which episodes are already there.
"""

from __future__ import annotations

import json
import os
import signal
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from khepera_mj.runner import episode_code_digest
from khepera_mj.study import Episode, StudyError

VOLATILE_FIELDS = ("wall_time_s", "total_wall_time_s", "finished_utc", "host")
"""Row fields that say how long (wall clock), when and where an episode ran: they differ
between runs; compare rows without them."""


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a results file, in file order; a truncated last line (from a kill) is skipped.

    Raises:
        StudyError: The file is missing, or a line other than the last is not a JSON object.
    """
    rows, _ = _scan(Path(path))
    return rows


def _scan(path: Path) -> tuple[list[dict[str, Any]], int | None]:
    """Rows of a results file and, when its tail is a partial line, the offset to cut at."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise StudyError(f"{path}: no such results file") from None
    except OSError as err:
        raise StudyError(f"{path}: cannot read ({err.strerror})") from None
    rows = []
    cut = None
    lines = raw.split(b"\n")
    offset = 0
    for number, line in enumerate(lines, start=1):
        last = number == len(lines)
        if line.strip():
            try:
                row = json.loads(line)
                if not isinstance(row, dict) or "key" not in row:
                    raise ValueError
            except ValueError:
                if last:
                    # The partial line a kill left behind: cut it off before appending.
                    cut = offset
                    break
                raise StudyError(
                    f"{path}: line {number}: not a results row (a JSON object with a 'key'); "
                    "the file is damaged"
                ) from None
            rows.append(row)
            if last:
                # A complete object whose newline never made it to disk.
                cut = -1
        offset += len(line) + 1
    return rows, cut


class ResultsWriter:
    """Appends rows to a results file, one JSON line each, flushed and fsync'ed per row."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file = open(path, "a", encoding="utf-8")  # noqa: SIM115 (closed in close())
        try:
            import fcntl

            fcntl.flock(self._file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:
            pass
        except OSError:
            self._file.close()
            raise StudyError(
                f"{path}: another sweep is writing this results file; wait for it or use --out"
            ) from None

    def write(self, row: Mapping[str, Any]) -> None:
        line = json.dumps(row, allow_nan=False) + "\n"
        # Ctrl-C waits until the line is on disk (a kill can still cut it: see _scan).
        mask = getattr(signal, "pthread_sigmask", None)
        blocked = mask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM}) if mask else None
        try:
            self._file.write(line)
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            if mask:
                mask(signal.SIG_SETMASK, blocked)

    def close(self) -> None:
        self._file.close()


def prepare_results(path: Path, episodes: Sequence[Episode]) -> tuple[set[str], int, int]:
    """Repairs a truncated tail and checks the rows against the study.

    Returns:
        The keys of this study's finished episodes, the number of rows of other studies, and
        the number of this study's rows run by code other than this process's.
    """
    if not path.exists():
        return set(), 0, 0
    rows, cut = _scan(path)
    if cut is not None:
        with open(path, "r+b") as handle:
            if cut == -1:
                handle.seek(0, os.SEEK_END)
                handle.write(b"\n")
            else:
                handle.truncate(cut)
            handle.flush()
            os.fsync(handle.fileno())
    by_key = {e.key: e for e in episodes}
    done: set[str] = set()
    foreign = other_code = 0
    for number, row in enumerate(rows, start=1):
        episode = by_key.get(row["key"])
        if episode is None or row.get("study") != episode.study:
            foreign += 1
            continue
        if row.get("config_sha") != episode.config_sha:
            raise StudyError(
                f"{path}: row {number} ({row['key']}) was run with a different configuration "
                "(the study's fixed values, time limit or scenario changed); use a new --out"
            )
        done.add(row["key"])
        other_code += row.get("code_sha") != episode_code_digest(episode)
    return done, foreign, other_code


def compare_rows(a: Iterable[Mapping[str, Any]], b: Iterable[Mapping[str, Any]]) -> list[str]:
    """Differences between two sets of rows, matched by key, ignoring :data:`VOLATILE_FIELDS`.

    Returns:
        One line per difference (a key in one set only, or a field that differs); empty when
        the two agree row for row.
    """

    def index(rows):
        return {r["key"]: {k: v for k, v in r.items() if k not in VOLATILE_FIELDS} for r in rows}

    left, right = index(a), index(b)
    out = [f"{key}: only in the first" for key in sorted(left.keys() - right.keys())]
    out += [f"{key}: only in the second" for key in sorted(right.keys() - left.keys())]
    for key in sorted(left.keys() & right.keys()):
        for field in sorted(left[key].keys() | right[key].keys()):
            if left[key].get(field, "<missing>") != right[key].get(field, "<missing>"):
                out.append(
                    f"{key}: {field}: {left[key].get(field, '<missing>')!r} != "
                    f"{right[key].get(field, '<missing>')!r}"
                )
    return out
