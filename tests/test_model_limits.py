"""Tests of what ``pdpso.Arm`` reads about a robot besides its dynamics: joint limits, kinds and
units, damping and friction, the control rate, the home pose and the default tool frame (from the
SRDF where there is one), and the description that records them.
"""

from __future__ import annotations

import importlib.metadata
import warnings
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

import pdpso
from pdpso import Arm, ConfigError
from pdpso.exceptions import URDFError
from pdpso.model.robots import PAPER_URDF, ROBOTS, robot_data_share

try:
    importlib.metadata.distribution("example-robot-data")
    HAVE_ROBOTS = True
except importlib.metadata.PackageNotFoundError:
    HAVE_ROBOTS = False
needs_robots = pytest.mark.skipif(not HAVE_ROBOTS, reason="example-robot-data is not installed")


def _srdf_state(relative: str, state: str) -> dict[str, float]:
    """A group state of an SRDF shipped by example-robot-data, read here without pdpso."""
    path = robot_data_share() / "example-robot-data" / "robots" / relative
    root = etree.parse(str(path)).getroot()
    (node,) = root.findall(f"group_state[@name='{state}']")
    return {j.get("name"): float(j.get("value")) for j in node.findall("joint")}


# Three joints of three kinds: a revolute one with 0 limits (URDF's "none"), a continuous one
# without <limit>, and a prismatic one with real limits and <dynamics>.
_KINDS = """<?xml version="1.0"?>
<robot name="kinds">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.3 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="b"><inertial><origin xyz="0.2 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="c"><inertial><origin xyz="0 0 0"/><mass value="0.5"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="spin" type="revolute"><parent link="base"/><child link="a"/>
    <axis xyz="0 0 1"/><limit effort="0" velocity="0" lower="0.5" upper="0.5"/></joint>
  <joint name="roll" type="continuous"><parent link="a"/><child link="b"/>
    <origin xyz="0.6 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="slide" type="prismatic"><parent link="b"/><child link="c"/>
    <origin xyz="0.4 0 0"/><axis xyz="1 0 0"/>
    <limit effort="50" velocity="0.2" lower="-0.1" upper="0.3"/>
    <dynamics damping="0.5" friction="0.2"/></joint>
  {extra}
</robot>
"""


def _kinds_file(folder: Path, extra: str = "", name: str = "kinds.urdf") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(_KINDS.format(extra=extra))
    return path


# ---------------------------------------------------------------------- limits, kinds, units
def test_zero_missing_and_point_limits_are_unbounded(tmp_path):
    arm = Arm.from_urdf(_kinds_file(tmp_path))
    assert arm.joint_names == ["spin", "roll", "slide"]
    np.testing.assert_array_equal(arm.effort_limits, [np.inf, np.inf, 50.0])
    np.testing.assert_array_equal(arm.velocity_limits, [np.inf, np.inf, 0.2])
    lower, upper = arm.position_limits
    # spin: lower = upper = 0.5 is no range; roll: continuous, loaded with ±1e10 placeholders
    np.testing.assert_array_equal(lower, [-np.inf, -np.inf, -0.1])
    np.testing.assert_array_equal(upper, [np.inf, np.inf, 0.3])
    # the dynamics do not see the limits, but the simulator's caller must not see 0 or 1e10
    assert not np.any(arm.effort_limits == 0) and not np.any(np.abs(lower) == 1e10)


def test_joint_kinds_and_units(tmp_path):
    arm = Arm.from_urdf(_kinds_file(tmp_path))
    assert arm.joint_kinds == ["revolute", "revolute", "prismatic"]
    units = arm.joint_units
    assert (units[0].position, units[0].velocity, units[0].effort) == ("rad", "rad/s", "N·m")
    assert units[1] == units[0]
    assert (units[2].position, units[2].velocity, units[2].acceleration, units[2].effort) == (
        "m",
        "m/s",
        "m/s²",
        "N",
    )


def test_damping_and_coulomb_friction_come_from_dynamics(tmp_path):
    arm = Arm.from_urdf(_kinds_file(tmp_path))
    np.testing.assert_array_equal(arm.damping, [0.0, 0.0, 0.5])
    np.testing.assert_array_equal(arm.coulomb_friction, [0.0, 0.0, 0.2])
    arm.damping[:] = 7.0  # a copy: the model is not changed through it
    np.testing.assert_array_equal(arm.damping, [0.0, 0.0, 0.5])


