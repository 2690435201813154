"""Faults in URDF files: every bad value is an error naming the file, the link or joint and the
value (``pdpso.model.urdf``), never a different robot that loads; the shipped arms keep loading.

The property test at the end mutates valid URDFs (drops, duplicates, bad numbers, re-linked
joints, truncation) and checks that each outcome is either an arm with sound physics or a
:class:`pdpso.PdpsoError`.
"""

from __future__ import annotations

import functools
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from lxml import etree

import pdpso
from pdpso import Arm, ConfigError, PdpsoError
from pdpso.exceptions import URDFError, URDFWarning
from pdpso.model.inertia import balanced_inertia, inertia_problem
from pdpso.model.robots import PAPER_URDF, robot_data_share

# One moving link with a real (solid) inertia; the fields are the values under test.
_ARM = """<?xml version="1.0"?>
<robot name="r">
  <link name="base"/>
  <link name="l1">
    <inertial>
      <origin xyz="{com}" rpy="0 0 0"/>
      <mass value="{mass}"/>
      <inertia ixx="{ixx}" ixy="{ixy}" ixz="{ixz}" iyy="{iyy}" iyz="{iyz}" izz="{izz}"/>
    </inertial>
  </link>
  <joint name="j1" type="{type}">
    <origin xyz="{xyz}" rpy="{rpy}"/>
    <parent link="base"/><child link="l1"/>
    <axis xyz="{axis}"/>
    <limit effort="{effort}" velocity="{velocity}" lower="{lower}" upper="{upper}"/>
  </joint>
  {extra}
</robot>
"""
_GOOD = {
    "com": "0.5 0 0",
    "mass": "2",
    "ixx": "0.1",
    "ixy": "0",
    "ixz": "0",
    "iyy": "0.2",
    "iyz": "0",
    "izz": "0.25",
    "type": "revolute",
    "xyz": "0 0 0",
    "rpy": "0 0 0",
    "axis": "0 0 1",
    "effort": "10",
    "velocity": "3",
    "lower": "-1",
    "upper": "1",
    "extra": "",
}


