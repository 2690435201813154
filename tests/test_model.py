"""Tests of ``pdpso.model.arm``: Pinocchio's dynamics against the paper's closed forms (3)–(5).

The paper's arm has point masses m1, m2 at the tips of links of length a1, a2, joint angles
measured from the horizontal and gravity g = 9.81 m/s² in the arm's plane:

    M  = [[(m1+m2)a1² + m2a2² + 2m2a1a2 cos θ2,  m2a2² + m2a1a2 cos θ2],
          [m2a2² + m2a1a2 cos θ2,                m2a2²               ]]          (3)
    Cq̇ = [−m2a1a2(2θ̇1θ̇2 + θ̇2²) sin θ2,  m2a1a2θ̇1² sin θ2]                      (4)
    G  = [(m1+m2) g a1 cos θ1 + m2 g a2 cos(θ1+θ2),  m2 g a2 cos(θ1+θ2)]          (5)
"""

from __future__ import annotations

import importlib.metadata
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import pdpso
from pdpso import Arm, ConfigError, PdpsoError
from pdpso.exceptions import ShapeError, UnknownNameError, URDFError, URDFWarning

G0 = 9.81
TOL = 1e-9


# ---------------------------------------------------------------------- closed forms (3)–(5)
def mass_matrix(q, m1, m2, a1, a2):
    c2 = np.cos(q[1])
    m12 = m2 * a2**2 + m2 * a1 * a2 * c2
    return np.array(
        [[(m1 + m2) * a1**2 + m2 * a2**2 + 2 * m2 * a1 * a2 * c2, m12], [m12, m2 * a2**2]]
    )


def coriolis(q, v, m1, m2, a1, a2):
    s2 = np.sin(q[1])
    h = m2 * a1 * a2 * s2
    return np.array([-h * (2 * v[0] * v[1] + v[1] ** 2), h * v[0] ** 2])


def gravity(q, m1, m2, a1, a2):
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return np.array([(m1 + m2) * G0 * a1 * c1 + m2 * G0 * a2 * c12, m2 * G0 * a2 * c12])


PAPER = (1.0, 1.0, 1.0, 1.0)
OTHER = (2.0, 0.5, 0.7, 1.3)  # m1, m2, a1, a2


def random_states(rng, count=25):
    q = rng.uniform(-np.pi, np.pi, (count, 2))
    v = rng.uniform(-3.0, 3.0, (count, 2))
    return q, v


@pytest.fixture(scope="module")
def other_arm(tmp_path_factory) -> Arm:
    m1, m2, a1, a2 = OTHER
    path = tmp_path_factory.mktemp("urdf") / "other.urdf"
    pdpso.model.write_planar_arm(path, [m1, m2], [a1, a2], name="other")
    return Arm.from_urdf(path)


# ---------------------------------------------------------------------- raw Pinocchio model
def test_committed_urdf_with_plain_pinocchio_matches_paper(repo_root, rng):
    """The committed URDF, loaded by Pinocchio alone with default gravity, is equations (3)–(5)."""
    model = pin.buildModelFromUrdf(str(repo_root / "urdf" / "two_link_arm.urdf"))
    data = model.createData()
    assert model.nq == model.nv == 2
    np.testing.assert_allclose(model.gravity.linear, [0.0, 0.0, -9.81])
    for q, v in zip(*random_states(rng), strict=True):
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        np.testing.assert_allclose(m, mass_matrix(q, *PAPER), atol=TOL, rtol=0)
        g = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(g, gravity(q, *PAPER), atol=TOL, rtol=0)
        nle = pin.nonLinearEffects(model, data, q, v)
        np.testing.assert_allclose(nle - g, coriolis(q, v, *PAPER), atol=TOL, rtol=0)