def test_paper_arm_regenerated_without_limits_keeps_its_dynamics(tmp_path, arm):
    """The builder's defaults are the committed file; explicit limits are still written."""
    path = pdpso.model.write_planar_arm(tmp_path / "p.urdf", [1, 1], [1, 1], name="two_link_arm")
    assert path.read_bytes() == PAPER_URDF.read_bytes()
    limited = Arm.from_urdf(
        pdpso.model.write_planar_arm(
            tmp_path / "l.urdf", [1, 1], [1, 1], effort_limit=40.0, position_limit=3.0
        )
    )
    np.testing.assert_array_equal(limited.effort_limits, [40.0, 40.0])
    np.testing.assert_array_equal(limited.velocity_limits, [np.inf, np.inf])
    np.testing.assert_array_equal(limited.position_limits[1], [3.0, 3.0])
    q = np.array([0.3, -1.2])
    np.testing.assert_allclose(limited.mass_matrix(q), arm.mass_matrix(q), atol=1e-12)
    np.testing.assert_allclose(limited.gravity(q), arm.gravity(q), atol=1e-12)


@needs_robots
def test_robot_limits_damping_and_friction():
    ur5 = Arm.from_robot_data("ur5")
    np.testing.assert_array_equal(ur5.effort_limits, [150, 150, 150, 28, 28, 28])
    assert np.all(np.isfinite(ur5.position_limits[0]))
    xarm = Arm.from_robot_data("xarm7")
    np.testing.assert_array_equal(xarm.damping, [10, 10, 5, 5, 5, 2, 2])
    np.testing.assert_array_equal(xarm.coulomb_friction, np.ones(7))
    pendulum = Arm.from_robot_data("double_pendulum")  # its URDF gives 0 for every limit
    np.testing.assert_array_equal(pendulum.effort_limits, [np.inf, np.inf])
    np.testing.assert_array_equal(pendulum.position_limits[0], [-np.inf, -np.inf])
    kinova = Arm.from_robot_data("kinova")  # joints 1, 4 and 6 are continuous
    lower, upper = kinova.position_limits
    assert np.isinf(lower[[0, 3, 5]]).all() and np.isinf(upper[[0, 3, 5]]).all()
    assert np.isfinite(lower[[1, 2, 4]]).all()


# ---------------------------------------------------------------------- control rate
@needs_robots
@pytest.mark.parametrize("name", ["paper", *ROBOTS])
def test_control_rate_table(name):
    expected = {"paper": None, "ur3": 500.0, "ur5": 500.0, "ur10": 500.0}.get(name, 1000.0)
    assert Arm.from_robot_data(name).control_rate == expected


def test_control_rate_of_a_users_urdf(tmp_path):
    path = _kinds_file(tmp_path)
    assert Arm.from_urdf(path).control_rate == 1000.0
    assert Arm.from_urdf(path, control_rate=250).control_rate == 250.0
    assert Arm.from_urdf(path, control_rate=None).control_rate is None
    assert pdpso.paper_arm(control_rate=100.0).control_rate == 100.0


@pytest.mark.parametrize("bad", [0.0, -5.0, float("nan"), float("inf"), "fast", True])
def test_bad_control_rate_is_refused(tmp_path, bad):
    with pytest.raises(ConfigError) as info:
        Arm.from_urdf(_kinds_file(tmp_path), control_rate=bad)
    assert info.value.name == "control_rate" and "> 0 [Hz]" in info.value.expected


def test_control_rate_round_trips_and_old_descriptions_load(tmp_path):
    arm = Arm.from_urdf(_kinds_file(tmp_path), control_rate=125.0)
    d = arm.describe()
    assert d["control_rate"] == 125.0
    assert Arm.from_description(d).control_rate == 125.0
    assert Arm.from_description({**d, "control_rate": None}).control_rate is None
    old = {k: v for k, v in d.items() if k not in ("control_rate", "srdf")}
    assert Arm.from_description(old).control_rate == 1000.0  # the URDF default
    assert Arm.from_description({"robot": "paper"}).control_rate is None
    with pytest.raises(ConfigError) as info:
        Arm.from_description({**d, "control_rate": -1.0}, "plant")
    assert info.value.name == "plant.control_rate"


# ---------------------------------------------------------------------- home pose
@needs_robots
def test_panda_home_is_its_srdf_default_state():
    panda = Arm.from_robot_data("panda")
    assert panda.srdf_path.name == "panda.srdf"
    state = _srdf_state("panda_description/srdf/panda.srdf", "default")
    np.testing.assert_allclose(panda.home, [state[n] for n in panda.joint_names])
    lower, upper = panda.position_limits
    assert not np.allclose(panda.home, (lower + upper) / 2)
    assert np.all((lower <= panda.home) & (panda.home <= upper))


