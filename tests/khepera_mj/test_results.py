"""The README's results block: which episodes it runs, how it judges each claim, the rewrite."""

from __future__ import annotations

import pytest

from khepera_mj import results
from khepera_mj.errors import UserInputError


def fake_metrics(scenario: str, tracker: str, avoider: str, overrides: dict) -> dict:
    # The SMC is steadier only on the paper's route; wall-following is slower everywhere.
    paper_route = overrides.get("planner.shortcut") is False
    rmse = {"smc": 0.004, "fuzzy": 0.018, "kanayama": 0.003}[tracker]
    variation = {"smc": 0.06, "fuzzy": 0.05, "kanayama": 0.055}[tracker]
    if paper_route and tracker == "smc":
        variation = 0.02
    return {
        "tracking_rmse_m": rmse,
        "cross_track_rmse_m": rmse / 2,
        "wheel_speed_variation": variation,
        "reference_wheel_speed_variation": 0.05,
        "travel_time_s": 40.0 + (avoider == "wall-following") + (tracker == "fuzzy"),
        "collisions": 1 if scenario == "paper-s4" else 0,
        "reached_goal": True,
        "avoidance_time_s": 3.0,
        "min_clearance_m": -0.01 if scenario == "paper-s4" else 0.01,
    }


@pytest.fixture(scope="module")
def data():
    calls = []

    def run(*args):
        calls.append(args)
        return fake_metrics(*args)

    out = results.collect(run=run)
    out["calls"] = calls
    return out


def test_collect_runs_each_claim_once_and_the_tracking_claims_on_both_routes(data):
    keys = [f"{s}/{t}/{a}/{o}" for s, t, a, o in data["calls"]]
    assert len(keys) == len(set(keys)) == 13
    paper_route = [c for c in data["calls"] if c[3] == results.PAPER_ROUTE]
    assert {(s, t) for s, t, _, _ in paper_route} == {("paper-tracking", "smc"),
                                                       ("paper-tracking", "fuzzy")}  # fmt: skip
    assert data["plans"]["off"][0] > data["plans"]["on"][0] >= 1.0


def test_markdown_judges_each_claim_from_the_numbers(data):
    rows = results.markdown(data).splitlines()
    verdict = {row.split(" | ")[0]: row.rsplit(" | ", 1)[1] for row in rows[2:]}
    assert verdict["| SMC tracks the reference more precisely than the fuzzy tracker "
                   "(tracking-only scenario)"] == "yes / yes |"  # fmt: skip
    assert verdict["| SMC's wheel velocities are steadier"] == "no / yes |"
    assert verdict["| SMC reaches the target sooner"] == "yes / yes |"
    assert verdict["| paper-s4: the robot avoids a moving obstacle (0.3 m/s) and returns to "
                   "its reference"] == "no |"  # fmt: skip
    assert "SMC 0.020, fuzzy 0.050" in "\n".join(rows)


def test_write_readme_replaces_only_the_block(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{results.BEGIN}\nold\n{results.END}\noutro\n", encoding="utf-8")
    results.write_readme(readme, "| new |")
    text = readme.read_text(encoding="utf-8")
    assert text.startswith("intro\n") and text.endswith("\noutro\n")
    assert "| new |" in text and "old" not in text and results.COMMAND in text
    readme.write_text("no markers", encoding="utf-8")
    with pytest.raises(UserInputError, match="markers"):
        results.write_readme(readme, "| new |")
