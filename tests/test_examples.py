"""examples/pure_pursuit.py as a user would use it: a tracker outside the package, named as
``module:Class``, through ``khepera-mj run``, ``compare``, a two-worker sweep, a Ray sweep and
``khepera_mj.evaluate(tracker=instance)``.

The module is copied to a temporary folder outside the repository, so that only the plug-in
machinery (the working directory on the path, spawned workers' inherited ``sys.path``, Ray's
runtime environment) can make it importable.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.sim

REPO_ROOT = Path(__file__).resolve().parents[1]
TINY = REPO_ROOT / "tests" / "khepera_mj" / "data" / "tiny.toml"
SPEC = "pure_pursuit:PurePursuit"
STUDY = f"""
name = "pp-study"
scenario = "tiny.toml"
seeds = 2
[axes]
tracker = ["{SPEC}"]
[fixed]
disturbances.ir_noise = 0.002
"""


@pytest.fixture(scope="module")
def user_dir(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("user")
    shutil.copy(REPO_ROOT / "examples" / "pure_pursuit.py", folder / "pure_pursuit.py")
    shutil.copy(TINY, folder / "tiny.toml")
    (folder / "study.toml").write_text(STUDY, encoding="utf-8")
    return folder


def _cli(folder: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(
        [sys.executable, "-m", "khepera_mj.cli", *args],
        cwd=folder,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_the_example_is_short_and_uses_only_the_protocol():
    text = (REPO_ROOT / "examples" / "pure_pursuit.py").read_text(encoding="utf-8")
    assert len(text.splitlines()) < 60
    assert "import khepera_mj" not in text and "from khepera_mj" not in text
    assert "controllers" not in text


def test_run_reaches_the_goal_on_paper_tracking(user_dir):
    done = _cli(user_dir, "run", "paper-tracking", "--tracker", SPEC, "--metrics", "m.json")
    assert done.returncode == 0, done.stderr
    metrics = json.loads((user_dir / "m.json").read_text())
    assert metrics["tracker"] == SPEC
    assert metrics["reached_goal"] and metrics["collisions"] == 0, metrics
    assert metrics["cross_track_rmse_m"] < 0.03


def test_a_bad_spec_exits_2_with_one_line(user_dir):
    done = _cli(user_dir, "run", "paper-tracking", "--tracker", "pure_pursuit:Pursuit")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "khepera-mj: error: --tracker: 'pure_pursuit:Pursuit': module 'pure_pursuit' has no "
        "attribute 'Pursuit'"
    ]


def test_compare_and_the_process_pool_and_ray_sweeps_agree(user_dir, monkeypatch):
    done = _cli(
        user_dir, "compare", "tiny.toml", "--trackers", SPEC, "--avoiders", "fuzzy",
        "--json", "c.json", "--quiet",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    (compared,) = json.loads((user_dir / "c.json").read_text())
    assert compared["tracker"] == SPEC and compared["reached_goal"]

    done = _cli(user_dir, "sweep", "study.toml", "--workers", "2", "--out", "pool.jsonl")
    assert done.returncode == 0, done.stderr
    from khepera_mj.sweep import compare_rows, load_study, read_results, run_study

    pool = read_results(user_dir / "pool.jsonl")
    assert len(pool) == 2 and all(r["error"] is None and r["reached_goal"] for r in pool)

    # In this process: the user's folder on sys.path, as a script beside the module has it.
    monkeypatch.syspath_prepend(str(user_dir))
    importlib.invalidate_caches()
    from khepera_mj.evaluation import evaluate

    pure_pursuit = importlib.import_module("pure_pursuit")
    result = evaluate(
        user_dir / "tiny.toml",
        tracker=pure_pursuit.PurePursuit(),
        seed=0,
        overrides={"disturbances.ir_noise": 0.002},
    )
    row = next(r for r in pool if r["seed"] == 0)
    for key, value in result.metrics.items():
        if key not in ("wall_time_s", "scenario"):
            assert row[key] == pytest.approx(value, nan_ok=True), key

    pytest.importorskip("ray")
    study = load_study(user_dir / "study.toml")
    summary = run_study(study, user_dir / "ray.jsonl", backend="ray", workers=1, progress=False)
    assert summary.ran == 2 and summary.errors == 0, read_results(user_dir / "ray.jsonl")
    assert compare_rows(pool, read_results(user_dir / "ray.jsonl")) == []