def _write(tmp_path: Path, text: str, name: str = "arm.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _arm_file(tmp_path: Path, **fields: str) -> Path:
    return _write(tmp_path, _ARM.format(**{**_GOOD, **fields}))


def _rejected(path: Path, *fragments: str, **kwargs) -> URDFError:
    """Loading ``path`` raises a one-line URDFError naming the file and every fragment."""
    with pytest.raises(URDFError) as info:
        Arm.from_urdf(path, **kwargs)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert "\n" not in message, message
    for fragment in fragments:
        assert fragment in message, message
    return info.value


def test_the_good_arm_loads(tmp_path):
    """Guard: the template with its good values loads, so each fault below is what fails."""
    arm = Arm.from_urdf(_arm_file(tmp_path))
    assert arm.nq == 1
    # 0.25 kg·m² about the COM's z, plus m r² = 2 · 0.5² = 0.5
    np.testing.assert_allclose(arm.mass_matrix(np.zeros(1)), [[0.75]])


# ---------------------------------------------------------------------- inertial values
@pytest.mark.parametrize(
    ("field", "value", "fragments"),
    [
        ("ixx", "nan", ("link 'l1'", "<inertia ixx='nan'>", "finite number")),
        (
            "iyy",
            "inf",
            (
                "link 'l1'",
                "<inertia iyy='inf'>",
            ),
        ),
        ("izz", "-inf", ("<inertia izz='-inf'>",)),
        ("ixy", "abc", ("<inertia ixy='abc'>",)),
        ("iyz", "", ("<inertia iyz=''>",)),
        ("ixz", "1e400", ("<inertia ixz='1e400'>",)),  # a decimal literal, infinite once read
        ("ixx", "1_0", ("<inertia ixx='1_0'>",)),  # Python's float() would read it as 10
        ("mass", "inf", ("link 'l1'", "<mass value='inf'>")),
        ("mass", "nan", ("<mass value='nan'>",)),
        ("mass", "heavy", ("<mass value='heavy'>",)),
        ("mass", "-1", ("link 'l1'", "<mass value='-1'>", ">= 0")),
        ("com", "0.5 nan 0", ("link 'l1' <inertial>", "<origin xyz='0.5 nan 0'>")),
        ("com", "0.5 0", ("<origin xyz='0.5 0'>", "3 finite numbers")),
    ],
)
def test_non_numbers_and_negative_mass_are_rejected(tmp_path, field, value, fragments):
    path = _arm_file(tmp_path, **{field: value})
    _rejected(path, *fragments)  # the default, "warn"
    # not a question of plausibility: no mode lets them through
    _rejected(path, *fragments, inertia="balance")


_IMPOSSIBLE = [
    ({"iyy": "-5"}, "negative moment of inertia iyy = -5"),
    ({"ixx": "0.1", "iyy": "0.1", "izz": "0.5"}, "triangle inequality (0.5 > 0.1 + 0.1)"),
    ({"ixx": "1", "iyy": "1", "izz": "1", "ixy": "2"}, "not positive semi-definite"),
    ({"ixx": "1", "iyy": "1", "izz": "1", "ixz": "0.9", "iyz": "0.9"}, "not positive semi"),
    ({"mass": "0"}, "mass 0 kg with a non-zero inertia"),
]


@pytest.mark.parametrize(("fields", "fragment"), _IMPOSSIBLE)
def test_impossible_inertia_is_an_error_with_strict(tmp_path, fields, fragment):
    path = _arm_file(tmp_path, **fields)
    err = _rejected(path, "link 'l1' <inertia>", fragment, inertia="strict")
    assert "inertia='strict' refuses it" in err.problem
    assert "inertia='warn'" in err.problem  # the message says how to load it anyway
    assert "inertia='balance'" in err.problem


@pytest.mark.parametrize(("fields", "fragment"), _IMPOSSIBLE[:3])
def test_impossible_inertia_warns_and_loads_by_default(tmp_path, fields, fragment):
    path = _arm_file(tmp_path, **fields)
    with pytest.warns(URDFWarning, match="link 'l1' <inertia>") as record:
        arm = Arm.from_urdf(path)
    assert len(record) == 1  # one warning for the one link
    assert fragment in str(record[0].message) and str(path) in str(record[0].message)
    assert "the link moves" in str(record[0].message)
    assert "inertia='strict' refuses it" in str(record[0].message)
    assert record[0].filename == __file__  # points at the caller, not into pdpso
    assert arm.inertia == "warn" and arm.describe()["inertia"] == "warn"
    # "as it is": the impossible moments reach the model unchanged
    ixx, iyy, izz = (float(fields.get(k, _GOOD[k])) for k in ("ixx", "iyy", "izz"))
    np.testing.assert_allclose(np.diag(arm.model.inertias[1].inertia), [ixx, iyy, izz])


@pytest.mark.parametrize(("fields", "fragment"), _IMPOSSIBLE[:4])
def test_impossible_inertia_is_balanced_with_balance(tmp_path, fields, fragment):
    path = _arm_file(tmp_path, **fields)
    with pytest.warns(UserWarning, match="link 'l1' <inertia>") as record:
        arm = Arm.from_urdf(path, inertia="balance")
    message = str(record[0].message)
    assert fragment in message and "replaced by the nearest possible" in message
    assert record[0].filename == __file__
    assert arm.inertia == "balance"
    body = arm.model.inertias[1]
    assert inertia_problem(body.mass, body.inertia) is None  # possible now
    small, middle, large = np.linalg.eigvalsh(body.inertia)
    assert small > 0 and large <= small + middle + 1e-12 * large
    assert body.mass == 2.0  # only the rotational inertia changes
    np.testing.assert_allclose(body.lever, [0.5, 0.0, 0.0])


def test_balance_reports_old_and_new_moments(tmp_path):
    """Moments (0.1, 0.1, 0.5) miss the triangle inequality by 0.3: each moves by 0.1."""
    path = _arm_file(tmp_path, ixx="0.1", iyy="0.1", izz="0.5")
    with pytest.warns(UserWarning) as record:
        arm = Arm.from_urdf(path, inertia="balance")
    assert "(0.1, 0.1, 0.5) kg·m² replaced by the nearest possible (0.2, 0.2, 0.4)" in str(
        record[0].message
    )
    np.testing.assert_allclose(np.diag(arm.model.inertias[1].inertia), [0.2, 0.2, 0.4])
    # the error names the link and offers both ways out
    err = _rejected(path, "link 'l1' <inertia>", "triangle inequality", inertia="strict")
    assert "inertia='balance'" in err.problem


def test_balanced_inertia_is_the_nearest_possible_one(rng):
    rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    impossible = rot @ np.diag([1.0, 2.0, 6.0]) @ rot.T
    balanced = balanced_inertia(impossible)
    np.testing.assert_allclose(np.linalg.eigvalsh(balanced), [2.0, 3.0, 5.0])
    np.testing.assert_allclose(balanced, rot @ np.diag([2.0, 3.0, 5.0]) @ rot.T, atol=1e-12)
    # no possible inertia with the same axes is nearer (the moments move 1 each, √3 in all)
    for _ in range(200):
        moments = np.sort(rng.uniform(0.0, 8.0, 3))
        if moments[2] <= moments[0] + moments[1]:
            candidate = rot @ np.diag(moments) @ rot.T
            assert np.linalg.norm(candidate - impossible) >= np.linalg.norm(balanced - impossible)
    possible = np.diag([1.0, 2.0, 2.5])
    np.testing.assert_array_equal(balanced_inertia(possible), possible)
    negative = balanced_inertia(np.diag([-5.0, 0.2, 0.25]))
    assert np.linalg.eigvalsh(negative)[0] > 0 and inertia_problem(1.0, negative) is None
    with pytest.raises(ConfigError) as info:
        balanced_inertia(np.eye(2))
    assert info.value.name == "inertia"


def test_balance_loads_a_massless_inertia_as_it_is(tmp_path):
    """Mass 0 with a non-zero inertia has no balanced form: warned about, loaded as it is."""
    path = _arm_file(tmp_path, mass="0", com="0 0 0")
    with pytest.warns(UserWarning, match="mass 0 has no balanced form"):
        arm = Arm.from_urdf(path, inertia="balance")
    np.testing.assert_allclose(arm.mass_matrix(np.zeros(1)), [[0.25]])


def test_warn_still_needs_a_positive_definite_mass_matrix(tmp_path):
    """A negative moment about the joint axis makes M(0) negative: an error even with "warn"."""
    path = _arm_file(tmp_path, izz="-5")
    with pytest.warns(URDFWarning, match="negative moment of inertia izz"):
        _rejected(path, "joint 'j1' has negative inertia", "link 'l1'")


# l2 turns about x (j2) and with l1 about z (j1): M[0, 0] = 1 + iyy sin² q2 + izz cos² q2, which
# is 1.5 at q = 0 (the neutral and home pose) and < 0 for |q2| > 0.89 rad, inside j2's limits
_REACHABLE_DEFECT = """<robot name="defect"><link name="base"/>
  <link name="l1"><inertial><mass value="1"/>
    <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <link name="l2"><inertial><mass value="1"/>
    <inertia ixx="0.5" ixy="0" ixz="0" iyy="-2" iyz="0" izz="0.5"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit effort="10" velocity="3" lower="-1" upper="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><axis xyz="1 0 0"/>
    <limit effort="10" velocity="3" lower="-2" upper="2"/></joint>
</robot>
"""


def test_warn_checks_the_mass_matrix_within_the_limits(tmp_path):
    """A defect that leaves M(q) positive definite at the neutral and home poses but not at every
    reachable one is refused too: with defects on moving links, poses within the limits are
    checked."""
    path = _write(tmp_path, _REACHABLE_DEFECT)
    with pytest.warns(URDFWarning, match="negative moment of inertia iyy"):
        err = _rejected(path, "drawn within the joint limits", "inertia defects")
    assert "links 'l2' have" in err.problem


def test_unknown_inertia_mode(tmp_path):
    with pytest.raises(
        ConfigError, match="inertia: expected 'warn' or 'strict' or 'balance', got 'error'"
    ):
        Arm.from_urdf(_arm_file(tmp_path), inertia="error")


@pytest.mark.parametrize(
    ("fields", "mass_matrix"),
    [
        # a thin rod along x: moments (0, I, I) sit on the triangle inequality's boundary
        ({"ixx": "0", "iyy": "0.1", "izz": "0.1"}, 0.6),
        # a point mass: zero inertia (the paper's arm)
        ({"ixx": "0", "iyy": "0", "izz": "0"}, 0.5),
        # rounding: 1e-7 of the trace over the triangle bound is accepted
        ({"ixx": "0.1", "iyy": "0.1", "izz": "0.20000004"}, 0.70000004),
    ],
)
def test_limiting_inertias_load(tmp_path, fields, mass_matrix):
    arm = Arm.from_urdf(_arm_file(tmp_path, **fields))
    np.testing.assert_allclose(arm.mass_matrix(np.zeros(1)), [[mass_matrix]])


def test_massless_frame_with_explicit_zero_inertial_loads(tmp_path):
    """UR's ``tool0`` style: mass 0 and a zero inertia on a fixed child is just a frame."""
    frame = """<link name="tool0"><inertial><mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
      <joint name="tool_joint" type="fixed"><parent link="l1"/><child link="tool0"/></joint>"""
    arm = Arm.from_urdf(_arm_file(tmp_path, extra=frame))
    assert arm.model.existFrame("tool0")


@pytest.mark.parametrize(
    ("mass", "inertia", "expected"),
    [
        (1.0, np.zeros((3, 3)), None),
        (0.0, np.zeros((3, 3)), None),
        (1.0, np.diag([1.0, 2.0, 2.5]), None),
        (1.0, np.diag([0.0, 1.0, 1.0]), None),
        (-1.0, np.zeros((3, 3)), "negative mass"),
        (0.0, np.eye(3), "mass 0 kg"),
        (1.0, np.diag([1.0, 1.0, 3.0]), "triangle"),
        (1.0, np.diag([1.0, -1.0, 1.0]), "negative moment"),
        (1.0, np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "semi-definite"),
        (np.nan, np.eye(3), "non-finite"),
    ],
)
def test_inertia_problem(mass, inertia, expected):
    problem = inertia_problem(mass, inertia)
    assert problem is None if expected is None else expected in problem


def test_a_moment_within_rounding_of_zero_counts_as_zero():
    """anymal's base: moments (-5.8e-22, -1.8e-23, 3e-6) are a disc's (0, 0, I) -- impossible
    for the triangle inequality, not for a negative moment, and shown as 0."""
    problem = inertia_problem(1.0, np.diag([-5.8e-22, -1.8e-23, 3e-6]))
    assert "principal moments (0, 0, 3e-06) kg·m² violate the triangle inequality" in problem
    assert inertia_problem(1.0, np.diag([-1e-12, 1.0, 1.0])) is None  # a rod, printed rounded


def test_triangle_inequality_uses_principal_moments():
    """A rotated box passes: the check does not read the diagonal as principal moments."""
    rot = np.array([[np.cos(0.7), -np.sin(0.7), 0], [np.sin(0.7), np.cos(0.7), 0], [0, 0, 1]])
    assert inertia_problem(1.0, rot @ np.diag([1.0, 2.0, 2.9]) @ rot.T) is None
    assert "triangle" in inertia_problem(1.0, rot @ np.diag([1.0, 2.0, 3.1]) @ rot.T)


# ---------------------------------------------------------------------- joints and origins
@pytest.mark.parametrize(
    ("fields", "fragments"),
    [
        ({"axis": "0 0 0"}, ("joint 'j1'", "<axis xyz='0 0 0'>", "zero axis")),
        ({"axis": "0 nan 1"}, ("joint 'j1'", "<axis xyz='0 nan 1'>")),
        ({"upper": "inf"}, ("joint 'j1'", "<limit upper='inf'>", "finite number")),
        ({"lower": "-inf"}, ("<limit lower='-inf'>",)),
        ({"lower": "1", "upper": "-1"}, ("joint 'j1'", "lower > upper")),
        ({"effort": "-1"}, ("joint 'j1'", "<limit effort='-1'>", ">= 0")),
        ({"velocity": "-3"}, ("<limit velocity='-3'>", ">= 0")),
        ({"velocity": "inf"}, ("<limit velocity='inf'>",)),
        ({"xyz": "0 0 nan"}, ("joint 'j1'", "<origin xyz='0 0 nan'>")),
        ({"rpy": "0 inf 0"}, ("joint 'j1'", "<origin rpy='0 inf 0'>")),
        ({"type": "floating"}, ("root joint 'j1' is floating", "pdpso tunes fixed-base arms")),
        ({"type": "hinge"}, ("joint 'j1' has type 'hinge'",)),
    ],
)
def test_bad_joint_values_are_rejected(tmp_path, fields, fragments):
    _rejected(_arm_file(tmp_path, **fields), *fragments)


def test_axis_of_any_length_is_a_direction(tmp_path):
    """(0, 0, 1e200) is the z axis: its norm would overflow inside Pinocchio, not here."""
    for axis in ("0 0 2", "0 0 1e200", "0 0 1e-200"):
        arm = Arm.from_urdf(_arm_file(tmp_path, axis=axis))
        np.testing.assert_allclose(arm.mass_matrix(np.zeros(1)), [[0.75]], err_msg=axis)


@pytest.mark.parametrize(
    ("old", "new", "fragment"),
    [
        ('<box size="0.2 0.2 0.1"/>', '<box size="nan 0.2 0.1"/>', "<box size='nan 0.2 0.1'>"),
        ('<cylinder radius="0.03"', '<cylinder radius="-0.03"', "<cylinder radius='-0.03'>"),
        ('<sphere radius="0.07"/>', '<sphere radius="inf"/>', "<sphere radius='inf'>"),
        ('<origin xyz="0.5 0.0 0.0" rpy="-0.0', '<origin xyz="0.5 0.0 0.0" rpy="nan', "<visual>"),
    ],
)
def test_bad_shapes_are_rejected(tmp_path, old, new, fragment):
    """urdfdom drops a visual or collision it cannot read; the arm would load without it."""
    text = PAPER_URDF.read_text()
    assert old in text
    _rejected(_write(tmp_path, text.replace(old, new, 1)), fragment)


def test_revolute_joint_needs_limits(tmp_path):
    text = _ARM.format(**_GOOD).replace('<limit effort="10" velocity="3"', "<ignored")
    _rejected(_write(tmp_path, text), "joint 'j1' is revolute but has no <limit")


def test_duplicated_element_is_rejected(tmp_path):
    """urdfdom would silently take the first of two <mass> elements."""
    text = _ARM.format(**_GOOD).replace('<mass value="2"/>', '<mass value="2"/><mass value="9"/>')
    _rejected(_write(tmp_path, text), "link 'l1' <inertial> has 2 <mass> elements")


def test_link_defined_twice_is_rejected(tmp_path):
    _rejected(_arm_file(tmp_path, extra='<link name="l1"/>'), "link 'l1' is defined twice")


# ---------------------------------------------------------------------- tree structure
def test_link_with_two_parents_is_rejected(tmp_path):
    """Pinocchio would load it with joints ['j1', 'j3', 'j3']."""
    extra = """<link name="l2"/>
      <joint name="j2" type="fixed"><parent link="base"/><child link="l2"/></joint>
      <joint name="j3" type="revolute"><parent link="l1"/><child link="l2"/>
        <limit effort="1" velocity="1"/></joint>"""
    _rejected(_arm_file(tmp_path, extra=extra), "link 'l2' has two parent joints, 'j2' and 'j3'")


def test_cycle_is_rejected(tmp_path):
    """l2 -> l3 -> l2: each link has one parent, and the loop never reaches the root."""
    extra = """<link name="l2"/><link name="l3"/>
      <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
        <limit effort="1" velocity="1"/></joint>
      <joint name="j4" type="fixed"><parent link="l3"/><child link="l2"/></joint>"""
    _rejected(_arm_file(tmp_path, extra=extra), "form a cycle", "'j3'", "'j4'", "'l2'", "'l3'")


def test_disconnected_link_is_rejected(tmp_path):
    _rejected(_arm_file(tmp_path, extra='<link name="loose"/>'), "2 root links", "'loose'")


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9, 0.99])
def test_truncated_xml_says_malformed(tmp_path, fraction):
    text = PAPER_URDF.read_text()
    path = _write(tmp_path, text[: int(len(text) * fraction)])
    err = _rejected(path, "malformed XML")
    assert "revolute" not in str(err)


