"""The scenario file format: built-ins load, bad input fails with one line naming file and key."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from khepera_mj.scenario import (
    ScenarioError,
    apply_overrides,
    builtin_names,
    load_scenario,
    parse_override,
    parse_scenario,
    to_toml_data,
)

MINIMAL = """
name = "mine"
[arena]
size = [2.0, 1.5]
[[known]]
box = [0.8, 0.0, 0.9, 1.0]
[[unexpected]]
circle = [1.4, 0.75, 0.05]
[start]
pose = [0.2, 0.2, 0.0]
[goal]
position = [1.7, 0.3]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_builtins_are_the_papers_scenarios():
    assert set(builtin_names()) >= {
        "paper-tracking",
        "paper-s1",
        "paper-s2",
        "paper-s3",
        "paper-s4",
    }
    for name in builtin_names():
        scenario = load_scenario(name)
        assert scenario.name == name
        assert scenario.source == f"builtin:{name}"


def test_paper_frame_mapping_at_5_mm_per_unit():
    s1 = load_scenario("paper-s1")
    assert s1.arena_size_m == (4.0, 4.0)
    assert s1.start_pose[:2] == pytest.approx((50 * 0.005, 750 * 0.005))
    assert s1.goal_xy_m == pytest.approx((600 * 0.005, 160 * 0.005))
    s2 = load_scenario("paper-s2")
    assert s2.start_pose[:2] == pytest.approx(s1.goal_xy_m)
    assert s2.goal_xy_m == pytest.approx(s1.start_pose[:2])
    s3 = load_scenario("paper-s3")
    assert s3.start_pose[:2] == pytest.approx((75.12 * 0.005, 732 * 0.005))
    assert s3.goal_xy_m == pytest.approx((678.6 * 0.005, 101 * 0.005))
    s4 = load_scenario("paper-s4")
    moving = [u for u in s4.unexpected if u.moving is not None]
    assert len(moving) == 1 and moving[0].moving.speed_mps == pytest.approx(0.3)
    assert not load_scenario("paper-tracking").unexpected


def test_user_file_defaults(tmp_path):
    scenario = load_scenario(write(tmp_path, MINIMAL))
    assert scenario.arena_size_m == (2.0, 1.5)
    assert scenario.goal_tolerance_m == 0.05
    assert scenario.navigator.tracker == "smc"
    assert scenario.planner.nodes == 9
    assert len(scenario.known) == 1 and len(scenario.unexpected) == 1


def test_round_trip_through_toml_data(tmp_path):
    scenario = load_scenario("paper-s4")
    again = parse_scenario(to_toml_data(scenario), scenario.source)
    assert again == scenario


@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        (lambda t: t + "\ncolour = 'red'\n", "colour: unknown key"),
        (
            lambda t: t.replace("size = [2.0, 1.5]", "size = [2.0]"),
            "arena.size: expected a list of 2",
        ),
        (lambda t: t.replace("size = [2.0, 1.5]", 'size = ["a", 1.0]'), "arena.size[0]"),
        (lambda t: t.replace("box = [0.8", "boks = [0.8"), "known[0].boks: unknown key"),
        (lambda t: t.replace("pose = [0.2, 0.2, 0.0]", "pose = [0.85, 0.5, 0.0]"), "start.pose"),
        (
            lambda t: t.replace("position = [1.7, 0.3]", "position = [2.5, 0.3]"),
            "outside the arena",
        ),
        (lambda t: t + "\n[navigator]\ntracker = 'pid'\n", "navigator.tracker: expected one of"),
        (lambda t: t + "\n[navigator]\nspeed = -1.0\n", "navigator.speed"),
        (lambda t: t + "\n[navigator]\nreplan = 'yes'\n", "navigator.replan"),
        (lambda t: t + "\n[physics]\nfriction = 0\n", "physics.friction"),
        (lambda t: t + "\n[planner]\nnodes = 2.5\n", "planner.nodes: expected an integer"),
        (lambda t: t + "\n[planner]\nsharpness = 0\n", "planner.sharpness: expected a number > 0"),
        (lambda t: t + "\n[planner]\nsmooth = 1\n", "planner.smooth"),
        (lambda t: t.replace('name = "mine"', ""), "name: missing"),
        (
            lambda t: t.replace(
                "circle = [1.4, 0.75, 0.05]",
                "circle = [1.4, 0.75, 0.05]\n"
                "moving = { path = [[1.4, 0.5], [1.4, 2.0]], speed = 0.3 }",
            ),
            "moving.path[1]",
        ),
        (lambda t: t.replace("[arena]", "[arena"), "invalid TOML"),
    ],
)
def test_bad_input_names_file_and_key(tmp_path, edit, fragment):
    path = write(tmp_path, edit(MINIMAL))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    assert str(path) in message
    assert fragment in message


def test_start_inside_known_obstacle_names_it(tmp_path):
    text = MINIMAL.replace(
        "box = [0.8, 0.0, 0.9, 1.0]", "box = [0.8, 0.0, 0.9, 1.0]\nname = 'wall'"
    )
    text = text.replace("pose = [0.2, 0.2, 0.0]", "pose = [0.75, 0.5, 0.0]")
    with pytest.raises(ScenarioError, match=r"start\.pose.*known\[0\].*'wall'"):
        load_scenario(write(tmp_path, text))


def test_unknown_builtin_lists_the_builtins():
    with pytest.raises(ScenarioError, match="paper-s1"):
        load_scenario("paper-s9")


