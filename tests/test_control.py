"""Tests of ``pdpso.sim.controllers``: the control laws, gain validation, saturation and
anti-windup."""

from __future__ import annotations

import numpy as np
import pytest

import pdpso
from pdpso import ComputedTorque, ConfigError, IndependentPID, PDGravity, PdpsoError
from pdpso.exceptions import ShapeError


def _states(rng, b=6):
    q, v = rng.uniform(-2, 2, (b, 2)), rng.uniform(-2, 2, (b, 2))
    qd, vd, ad = rng.uniform(-2, 2, (b, 2)), rng.uniform(-2, 2, (b, 2)), rng.uniform(-2, 2, (b, 2))
    return q, v, qd, vd, ad


def test_computed_torque_law(arm, rng):
    """τ = M(q)(q̈_d + Kp e + Kd ė + Ki z) + C(q, q̇) q̇ + G(q), per batch item."""
    kp = rng.uniform(1, 100, (6, 2))
    kd = rng.uniform(1, 20, (6, 2))
    ki = rng.uniform(1, 50, (6, 2))
    bound = ComputedTorque(kp, kd, ki).bind(arm)
    q, v, qd, vd, ad = _states(rng)
    z = rng.normal(size=(6, 2))
    tau, dz = bound.torque(slice(None), q, v, qd, vd, ad, z)
    acc = ad + kp * (qd - q) + kd * (vd - v) + ki * z
    expected = np.einsum("bij,bj->bi", arm.mass_matrix(q), acc) + arm.nonlinear_effects(q, v)
    np.testing.assert_allclose(tau, expected, atol=1e-9)
    np.testing.assert_allclose(dz, qd - q)
    # a subset of items uses the gains of those items
    rows = np.array([4, 1])
    tau_sub, _ = bound.torque(rows, q[rows], v[rows], qd[rows], vd[rows], ad[rows], z[rows])
    np.testing.assert_allclose(tau_sub, expected[rows], atol=1e-9)


def test_computed_torque_uses_its_own_model(arm, rng):
    heavy = arm.perturbed(mass_scale=2.0)
    q, v, qd, vd, ad = _states(rng)
    plain = ComputedTorque(50.0, 10.0).bind(arm, 6)
    nominal = ComputedTorque(50.0, 10.0, model=heavy).bind(arm, 6)
    t1, _ = plain.torque(slice(None), q, v, qd, vd, ad, None)
    t2, _ = nominal.torque(slice(None), q, v, qd, vd, ad, None)
    np.testing.assert_allclose(t2, 2 * t1, atol=1e-9)


def test_pd_gravity_and_independent_pid_laws(arm, rng):
    q, v, qd, vd, ad = _states(rng)
    z = rng.normal(size=(6, 2))
    kp, kd, ki = np.array([30.0, 10.0]), np.array([5.0, 2.0]), np.array([7.0, 3.0])
    pdg, _ = PDGravity(kp, kd, ki).bind(arm, 6).torque(slice(None), q, v, qd, vd, ad, z)
    pid, _ = IndependentPID(kp, kd, ki).bind(arm, 6).torque(slice(None), q, v, qd, vd, ad, z)
    feedback = kp * (qd - q) + kd * (vd - v) + ki * z
    np.testing.assert_allclose(pid, feedback, atol=1e-12)
    np.testing.assert_allclose(pdg, feedback + arm.gravity(q), atol=1e-9)


def test_pd_has_no_integral_state(arm):
    assert ComputedTorque(1.0, 1.0).bind(arm).n_integral == 0
    assert ComputedTorque(1.0, 1.0, ki=[0.0, 2.0]).bind(arm).n_integral == 2


@pytest.mark.parametrize("gain", ["kp", "kd", "ki"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -1.0])
def test_non_finite_or_negative_gains(gain, bad):
    kwargs = {"kp": 1.0, "kd": 1.0, "ki": 0.0, gain: [1.0, bad]}
    with pytest.raises(ConfigError) as info:
        ComputedTorque(**kwargs)
    assert isinstance(info.value, PdpsoError) and isinstance(info.value, ValueError)
    assert info.value.name == gain
    assert str(info.value).startswith(gain)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"kp": [1.0, 2.0, 3.0], "kd": 1.0}, "kp"),
        ({"kp": 1.0, "kd": np.ones((3, 3))}, "kd"),
        ({"kp": 1.0, "kd": 1.0, "ki": np.ones((2, 2, 2))}, "ki"),
    ],
)
def test_wrong_gain_shapes(arm, kwargs, name):
    with pytest.raises(ShapeError) as info:
        ComputedTorque(**kwargs).bind(arm)
    assert info.value.name == name


