"""Peak resident memory of one ``run`` with video and of a 2-worker sweep, in subprocesses.

Each command runs in its own subprocess from the repository root (``python -m khepera_mj.cli``,
the ``khepera-mj`` console script's module). Two peaks are taken:

* the largest single process: a small wrapper process (a few MB) runs the command and reports
  ``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` once it has exited (Linux: the peak of the
  largest process among the command and the descendants it waited for). The wrapper is there
  because a child carries its parent's peak across ``fork`` and ``exec``: launched straight
  from a large benchmark process, every command would report at least that process's size;
* the process tree: the sum of the resident sets (``/proc/PID/statm``) of the command and all
  its descendants (the sweep's workers, the ffmpeg encoder), sampled every ``interval_s``; a
  short spike between samples can be missed.

The baseline, side by side, is a process that imports the package and builds and resets the
``paper-s1`` environment (the least any episode needs). The sweep is ``bench_sweep``'s tiny
study cut to one seed (4 short episodes: 2 frictions x 2 trackers) with ``--workers 2``.

Run: ``python benchmarks/bench_memory.py`` from the repository root. ``run()`` returns a dict.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if __package__ in (None, ""):
    sys.path.insert(0, str(ROOT))

from benchmarks.bench_sweep import TINY_SCENARIO, TINY_STUDY  # noqa: E402

_PAGE_KB = os.sysconf("SC_PAGE_SIZE") // 1024
BASELINE = "from khepera_mj.evaluation import load; load('paper-s1').reset()"
WRAPPER = (
    "import resource, subprocess, sys\n"
    "rc = subprocess.call(sys.argv[2:])\n"
    "with open(sys.argv[1], 'w') as f:\n"
    "    f.write(str(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss))\n"
    "sys.exit(rc)\n"
)


def _children(pid: int) -> list[int]:
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as f:
                out += [int(c) for c in f.read().split()]
    except OSError:
        pass
    return out


def _tree_rss_kb(pid: int) -> int:
    """Summed resident set (kB) of ``pid`` and its descendants (0 for any already gone)."""
    total, stack, seen = 0, [pid], set()
    while stack:
        p = stack.pop()
        if p in seen:
            continue
        seen.add(p)
        try:
            with open(f"/proc/{p}/statm") as f:
                total += int(f.read().split()[1]) * _PAGE_KB
        except OSError:
            continue
        stack += _children(p)
    return total


def measure(args: list[str], interval_s: float = 0.05) -> dict:
    """Runs ``args`` from the repository root; returns its memory peaks (MB) and wall time.

    Returns keys: max_process_mb, tree_mb, wall_s, returncode.

    Raises:
        RuntimeError: If the command fails (its stderr tail in the message).
    """
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    with tempfile.TemporaryFile() as err, tempfile.TemporaryDirectory() as folder:
        report = Path(folder) / "maxrss"
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-c", WRAPPER, str(report), *args],
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
        tree_kb = 0
        while proc.poll() is None:
            # The wrapper itself is left out: only the command and its descendants count.
            tree_kb = max(tree_kb, sum(_tree_rss_kb(c) for c in _children(proc.pid)))
            time.sleep(interval_s)
        wall = time.perf_counter() - t0
        if proc.returncode:
            err.seek(0)
            tail = err.read().decode(errors="replace")[-600:]
            raise RuntimeError(f"{' '.join(args)} exited {proc.returncode}: {tail}")
        max_kb = int(report.read_text())  # kB on Linux
    return {
        "max_process_mb": max_kb / 1024,
        "tree_mb": max(tree_kb, max_kb) / 1024,
        "wall_s": wall,
        "returncode": proc.returncode,
    }


def run(scenario: str = "paper-s1") -> dict:
    """Baseline, one ``run SCENARIO --video`` and a 2-worker tiny sweep, one after another.

    Returns keys: baseline, run_video, sweep_2 (each a :func:`measure` dict) and the ratios
    run_video_ratio (largest process / baseline), sweep_tree_ratio (tree / baseline).
    """
    py = sys.executable
    with tempfile.TemporaryDirectory() as folder:
        base = Path(folder)
        (base / "tiny.toml").write_text(TINY_SCENARIO, encoding="utf-8")
        study = TINY_STUDY.replace("seeds = 4", "seeds = 1")
        if study == TINY_STUDY:
            raise RuntimeError("bench_sweep.TINY_STUDY changed: update the seeds line here")
        (base / "study.toml").write_text(study, encoding="utf-8")
        baseline = measure([py, "-c", BASELINE])
        run_video = measure(
            [py, "-m", "khepera_mj.cli", "run", scenario, "--quiet", "--video", str(base / "r.mp4")]
        )
        sweep = measure(
            [
                py,
                "-m",
                "khepera_mj.cli",
                "sweep",
                str(base / "study.toml"),
                "--workers",
                "2",
                "--out",
                str(base / "rows.jsonl"),
                "--quiet",
            ]
        )
    return {
        "baseline": baseline,
        "run_video": run_video,
        "sweep_2": sweep,
        "run_video_ratio": run_video["max_process_mb"] / baseline["max_process_mb"],
        "sweep_tree_ratio": sweep["tree_mb"] / baseline["max_process_mb"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-s1")
    args = parser.parse_args()
    r = run(args.scenario)
    print(f"{'command':34s} {'largest MB':>10s} {'tree MB':>8s} {'wall s':>7s}")
    for label, key in (
        ("baseline (import + env reset)", "baseline"),
        (f"run {args.scenario} --video", "run_video"),
        ("sweep 4 episodes, 2 workers", "sweep_2"),
    ):
        m = r[key]
        print(f"{label:34s} {m['max_process_mb']:10.0f} {m['tree_mb']:8.0f} {m['wall_s']:7.1f}")


if __name__ == "__main__":
    main()