# ---------------------------------------------------------------------- Arm methods
@pytest.mark.parametrize("which", ["paper", "other"])
def test_arm_methods_match_closed_forms(which, arm, other_arm, rng):
    a, params = (arm, PAPER) if which == "paper" else (other_arm, OTHER)
    qs, vs = random_states(rng)
    for q, v in zip(qs, vs, strict=True):
        np.testing.assert_allclose(a.mass_matrix(q), mass_matrix(q, *params), atol=TOL, rtol=0)
        np.testing.assert_allclose(a.gravity(q), gravity(q, *params), atol=TOL, rtol=0)
        np.testing.assert_allclose(
            a.nonlinear_effects(q, v) - a.gravity(q), coriolis(q, v, *params), atol=TOL, rtol=0
        )
        acc = np.array([0.7, -1.1])
        tau = mass_matrix(q, *params) @ acc + coriolis(q, v, *params) + gravity(q, *params)
        np.testing.assert_allclose(a.inverse_dynamics(q, v, acc), tau, atol=TOL, rtol=0)


def test_other_arm_really_differs_from_paper(arm, other_arm):
    """Guard: the second arm would catch a builder that ignored masses or lengths."""
    q = np.array([0.3, -0.4])
    assert not np.allclose(other_arm.gravity(q), arm.gravity(q))
    assert not np.allclose(other_arm.mass_matrix(q), arm.mass_matrix(q))


def test_tip_position_is_planar_kinematics(other_arm, rng):
    """The tool frame sits at (a1 cos θ1 + a2 cos θ12, ·, a1 sin θ1 + a2 sin θ12) in world x–z."""
    _, _, a1, a2 = OTHER
    q = rng.uniform(-np.pi, np.pi, (10, 2))
    p = other_arm.frame_positions(q)
    x = a1 * np.cos(q[:, 0]) + a2 * np.cos(q[:, 0] + q[:, 1])
    z = a1 * np.sin(q[:, 0]) + a2 * np.sin(q[:, 0] + q[:, 1])
    np.testing.assert_allclose(p[:, 0], x, atol=TOL)
    np.testing.assert_allclose(p[:, 2], z, atol=TOL)
    np.testing.assert_allclose(p[:, 1], 0.0, atol=TOL)


def test_batch_equals_rows(other_arm, rng):
    a = other_arm
    q, v = random_states(rng, 17)
    tau = rng.normal(size=(17, 2)) * 10
    acc = rng.normal(size=(17, 2))
    batched = {
        "mass_matrix": a.mass_matrix(q),
        "gravity": a.gravity(q),
        "nonlinear_effects": a.nonlinear_effects(q, v),
        "forward_dynamics": a.forward_dynamics(q, v, tau),
        "inverse_dynamics": a.inverse_dynamics(q, v, acc),
        "frame_positions": a.frame_positions(q),
    }
    assert batched["mass_matrix"].shape == (17, 2, 2)
    assert batched["frame_positions"].shape == (17, 3)
    for name in ("gravity", "nonlinear_effects", "forward_dynamics", "inverse_dynamics"):
        assert batched[name].shape == (17, 2), name
    for i in range(17):
        rows = {
            "mass_matrix": a.mass_matrix(q[i]),
            "gravity": a.gravity(q[i]),
            "nonlinear_effects": a.nonlinear_effects(q[i], v[i]),
            "forward_dynamics": a.forward_dynamics(q[i], v[i], tau[i]),
            "inverse_dynamics": a.inverse_dynamics(q[i], v[i], acc[i]),
            "frame_positions": a.frame_positions(q[i]),
        }
        for name, value in rows.items():
            np.testing.assert_allclose(batched[name][i], value, atol=1e-12, rtol=0, err_msg=name)


def test_forward_inverse_dynamics_are_inverse(other_arm, rng):
    q, v = random_states(rng, 30)
    tau = rng.normal(size=(30, 2)) * 20
    acc = other_arm.forward_dynamics(q, v, tau)
    np.testing.assert_allclose(other_arm.inverse_dynamics(q, v, acc), tau, atol=1e-9, rtol=0)
    acc2 = rng.normal(size=(30, 2))
    tau2 = other_arm.inverse_dynamics(q, v, acc2)
    np.testing.assert_allclose(other_arm.forward_dynamics(q, v, tau2), acc2, atol=1e-9, rtol=0)