@needs_robots
def test_ur5_srdf_has_no_state_so_home_is_the_middle_of_the_limits():
    ur5 = Arm.from_robot_data("ur5")
    assert ur5.srdf_path.name == "ur5.srdf"  # named in ROBOTS: ur5_robot.urdf has no ur5_robot.srdf
    lower, upper = ur5.position_limits
    np.testing.assert_allclose(ur5.home, (lower + upper) / 2)


@needs_robots
def test_srdf_angle_outside_the_limits_is_taken_a_turn_away():
    """Kinova's SRDF puts joint 3 at -1.5707 rad; its limits are 0.33 to 5.95 rad."""
    kinova = Arm.from_robot_data("kinova")
    state = _srdf_state("kinova_description/srdf/kinova.srdf", "arm_up")
    lower, upper = kinova.position_limits
    assert not lower[2] <= state["j2s6s200_joint_3"] <= upper[2]
    assert kinova.home[2] == pytest.approx(state["j2s6s200_joint_3"] + 2 * np.pi)
    assert np.all((lower <= kinova.home) & (kinova.home <= upper))


_SRDF = """<?xml version="1.0"?>
<robot name="kinds">
  <group_state name="first" group="all"><joint name="slide" value="0.25"/></group_state>
  <group_state name="home" group="all">
    <joint name="roll" value="0.7"/><joint name="slide" value="{slide}"/>
    <joint name="not_in_this_robot" value="1"/>
  </group_state>
  {effector}
</robot>
"""


def _srdf(folder: Path, slide: str = "-0.05", effector: str = "", name: str = "kinds") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.srdf"
    path.write_text(_SRDF.format(slide=slide, effector=effector))
    return path


def test_srdf_beside_the_urdf_gives_the_home_pose(tmp_path):
    urdf = _kinds_file(tmp_path / "urdf")
    assert Arm.from_urdf(urdf).srdf_path is None
    np.testing.assert_allclose(Arm.from_urdf(urdf).home, [0.0, 0.0, 0.1])  # middle of limits
    srdf = _srdf(tmp_path / "srdf")  # a sibling srdf/ folder, named like the URDF
    arm = Arm.from_urdf(urdf)
    assert arm.srdf_path == srdf
    # "home" is preferred to the first state; "spin" is not in it: the middle of its limits
    np.testing.assert_allclose(arm.home, [0.0, 0.7, -0.05])
    assert Arm.from_urdf(urdf, srdf=False).srdf_path is None
    other = _srdf(tmp_path / "elsewhere", slide="0.2", name="other")
    np.testing.assert_allclose(Arm.from_urdf(urdf, srdf=other).home, [0.0, 0.7, 0.2])


def test_home_survives_locking_by_joint_name(tmp_path):
    _srdf(tmp_path)  # in the URDF's own folder
    arm = Arm.from_urdf(_kinds_file(tmp_path))
    np.testing.assert_allclose(arm.with_locked({"spin": 0.4}).home, [0.7, -0.05])
    np.testing.assert_allclose(
        Arm.from_urdf(_kinds_file(tmp_path), locked_joints={"roll": 1.0}).home, [0.0, -0.05]
    )


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (_SRDF.format(slide="nan", effector=""), "group_state 'home' <joint name='slide'"),
        (_SRDF.format(slide="0.5", effector=""), "'slide' at 0.5, outside its limits [-0.1, 0.3]"),
        ("<robot name='x'><group_state", "malformed XML"),
        ("<group_state name='s'/>", "expected <robot>"),
    ],
)
def test_bad_srdf_is_an_error_naming_it(tmp_path, text, fragment):
    srdf = tmp_path / "bad.srdf"
    srdf.write_text(text)
    with pytest.raises(URDFError) as info:
        Arm.from_urdf(_kinds_file(tmp_path), srdf=srdf)
    assert str(info.value).startswith(f"{srdf}: ") and fragment in str(info.value)


def test_missing_srdf_file_is_an_error(tmp_path):
    with pytest.raises(URDFError, match="no such SRDF file"):
        Arm.from_urdf(_kinds_file(tmp_path), srdf=tmp_path / "nope.srdf")
    with pytest.raises(ConfigError) as info:
        Arm.from_urdf(_kinds_file(tmp_path), srdf=3)
    assert info.value.name == "srdf"


