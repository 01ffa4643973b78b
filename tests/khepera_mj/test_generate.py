"""Generated worlds, suites over them and the bench leaderboard."""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from khepera_mj.bench import PairSelection, parse_pairs, selection
from khepera_mj.cli import main
from khepera_mj.leaderboard import (
    compare_runs,
    comparison_table,
    leaderboard,
    leaderboard_table,
    mean_interval,
    median_interval,
    paired,
    wilson_interval,
)
from khepera_mj.scenario import ScenarioError, parse_scenario, to_toml_data
from khepera_mj.sweep import StudyError, load_study, read_results, run_study
from khepera_mj.worlds import GenerateError, generate_world, scenario_toml
from planners.world import WorldMap, distance_to_polyline

REPO_ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def worlds():
    """Two worlds of each kind, with unexpected obstacles and a mover (drawn once)."""
    options = {"unexpected": 2, "movers": 1}
    return {
        (kind, seed): generate_world(kind, seed, options)
        for kind in ("maze", "clutter", "rooms")
        for seed in (0, 1)
    }


def test_same_seed_same_bytes_other_seed_other_world(worlds):
    again = generate_world("clutter", 0, {"unexpected": 2, "movers": 1})
    assert scenario_toml(again) == scenario_toml(worlds["clutter", 0])
    assert scenario_toml(worlds["clutter", 1]) != scenario_toml(worlds["clutter", 0])


def test_file_round_trips_through_the_parser(worlds):
    for world in worlds.values():
        text = scenario_toml(world, "a header\nof two lines")
        assert text.startswith("# a header\n# of two lines\n")
        parsed = parse_scenario(tomllib.loads(text), "gen.toml")
        assert to_toml_data(parsed) == to_toml_data(world)
        assert dict(parsed.meta)["generator"] == world.meta[0][1]


def test_worlds_are_what_the_options_ask_for(worlds):
    from khepera_mj.task import plan_reference

    for (kind, _), world in worlds.items():
        meta = dict(world.meta)
        assert meta["generator"] == kind
        static = [u for u in world.unexpected if u.moving is None]
        moving = [u for u in world.unexpected if u.moving is not None]
        assert len(static) == 2 and len(moving) == 1
        # The planner plans it (the route the metrics were measured on).
        _, trajectory = plan_reference(world)
        assert trajectory.length_m == pytest.approx(meta["route_length_m"], rel=1e-3)
        route = trajectory.polyline(step_m=0.01)
        # "on the route": every static unexpected obstacle's centre lies on it.
        for u in static:
            assert distance_to_polyline([[u.shape.x_m, u.shape.y_m]], route)[0] < 0.01
        # The mover's path crosses the route.
        path = np.linspace(*np.asarray(moving[0].moving.path_m), 200)
        assert distance_to_polyline(path, route).min() < 0.01
        assert meta["unexpected_on_route"] == 3
        # Far apart, and the time limit scales with the route.
        width, height = world.arena_size_m
        assert meta["straight_line_m"] > 0.4 * math.hypot(width, height)
        expected = math.ceil(2.5 * meta["route_length_m"] / 0.15 + 20.0)
        assert world.physics.time_limit_s == pytest.approx(expected, abs=1.0)
        # Every unexpected obstacle is clear of the known ones.
        known = WorldMap(width, height, world.known)
        for u in static:
            assert known.obstacle_clearance([[u.shape.x_m, u.shape.y_m]])[0] > u.shape.radius_m


def test_more_worlds_of_each_kind_plan():
    for kind in ("maze", "clutter", "rooms"):
        for seed in range(10, 13):
            world = generate_world(kind, seed, {"unexpected": 1})
            assert dict(world.meta)["tortuosity"] >= 1.0