def test_overrides_are_validated():
    scenario = load_scenario("paper-s1")
    changed = apply_overrides(scenario, dict([parse_override("navigator.speed=0.2")]))
    assert changed.navigator.speed_mps == 0.2
    assert apply_overrides(scenario, {"navigator.tracker": "fuzzy"}).navigator.tracker == "fuzzy"
    assert scenario.navigator.replan is True
    off = apply_overrides(scenario, dict([parse_override("navigator.replan=false")]))
    assert off.navigator.replan is False
    with pytest.raises(ScenarioError, match=r"unknown key"):
        parse_override("navigator.colour=red")
    with pytest.raises(ScenarioError, match=r"navigator\.tracker"):
        apply_overrides(scenario, dict([parse_override("navigator.tracker=pid")]))
    with pytest.raises(ScenarioError, match=r"expected section\.key=value"):
        parse_override("navigator.speed")
    sharp = apply_overrides(scenario, dict([parse_override("planner.sharpness=100")]))
    assert sharp.planner.sharpness_1pm2 == 100.0 and scenario.planner.sharpness_1pm2 == 250.0
    assert scenario.planner.smooth is True  # the default
    assert apply_overrides(scenario, {"planner.smooth": False}).planner.smooth is False


def test_builtin_files_are_valid_toml_with_descriptions():
    from importlib import resources

    for name in builtin_names():
        text = (resources.files("khepera_mj") / "scenarios" / f"{name}.toml").read_text()
        data = tomllib.loads(text)
        assert data["description"]


def test_every_override_key_reaches_its_field():
    """Each --set key, given a value other than the current one, changes exactly that field."""
    import dataclasses

    from khepera_mj.scenario import SECTIONS, override_keys

    base = load_scenario("paper-s1")
    data = to_toml_data(base)
    for key in override_keys():
        section, *path = key.split(".")
        current = data[section]
        for part in path:
            current = current.get(part)  # None: an optional field left unset (not written)
        if isinstance(current, dict):  # a group's on/off shorthand
            current = current["enabled"]
        if isinstance(current, bool):
            new = not current
        elif isinstance(current, str):
            new = {"tracker": "fuzzy", "avoider": "wall-following"}.get(path[-1], "odometry")
        elif isinstance(current, int):
            new = current + 1
        elif isinstance(current, list):  # a tuple of numbers (the shield's speed scales)
            new = [0.5 * v for v in current]
        else:
            new = current * 0.5 if current else 0.01  # also an unset (None) optional number
        changed = apply_overrides(base, {key: new})
        assert changed != base, key
        if section in SECTIONS:
            differing = [
                f.name
                for f in dataclasses.fields(base)
                if f.name != "source" and getattr(base, f.name) != getattr(changed, f.name)
            ]
            assert differing == [section], key


def test_every_navigator_parameter_has_a_set_key_that_reaches_the_task():
    """``--set navigator.<group>.<field>`` exists for every field of every NavigatorParams
    group, and the value arrives in the task's navigator parameters."""
    import dataclasses

    from khepera_mj.navigation import NavigatorParams
    from khepera_mj.scenario import override_keys
    from khepera_mj.task import NavigationTask

    keys = set(override_keys())
    for group in dataclasses.fields(NavigatorParams):
        name = NavigatorParams.FILE_NAMES.get(group.name, group.name)
        for leaf in dataclasses.fields(
            group.type
            if isinstance(group.type, type)
            else type(getattr(NavigatorParams(), group.name))
        ):
            assert f"navigator.{name}.{leaf.name}" in keys, (name, leaf.name)
    scenario = apply_overrides(
        load_scenario("paper-s1"),
        {"navigator.yield.patience_s": 3.0, "navigator.rejoin.known_clearance_m": 0.02},
    )
    params = NavigationTask(scenario).navigator_params
    assert params.yield_.patience_s == 3.0
    assert params.rejoin.known_clearance_m == 0.02
    # Left unset, the known-map clearance is the planner's.
    assert params.approach.known_clearance_m == scenario.planner.clearance_m


def test_smoothing_switch_reaches_the_planner_and_the_speed_profile():
    from khepera_mj.task import REFERENCE_WHEEL_ACCEL_MPS2, plan_reference

    base = load_scenario("paper-s1")  # smoothed by default
    rough_plan, rough = plan_reference(apply_overrides(base, {"planner.smooth": False}))
    smooth_plan, smooth = plan_reference(base)
    assert rough_plan.method == "visibility" and rough.max_wheel_accel_mps2 is None
    assert smooth_plan.method == "smoothed"
    assert smooth.max_wheel_accel_mps2 == REFERENCE_WHEEL_ACCEL_MPS2
    assert smooth_plan.max_sharpness_1pm2 <= base.planner.sharpness_1pm2
    # The paper's planner ignores the switch: route and timing as without it.
    paper = {"planner.shortcut": False}
    paper_plan, paper_ref = plan_reference(apply_overrides(base, paper))
    unsmoothed = {**paper, "planner.smooth": False}
    both_plan, both_ref = plan_reference(apply_overrides(base, unsmoothed))
    assert both_plan.method == "paper" and both_ref.max_wheel_accel_mps2 is None
    assert both_plan.control_points.tobytes() == paper_plan.control_points.tobytes()
    assert both_ref.duration_s == paper_ref.duration_s
