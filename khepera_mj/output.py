"""Output utilities shared by the command line, the video writer and the sweeps.

- :func:`check_output_path` / :func:`check_output_dir`: an output is checked before any
  simulation (not a directory, its folder exists or is made, a file can be created there), so a
  run never ends in an unwritable path.
- :func:`atomic_output`, :func:`write_json`, :func:`write_text`: a file appears under its final
  name complete or not at all; the partial file (``.NAME.partial.EXT`` beside it) is removed on
  every way out (an exception, Ctrl-C, SIGTERM once :class:`~khepera_mj.errors.Terminated` is
  raised for it, a full disk).
- :func:`plain`: values made JSON-ready (numpy to Python, NaN and infinities to ``null``).
- :func:`progress_bar`: the one tqdm factory, on a standard error that may be closed.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from khepera_mj.errors import OutputPathError, RunFailure

__all__ = [
    "atomic_output",
    "check_output_dir",
    "check_output_path",
    "partial_path",
    "plain",
    "progress_bar",
    "write_json",
    "write_text",
]


def plain(value: Any) -> Any:
    """JSON-ready: numpy arrays and scalars to Python, NaN and infinities to None, tuples to lists.

    Dictionary keys become strings.
    """
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, str | bytes):
        value = value.tolist()  # numpy array or scalar
        if isinstance(value, list):
            return plain(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def partial_path(path: str | Path) -> Path:
    """Where ``path`` is written before it is complete: ``.NAME.partial.EXT`` beside it.

    The extension is kept so that writers that pick the format from it (matplotlib, ffmpeg) work.
    """
    path = Path(path)
    return path.with_name(f".{path.stem}.partial{path.suffix}")


def _why(err: OSError) -> str:
    return err.strerror or type(err).__name__


def _make_folder(folder: Path, label: str) -> None:
    for ancestor in (folder, *folder.parents):
        if ancestor.exists() or ancestor.is_symlink():
            if not ancestor.is_dir():
                raise OutputPathError(f"{label}: {ancestor} is a file, not a folder")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputPathError(f"{label}: cannot create the folder {folder} ({_why(err)})") from None


def _probe(folder: Path, label: str) -> None:
    # os.access would say yes to root in a read-only folder and on a read-only file system.
    try:
        handle, name = tempfile.mkstemp(dir=folder, prefix=".khepera-mj-", suffix=".probe")
    except OSError as err:
        raise OutputPathError(f"{label}: cannot write in {folder} ({_why(err)})") from None
    os.close(handle)
    with contextlib.suppress(OSError):
        os.unlink(name)


def check_output_path(path: str | Path, option: str, suffix: str | None = None) -> Path:
    """Checks that a file can be written at ``path`` (creating its folder); returns it.

    Args:
        path: The output file.
        option: How the user named it, for messages (``--metrics``).
        suffix: The extension it must have (``.json``), or None.

    Raises:
        OutputPathError: One line: a wrong extension, a directory there, a path component that
            is a file, a folder that cannot be created or written.
    """
    path = Path(path)
    label = f"{option} {path}"
    if suffix is not None and path.suffix.lower() != suffix:
        raise OutputPathError(f"{label}: expected a {suffix} file name")
    if path.is_dir():
        raise OutputPathError(f"{label}: is a directory (expected a file name)")
    if path.exists() and not path.is_file():
        raise OutputPathError(f"{label}: exists and is not a regular file")
    folder = path.parent if str(path.parent) else Path(".")
    _make_folder(folder, label)
    _probe(folder, label)
    return path


def check_output_dir(path: str | Path, option: str) -> Path:
    """Checks that files can be written in the folder ``path`` (creating it); returns it.

    Raises:
        OutputPathError: A file there, or a folder that cannot be created or written.
    """
    path = Path(path)
    label = f"{option} {path}"
    _make_folder(path, label)
    _probe(path, label)
    return path


@contextlib.contextmanager
def atomic_output(path: str | Path, option: str | None = None) -> Iterator[Path]:
    """Yields the partial path to write; renames it to ``path`` when the block succeeds.

    On any exception (Ctrl-C included) the partial file is deleted and the exception goes on;
    ``path`` is never touched. An ``OSError`` while writing (a full disk) becomes a
    :class:`~khepera_mj.errors.RunFailure` naming the file.

    Args:
        path: The final file.
        option: How the user named it (``--figure``), for messages.
    """
    path = Path(path)
    tmp = partial_path(path)
    label = f"{option} {path}" if option else str(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if err.errno == errno.ENOSPC:
            raise RunFailure(f"{label}: cannot write (no space left on the device)") from err
        raise RunFailure(f"{label}: cannot write ({_why(err)})") from err
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_text(path: str | Path, text: str, option: str | None = None) -> Path:
    """Writes UTF-8 text atomically (flushed to disk before the rename); returns the path."""
    path = Path(path)
    with atomic_output(path, option) as tmp, open(tmp, "w", encoding="utf-8") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    return path


def write_json(path: str | Path, data: Any, option: str | None = None) -> Path:
    """Writes ``plain(data)`` as indented JSON, atomically; returns the path."""
    text = json.dumps(plain(data), indent=2, allow_nan=False) + "\n"
    return write_text(path, text, option)


class _QuietStream:
    """A text stream that stops writing, silently, once the stream under it fails.

    A progress bar on a closed or broken standard error must not stop the run.
    """

    def __init__(self, stream) -> None:
        self._stream = stream
        self._broken = stream is None

    def write(self, text: str) -> int:
        if not self._broken:
            try:
                self._stream.write(text)
            except (OSError, ValueError):
                self._broken = True
        return len(text)

    def flush(self) -> None:
        if not self._broken:
            try:
                self._stream.flush()
            except (OSError, ValueError):
                self._broken = True

    def isatty(self) -> bool:
        try:
            return not self._broken and self._stream.isatty()
        except (OSError, ValueError):
            return False


def progress_bar(
    total: float,
    desc: str,
    unit: str,
    disable: bool = False,
    initial: float = 0,
    **options: Any,
):
    """A tqdm progress bar on standard error that never raises for a closed stream.

    Args:
        total: The count at 100 %.
        desc: The label before the bar.
        unit: What is counted (``episode``, ``sim s``).
        disable: No bar at all.
        initial: The count already done (a resumed sweep).
        **options: More tqdm options (``bar_format``, ``dynamic_ncols``, ``smoothing``).
    """
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc=desc,
        unit=unit,
        disable=disable or sys.stderr is None,
        file=_QuietStream(sys.stderr),
        **options,
    )
