"""Robot models: the shipped URDF + sidecar pairs, their reach, and clear errors for bad files."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from simulator.robot.robot import Robot
from simulator.robot.spec import RobotSpecError, UnknownRobotError, available_robots, load_spec


def test_shipped_models_load_with_their_datasheet_figures():
    assert {"potenza", "mamba"} <= set(available_robots())
    potenza, mamba = load_spec("potenza"), load_spec("mamba")
    assert potenza.pump_range_m3h[1] == 30.0 and mamba.pump_range_m3h[1] == 20.0
    assert potenza.setting_range("air_pressure_bar")[1] >= 7.0
    slew = mamba.joint("boom_slew")
    assert math.degrees(slew.upper - slew.lower) == pytest.approx(270.0, abs=0.1)
    assert potenza.nozzle.link == "nozzle" and potenza.lights
    with pytest.raises(KeyError, match="settings"):
        potenza.setting_range("water_lpm")


def test_potenza_reaches_about_14_m_up_and_16_m_across():
    robot = Robot("potenza")
    lift = robot.spec.joint("boom_lift").upper
    robot.set_joint_positions({"boom_lift": lift, "boom2_fold": math.pi / 2 - lift, "boom_telescope": 9,
                               "boom2_telescope": 9, "nozzle_tilt": 0.0})
    assert 13.5 < robot.nozzle_pose()[0][2] < 15.5
    robot.set_joint_positions({"boom_lift": 0.0, "boom2_fold": 0.0})
    widths = []
    for slew in ("lower", "upper"):
        robot.set_joint_positions({"boom_slew": getattr(robot.spec.joint("boom_slew"), slew)})
        widths.append(robot.nozzle_pose()[0][0])
    assert 15.0 < widths[0] - widths[1] < 18.0 or 15.0 < widths[1] - widths[0] < 18.0
    robot.close()


def test_mamba_arm_reaches_about_7_8_m():
    robot = Robot("mamba")
    robot.set_joint_positions({"boom_lift": 0.0, "boom_telescope": 9, "nozzle_tilt": 0.0})
    pivot = robot.link_pose("boom1")[0]
    assert np.linalg.norm(robot.nozzle_pose()[0] - pivot) == pytest.approx(7.8, abs=0.15)
    robot.close()


def test_adding_a_robot_is_adding_two_files(tmp_path):
    for suffix in ("urdf", "toml"):
        shutil.copy(f"simulator/robot/models/mamba.{suffix}", tmp_path / f"mamba.{suffix}")
    (tmp_path / "mini.toml").write_text(
        (tmp_path / "mamba.toml").read_text().replace('urdf = "mamba.urdf"', 'urdf = "mini.urdf"')
    )
    (tmp_path / "mamba.urdf").rename(tmp_path / "mini.urdf")
    robot = Robot("mini", models_dir=tmp_path)
    assert robot.spec.name == "mini" and len(robot.spec.joints) == 5
    robot.close()


def _broken(tmp_path, old: str, new: str) -> None:
    shutil.copy("simulator/robot/models/mamba.urdf", tmp_path / "mamba.urdf")
    text = open("simulator/robot/models/mamba.toml").read()
    assert old in text
    (tmp_path / "mamba.toml").write_text(text.replace(old, new))


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("[joints.nozzle_tilt]", "[joints.nozzle_tlit]", "missing nozzle_tilt"),
        ('control = "nozzle_tilt"', 'control = "boom_slew"', "already drives"),
        ('control = "nozzle_tilt"', 'control = "spray"', "'control' must be"),
        ("home = -30.0", "home = -300.0", "outside the URDF limits"),
        ('urdf = "mamba.urdf"', 'urdf = "gone.urdf"', "not found"),
        ('link = "nozzle"', 'link = "hose"', "must name a URDF link"),
        ("pump_m3h = [4.0, 20.0]", "pump_m3h = [20.0, 4.0]", "settings.pump_m3h"),
        ("speed = 20.0", "speed = -1.0", "'speed' must be positive"),
    ],
)
def test_bad_model_files_get_a_clear_error(tmp_path, old, new, message):
    _broken(tmp_path, old, new)
    with pytest.raises(RobotSpecError, match=message):
        load_spec("mamba", tmp_path)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('filename="soe:boom_section"', 'filename="soe:banana"', "is not one of soe:boom_section"),
        ('filename="soe:boom_section" scale="0.36 4.2 0.4"', 'filename="soe:boom_section" scale="0.36 0 0.4"',
         "positive scale"),
        ('<geometry><box size="0.36 4.2 0.4"/></geometry>\n    </collision>',
         '<geometry><mesh filename="soe:boom_section" scale="0.36 4.2 0.4"/></geometry>\n    </collision>',
         "box, cylinder and sphere shapes"),
        ('<material name="steel"/>', '<material name="stainless"/>', "'stainless' is not defined"),
    ],
)
def test_bad_visuals_get_a_clear_error(tmp_path, old, new, message):
    text = open("simulator/robot/models/mamba.urdf").read()
    assert old in text
    (tmp_path / "mamba.urdf").write_text(text.replace(old, new, 1))
    shutil.copy("simulator/robot/models/mamba.toml", tmp_path / "mamba.toml")
    with pytest.raises(RobotSpecError, match=message):
        load_spec("mamba", tmp_path)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("chrome = 0.9", "chrome = 1.5", "'chrome' must be a specular strength"),
        ("chrome = 0.9", "gold = 0.9", "gold is not a material"),
    ],
)
def test_bad_materials_get_a_clear_error(tmp_path, old, new, message):
    _broken(tmp_path, old, new)
    with pytest.raises(RobotSpecError, match=message):
        load_spec("mamba", tmp_path)


@pytest.mark.parametrize("name", ["potenza", "mamba"])
def test_visuals_are_meshes_with_materials_and_collisions_stay_primitives(name):
    spec = load_spec(name)
    meshes = {shape.mesh for shape in spec.visuals if shape.kind == "mesh"}
    assert {"chassis", "cab", "cab_glass", "wheel", "wheel_rim", "turret", "boom_section", "tele_section",
            "rotator", "nozzle"} <= meshes
    assert all(shape.material for shape in spec.visuals)
    shine = {shape.material: shape.specular for shape in spec.visuals}
    assert shine["chrome"] > shine["boom_yellow"] > shine["tyre_black"]
    assert {shape.kind for shape in spec.collisions} <= {"box", "cylinder", "sphere"}
    # every moving link is drawn
    assert {joint.child for joint in spec.joints} <= {shape.link for shape in spec.visuals}


def test_unknown_robot_names_the_choices():
    with pytest.raises(UnknownRobotError, match="potenza"):
        load_spec("meyco9000")