def test_empty_file_says_malformed(tmp_path):
    _rejected(_write(tmp_path, ""), "malformed XML")


# ---------------------------------------------------------------------- mass matrix
def _two_link_text(second_inertial: str) -> str:
    """The paper's arm with link2's <inertial> replaced by ``second_inertial``."""
    root = etree.fromstring(PAPER_URDF.read_bytes())
    link2 = root.find("link[@name='link2']")
    link2.remove(link2.find("inertial"))
    if second_inertial:
        link2.insert(0, etree.fromstring(second_inertial))
    return etree.tostring(root, encoding="unicode")


def test_massless_tip_link_is_rejected_naming_it(tmp_path):
    path = _write(tmp_path, _two_link_text(""))
    _rejected(path, "joint 'joint2' moves no inertia", "link 'link2'", "lock the joint")
    # the remedy the message names: with joint2 locked the arm is a 1-link arm with m = 1 kg
    arm = Arm.from_urdf(path, locked_joints=["joint2"])
    np.testing.assert_allclose(arm.mass_matrix(np.zeros(1)), [[1.0]])


def test_massless_tip_names_every_link_it_moves(tmp_path):
    """link2 and the tool frame after it carry nothing; the message says so for both."""
    _rejected(
        _write(tmp_path, _two_link_text("")),
        "at the neutral pose",
        "the links it moves, link 'link2' and link 'tool', carry no inertia",
    )


