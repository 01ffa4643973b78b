"""Where a study's episodes run: a local process pool or Ray, behind one small interface.

A backend is a function ``(episodes, fn) -> iterator of (episode, row)`` that yields each row as
its episode finishes (in any order); closing the iterator stops the work. :func:`make_backend`
builds one from the ``sweep`` command's options. ``fn`` runs one episode
(:func:`khepera_mj.runner.run_episode`) and must be a module-level function, so that it pickles.

Plug-in trackers and avoiders (``package.module:Name``) are imported in the workers: the process
pool's spawned workers inherit this process's ``sys.path``; a local Ray started here gets it on
``PYTHONPATH``, and so do the tasks sent to a Ray the caller started on this machine.
"""

from __future__ import annotations

import collections
import contextlib
import functools
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from khepera_mj.runner import error_row, one_line_error
from khepera_mj.study import Episode, StudyError

BACKENDS = ("process", "ray")
EpisodeFn = Callable[[Episode], dict[str, Any]]
Backend = Callable[[Sequence[Episode], EpisodeFn], Iterator[tuple[Episode, dict[str, Any]]]]
"""``backend(episodes, fn)`` yields ``(episode, row)`` as each episode finishes."""


def make_backend(
    name: str,
    workers: int | None = None,
    *,
    ray_address: str | None = None,
    start_method: str = "spawn",
) -> Backend:
    """The backend ``name`` (``process`` or ``ray``) with its options bound.

    Args:
        name: ``process`` (a pool of local worker processes) or ``ray``.
        workers: Parallel episodes (default ``os.cpu_count()``); for Ray, the CPUs of a local
            Ray started here (a cluster's own otherwise).
        ray_address: A running Ray cluster (``ray://host:10001``, ``auto``); Ray only.
        start_method: ``spawn`` or ``forkserver`` for the process pool (never ``fork``:
            MuJoCo and EGL contexts must not be forked).

    Raises:
        StudyError: A bad option, in one line.
    """
    if name not in BACKENDS:
        raise StudyError(f"--backend {name}: expected one of {', '.join(BACKENDS)}")
    if workers is not None and (isinstance(workers, bool) or workers < 1):
        raise StudyError(f"--workers {workers}: expected an integer >= 1")
    if start_method not in ("spawn", "forkserver"):
        raise StudyError(f"start_method {start_method!r}: expected 'spawn' or 'forkserver'")
    if ray_address and name != "ray":
        raise StudyError("--ray-address: only with --backend ray")
    if name == "process":
        count = workers or os.cpu_count() or 1
        return functools.partial(process_backend, workers=count, start_method=start_method)
    return functools.partial(ray_backend, workers=workers, address=ray_address)


def _worker_main(conn, fn: EpisodeFn) -> None:
    # Ctrl-C reaches the whole process group: the main process decides what stops, and when.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(ImportError):
        import khepera_mj.evaluation  # noqa: F401 (import MuJoCo once, while the pool starts)
    while True:
        try:
            episode = conn.recv()
        except (EOFError, OSError):
            return
        if episode is None:
            return
        try:
            conn.send(fn(episode))
        except (BrokenPipeError, OSError):
            return