@pytest.mark.parametrize(
    ("kind", "options", "message"),
    [
        ("maze", {"corridor": 0.2}, "corridor: 0.2 m is narrower than the planner needs"),
        ("maze", {"density": 0.1}, "density: not an option of maze"),
        ("clutter", {"density": 0.7}, "density: expected at most 0.5"),
        ("clutter", {"placement": "under"}, "placement: expected one of on, near, anywhere"),
        ("rooms", {"rooms": [6, 6]}, "too small for a 0.4 m door"),
        ("clutter", {"mover_speed": [0.2, 0.1]}, "mover_speed: expected [low, high]"),
        ("forest", {}, "kind 'forest': expected one of maze, clutter, rooms"),
    ],
)
def test_impossible_requests_are_one_line_errors(kind, options, message):
    with pytest.raises(GenerateError, match=message.replace("[", r"\[")) as err:
        generate_world(kind, 0, options)
    assert "\n" not in str(err.value)


def test_a_crowded_floor_says_why_it_could_not_be_drawn():
    with pytest.raises(GenerateError, match="no usable world in 25 draws"):
        generate_world("clutter", 0, {"arena": [1.0, 1.0], "density": 0.5})


def test_meta_table_accepts_scalars_and_lists_only():
    data = tomllib.loads(
        'name = "m"\n[arena]\nsize = [1.0, 1.0]\n[start]\npose = [0.2, 0.2, 0.0]\n'
        '[goal]\nposition = [0.8, 0.8]\n[meta]\nkind = "x"\nn = 3\nsizes = [0.1, 0.2]\n'
    )
    assert dict(parse_scenario(data, "m.toml").meta) == {"kind": "x", "n": 3, "sizes": (0.1, 0.2)}
    data["meta"]["nested"] = {"a": 1}
    with pytest.raises(ScenarioError, match=r"m.toml: meta.nested: expected a finite number"):
        parse_scenario(data, "m.toml")