# A mass at (0, 1, 0) of link l2 turns onto joint j1's z axis when j2 (about x) is at π/2: the
# home pose, the middle of j2's limits [0, π]. At the neutral pose (0, 0) M is the identity.
_SINGULAR_AT_HOME = """<robot name="turns"><link name="base"/><link name="l1"/>
  <link name="l2"><inertial><origin xyz="0 1 0"/><mass value="1"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit effort="1" velocity="1" lower="-1" upper="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <axis xyz="1 0 0"/><limit effort="1" velocity="1" lower="0" upper="3.141592653589793"/></joint>
</robot>"""


def test_mass_matrix_singular_at_home_is_rejected_at_load(tmp_path):
    path = _write(tmp_path, _SINGULAR_AT_HOME)
    _rejected(
        path,
        "joint 'j1' moves no inertia at the home pose",
        "link 'l1' and link 'l2'",
        "have all their mass on the joint axis",
    )
    # the same file with the other half of j2's range: home at -π/2, the mass off the axis too
    other = _write(tmp_path, _SINGULAR_AT_HOME.replace('lower="0" upper', 'lower="-1" upper'), "b")
    arm = Arm.from_urdf(other)
    assert np.all(np.linalg.eigvalsh(arm.mass_matrix(arm.home)) > 0)


