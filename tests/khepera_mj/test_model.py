"""The MJCF files: geometry and limits as documented, naming, clean stepping, and the demo."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import imageio_ffmpeg
import mujoco
import numpy as np
import pytest
from dm_control import mjcf

from khepera_mj import assets
from khepera_mj import robot as robot_module
from khepera_mj.demo import run_demo
from khepera_mj.geometry import KHEPERA_IV
from khepera_mj.rendering import RenderingError, make_renderer, write_mp4

SNAKE_CASE = re.compile(r"^[a-z][a-z0-9_]*$")


@pytest.fixture(scope="module")
def scene():
    model = mujoco.MjModel.from_xml_path(str(assets.scene_xml_path()))
    return model


def test_assets_find_the_model_files():
    assert assets.robot_xml_path().is_file()
    assert assets.scene_xml_path().is_file()
    assert assets.robot_xml_path().parent == assets.models_dir()


def test_models_dir_prefers_the_packaged_copy(tmp_path, monkeypatch):
    packaged = tmp_path / "khepera_mj"
    (packaged / "models").mkdir(parents=True)
    (packaged / "models" / "khepera_iv.xml").write_text("<mujoco/>")
    monkeypatch.setattr(assets.importlib.resources, "files", lambda package: packaged)
    assert assets.models_dir() == packaged / "models"
    (packaged / "models" / "khepera_iv.xml").unlink()
    checkout = Path(assets.__file__).resolve().parents[1] / "models"
    if (checkout / "khepera_iv.xml").is_file():  # running from a source checkout
        assert assets.models_dir() == checkout
    else:  # an installed wheel: no checkout to fall back on, and the error says where it looked
        with pytest.raises(FileNotFoundError, match=r"installed package.*checkout"):
            assets.models_dir()


def test_renderer_failure_names_the_debian_packages(scene, monkeypatch):
    def no_gl(*args, **kwargs):
        raise RuntimeError("no display")

    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    with pytest.raises(RenderingError, match="libegl1") as info:
        make_renderer(scene, 64, 64)
    assert "libgl1-mesa-dri" in str(info.value)


def _walk(element):
    yield element
    for child in element.all_children():
        yield from _walk(child)


@pytest.mark.parametrize(
    "path", [assets.robot_xml_path, assets.scene_xml_path], ids=["khepera_iv", "scene"]
)
def test_every_element_is_named_in_snake_case(path):
    root = mjcf.from_path(str(path()))
    checked = 0
    for element in _walk(root):
        tag = element.tag
        if tag == "default":
            if element.parent is not root:  # nested defaults are the classes
                assert element.dclass and SNAKE_CASE.match(element.dclass), element
            continue
        if "name" not in element.spec.attributes:  # e.g. <option>, <inertial>, <compiler>
            continue
        name = element.name
        assert name, f"unnamed <{tag}> in {path().name}: {element}"
        assert SNAKE_CASE.match(name), f"<{tag} name={name!r}> is not snake_case"
        checked += 1
    assert checked > 40


def test_dimensions_and_mass_match_the_reference(scene):
    model = scene
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    base = model.body("base").id
    assert model.body_subtreemass[base] == pytest.approx(0.540, abs=1e-9)
    shell = model.geom("shell_collision")
    assert shell.size[0] == pytest.approx(KHEPERA_IV.body_radius_m)  # the one Python source
    assert shell.pos[2] + shell.size[1] == pytest.approx(0.058)  # overall height
    for side, sign in (("left", 1), ("right", -1)):
        np.testing.assert_allclose(
            model.body(f"{side}_wheel").pos, [0, sign * KHEPERA_IV.wheel_base_m / 2, 0.021]
        )
        assert model.geom(f"{side}_wheel_collision").size[0] == pytest.approx(0.021)
        joint = model.joint(f"{side}_wheel_joint")
        np.testing.assert_allclose(joint.axis, [0, 1, 0])
        assert joint.armature[0] > 0
    for name, x in (("front_caster", 0.05), ("rear_caster", -0.05)):
        caster = model.geom(name)
        assert caster.size[0] == pytest.approx(0.005)
        assert caster.pos[0] == pytest.approx(x)
        assert caster.condim[0] == 1 and caster.priority[0] == 1
    assert model.opt.timestep == pytest.approx(0.002)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.noslip_iterations == 0
    assert model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    for name in ("left_wheel_motor", "right_wheel_motor"):
        actuator = model.actuator(name)
        np.testing.assert_allclose(actuator.ctrlrange, [-47.619, 47.619])
        np.testing.assert_allclose(
            actuator.forcerange,
            [-robot_module.MAX_WHEEL_TORQUE_NM, robot_module.MAX_WHEEL_TORQUE_NM],
        )


def test_rangefinders_point_outward_from_the_rim_without_cutoff(scene):
    model = scene
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    layout = [("ir", robot_module.IR_ANGLES_RAD, 0.014), ("us", robot_module.US_ANGLES_RAD, 0.045)]
    for prefix, angles, height in layout:
        for i, angle in enumerate(angles):
            sensor = model.sensor(f"{prefix}_{i}")
            assert sensor.type[0] == mujoco.mjtSensor.mjSENS_RANGEFINDER
            assert sensor.cutoff[0] == 0.0
            site = model.site(f"{prefix}_{i}_site")
            radial = np.array([math.cos(angle), math.sin(angle), 0.0])
            np.testing.assert_allclose(
                site.pos, [*(KHEPERA_IV.sensors.rim_radius_m * radial[:2]), height], atol=1e-5
            )
            ray = data.site_xmat[site.id].reshape(3, 3)[:, 2]
            np.testing.assert_allclose(ray, radial, atol=1e-6)


@pytest.mark.sim
def test_wheels_carry_the_weight_at_rest(scene):
    """Casters sit 0.5 mm above the floor: at rest the wheels carry (nearly) all the weight."""
    model = scene
    data = mujoco.MjData(model)
    for _ in range(500):
        mujoco.mj_step(model, data)
    force = np.zeros(6)
    on_wheels = on_casters = 0.0
    wheel_ids = {model.geom(f"{s}_wheel_collision").id for s in ("left", "right")}
    for i in range(data.ncon):
        mujoco.mj_contactForce(model, data, i, force)
        contact = data.contact[i]
        if {contact.geom1, contact.geom2} & wheel_ids:
            on_wheels += force[0]
        else:
            on_casters += force[0]
    weight = float(model.body_subtreemass[model.body("base").id]) * 9.81
    assert on_wheels + on_casters == pytest.approx(weight, rel=1e-3)
    assert on_wheels >= 0.99 * weight


@pytest.mark.sim
def test_scene_steps_10_s_without_warnings(scene):
    model = scene
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    schedule = [
        (0.0, (20.0, 20.0)),
        (2.0, (47.619, -47.619)),
        (4.0, (-30.0, 10.0)),
        (6.0, (47.619, 47.619)),
        (8.0, (-47.619, -47.619)),
    ]
    for _ in range(round(10.0 / model.opt.timestep)):
        for start, ctrl in schedule:
            if abs(data.time - start) < 1e-9:
                data.ctrl[:] = ctrl
        mujoco.mj_step(model, data)
    assert data.time == pytest.approx(10.0)
    assert [w.number for w in data.warning] == [0] * len(data.warning)
    assert np.all(np.isfinite(data.qpos))
    assert abs(data.qpos[2]) < 1e-3  # still on the floor


@pytest.mark.sim
def test_demo_writes_a_playable_mp4(tmp_path):
    path = tmp_path / "videos" / "demo.mp4"
    result = run_demo(path, duration_s=1.0, width=160, height=120, fps=20)
    assert result["video_path"] == str(path)
    assert path.stat().st_size > 0
    assert result["frames"] == 20
    assert result["duration_s"] == pytest.approx(1.0)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert meta["size"] == (160, 120) and meta["codec"] == "h264"
    frames = [np.frombuffer(f, np.uint8).reshape(120, 160, 3) for f in reader]
    assert len(frames) == 20
    assert frames[0].std() > 1.0  # not a blank (black) frame
    x, y, heading = result["final_pose"]
    ex, ey, eheading = result["eq1_pose"]
    assert math.hypot(x - ex, y - ey) < 0.01
    assert abs(math.remainder(heading - eheading, 2 * math.pi)) < 0.05
    assert result["distance_m"] == pytest.approx(0.125, rel=0.1)


def test_write_mp4_rejects_bad_frames(tmp_path):
    with pytest.raises(ValueError, match="frames"):
        write_mp4([], tmp_path / "a.mp4")
    with pytest.raises(ValueError, match="height: expected an even number"):
        write_mp4([np.zeros((17, 16, 3), np.uint8)], tmp_path / "b.mp4")
    with pytest.raises(ValueError, match="frames"):
        write_mp4([np.zeros((16, 16), np.uint8)], tmp_path / "c.mp4")
    with pytest.raises(ValueError, match=r"frames\[1\]"):
        write_mp4(
            [np.zeros((16, 16, 3), np.uint8), np.zeros((8, 8, 3), np.uint8)], tmp_path / "d.mp4"
        )
    assert not list(tmp_path.iterdir())  # no partial file, no half-written video