def test_inconsistent_gain_batches(arm):
    ctrl = ComputedTorque(np.ones((3, 2)), np.ones((4, 2)))
    with pytest.raises(ShapeError):
        ctrl.bind(arm)
    with pytest.raises(ShapeError) as info:
        ComputedTorque(np.ones((3, 2)), 1.0).bind(arm, 5)
    assert info.value.name == "kp"


def test_gain_broadcasting(arm):
    bound = ComputedTorque(5.0, [1.0, 2.0], ki=np.array([[0.0, 1.0]] * 4)).bind(arm)
    assert bound.kp.shape == bound.kd.shape == bound.ki.shape == (4, 2)
    np.testing.assert_array_equal(bound.kp, 5.0)
    np.testing.assert_array_equal(bound.kd, [[1.0, 2.0]] * 4)
    assert ComputedTorque(np.ones((4, 2)), 1.0).batch_size == 4


def test_controller_copies_gains():
    """STYLE rule 8: mutating the caller's array afterwards must not change the controller."""
    kp = np.array([10.0, 20.0])
    ctrl = ComputedTorque(kp, 1.0)
    kp[0] = 1e6
    np.testing.assert_array_equal(ctrl.kp, [10.0, 20.0])


def test_with_gains_keeps_options(arm):
    heavy = arm.perturbed(mass_scale=2.0)
    ctrl = ComputedTorque(1.0, 2.0, ki=3.0, model=heavy, torque_limit=50.0)
    other = ctrl.with_gains([4.0, 5.0], 6.0)
    assert isinstance(other, ComputedTorque)
    assert other.model is heavy and other.torque_limit == 50.0
    np.testing.assert_array_equal(other.kp, [4.0, 5.0])
    np.testing.assert_array_equal(other.ki, 3.0)
    np.testing.assert_array_equal(ctrl.kp, 1.0)  # the original is unchanged
    with pytest.raises(ConfigError):
        ctrl.with_gains(-1.0, 1.0)


def test_gain_set_controller():
    gs = pdpso.sim.GainSet("pso", 645.477, 43.905)
    ctrl = gs.controller(torque_limit=100.0)
    assert isinstance(ctrl, ComputedTorque)
    assert float(ctrl.kp) == 645.477 and float(ctrl.kd) == 43.905 and ctrl.torque_limit == 100.0


# ---------------------------------------------------------------------- saturation
@pytest.mark.parametrize("bad", ["bogus", 0.0, -5.0, [10.0, -1.0]])
def test_bad_torque_limit(arm, bad):
    with pytest.raises(ConfigError) as info:
        ComputedTorque(1.0, 1.0, torque_limit=bad).bind(arm)
    assert info.value.name == "torque_limit"
    assert "torque_limit" in str(info.value)


def test_urdf_torque_limit(arm):
    # the paper's arm has no effort limits: nothing to clip
    assert ComputedTorque(1.0, 1.0, torque_limit="urdf").bind(arm).limit is None
    ur5 = pdpso.Arm.from_robot_data("ur5")
    bound = ComputedTorque(1.0, 1.0, torque_limit="urdf").bind(ur5)
    np.testing.assert_array_equal(bound.limit, [150, 150, 150, 28, 28, 28])


def test_saturation_clips_and_stops_integration_on_saturated_joints(arm):
    limit = np.array([5.0, 2.0])
    bound = IndependentPID(kp=10.0, kd=0.0, ki=1.0, torque_limit=limit).bind(arm, 3)
    q = np.zeros((3, 2))
    qd = np.array([[1.0, 0.1], [-1.0, -0.1], [0.1, 1.0]])  # raw kp·e: 10, 1 / −10, −1 / 1, 10
    z = np.zeros((3, 2))
    tau, dz = bound.torque(slice(None), q, q, qd, q, q, z)
    np.testing.assert_allclose(tau, [[5.0, 1.0], [-5.0, -1.0], [1.0, 2.0]])
    # conditional integration: saturated joints stop integrating, the others integrate e
    np.testing.assert_allclose(dz, [[0.0, 0.1], [0.0, -0.1], [0.1, 0.0]])