def test_locking_onto_a_singular_pose_is_rejected(tmp_path):
    arm = Arm.from_urdf(
        _write(tmp_path, _SINGULAR_AT_HOME.replace('lower="0" upper', 'lower="-1" upper'))
    )
    with pytest.raises(URDFError, match="joint 'j1' moves no inertia at the neutral pose"):
        arm.with_locked({"j2": np.pi / 2})


def test_tip_mass_on_the_joint_axis_is_rejected(tmp_path):
    """A point mass at the joint itself moves no inertia either."""
    inertial = """<inertial><origin xyz="0 0 0"/><mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>"""
    _rejected(_write(tmp_path, _two_link_text(inertial)), "joint 'joint2' moves no inertia")


def test_singular_combination_of_joints_is_rejected(tmp_path):
    """Two prismatic joints along x with a massless first link: M = m [[1, 1], [1, 1]]."""
    text = """<robot name="slides"><link name="base"/><link name="a"/>
      <link name="b"><inertial><mass value="1"/>
        <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
      <joint name="s1" type="prismatic"><parent link="base"/><child link="a"/>
        <axis xyz="1 0 0"/><limit effort="1" velocity="1" lower="-1" upper="1"/></joint>
      <joint name="s2" type="prismatic"><parent link="a"/><child link="b"/>
        <axis xyz="1 0 0"/><limit effort="1" velocity="1" lower="-1" upper="1"/></joint>
    </robot>"""
    _rejected(_write(tmp_path, text), "singular", "'s1' (link 'a')", "'s2' (link 'b')")