def test_cli_generate_writes_a_file_and_rejects_bad_options(tmp_path, capsys):
    out = tmp_path / "m.toml"
    assert main(["generate", "maze", "--seed", "3", "--unexpected", "1", "-o", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("# Generated by: khepera-mj generate maze --seed 3 --unexpected 1\n")
    assert "[meta]" in text and "characteristic_dimension_m = " in text
    assert main(["generate", "maze", "--seed", "3", "--corridor", "0.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("khepera-mj: error: corridor: 0.1 m") and "\n" not in err
    assert main(["generate", "maze", "--seed", "3", "-o", str(tmp_path / "m.json")]) == 2


# ----------------------------------------------------------------------------------------------
# Suites.

FAMILY_STUDY = """
name = "family"
seeds = 1
[scenario]
generate = "clutter"
worlds = [4, 5]
density = [0.05, 0.1]
arena = [1.5, 1.5]
[axes]
tracker = ["smc", "fuzzy"]
"""


def _write(tmp_path: Path, text: str, name: str = "family.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_study_over_a_family_sweeps_the_map_seed_and_the_options(tmp_path):
    study = load_study(_write(tmp_path, FAMILY_STUDY))
    assert study.size == 2 * 2 * 2
    episodes = study.episodes()
    assert [e.key for e in episodes[:3]] == [
        "generate.density=0.05,generate.seed=4,navigator.tracker=smc,seed=0",
        "generate.density=0.05,generate.seed=4,navigator.tracker=fuzzy,seed=0",
        "generate.density=0.05,generate.seed=5,navigator.tracker=smc,seed=0",
    ]
    header = episodes[1].header()
    assert header["generate.seed"] == 4 and header["generate.density"] == 0.05
    assert header["tracker"] == "fuzzy" and header["scenario"] == "clutter-s4"
    assert len({e.config_sha for e in episodes}) == len(episodes)
    assert [e.config_sha for e in load_study(_write(tmp_path, FAMILY_STUDY)).episodes()] == [
        e.config_sha for e in episodes
    ]
    world = episodes[1].scenario()
    assert world.navigator.tracker == "fuzzy" and world.arena_size_m == (1.5, 1.5)
    assert world.meta == generate_world("clutter", 4, {"density": 0.05, "arena": [1.5, 1.5]}).meta


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ("worlds = [4, 5]", None),
        ("worlds = 0", "scenario.worlds: expected a count >= 1"),
        ('generate = "forest"', "kind 'forest'"),
        ("density = [0.05, 0.9]", "scenario.density: expected at most 0.5"),
        ("density = [0.05, 0.05]", r"scenario.density\[1\]: 0.05 appears twice"),
        ("corridor = 0.4", "scenario.corridor: not an option of clutter"),
    ],
)
def test_family_errors_name_the_file_and_the_key(tmp_path, change, message):
    key = change.split(" =")[0]
    lines = [line for line in FAMILY_STUDY.splitlines() if not line.startswith(f"{key} =")]
    text = "\n".join(lines).replace("[axes]", f"{change}\n[axes]")
    path = _write(tmp_path, text)
    if message is None:
        load_study(path)
        return
    with pytest.raises(StudyError, match=message) as err:
        load_study(path)
    assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)


def test_built_in_suites_have_100_worlds_and_six_pairs():
    for name in ("mazes-100", "clutter-100"):
        study = load_study(name)
        assert study.family.size == 100 and study.size == 600


def _fake_episode(episode):
    """A results row without physics: the world's meta, success when the map seed is even."""
    from khepera_mj.sweep import code_digest

    world = episode.scenario()
    even = episode.scenario_data["map_seed"] % 2 == 0
    fuzzy = episode.header()["avoider"] == "fuzzy"
    return {
        **episode.header(),
        "code_sha": code_digest(),
        "error": None,
        "warnings": [],
        "meta": {k: list(v) if isinstance(v, tuple) else v for k, v in world.meta},
        "reached_goal": even or fuzzy,
        "travel_time_s": 20.0 + (0.0 if fuzzy else 5.0) if (even or fuzzy) else None,
        "collisions": 0,
        "path_length_m": dict(world.meta)["shortest_length_m"] * 1.1,
        "tracking_rmse_m": 0.01,
    }


def test_bench_runs_the_chosen_pairs_resumably(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(REPO_ROOT))
    text = FAMILY_STUDY.replace("density = [0.05, 0.1]\n", "").replace(
        '[axes]\ntracker = ["smc", "fuzzy"]\n', ""
    )
    study = load_study(_write(tmp_path, text))
    chosen = selection(study, parse_pairs("smc+fuzzy,smc+wall-following"))
    assert isinstance(chosen, PairSelection) and len(chosen.episodes()) == 4
    out = tmp_path / "family.jsonl"
    first = run_study(chosen, out, workers=1, progress=False, episode_fn=_fake_episode)
    assert first.ran == 4 and first.complete
    again = run_study(chosen, out, workers=1, progress=False, episode_fn=_fake_episode)
    assert again.ran == 0 and again.skipped == 4
    rows = read_results(out)
    board = leaderboard(rows)
    assert [e["pair"] for e in board] == ["smc+fuzzy", "smc+wall-following"]
    assert board[0]["success_rate"] == 1.0 and board[1]["success_rate"] == 0.5
    assert board[0]["path_ratio"][0] == pytest.approx(1.1)
    (compared,) = paired(rows)
    assert (compared["only_fuzzy"], compared["only_wall"], compared["both"]) == (1, 0, 1)
    assert compared["time_diff_s"][0] == pytest.approx(-5.0)
    with pytest.raises(StudyError, match="--pairs smc\\+walls: expected TRACKER\\+AVOIDER"):
        parse_pairs("smc+walls")
    json.dumps(board)  # plain data


def _row(key, reached, time_s=None, contacts=0, at_fault=0, config="c", pair=("smc", "fuzzy")):
    return {
        "key": key,
        "config_sha": config,
        "tracker": pair[0],
        "avoider": pair[1],
        "error": None,
        "reached_goal": reached,
        "travel_time_s": time_s,
        "collisions": contacts,
        "at_fault_contacts": at_fault,
        "passive_contacts": contacts - at_fault,
        "path_length_m": 2.0,
        "final_goal_distance_m": 0.05 if reached else 1.0,
    }


def test_two_runs_of_the_same_episodes_compare_episode_by_episode():
    baseline = [
        _row("a", True, 30.0),
        _row("b", True, 40.0, contacts=2, at_fault=1),
        _row("c", False, contacts=5, at_fault=2),
        _row("d", False),
        _row("e", True, 20.0, pair=("fuzzy", "fuzzy")),
        _row("x", True, 10.0),  # not in the run
        _row("f", True, 10.0, config="other"),  # the same key, another configuration
    ]
    run = [
        _row("a", True, 30.0),  # identical
        _row("b", False, contacts=1, at_fault=1),  # lost the goal, still a contact
        _row("c", True, 50.0),  # gained the goal, no contact now
        _row("d", True, 45.0),  # gained
        _row("e", True, 25.0, pair=("fuzzy", "fuzzy")),  # both solved, 5 s slower
        _row("f", True, 10.0),
        _row("y", True, 10.0),  # not in the baseline
    ]
    out = compare_runs(run, baseline)
    assert (out["matched"], out["only_run"], out["only_baseline"], out["other_config"]) == (
        5,
        1,
        1,
        1,
    )
    *pairs, every = out["groups"]
    assert [g["label"] for g in pairs] == ["fuzzy+fuzzy", "smc+fuzzy"] and every["label"] == "all"
    assert every["episodes"] == 5 and every["identical"] == 1
    goal = every["goal"]
    assert (goal["run"], goal["baseline"], goal["only_run"], goal["only_baseline"]) == (4, 3, 2, 1)
    assert goal["p"] == pytest.approx(1.0)  # 2 against 1 discordant: exact binomial, two-sided
    free = every["free"]
    assert (free["run"], free["baseline"], free["only_run"], free["only_baseline"]) == (4, 3, 1, 0)
    assert every["at_fault"] == (1, 3) and every["passive"] == (0, 4)
    assert every["both_solved"] == 2 and every["time_diff_s"][0] == pytest.approx(2.5)
    assert pairs[0]["time_diff_s"][0] == pytest.approx(5.0)
    # Eight discordant episodes all one way: p = 2 / 2^8.
    many = [_row(str(i), True, 10.0) for i in range(8)]
    fewer = [_row(str(i), False) for i in range(8)]
    assert compare_runs(many, fewer)["groups"][-1]["goal"]["p"] == pytest.approx(2 / 256)
    table = comparison_table(out)
    assert "4 / 3" in table and "2 / 1" in table and table.count("\n") == 4
    assert compare_runs(run, [])["matched"] == 0


def test_the_avoiders_compared_over_all_trackers_pool_the_pairs_of_episodes():
    rows = []
    for tracker, fuzzy_solves, wall_solves in (("smc", 3, 1), ("kanayama", 2, 0)):
        for world in range(3):
            for avoider, solves in (("fuzzy", fuzzy_solves), ("wall-following", wall_solves)):
                rows.append(
                    {
                        **_row(
                            f"generate.seed={world},navigator.tracker={tracker},"
                            f"navigator.avoider={avoider},seed=0",
                            world < solves,
                            30.0 + (avoider == "fuzzy"),
                            pair=(tracker, avoider),
                        ),
                        "seed": 0,
                    }
                )
    *per_tracker, pooled = paired(rows)
    assert [p["tracker"] for p in per_tracker] == ["smc", "kanayama"]
    assert pooled["tracker"] == "all" and pooled["worlds"] == 6
    assert (pooled["only_fuzzy"], pooled["only_wall"], pooled["both"]) == (4, 0, 1)
    assert pooled["mcnemar_p"] == pytest.approx(2 / 16)
    assert pooled["time_diff_s"][0] == pytest.approx(1.0) and pooled["fuzzy_faster"] == 0


def test_the_leaderboard_counts_contacts_by_kind():
    rows = [_row("a", True, 30.0, contacts=3, at_fault=1), _row("b", True, 40.0)]
    (entry,) = leaderboard(rows)
    assert entry["at_fault_contacts"][0] == pytest.approx(0.5)
    assert entry["passive_contacts"][0] == pytest.approx(1.0)
    header = leaderboard_table([entry]).splitlines()[0]
    assert "at fault /episode" in header and "passive /episode" in header
    for row in rows:
        del row["at_fault_contacts"], row["passive_contacts"]
    assert "at fault" not in leaderboard_table(leaderboard(rows))


def test_bench_against_a_baseline_prints_the_comparison_and_rejects_bad_files(
    tmp_path, monkeypatch, capsys
):
    monkeypatch.syspath_prepend(str(REPO_ROOT))
    text = FAMILY_STUDY.replace("density = [0.05, 0.1]\n", "").replace(
        '[axes]\ntracker = ["smc", "fuzzy"]\n', ""
    )
    study_path = _write(tmp_path, text)
    chosen = selection(load_study(study_path), parse_pairs("smc+fuzzy"))
    out = tmp_path / "run.jsonl"
    run_study(chosen, out, workers=1, progress=False, episode_fn=_fake_episode)
    base = tmp_path / "base.jsonl"
    base.write_text(out.read_text())
    bench = ["bench", str(study_path), "--pairs", "smc+fuzzy", "--out", str(out), "--no-run"]
    assert main([*bench, "--against", str(base)]) == 0
    printed = capsys.readouterr().out
    assert "2 episodes in both (0 only here, 0 only there" in printed
    assert re.search(r"^all\s+2\s+2 / 2\s+0 / 0\s+1 ", printed, re.M)
    assert main([*bench, "--against", str(tmp_path / "missing.jsonl")]) == 2
    assert "missing.jsonl: no such results file" in capsys.readouterr().err
    base.write_text(json.dumps(_row("other", True, 1.0)) + "\n")
    assert main([*bench, "--against", str(base)]) == 2
    assert "no episode in common" in capsys.readouterr().err
    assert main(["bench", "clutter-100", "mazes-100", "--no-run", "--against", str(base)]) == 2
    assert "--against: only with a single SUITE" in capsys.readouterr().err


def test_a_leaderboard_says_when_and_where_its_rows_ran():
    from khepera_mj.bench import rows_ran

    rows = [
        {"finished_utc": "2026-12-15T11:00:00Z", "host": "b"},
        {"finished_utc": "2026-12-15T10:00:00Z", "host": "a"},
        {"key": "an old row"},
    ]
    assert rows_ran(rows) == (
        "rows finished 2026-12-15T10:00:00Z to 2026-12-15T11:00:00Z on a, b; "
        "1 rows without a record of when or where they ran"
    )
    assert rows_ran(rows[:1]) == "rows finished 2026-12-15T11:00:00Z on b"


def test_a_metric_every_world_shares_gets_no_difficulty_panel(tmp_path):
    from khepera_mj.leaderboard import difficulty_axes, plot_difficulty

    rows = [
        {
            "tracker": "smc",
            "avoider": "fuzzy",
            "reached_goal": i % 2 == 0,
            "travel_time_s": 30.0 + i,
            "meta": {"tortuosity": 1.0 + 0.1 * i, "unexpected_on_route": 3},
        }
        for i in range(6)
    ]
    varying, constant = difficulty_axes(rows)
    assert varying == [("tortuosity", "tortuosity")]
    assert constant == [("unexpected_on_route", "unexpected obstacles on the route", 3.0)]
    rows[0]["meta"]["unexpected_on_route"] = 2
    assert [k for k, _ in difficulty_axes(rows)[0]] == ["tortuosity", "unexpected_on_route"]
    assert difficulty_axes([{"meta": {}}]) == ([], [])
    assert plot_difficulty(rows, tmp_path / "b.png", "t").stat().st_size > 0


def test_interval_statistics_have_their_textbook_values():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    for trials in range(1, 201):  # the interval holds p, rounding or not (p = 0 and 1 above all)
        for solved in (0, trials):
            lo, hi = wilson_interval(solved, trials)
            assert lo <= solved / trials <= hi
    mean, lo, hi = mean_interval([0, 0, 0, 0, 1], lower_bound=0.0)  # a count: not below 0
    assert (mean, lo) == (0.2, 0.0) and hi == pytest.approx(
        0.2 + 2.7764 * math.sqrt(0.2) / math.sqrt(5), abs=1e-3
    )
    assert mean_interval([0, 0, 0, 0, 1])[1] < 0.0  # the plain t interval
    # n = 10: P(B <= 1) = 1.1 % <= 2.5 % < P(B <= 2) = 5.5 %, so the interval is [x_2, x_9].
    assert median_interval(list(range(1, 11))) == (5.5, 2.0, 9.0)
    assert all(math.isnan(v) for v in median_interval([]))


CROSSING_OPTIONS = {
    "movers": 2,
    "mover_speed": [0.05, 0.3],
    "mover_radius": [0.04, 0.1],
    "mover_angle": [30.0, 150.0],
    "mover_timing": [-3.0, 3.0],
}


def _crossing_facts(scenario):
    """For each mover: (angle to the route deg, radius, speed, when it reaches the route minus
    when the reference does, s)."""
    import math

    import numpy as np

    from khepera_mj.task import plan_reference

    _, reference = plan_reference(scenario)
    route = reference.polyline(step_m=0.005)
    facts = []
    for u in scenario.unexpected:
        (ax, ay), (bx, by) = u.moving.path_m
        line = np.linspace((ax, ay), (bx, by), 400)
        gaps = np.hypot(*(line[:, None, :] - route[None, :, :]).transpose(2, 0, 1))
        i, j = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
        assert gaps[i, j] < 0.01  # the path crosses the route
        tangent = route[min(j + 1, len(route) - 1)] - route[max(j - 1, 0)]
        direction = np.array([bx - ax, by - ay])
        cosine = abs(tangent @ direction) / np.hypot(*tangent) / np.hypot(*direction)
        angle = math.degrees(math.acos(min(cosine, 1.0)))
        reached_s = u.moving.pause_s + np.hypot(*(line[i] - (ax, ay))) / u.moving.speed_mps
        s = reference.nearest_arclength(route[j])
        facts.append(
            (
                angle,
                u.shape.radius_m,
                u.moving.speed_mps,
                reached_s - reference.time_at_arclength(s),
            )
        )
    return facts


@pytest.mark.parametrize("kind, options", [("clutter", {}), ("builtin", {"map": "paper-s3"})])
def test_crossing_movers_cross_at_the_angle_speed_size_and_time_asked(kind, options):
    scenario = generate_world(kind, 3, {**CROSSING_OPTIONS, **options})
    movers = [u for u in scenario.unexpected if u.moving is not None]
    assert len(movers) == 2
    for angle, radius, speed, early_late_s in _crossing_facts(scenario):
        # The route's angle (either way round) to the path, 30-150 deg asked: 30-90 seen.
        assert 30.0 - 1.0 <= angle <= 90.0 + 1e-9
        assert 0.04 <= radius <= 0.1 and 0.05 <= speed <= 0.3
        assert -3.0 - 0.1 <= early_late_s <= 3.0 + 0.1


def test_a_builtin_map_keeps_its_known_obstacles_start_goal_and_planner():
    from khepera_mj.scenario import load_scenario

    base = load_scenario("paper-s1")
    scenario = generate_world(
        "builtin", 0, {"map": "paper-s1", "movers": 1, "mover_timing": [0, 0]}
    )
    assert scenario.known == base.known and scenario.goal_xy_m == base.goal_xy_m
    assert scenario.start_pose[:2] == base.start_pose[:2] and scenario.planner == base.planner
    assert (
        generate_world("builtin", 0, {"map": "paper-s1", "movers": 1, "mover_timing": [0, 0]})
        == scenario
    )


@pytest.mark.parametrize(
    "options, message",
    [
        ({"mover_angle": [100.0, 40.0]}, "mover_angle: expected [low, high]"),
        ({"mover_angle": [30.0, 180.0]}, "mover_angle: expected angles in (0, 180)"),
        ({"mover_radius": [0.1, 0.5]}, "mover_radius: expected at most 0.3 m"),
        ({"map": "no-such-map"}, "map: expected one of"),
    ],
)
def test_bad_crossing_options_are_one_line(options, message):
    kind = "builtin" if "map" in options else "clutter"
    with pytest.raises(GenerateError, match=re.escape(message)):
        generate_world(kind, 0, options)
