"""The tracker/avoider registry: names, specs, entry points, protocol checks (no physics)."""

from __future__ import annotations

import textwrap

import pytest

from khepera_mj.plugins import AVOIDERS, TRACKERS, PluginError, describe, exit_rule_of
from khepera_mj.scenario import ScenarioError, apply_overrides, load_scenario

PLUGIN = textwrap.dedent(
    """
    class Straight:
        def reset(self):
            pass

        def __call__(self, pose, reference, dt_s):
            return reference.v_mps, reference.v_mps

    def make_straight():
        return Straight()

    class Follower:
        exit_rule = "path-regained"

        def reset(self):
            pass

        def __call__(self, pose, view, dt_s):
            return 0.1, 0.1

    class Sloppy:
        exit_rule = "when-bored"

        def reset(self):
            pass

        def __call__(self, pose, view, dt_s):
            return 0.0, 0.0

    class TwoArgs:
        def reset(self):
            pass

        def __call__(self, pose, reference):
            return 0.0, 0.0

    class NoReset:
        def __call__(self, pose, reference, dt_s):
            return 0.0, 0.0

    class NeedsGain:
        def __init__(self, gain):
            self.gain = gain

    def broken_factory():
        raise RuntimeError("no licence")

    NOT_CALLABLE = 3
    """
)


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch):
    (tmp_path / "myplug.py").write_text(PLUGIN, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_builtin_names_resolve_to_the_paper_controllers():
    assert TRACKERS.names()[:3] == ("smc", "fuzzy", "kanayama")
    assert AVOIDERS.names()[:2] == ("fuzzy", "wall-following")
    assert type(TRACKERS.create("smc")).__name__ == "SlidingModeTracker"
    assert exit_rule_of(AVOIDERS.create("fuzzy")) == "clear-ahead"
    assert exit_rule_of(AVOIDERS.create("wall-following")) == "path-regained"


def test_a_spec_names_a_class_or_a_zero_argument_factory(plugin_dir):
    assert TRACKERS.check("myplug:Straight") == "myplug:Straight"
    made = TRACKERS.create("myplug:make_straight")
    assert describe(made) == "myplug:Straight"
    assert TRACKERS.create("myplug:Straight") is not TRACKERS.create("myplug:Straight")
    avoider = AVOIDERS.create("myplug:Follower")
    assert exit_rule_of(avoider) == "path-regained"
    # An avoider without an exit rule gets the fuzzy avoider's.
    assert exit_rule_of(TRACKERS.create("myplug:Straight")) == "clear-ahead"


def test_an_instance_or_a_class_is_used_as_given(plugin_dir):
    import myplug

    instance = myplug.Straight()
    assert TRACKERS.create(instance) is instance
    assert isinstance(TRACKERS.create(myplug.Straight), myplug.Straight)
    with pytest.raises(PluginError, match=r"tracker: 'myplug:NoReset': has no reset\(\)"):
        TRACKERS.create(myplug.NoReset())


@pytest.mark.parametrize(
    ("spec", "fragment"),
    [
        ("pid", "expected one of 'smc' | 'fuzzy' | 'kanayama'"),
        ("nowhere:Tracker", "no module named 'nowhere' on the Python path"),
        ("myplug:Missing", "module 'myplug' has no attribute 'Missing'"),
        ("myplug:NOT_CALLABLE", "expected a class or a zero-argument factory, got int"),
        ("myplug:NeedsGain", "expected a class or a zero-argument factory, but it takes (gain)"),
        ("myplug:TwoArgs", "expected __call__(pose, reference, dt_s)"),
        ("myplug:NoReset", "has no reset() method"),
        ("myplug:broken_factory", "making one failed (RuntimeError: no licence)"),
        (":Straight", "expected 'package.module:Name'"),
    ],
)
def test_a_bad_spec_is_one_line_naming_it(plugin_dir, spec, fragment):
    with pytest.raises(PluginError) as caught:
        TRACKERS.check(spec, "--tracker")
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith("--tracker: ")
    assert fragment in message


def test_a_bad_exit_rule_is_reported(plugin_dir):
    with pytest.raises(PluginError, match=r"exit_rule: expected one of 'clear-ahead'"):
        AVOIDERS.check("myplug:Sloppy")


def test_scenario_files_and_overrides_take_specs_and_name_the_key(plugin_dir):
    base = load_scenario("paper-s1")
    changed = apply_overrides(base, {"navigator.tracker": "myplug:Straight"})
    assert changed.navigator.tracker == "myplug:Straight"
    with pytest.raises(ScenarioError, match=r"navigator\.avoider: 'myplug:Sloppy': exit_rule"):
        apply_overrides(base, {"navigator.avoider": "myplug:Sloppy"})


def test_packages_register_names_through_entry_points(tmp_path, monkeypatch):
    (tmp_path / "ep_plug.py").write_text(PLUGIN, encoding="utf-8")
    info = tmp_path / "ep_plug-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: ep-plug\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        "[khepera_mj.trackers]\nstraight = ep_plug:Straight\n"
        "[khepera_mj.avoiders]\nfollower = ep_plug:Follower\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "straight" in TRACKERS.names()
    assert describe(TRACKERS.create("straight")) == "ep_plug:Straight"
    assert exit_rule_of(AVOIDERS.create("follower")) == "path-regained"
    assert "'straight'" in TRACKERS.expected()


def test_a_plugins_source_is_part_of_the_rows_code_digest(tmp_path, monkeypatch, tiny_text):
    from khepera_mj.runner import code_digest, episode_code_digest
    from khepera_mj.study import parse_study

    (tmp_path / "tiny.toml").write_text(tiny_text, encoding="utf-8")
    (tmp_path / "digested.py").write_text(PLUGIN, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    data = {"name": "d", "scenario": "tiny.toml", "seeds": 1}
    data["axes"] = {"tracker": ["smc", "digested:Straight"]}
    builtin, plugin = parse_study(data, "d.toml", tmp_path).episodes()
    assert episode_code_digest(builtin) == code_digest()
    first = episode_code_digest(plugin)
    assert first != code_digest()
    (tmp_path / "digested.py").write_text(PLUGIN + "\n# edited\n", encoding="utf-8")
    assert episode_code_digest(plugin) != first