def process_backend(
    episodes: Sequence[Episode], fn: EpisodeFn, *, workers: int, start_method: str = "spawn"
) -> Iterator[tuple[Episode, dict[str, Any]]]:
    """A pool of long-lived worker processes, one episode each at a time.

    Written over :mod:`multiprocessing` rather than ``concurrent.futures`` because a worker
    that dies (a segfault) must cost only its own episode, which an executor cannot tell.
    """
    import multiprocessing
    from multiprocessing.connection import wait

    ctx = multiprocessing.get_context(start_method)
    queue = collections.deque(episodes)
    busy: dict[Any, tuple[Any, Episode]] = {}  # connection -> (process, episode)

    def start(episode: Episode) -> None:
        parent, child = ctx.Pipe()
        process = ctx.Process(target=_worker_main, args=(child, fn), daemon=True)
        process.start()
        child.close()
        give(parent, process, episode)

    def give(conn, process, episode: Episode) -> None:
        try:
            conn.send(episode)
        except OSError:
            # The worker died after its last row: this episode never reached it.
            conn.close()
            process.join(timeout=5)
            queue.appendleft(episode)
            start(queue.popleft())
            return
        busy[conn] = (process, episode)

    try:
        for _ in range(min(workers, len(queue))):
            start(queue.popleft())
        while busy:
            for conn in wait(list(busy)):
                process, episode = busy.pop(conn)
                try:
                    row = conn.recv()
                except Exception:
                    conn.close()
                    process.join(timeout=5)
                    row = error_row(
                        episode, f"WorkerDied: worker process exited with code {process.exitcode}"
                    )
                    if queue:
                        start(queue.popleft())
                    yield episode, row
                    continue
                if queue:
                    give(conn, process, queue.popleft())
                else:
                    with contextlib.suppress(OSError):
                        conn.send(None)
                    conn.close()
                    process.join(timeout=5)
                yield episode, row
    finally:
        for conn, (process, _) in busy.items():
            process.terminate()
            conn.close()
        for process, _ in busy.values():
            process.join(timeout=5)
            if process.is_alive():
                process.kill()
                process.join()


def _import_path() -> str:
    """``PYTHONPATH`` for Ray workers: this checkout, then this process's own ``sys.path``
    entries outside the interpreter's prefix (a user's plug-in folders), then the old value."""
    prefixes = {Path(p).resolve() for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    entries = [str(Path(__file__).resolve().parents[1])]
    for entry in sys.path:
        path = Path(entry or os.getcwd()).resolve()
        if path.is_dir() and not any(path.is_relative_to(p) for p in prefixes):
            entries.append(str(path))
    entries += [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    return os.pathsep.join(dict.fromkeys(entries))


def _uses_plugins(episodes: Sequence[Episode]) -> bool:
    navigators = (e.scenario_data["navigator"] for e in episodes)
    return any(":" in n["tracker"] or ":" in n["avoider"] for n in navigators)


def ray_backend(
    episodes: Sequence[Episode], fn: EpisodeFn, *, workers: int | None, address: str | None
) -> Iterator[tuple[Episode, dict[str, Any]]]:
    """Ray tasks on ``ray.init(address=...)``, or a local Ray when no address is given.

    A Ray already initialised by the caller is used as it is; when the study names plug-in
    controllers, its tasks get this process's import path (see :func:`_import_path`), which
    serves a Ray on this machine. A local Ray started here gets the same path, so that its
    workers find the package and the plug-ins when they are not installed; a cluster's workers
    must have khepera-mj and the plug-ins installed.
    """
    try:
        import ray
    except ImportError:
        raise StudyError(
            "--backend ray: Ray is not installed (pip install 'khepera-mj[ray]')"
        ) from None
    started = False
    options: dict[str, Any] = {"num_cpus": 1, "max_retries": 0}
    if not ray.is_initialized():
        import logging

        settings: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
        if address:
            ray.init(address=address, **settings)
        else:
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                runtime_env={"env_vars": {"PYTHONPATH": _import_path(), "MUJOCO_GL": "egl"}},
                **settings,
            )
        started = True
    if _uses_plugins(episodes) and not started:
        options["runtime_env"] = {"env_vars": {"PYTHONPATH": _import_path()}}
    remote = ray.remote(**options)(fn)
    window = max(1, 2 * int(ray.cluster_resources().get("CPU", 1)))
    queue = collections.deque(episodes)
    in_flight: dict[Any, Episode] = {}
    try:
        while queue or in_flight:
            while queue and len(in_flight) < window:
                episode = queue.popleft()
                in_flight[remote.remote(episode)] = episode
            ready, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in ready:
                episode = in_flight.pop(ref)
                try:
                    row = ray.get(ref)
                except ray.exceptions.RayError as err:
                    row = error_row(episode, one_line_error(err))
                yield episode, row
    finally:
        for ref in in_flight:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