def test_forward_dynamics_is_minv_times_residual(arm, rng):
    for q, v in zip(*random_states(rng, 10), strict=True):
        tau = np.array([3.0, -2.0])
        expected = np.linalg.solve(
            mass_matrix(q, *PAPER), tau - coriolis(q, v, *PAPER) - gravity(q, *PAPER)
        )
        np.testing.assert_allclose(arm.forward_dynamics(q, v, tau), expected, atol=1e-9)


def test_dynamics_inputs_are_not_modified(arm):
    q = np.array([[0.1, 0.2], [0.3, 0.4]])
    v = np.array([[1.0, 2.0], [3.0, 4.0]])
    tau = np.array([[5.0, 6.0], [7.0, 8.0]])
    copies = q.copy(), v.copy(), tau.copy()
    arm.forward_dynamics(q, v, tau)
    arm.inverse_dynamics(q, v, tau)
    for a, b in zip((q, v, tau), copies, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize(
    ("call", "bad"),
    [
        ("gravity", np.zeros(3)),
        ("gravity", np.zeros((2, 3))),
        ("mass_matrix", np.zeros((2, 2, 2))),
    ],
)
def test_dynamics_shape_errors(arm, call, bad):
    with pytest.raises(ShapeError) as info:
        getattr(arm, call)(bad)
    assert isinstance(info.value, ValueError)
    assert info.value.name.endswith("q")
    assert "(B, 2)" in str(info.value)


def test_mismatched_batch_sizes_raise(arm):
    with pytest.raises(ShapeError):
        arm.forward_dynamics(np.zeros((3, 2)), np.zeros((2, 2)), np.zeros((3, 2)))


def test_description(arm):
    assert (arm.nq, arm.nv) == (2, 2)
    assert arm.joint_names == ["joint1", "joint2"]
    assert arm.tool_frame == "tool"
    assert isinstance(arm.model, pin.Model)
    # the paper states no limits: the arm has none
    np.testing.assert_array_equal(arm.effort_limits, [np.inf, np.inf])
    np.testing.assert_array_equal(arm.velocity_limits, [np.inf, np.inf])
    lo, hi = arm.position_limits
    np.testing.assert_array_equal(lo, [-np.inf, -np.inf])
    np.testing.assert_array_equal(hi, [np.inf, np.inf])
    np.testing.assert_array_equal(arm.home, [0.0, 0.0])
    assert arm.control_rate is None and arm.srdf_path is None
    assert arm.joint_kinds == ["revolute", "revolute"]
    assert [u.effort for u in arm.joint_units] == ["N·m", "N·m"]


# ---------------------------------------------------------------------- errors
def _check_urdf_error(path: Path, match: str | None = None) -> URDFError:
    with pytest.raises(URDFError) as info:
        Arm.from_urdf(path)
    err = info.value
    assert isinstance(err, PdpsoError)
    assert isinstance(err, ValueError)
    assert str(path) in str(err), f"message does not name the file: {err}"
    if match is not None:
        assert match in str(err), str(err)
    return err


def test_missing_file(tmp_path):
    _check_urdf_error(tmp_path / "nope.urdf")


def test_malformed_xml(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'></robot")
    _check_urdf_error(path, "malformed XML")


_TWO_LINKS = """<?xml version="1.0"?>
<robot name="r">
  <link name="base"/>
  <link name="l1">
    <inertial><origin xyz="1 0 0"/><mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <joint name="j1" type="{type}">
    <parent link="base"/><child link="{child}"/>
    <axis xyz="0 0 1"/><limit effort="1" velocity="1" lower="-1" upper="1"/>
  </joint>
</robot>
"""


def test_joint_naming_unknown_link(tmp_path):
    path = tmp_path / "unknown_link.urdf"
    path.write_text(_TWO_LINKS.format(type="revolute", child="ghost"))
    _check_urdf_error(path, "ghost")


_FLOATING = """<robot name="drone"><link name="world"/>
  <link name="body"><inertial><mass value="1"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="rotor"><inertial><origin xyz="0.2 0 0"/><mass value="0.1"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="{base}" type="{type}"><parent link="world"/><child link="body"/></joint>
  <joint name="spin" type="{spin}"><parent link="body"/><child link="rotor"/><axis xyz="0 0 1"/>
    <limit effort="1" velocity="1" lower="-1" upper="1"/></joint>
</robot>"""


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_a_floating_root_joint_is_refused_or_bolted(tmp_path, kind):
    """A root joint marked floating (or planar) is a floating base: refused with how to bolt it;
    with fixed_base=True it becomes fixed, with a warning, and the arm is the rest."""
    path = tmp_path / "drone.urdf"
    path.write_text(_FLOATING.format(base="free", type=kind, spin="revolute"))
    with pytest.raises(URDFError) as err:
        Arm.from_urdf(path)
    assert f"its root joint 'free' is {kind}" in err.value.problem
    assert "pdpso tunes fixed-base arms" in err.value.problem
    assert "fixed_base=True" in err.value.problem
    with pytest.warns(URDFWarning, match="bolted at its root link 'body'") as record:
        arm = Arm.from_urdf(path, fixed_base=True)
    assert len(record) == 1 and record[0].filename == __file__
    assert arm.joint_names == ["spin"] and arm.fixed_base
    assert arm.describe()["fixed_base"] is True


def test_a_floating_joint_inside_the_chain_is_refused(tmp_path):
    path = tmp_path / "inner.urdf"
    path.write_text(_FLOATING.format(base="mount", type="revolute", spin="floating"))
    for fixed_base in (False, True):
        with pytest.raises(URDFError, match="joint 'spin' is floating inside the chain"):
            Arm.from_urdf(path, fixed_base=fixed_base)


def test_fixed_base_leaves_a_fixed_arm_alone(tmp_path):
    """No joint to world is no evidence of a floating base: the arm loads, no warning either way."""
    path = tmp_path / "ok.urdf"
    path.write_text(_TWO_LINKS.format(type="revolute", child="l1"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert Arm.from_urdf(path, fixed_base=True).nq == Arm.from_urdf(path).nq == 1
    with pytest.raises(ConfigError, match="fixed_base"):
        Arm.from_urdf(path, fixed_base="yes")


def test_valid_minimal_urdf_loads(tmp_path):
    """Guard for the two tests above: the same file with legal content loads."""
    path = tmp_path / "ok.urdf"
    path.write_text(_TWO_LINKS.format(type="revolute", child="l1"))
    assert Arm.from_urdf(path).nq == 1


def test_unknown_locked_joint_lists_known_joints(repo_root):
    with pytest.raises(UnknownNameError) as info:
        Arm.from_urdf(repo_root / "urdf" / "two_link_arm.urdf", locked_joints=["elbow"])
    err = info.value
    assert isinstance(err, PdpsoError) and isinstance(err, KeyError)
    assert err.name == "elbow"
    assert {"joint1", "joint2"} <= set(err.known)
    assert "'elbow'" in str(err) and "'joint1'" in str(err) and "'joint2'" in str(err)


def test_locked_joint_reduces_model(repo_root):
    arm1 = Arm.from_urdf(repo_root / "urdf" / "two_link_arm.urdf", locked_joints={"joint2": 0.5})
    assert arm1.nq == 1 and arm1.joint_names == ["joint1"]
    q1 = np.array([0.2])
    expected = gravity(np.array([0.2, 0.5]), *PAPER)[0]
    np.testing.assert_allclose(arm1.gravity(q1), [expected], atol=TOL)


def test_unknown_robot_name():
    with pytest.raises(UnknownNameError) as info:
        Arm.from_robot_data("nope")
    assert "ur5" in info.value.known
    assert "'nope'" in str(info.value) and "'ur5'" in str(info.value)


def test_robot_data_arms():
    try:
        importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    ur5 = Arm.from_robot_data("ur5")
    assert (ur5.nq, ur5.nv) == (6, 6)
    panda = Arm.from_robot_data("panda")
    assert panda.nq == 7
    assert not any("finger" in name for name in panda.joint_names)
    assert set(panda.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    q = np.zeros(7)
    assert panda.gravity(q).shape == (7,)
    assert np.all(np.isfinite(panda.forward_dynamics(q, q, q)))


# ---------------------------------------------------------------------- perturbed
def test_payload_at_tool_is_extra_tip_mass(arm, rng):
    """A 0.5 kg payload at the tool (the second tip) is the closed form with m2 = 1.5 kg."""
    heavy = arm.perturbed(payload=0.5)
    for q, v in zip(*random_states(rng, 10), strict=True):
        np.testing.assert_allclose(heavy.gravity(q), gravity(q, 1.0, 1.5, 1.0, 1.0), atol=TOL)
        np.testing.assert_allclose(
            heavy.mass_matrix(q), mass_matrix(q, 1.0, 1.5, 1.0, 1.0), atol=TOL
        )
        np.testing.assert_allclose(
            heavy.nonlinear_effects(q, v) - heavy.gravity(q),
            coriolis(q, v, 1.0, 1.5, 1.0, 1.0),
            atol=TOL,
        )
    q = np.array([0.2, 0.3])  # cosines positive: every gravity torque grows
    assert np.all(heavy.gravity(q) > arm.gravity(q) + 1.0)


def test_mass_scale_two_doubles_gravity_and_inertia(arm, rng):
    g_before = arm.gravity(np.array([0.4, -0.2]))
    double = arm.perturbed(mass_scale=2.0)
    q, _ = random_states(rng, 10)
    np.testing.assert_allclose(double.gravity(q), 2 * arm.gravity(q), atol=TOL, rtol=0)
    np.testing.assert_allclose(double.mass_matrix(q), 2 * arm.mass_matrix(q), atol=TOL, rtol=0)
    # the original is unchanged
    np.testing.assert_array_equal(arm.gravity(np.array([0.4, -0.2])), g_before)
    np.testing.assert_allclose(arm.gravity(q), [gravity(qi, *PAPER) for qi in q], atol=TOL)
    assert double.model is not arm.model


def test_per_joint_mass_scale(arm):
    q = np.array([0.1, 0.6])
    scaled = arm.perturbed(mass_scale=[3.0, 1.0])
    np.testing.assert_allclose(scaled.gravity(q), gravity(q, 3.0, 1.0, 1.0, 1.0), atol=TOL)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"payload": -1.0}, "payload"),
        ({"payload": float("nan")}, "payload"),
        ({"mass_scale": 0.0}, "mass_scale"),
        ({"mass_scale": [1.0, 2.0, 3.0]}, "mass_scale"),
        ({"payload_offset": [0.0, 0.0]}, "payload_offset"),
    ],
)
def test_perturbed_bad_inputs(arm, kwargs, name):
    with pytest.raises(ConfigError) as info:
        arm.perturbed(**kwargs)
    assert info.value.name == name
    assert str(info.value).startswith(name)


def test_paper_by_name_keeps_its_options():
    """from_robot_data("paper", ...) used to drop locked_joints and tool_frame."""
    arm = Arm.from_robot_data("paper", locked_joints={"joint2": 0.5}, tool_frame="link1")
    assert arm.joint_names == ["joint1"] and arm.tool_frame == "link1"
    assert arm.locked_joints == {"joint2": 0.5}


def test_description_rebuilds_the_arm_with_its_variants(tmp_path):
    path = pdpso.model.write_planar_arm(tmp_path / "three.urdf", [1.0, 0.5, 0.2], [0.6, 0.4, 0.3])
    arm = Arm.from_urdf(path).perturbed(payload=0.3).with_locked({"joint3": -0.2})
    d = arm.describe()
    assert d["urdf"] == str(path.resolve())
    assert [next(iter(v)) for v in d["variants"]] == ["perturbed", "locked"]
    back = Arm.from_description(d)
    assert back.joint_names == arm.joint_names
    q = np.array([0.4, -0.3])
    np.testing.assert_allclose(back.mass_matrix(q), arm.mass_matrix(q), rtol=1e-14)
    np.testing.assert_allclose(back.gravity(q), arm.gravity(q), rtol=1e-14)
    assert back.describe() == d