# ---------------------------------------------------------------------- default tool frame
@needs_robots
def test_default_tool_frames_of_robots():
    panda = Arm.from_robot_data("panda")  # the SRDF's end effector
    assert panda.tool_frame == "panda_hand_tcp"
    assert Arm.from_robot_data("ur5").tool_frame == "tool0"  # the deepest frame, the later one
    kinova = Arm.from_robot_data("kinova")  # the URDF's last frame is a finger tip
    assert kinova.tool_frame == "j2s6s200_end_effector"
    assert pdpso.paper_arm().tool_frame == "tool"
    for name in ROBOTS:
        frame = Arm.from_robot_data(name).tool_frame
        if name != "z1":  # Z1's SRDF names its gripper jaw 'gripperMover' as end effector
            assert not any(w in frame.lower() for w in ("finger", "gripper", "jaw")), name


def test_deepest_frame_skips_gripper_parts(tmp_path):
    fingers = """<link name="finger_tip"/><link name="flange"/>
      <joint name="finger_fix" type="fixed"><parent link="c"/><child link="finger_tip"/></joint>
      <joint name="flange_fix" type="fixed"><parent link="c"/><child link="flange"/></joint>
      <link name="left_jaw"/>
      <joint name="jaw_fix" type="fixed"><parent link="c"/><child link="left_jaw"/></joint>"""
    assert Arm.from_urdf(_kinds_file(tmp_path, fingers)).tool_frame == "flange"
    # the SRDF's end effector comes first, even on a shallower link
    _srdf(tmp_path, effector='<end_effector name="ee" parent_link="b" group="all"/>')
    assert Arm.from_urdf(_kinds_file(tmp_path, fingers)).tool_frame == "b"
    assert Arm.from_urdf(_kinds_file(tmp_path, fingers), tool_frame="a").tool_frame == "a"


# ---------------------------------------------------------------------- description
@needs_robots
def test_named_robot_description_records_its_files_and_prefers_its_name(tmp_path):
    panda = Arm.from_robot_data("panda", control_rate=500.0)
    d = panda.describe()
    assert d["robot"] == "panda"
    assert Path(d["urdf"]).is_absolute() and Path(d["urdf"]).is_file()
    assert d["urdf"].endswith("panda.urdf") and d["srdf"].endswith("panda.srdf")
    assert d["package_dirs"] == [str(robot_data_share())]
    assert Arm.from_description(d).describe() == d
    # the name wins over recorded files that moved away since (another machine, say)
    gone = tmp_path / "elsewhere"
    moved = {**d, "urdf": str(gone / "panda.urdf"), "srdf": str(gone / "panda.srdf")}
    back = Arm.from_description(moved)
    assert back.robot == "panda" and back.control_rate == 500.0
    np.testing.assert_allclose(back.home, panda.home)
    # but a file that is not the robot's own contradicts the name
    with pytest.raises(ConfigError) as info:
        Arm.from_description({**d, "urdf": str(tmp_path / "mine.urdf")}, "plant")
    assert info.value.name == "plant.robot"


def test_urdf_description_with_absolute_path_and_its_srdf(tmp_path):
    urdf = _kinds_file(tmp_path / "urdf")
    srdf = _srdf(tmp_path / "srdf")
    arm = Arm.from_urdf(urdf)
    d = arm.describe()
    assert d["robot"] is None and d["urdf"] == str(urdf.resolve()) and d["srdf"] == str(srdf)
    elsewhere = tmp_path / "run"
    elsewhere.mkdir()
    with pytest.MonkeyPatch.context() as mp:  # a relative path would break from another folder
        mp.chdir(elsewhere)
        np.testing.assert_allclose(Arm.from_description(d).home, arm.home)
    no_srdf = Arm.from_description({**d, "srdf": None})
    assert no_srdf.srdf_path is None and no_srdf.describe()["srdf"] is None
    np.testing.assert_allclose(no_srdf.home, [0.0, 0.0, 0.1])


def test_every_shipped_robot_loads_with_defaults():
    names = ["paper", *ROBOTS] if HAVE_ROBOTS else ["paper"]
    for name in names:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            arm = Arm.from_robot_data(name)
        lower, upper = arm.position_limits
        assert np.all((lower <= arm.home) & (arm.home <= upper)), name
        assert np.all(np.linalg.eigvalsh(arm.mass_matrix(arm.home)) > 0), name
        assert len(arm.joint_kinds) == arm.nq and len(arm.joint_units) == arm.nq