def test_a_huge_mass_is_blamed_on_its_link_not_on_the_joint_it_outweighs(tmp_path):
    """1e30 kg on link1 of the paper's arm leaves joint2's own inertia (1 kg·m²) below the
    rounding of M's largest entry: the message names link1, its mass and the ratio."""
    root = etree.fromstring(PAPER_URDF.read_bytes())
    root.find("link[@name='link1']/inertial/mass").set("value", "1e30")
    error = _rejected(
        _write(tmp_path, etree.tostring(root, encoding="unicode")),
        "link 'link1' (mass 1e+30 kg) outweighs the rest of the arm",
        "joint 'joint2' moves 1 kg·m²",
        "check the <inertial> of link 'link1'",
    )
    assert "moves no inertia" not in str(error)


def test_a_deep_path_keeps_the_whole_problem_from_the_command_line(tmp_path, capsys):
    """Under a deep folder the CLI's message shortens the path, never the problem."""
    from pdpso.cli.main import main

    deep = tmp_path.joinpath(*(c * 40 for c in "abcd"))
    deep.mkdir(parents=True)
    root = etree.fromstring(PAPER_URDF.read_bytes())
    root.find("link[@name='link1']/inertial/mass").set("value", "-1")
    path = _write(deep, etree.tostring(root, encoding="unicode"))
    assert main(["simulate", "--urdf", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "link 'link1' <mass value='-1'>: a mass must be >= 0" in err, err
    assert f".../{'d' * 40}/arm.urdf" in err, err


def test_absurd_magnitude_is_rejected_before_it_gives_nan(tmp_path):
    """A centre of mass 3.7e24 m along a joint axis: M stays well conditioned, but the world-frame
    ABA the simulator runs loses every digit (hypothesis found it)."""
    root = etree.fromstring(
        pdpso.model.planar_arm([1.0, 0.5, 2.0], [0.8, 1.2, 0.5]).write_xml_string()
    )
    root.find("link[@name='link2']/inertial/origin").set("xyz", "1.2 0 3.7e24")
    path = _write(tmp_path, etree.tostring(root, encoding="unicode"))
    _rejected(path, "forward dynamics at the neutral pose are numerically unsound")


# ---------------------------------------------------------------------- mimic joints
# j2 follows j1 as q2 = 2 q1 + 0.1, as a gripper's second finger follows the first.
_MIMIC = """<robot name="mimic"><link name="base"/>
  <link name="l1"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit effort="1" velocity="1" lower="-1" upper="1"/></joint>
  <link name="l3"><inertial><origin xyz="0.5 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/><limit effort="1" velocity="1" lower="-3" upper="3"/>
    <mimic joint="{leader}" multiplier="2" offset="0.1"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/><limit effort="1" velocity="1" lower="-1" upper="1"/>
  </joint>
</robot>"""


def test_pinocchio_mimic_models_have_no_forward_dynamics(tmp_path):
    """Why pdpso locks mimic joints: Pinocchio 4.1 builds them (nq = nv) but its ABA refuses
    them. If a later Pinocchio runs this, loading them as followers becomes possible."""
    model = pin.buildModelFromXML(_MIMIC.format(leader="j1"), mimic=True)
    assert model.nq == model.nv == 2  # j2 is no degree of freedom
    zero = np.zeros(model.nv)
    with pytest.raises(RuntimeError, match=r"[Mm]imic"):
        pin.aba(model, model.createData(), pin.neutral(model), zero, zero)


def test_mimic_joint_is_locked_with_a_warning(tmp_path):
    path = _write(tmp_path, _MIMIC.format(leader="j1"))
    with pytest.warns(UserWarning, match="mimic joints locked") as record:
        arm = Arm.from_urdf(path)
    message = str(record[0].message)
    assert "'j2' (follows 'j1') at 0.1" in message and "ABA" in message
    assert message.startswith(f"{path}: ") and record[0].filename == __file__
    assert arm.nq == 2 and arm.joint_names == ["j1", "j3"]
    assert arm.locked_joints == {"j2": pytest.approx(0.1)}
    # a locked leader carries its follower along: 2 · 0.3 + 0.1
    with pytest.warns(UserWarning, match="at 0.7"):
        assert Arm.from_urdf(path, locked_joints={"j1": 0.3}).locked_joints["j2"] == 0.7
    # locking it yourself says you know: no warning, your position
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mine = Arm.from_urdf(path, locked_joints={"j2": -0.5})
    assert mine.locked_joints == {"j2": -0.5}
    # the description rebuilds it without a second warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Arm.from_description(arm.describe()).joint_names == ["j1", "j3"]


def test_mimic_on_a_fixed_joint_is_ignored_with_a_warning(tmp_path):
    """A fixed joint cannot follow anything (Talos's grippers have such <mimic>s): dropped."""
    text = _MIMIC.format(leader="j1").replace('name="j2" type="revolute"', 'name="j2" type="fixed"')
    path = _write(tmp_path, text)
    with pytest.warns(URDFWarning, match="fixed joints 'j2' have a <mimic>") as record:
        arm = Arm.from_urdf(path)
    assert len(record) == 1 and record[0].filename == __file__
    assert arm.joint_names == ["j1", "j3"] and arm.locked_joints == {}


@pytest.mark.parametrize("leader", ["ghost", "j2", ""])
def test_mimic_of_no_other_moving_joint_is_rejected(tmp_path, leader):
    _rejected(_write(tmp_path, _MIMIC.format(leader=leader)), "joint 'j2' <mimic joint=")


# ---------------------------------------------------------------------- locking every joint
def test_locking_every_joint_is_a_config_error(arm):
    for attempt in (
        lambda: arm.with_locked(arm.joint_names),
        lambda: pdpso.paper_arm(locked_joints=["joint1", "joint2"]),
        lambda: arm.with_locked(["joint1"]).with_locked({"joint2": 0.3}),
    ):
        with pytest.raises(ConfigError) as info:
            attempt()
        assert info.value.name == "locked_joints"
        assert info.value.expected == "at least one joint left free"


# ---------------------------------------------------------------------- shipped arms
@pytest.mark.parametrize("name", ["paper", *pdpso.model.ROBOTS])
def test_shipped_robot_loads_without_warning(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        arm = Arm.from_robot_data(name)
    assert arm.inertia == "warn"
    eigenvalues = np.linalg.eigvalsh(arm.mass_matrix(np.zeros(arm.nq)))
    assert np.all(eigenvalues > 0)
    for j in range(1, arm.model.njoints):
        body = arm.model.inertias[j]
        assert inertia_problem(body.mass, body.inertia) is None, (name, arm.model.names[j])


def test_inertia_mode_round_trips_through_the_description(tmp_path):
    path = _arm_file(tmp_path, izz="0.5")  # 0.5 > 0.1 + 0.2
    with pytest.warns(URDFWarning):
        arm = Arm.from_urdf(path, inertia="warn")
    d = arm.describe()
    with pytest.warns(URDFWarning):
        assert Arm.from_description(d).describe() == d
    with pytest.raises(URDFError, match="triangle"):
        Arm.from_description({**d, "inertia": "strict"})
    with pytest.raises(ConfigError, match=r"arm\.inertia"):
        Arm.from_description({**d, "inertia": "maybe"})


# ---------------------------------------------------------------------- property: mutations
@functools.cache
def _bases() -> dict[str, bytes]:
    """Valid URDFs to mutate: the paper's arm, a generated 3-link arm, and a shipped robot with
    solid inertias (whose numbers can break the triangle inequality)."""
    three = pdpso.model.planar_arm(
        [1.0, 0.5, 2.0], [0.8, 1.2, 0.5], name="three"
    ).write_xml_string()
    pendulum = "example-robot-data/robots/double_pendulum_description/urdf/double_pendulum.urdf"
    return {
        "paper": PAPER_URDF.read_bytes(),
        "three": three,
        "pendulum": (robot_data_share() / pendulum).read_bytes(),
    }


_BAD_NUMBERS = st.one_of(
    st.sampled_from(
        (
            *("nan", "NaN", "inf", "-inf", "1e400", "-1", "-0.5", "-1e-9", "0", "1e9", "1e30"),
            *("abc", "", " ", "1_0", "0x10", "1,5", "1 2", "--1"),
        )
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)
_INDEX = st.integers(0, 10_000)  # taken modulo the number of candidates
_MUTATION = st.one_of(
    st.tuples(st.just("drop"), _INDEX),
    st.tuples(st.just("duplicate"), _INDEX),
    st.tuples(st.just("number"), _INDEX, st.integers(-1, 2), _BAD_NUMBERS),
    st.tuples(st.just("relink"), _INDEX, _INDEX),
)


def _mutate(xml: bytes, mutations: list[tuple], cut: float | None) -> bytes:
    root = etree.fromstring(xml, etree.XMLParser(remove_comments=True))
    for kind, index, *args in mutations:
        elements = list(root.iter())[1:]
        if not elements:  # earlier drops took everything
            break
        if kind == "drop":
            element = elements[index % len(elements)]
            element.getparent().remove(element)
        elif kind == "duplicate":
            element = elements[index % len(elements)]
            element.addnext(etree.fromstring(etree.tostring(element)))
        elif kind == "number":
            token, value = args
            numeric = [
                (e, k) for e in elements for k, v in e.attrib.items() if any(c.isdigit() for c in v)
            ]
            if not numeric:
                continue
            element, key = numeric[index % len(numeric)]
            tokens = element.get(key).split()
            if token < 0 or token >= len(tokens):
                element.set(key, value)  # the whole attribute
            else:
                element.set(key, " ".join([*tokens[:token], value, *tokens[token + 1 :]]))
        else:  # relink: a joint's parent or child becomes another link
            ends = [e for e in elements if e.tag in ("parent", "child") and e.get("link")]
            links = [e.get("name") for e in root.findall("link")]
            if ends and links:
                ends[index % len(ends)].set("link", links[args[0] % len(links)])
    text = etree.tostring(root)
    return text if cut is None else text[: int(len(text) * cut)]


def _check_outcome(path: Path, inertia: str, seed: int) -> str:
    """Loading is an arm with sound physics or a PdpsoError; nothing else, no stray warnings."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            arm = Arm.from_urdf(path, inertia=inertia)
        except PdpsoError as e:
            assert "\n" not in str(e), str(e)
            if isinstance(e, URDFError):
                assert str(e).startswith(f"{path}: "), str(e)
            arm = None
    for w in caught:  # only "warn" warns, and only about the file
        assert inertia == "warn" and w.category is URDFWarning, str(w.message)
        assert str(w.message).startswith(f"{path}: "), str(w.message)
    if arm is None:
        return "rejected"
    zero = np.zeros(arm.nq)
    assert np.all(np.linalg.eigvalsh(arm.mass_matrix(zero)) > 0)
    if inertia == "warn":
        return "loaded"  # "as it is": only M(0) is promised
    for j in range(1, arm.model.njoints):
        body = arm.model.inertias[j]
        assert inertia_problem(body.mass, body.inertia) is None, arm.model.names[j]
    lower, upper = arm.position_limits
    q = np.random.default_rng(seed).uniform(np.maximum(lower, -np.pi), np.minimum(upper, np.pi))
    m = arm.mass_matrix(q)
    assert np.all(np.isfinite(m))
    np.testing.assert_array_equal(m, m.T)
    assert np.all(np.linalg.eigvalsh(m) > 0), (q, m)
    assert np.all(np.isfinite(arm.forward_dynamics(q, zero, zero)))
    return "loaded"


@pytest.fixture(scope="module")
def mutation_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("mutated")


@pytest.mark.slow
@settings(
    max_examples=600,
    deadline=5000,  # typical examples take ~10 ms; 2 s flaked on a machine loaded 8-fold
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    base=st.sampled_from(["paper", "three", "pendulum"]),
    mutations=st.lists(_MUTATION, min_size=1, max_size=3),
    cut=st.one_of(st.none(), st.none(), st.floats(0.0, 1.0, exclude_max=True)),
    seed=st.integers(0, 2**32 - 1),
)
def test_mutated_urdf_loads_soundly_or_fails_cleanly(mutation_dir, base, mutations, cut, seed):
    path = mutation_dir / "mutated.urdf"
    path.write_bytes(_mutate(_bases()[base], mutations, cut))
    for inertia in ("strict", "warn"):
        # --hypothesis-show-statistics shows the mix; both outcomes are common
        event(f"inertia={inertia}: {_check_outcome(path, inertia, seed)}")


def test_unmutated_bases_load(mutation_dir):
    """Guard: the property test mutates files that load, so a failure is the mutation's."""
    for name, xml in _bases().items():
        path = mutation_dir / f"{name}.urdf"
        path.write_bytes(_mutate(xml, [], None))
        assert _check_outcome(path, "strict", 0) == "loaded", name
