"""Tests of ``pdpso.simulate``: reference solutions, invariants, divergence, the paper's case 2.

Reference answers used here:
- exact model, no disturbance: every joint's error obeys ë + Kd ė + Kp e = 0 (closed form below);
- a passive arm without friction conserves ½ q̇ᵀ M q̇ + V(q);
- batched runs equal the same runs one by one;
- fixed-step RK4 converges with order 4.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pdpso
from pdpso import ComputedTorque, ConfigError, IndependentPID, PDGravity, PdpsoError, simulate
from pdpso.exceptions import ShapeError
from pdpso.sim import Experiment, Sampling, Sine, SineDisturbance, Solver, Step

G0 = 9.81
CASE1 = Sine(amplitude=[1.0, 1.0], omega=[1.0, 1.0], phase=[0.0, np.pi / 2])  # [sin t, cos t]
CASE1_Q0, CASE1_V0 = np.array([0.5, 0.0]), np.array([0.1, 0.1])
TIGHT = {"rtol": 1e-9, "atol": 1e-11}  # the solver's tolerances


def linear_error(t, e0, de0, kp, kd):
    """Solution (e, ė) of ë + kd ė + kp e = 0 with e(0) = e0, ė(0) = de0 (one joint, scalars)."""
    alpha = kd / 2
    disc = alpha**2 - kp
    if abs(disc) < 1e-12:  # critically damped
        c = de0 + alpha * e0
        e = (e0 + c * t) * np.exp(-alpha * t)
        return e, (c - alpha * (e0 + c * t)) * np.exp(-alpha * t)
    if disc < 0:  # underdamped
        w = np.sqrt(-disc)
        decay = np.exp(-alpha * t)
        e = decay * (e0 * np.cos(w * t) + (de0 + alpha * e0) / w * np.sin(w * t))
        de = decay * (de0 * np.cos(w * t) - (alpha * de0 + kp * e0) / w * np.sin(w * t))
        return e, de
    r1, r2 = -alpha + np.sqrt(disc), -alpha - np.sqrt(disc)  # overdamped
    c1 = (de0 - r2 * e0) / (r1 - r2)
    c2 = e0 - c1
    return c1 * np.exp(r1 * t) + c2 * np.exp(r2 * t), c1 * r1 * np.exp(r1 * t) + c2 * r2 * np.exp(
        r2 * t
    )


def test_linear_error_helper_solves_the_ode():
    """Guard on the reference itself: residual of ë + kd ė + kp e and the initial values."""
    t = np.linspace(0, 2, 2001)
    for kp, kd in ((100.0, 4.0), (25.0, 20.0), (25.0, 10.0)):
        e, de = linear_error(t, -0.5, 0.9, kp, kd)
        assert e[0] == pytest.approx(-0.5) and de[0] == pytest.approx(0.9)
        np.testing.assert_allclose(np.gradient(e, t, edge_order=2), de, atol=2e-4)
        dde = np.gradient(de, t, edge_order=2)
        np.testing.assert_allclose(dde + kd * de + kp * e, 0.0, atol=5e-3)


# ---------------------------------------------------------------------- 5. linear error ODE
# Per item, per joint: (kp, kd). Item 0: joint 1 underdamped (ζ = 0.2), joint 2 overdamped (ζ = 2);
# item 1: joint 1 overdamped (ζ = 1.25), joint 2 underdamped (ζ = 0.25); item 2: critical.
KP = np.array([[100.0, 25.0], [16.0, 400.0], [49.0, 36.0]])
KD = np.array([[4.0, 20.0], [10.0, 10.0], [14.0, 12.0]])


@pytest.mark.parametrize(
    ("integrator", "options"),
    [
        ("rk4", {}),
        ("adaptive", TIGHT),
        ("dopri5", TIGHT),
    ],
)
def test_exact_model_error_obeys_linear_ode(arm, integrator, options):
    res = simulate(
        Experiment(
            arm=arm,
            reference=CASE1,
            t_final=3.0,
            q0=CASE1_Q0,
            v0=CASE1_V0,
            dt=1e-3 if integrator == "rk4" else 1e-2,
            solver=Solver(integrator=integrator, **options),
        ),
        ComputedTorque(KP, KD),
    )
    assert not res.diverged.any()
    qd0, vd0, _ = CASE1(np.float64(0.0))
    e0, de0 = qd0 - CASE1_Q0, vd0 - CASE1_V0
    assert np.all(np.abs(e0) > 0.4)  # q0 ≠ q_d(0): a real transient
    for b in range(KP.shape[0]):
        for j in range(2):
            e, de = linear_error(res.t, e0[j], de0[j], KP[b, j], KD[b, j])
            np.testing.assert_allclose(res.error[b, :, j], e, atol=1e-6, rtol=0)
            np.testing.assert_allclose(res.v_des[b, :, j] - res.v[b, :, j], de, atol=1e-5, rtol=0)


def test_exact_model_with_payload_arm_still_linear(arm):
    """ "Whatever the arm": the heavier arm, controlled with its own model, has the same error."""
    heavy = arm.perturbed(payload=0.5, mass_scale=[1.5, 0.7])
    kp, kd = np.array([100.0, 25.0]), np.array([4.0, 20.0])
    res = simulate(
        Experiment(
            arm=heavy,
            reference=CASE1,
            t_final=2.0,
            q0=CASE1_Q0,
            v0=CASE1_V0,
            dt=1e-2,
            solver=Solver(integrator="adaptive", **TIGHT),
        ),
        ComputedTorque(kp, kd),
    )
    qd0, vd0, _ = CASE1(np.float64(0.0))
    for j in range(2):
        e, _ = linear_error(res.t, qd0[j] - CASE1_Q0[j], vd0[j] - CASE1_V0[j], kp[j], kd[j])
        np.testing.assert_allclose(res.error[0, :, j], e, atol=1e-6)


def test_model_mismatch_breaks_linear_error(arm):
    """Guard: with a plant the controller does not know, the linear prediction is wrong."""
    kp, kd = np.array([100.0, 25.0]), np.array([4.0, 20.0])
    res = simulate(
        Experiment(
            arm=arm,
            reference=CASE1,
            t_final=2.0,
            q0=CASE1_Q0,
            v0=CASE1_V0,
            plant=arm.perturbed(payload=0.5),
            dt=1e-2,
            solver=Solver(integrator="adaptive"),
        ),
        ComputedTorque(kp, kd),
    )
    qd0, vd0, _ = CASE1(np.float64(0.0))
    e, _ = linear_error(res.t, qd0[0] - CASE1_Q0[0], vd0[0] - CASE1_V0[0], kp[0], kd[0])
    assert np.max(np.abs(res.error[0, :, 0] - e)) > 1e-3


def test_default_initial_state_is_the_reference(arm):
    """Started on the reference (q0, v0 default to q_d(0), q̇_d(0)), an exact model stays on it."""
    res = simulate(
        Experiment(arm=arm, reference=CASE1, t_final=1.0, dt=1e-2), ComputedTorque(100.0, 20.0)
    )
    np.testing.assert_allclose(res.q[0, 0], CASE1(np.float64(0.0))[0])
    assert np.max(np.abs(res.error)) < 1e-6  # RK4 truncation only (dt = 10 ms)


# ---------------------------------------------------------------------- 6. batch == loop
def _random_gains(rng, b):
    return rng.uniform(1, 1000, (b, 2)), rng.uniform(1, 100, (b, 2))


@pytest.mark.parametrize(
    ("integrator", "b", "options"),
    [
        ("rk4", 64, {"dt": 5e-3, "t_final": 0.5}),
        ("adaptive", 16, {"dt": 1e-2, "t_final": 1.0}),
    ],
)
def test_batch_equals_single_runs(arm, rng, integrator, b, options):
    kp, kd = _random_gains(rng, b)
    tight = {} if integrator == "rk4" else {"rtol": 1e-8, "atol": 1e-10}
    solver = Solver(integrator=integrator, **tight)
    common = {"q0": CASE1_Q0, "v0": CASE1_V0, "solver": solver, **options}
    # a plant mismatch so the error is not the same linear ODE for every item
    plant = arm.perturbed(payload=0.3)
    batch = simulate(
        Experiment(arm=arm, reference=CASE1, plant=plant, **common), ComputedTorque(kp, kd)
    )
    assert batch.q.shape == (b, batch.t.size, 2)
    assert not batch.diverged.any()
    for i in range(b):
        one = simulate(
            Experiment(arm=arm, reference=CASE1, plant=plant, **common),
            ComputedTorque(kp[i], kd[i]),
        )
        np.testing.assert_allclose(one.q[0], batch.q[i], atol=1e-12, rtol=0, err_msg=f"item {i}")
        np.testing.assert_allclose(one.v[0], batch.v[i], atol=1e-10, rtol=0, err_msg=f"item {i}")
        np.testing.assert_allclose(one.rms()[0], batch.rms()[i], rtol=1e-10, err_msg=f"item {i}")


def test_batch_of_initial_states(arm):
    q0 = np.array([[0.5, 0.0], [0.0, 0.5], [-0.3, 0.2]])
    batch = simulate(
        Experiment(arm=arm, reference=CASE1, t_final=0.5, q0=q0, v0=[0, 0], dt=1e-2),
        ComputedTorque(50.0, 10.0),
    )
    assert batch.batch_size == 3
    for i in range(3):
        one = simulate(
            Experiment(arm=arm, reference=CASE1, t_final=0.5, q0=q0[i], v0=[0, 0], dt=1e-2),
            ComputedTorque(50.0, 10.0),
        )
        np.testing.assert_allclose(one.q[0], batch.q[i], atol=1e-12)


# ---------------------------------------------------------------------- 7. RK4 order
def test_rk4_is_fourth_order_on_a_nonlinear_loop(arm):
    """PD + gravity does not cancel M(q): the closed loop is nonlinear."""
    ctrl = PDGravity([50.0, 30.0], [10.0, 5.0])
    exp = Experiment(arm=arm, reference=CASE1, t_final=2.0, q0=CASE1_Q0, v0=CASE1_V0, dt=0.02)

    def positions(substeps: int) -> np.ndarray:
        return simulate(exp.replace(solver=Solver(integrator="rk4", substeps=substeps)), ctrl).q

    reference = positions(32)
    coarse = np.max(np.abs(positions(2) - reference))
    fine = np.max(np.abs(positions(4) - reference))
    order = np.log2(coarse / fine)
    assert coarse > 1e-8  # well above round-off, so the ratio measures truncation error
    assert 3.5 < order < 4.5, (coarse, fine, order)


# ---------------------------------------------------------------------- 8. adaptive vs RK4
def test_adaptive_agrees_with_rk4_on_random_step_responses(arm, rng):
    kp, kd = _random_gains(rng, 50)
    ctrl = ComputedTorque(kp, kd)
    step = Step(final=[1.0, 1.0])
    fixed = simulate(Experiment(arm=arm, reference=step, t_final=5.0, dt=1e-3), ctrl)
    adaptive = simulate(
        Experiment(
            arm=arm,
            reference=step,
            t_final=5.0,
            dt=1e-3,
            solver=Solver(integrator="adaptive", rtol=1e-7, atol=1e-9),
        ),
        ctrl,
    )
    assert not (fixed.diverged.any() or adaptive.diverged.any())
    c_fixed, c_adaptive = fixed.rms().sum(axis=1), adaptive.rms().sum(axis=1)
    np.testing.assert_allclose(c_adaptive, c_fixed, rtol=1e-5)
    # the adaptive integrator chose its steps per item: stiff and soft items differ
    steps = np.asarray(adaptive.info["steps"])
    assert steps.shape == (50,) and steps.max() > 2 * steps.min()


# ---------------------------------------------------------------------- 9. energy
def _energy(q, v):
    """½ q̇ᵀ M q̇ + V for the paper's arm, V = g[(m1+m2) a1 sin θ1 + m2 a2 sin(θ1+θ2)]."""
    c2 = np.cos(q[:, 1])
    m11, m12, m22 = 3 + 2 * c2, 1 + c2, 1.0
    kinetic = 0.5 * (m11 * v[:, 0] ** 2 + 2 * m12 * v[:, 0] * v[:, 1] + m22 * v[:, 1] ** 2)
    return kinetic + G0 * (2 * np.sin(q[:, 0]) + np.sin(q[:, 0] + q[:, 1]))


@pytest.mark.parametrize(
    ("integrator", "options"),
    [("rk4", {}), ("adaptive", {"rtol": 1e-11, "atol": 1e-13})],
)
def test_passive_arm_conserves_energy(arm, integrator, options):
    res = simulate(
        Experiment(
            arm=arm,
            reference=Step(final=[0.0, 0.0]),
            t_final=3.0,
            q0=[0.3, 0.2],
            v0=[0.0, 0.0],
            dt=1e-3 if integrator == "rk4" else 1e-2,
            solver=Solver(integrator=integrator, **options),
        ),
        IndependentPID(0.0, 0.0),
    )
    np.testing.assert_array_equal(res.tau, 0.0)
    q, v = res.q[0], res.v[0]
    energy = _energy(q, v)
    assert np.max(np.abs(v)) > 3.0  # it really fell
    assert np.max(np.abs(energy - energy[0])) < 1e-6 * abs(energy[0])


def test_friction_dissipates_energy(arm):
    """Guard for the energy test: viscous friction on the plant makes energy decrease."""
    res = simulate(
        Experiment(
            arm=arm,
            reference=Step(final=[0.0, 0.0]),
            t_final=2.0,
            q0=[0.3, 0.2],
            v0=[0.0, 0.0],
            dt=1e-3,
            friction=pdpso.sim.Friction(viscous=0.5),
        ),
        IndependentPID(0.0, 0.0),
    )
    energy = _energy(res.q[0], res.v[0])
    assert energy[-1] < energy[0] - 0.1
    assert np.all(np.diff(energy) < 1e-9)
    np.testing.assert_allclose(res.tau_load[0], 0.5 * res.v[0], atol=1e-12)


# ---------------------------------------------------------------------- 10. divergence
# Zero-order-hold control at 10 Hz: kp T² = 10 is far outside the sampled loop's stability region,
# kp T² = 0.2 well inside. An unstable item spins the arm ever faster; a low ``bound`` flags it
# before the adaptive integrator spends tens of thousands of steps resolving the spin.
DIV_KP = np.array([[20, 20], [1000, 1000], [30, 15], [2000, 500], [10, 10], [25, 25]], float)
DIV_KD = np.array([[8, 8], [60, 60], [6, 5], [100, 20], [4, 4], [10, 10]], float)
UNSTABLE = np.array([False, True, False, True, False, False])


@pytest.mark.parametrize("integrator", ["rk4", "adaptive", "dopri5"])
def test_diverging_items_are_flagged_and_others_are_exact(arm, integrator):
    common = {
        "t_final": 3.0,
        "q0": CASE1_Q0,
        "v0": CASE1_V0,
        "dt": 1e-2,
        "sampling": Sampling(rate=10.0),
        "solver": Solver(integrator=integrator, bound=1e3),
    }
    res = simulate(Experiment(arm=arm, reference=CASE1, **common), ComputedTorque(DIV_KP, DIV_KD))
    np.testing.assert_array_equal(res.diverged, UNSTABLE)
    rms = res.rms()
    assert np.all(np.isinf(rms[UNSTABLE]))
    assert np.all(np.isfinite(rms[~UNSTABLE]))
    m = res.metrics()
    assert np.all(np.isinf(m.rms[UNSTABLE])) and np.all(np.isinf(m.iae[UNSTABLE]))
    assert np.all(np.isfinite(m.rms[~UNSTABLE]))
    final = np.asarray(res.info["final_time"])
    assert np.all(final[UNSTABLE] < 3.0) and np.all(final[~UNSTABLE] == pytest.approx(3.0))
    for i in np.flatnonzero(UNSTABLE):  # nothing is recorded after an item blew up
        assert np.all(np.isnan(res.q[i, res.t > final[i] + 1e-9]))
    for i in range(len(UNSTABLE)):
        one = simulate(
            Experiment(arm=arm, reference=CASE1, **common), ComputedTorque(DIV_KP[i], DIV_KD[i])
        )
        assert bool(one.diverged[0]) == UNSTABLE[i]
        if not UNSTABLE[i]:
            np.testing.assert_allclose(one.q[0], res.q[i], atol=1e-12, rtol=0)
            np.testing.assert_allclose(one.tau[0], res.tau[i], atol=1e-9, rtol=0)
            np.testing.assert_allclose(one.rms()[0], rms[i], rtol=1e-12)


def test_all_items_diverging(arm):
    res = simulate(
        Experiment(
            arm=arm,
            reference=CASE1,
            t_final=3.0,
            q0=CASE1_Q0,
            v0=CASE1_V0,
            dt=1e-2,
            sampling=Sampling(rate=10.0),
            solver=Solver(bound=1e3),
        ),
        ComputedTorque(DIV_KP[UNSTABLE], DIV_KD[UNSTABLE]),
    )
    assert res.diverged.all()
    assert np.all(np.isinf(res.rms()))


# ---------------------------------------------------------------------- 11. paper case 2
def test_paper_case_2(arm):
    ref = Sine(amplitude=[1.0, 1.0], omega=[1.0, 1.0])  # q_d = [sin t, sin t]
    common = {
        "t_final": 10.0,
        "q0": [0.5, 0.0],
        "v0": [0.0, 0.0],
        "dt": 5e-3,
        "solver": Solver(integrator="adaptive", rtol=1e-8, atol=1e-10),
    }
    ctrl = ComputedTorque(645.477, 43.905)
    dist = SineDisturbance([0.4, 0.6], omega=5 * np.pi)
    res = simulate(Experiment(arm=arm, reference=ref, disturbance=dist, **common), ctrl)
    clean = simulate(Experiment(arm=arm, reference=ref, **common), ctrl)
    assert not res.diverged.any()
    rms, rms_clean = res.rms()[0], clean.rms()[0]
    assert np.all(np.isfinite(rms)) and np.all(rms > 0)
    # the disturbance enters the plant and is recorded
    expected_load = np.outer(np.sin(5 * np.pi * res.t), [0.4, 0.6])
    np.testing.assert_allclose(res.tau_load[0], expected_load, atol=1e-12)
    assert clean.tau_load is None
    # visible, but small: about a milliradian on top of the same transient. The forced response
    # of ë + Kd ė + Kp e = M⁻¹ τ_d at 5π rad/s is |M⁻¹ τ_d| / |Kp − ω² + i Kd ω| ≈ 1.2e-3 |M⁻¹ τ_d|.
    diff = np.abs(res.q[0] - clean.q[0])
    assert 1e-5 < diff.max() < 5e-3
    np.testing.assert_allclose(rms, rms_clean, atol=1e-3)
    assert rms[0] == pytest.approx(rms_clean[0], rel=0.01)  # joint 1: dominated by the transient
    # the controller works harder against it
    assert np.max(np.abs(res.tau[0] - clean.tau[0])) > 0.1


def test_constant_disturbance_sign_convention(arm):
    """M q̈ + C q̇ + G = τ − τ_d: at rest under a constant τ_d, Kp e = M(q)⁻¹ τ_d (e = q_d − q)."""
    tau_d = np.array([3.0, -2.0])
    dist = SineDisturbance(tau_d, omega=0.0, phase=np.pi / 2)  # sin(π/2) = 1: constant
    kp = 100.0
    res = simulate(
        Experiment(
            arm=arm,
            reference=Step(final=[0.4, 0.3]),
            t_final=3.0,
            dt=1e-3,
            disturbance=dist,
            solver=Solver(rtol=1e-9),
        ),
        ComputedTorque(kp, 20.0),
    )
    q_end = res.q[0, -1]
    expected = np.linalg.solve(arm.mass_matrix(q_end), tau_d) / kp
    np.testing.assert_allclose(res.error[0, -1], expected, atol=1e-8)
    assert np.abs(res.v[0, -1]).max() < 1e-8


# ---------------------------------------------------------------------- 12. bad inputs
def _sim(arm, controller=None, integrals=(), sampling=None, solver=None, **overrides):
    """One short run; ``sampling`` and ``solver`` are the fields of those value objects (built
    here, where their errors are expected)."""
    kwargs = {
        "reference": CASE1,
        "t_final": 0.1,
        "dt": 1e-2,
        "q0": [0.0, 0.0],
        "v0": [0.0, 0.0],
        "sampling": Sampling(**(sampling or {})),
        "solver": Solver(**(solver or {})),
    }
    kwargs.update(overrides)
    controller = ComputedTorque(10.0, 5.0) if controller is None else controller
    return simulate(Experiment(arm=arm, **kwargs), controller, integrals=integrals)


@pytest.mark.parametrize(
    ("overrides", "error", "name"),
    [
        ({"controller": ComputedTorque([1.0, 2.0, 3.0], 1.0)}, ShapeError, "kp"),
        ({"controller": ComputedTorque(1.0, np.ones((2, 3)))}, ShapeError, "kd"),
        ({"q0": [0.0, 0.0, 0.0]}, ShapeError, "q0"),
        ({"v0": np.zeros((2, 2, 2))}, ShapeError, "v0"),
        ({"q0": [0.0, float("nan")]}, ConfigError, "q0"),
        ({"v0": [float("inf"), 0.0]}, ConfigError, "v0"),
        ({"q0": np.zeros((3, 2)), "v0": np.zeros((4, 2))}, ShapeError, "q0, v0"),
        ({"dt": 0.0}, ConfigError, "dt"),
        ({"dt": -1e-3}, ConfigError, "dt"),
        ({"dt": float("nan")}, ConfigError, "dt"),
        ({"dt": "fast"}, ConfigError, "dt"),
        ({"t_final": 0.0}, ConfigError, "t_final"),
        ({"t_final": -1.0}, ConfigError, "t_final"),
        ({"t_final": float("nan")}, ConfigError, "t_final"),
        ({"t_final": float("inf")}, ConfigError, "t_final"),
        ({"t_final": 0.105}, ConfigError, "t_final"),
        ({"t_final": 0.004}, ConfigError, "t_final"),
        ({"solver": {"integrator": "euler"}}, ConfigError, "solver.integrator"),
        ({"integrals": ["ise", "bogus"]}, ConfigError, "integrals"),
        (
            {"controller": ComputedTorque(1.0, 1.0, torque_limit="bogus")},
            ConfigError,
            "torque_limit",
        ),
        ({"sampling": {"rate": 0.0}}, ConfigError, "sampling.rate"),
        # a period that is not a multiple of dt, and one faster than the grid
        ({"sampling": {"rate": 30.0}}, ConfigError, "sampling.rate"),
        ({"sampling": {"rate": 1000.0}}, ConfigError, "sampling.rate"),
        ({"solver": {"substeps": 0}}, ConfigError, "solver.substeps"),
        ({"solver": {"substeps": 1.5}}, ConfigError, "solver.substeps"),
        ({"solver": {"rtol": -1.0}}, ConfigError, "solver.rtol"),
        ({"solver": {"atol": float("nan")}}, ConfigError, "solver.atol"),
        ({"reference": Sine(n=3)}, ShapeError, "reference"),
        ({"plant": pdpso.Arm.from_urdf}, ConfigError, "plant"),
        ({"controller": "pd"}, ConfigError, "controller"),
    ],
)
def test_bad_inputs(arm, overrides, error, name):
    with pytest.raises(error) as info:
        _sim(arm, **overrides)
    err = info.value
    assert isinstance(err, PdpsoError) and isinstance(err, ValueError)
    assert err.name == name
    assert str(err).startswith(name)


@pytest.mark.parametrize("gain", ["kp", "kd", "ki"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -0.5])
def test_bad_gain_values(gain, bad):
    with pytest.raises(ConfigError) as info:
        ComputedTorque(**{"kp": 1.0, "kd": 1.0, gain: bad})
    assert isinstance(info.value, ValueError)
    assert info.value.name == gain


def test_arm_must_be_an_arm():
    with pytest.raises(ConfigError) as info:
        Experiment(arm="two_link_arm", reference=CASE1, t_final=0.1, dt=1e-2)
    assert info.value.name == "arm"
    with pytest.raises(ConfigError) as info:
        simulate(pdpso.paper_arm(), ComputedTorque(1.0, 1.0))  # an Experiment, not an arm
    assert info.value.name == "experiment"


# ---------------------------------------------------------------------- 13. saturation, ZOH
def test_torque_limit_caps_recorded_torque(arm):
    limit = np.array([40.0, 12.0])
    res = simulate(
        Experiment(arm=arm, reference=Step(final=[1.0, 1.0]), t_final=2.0, dt=1e-3),
        ComputedTorque(400.0, 40.0, torque_limit=limit),
    )
    peak = np.abs(res.tau[0]).max(axis=0)
    assert np.all(peak <= limit + 1e-12)
    np.testing.assert_allclose(peak, limit)  # it did saturate
    free = simulate(
        Experiment(arm=arm, reference=Step(final=[1.0, 1.0]), t_final=2.0, dt=1e-3),
        ComputedTorque(400.0, 40.0),
    )
    assert np.all(np.abs(free.tau[0]).max(axis=0) > 2 * limit)


PID = {"kp": np.array([200.0, 100.0]), "kd": np.array([40.0, 20.0]), "ki": np.array([400.0, 200.0])}
PID_LIMIT = np.array([40.0, 15.0])


def _manual_pid(arm, t, anti_windup):
    """The saturated PID step response integrated independently with scipy (q_d = [1, 1])."""
    kp, kd, ki = PID["kp"], PID["kd"], PID["ki"]

    def rhs(_t, y):
        q, v, z = y[:2], y[2:4], y[4:]
        e = 1.0 - q
        raw = kp * e - kd * v + ki * z
        tau = np.clip(raw, -PID_LIMIT, PID_LIMIT)
        dz = np.where((tau != raw) & anti_windup, 0.0, e)
        return np.concatenate([v, arm.forward_dynamics(q, v, tau), dz])

    sol = solve_ivp(rhs, (0.0, t[-1]), np.zeros(6), t_eval=t, rtol=1e-9, atol=1e-11)
    return sol.y[:2].T


def test_anti_windup_bounds_overshoot(arm):
    ctrl = IndependentPID(**PID, torque_limit=PID_LIMIT)
    res = simulate(
        Experiment(arm=arm, reference=Step(final=[1.0, 1.0]), t_final=3.0, dt=1e-3), ctrl
    )
    assert np.all(np.abs(res.tau[0]) <= PID_LIMIT + 1e-12)
    assert np.any(np.abs(res.tau[0, :, 0]) == PID_LIMIT[0])  # saturated for a while
    overshoot = 100 * np.max(res.q[0] - 1.0, axis=0)
    assert np.all(overshoot < 40.0), overshoot
    assert np.all(np.abs(res.error[0, -1]) < 0.05)  # and still converging to the target
    # the same loop integrated independently: with conditional integration it matches, without
    # it the integral winds up and joint 1 overshoots by more than 100 %
    t = res.t
    with_aw = _manual_pid(arm, t, anti_windup=True)
    np.testing.assert_allclose(res.q[0], with_aw, atol=1e-3)
    without = _manual_pid(arm, t, anti_windup=False)
    assert 100 * np.max(without[:, 0] - 1.0) > 100.0


@pytest.mark.parametrize("integrator", ["rk4", "adaptive"])
def test_sampled_control_is_piecewise_constant(arm, integrator):
    ratio = 20  # 50 Hz control on a 1 kHz grid
    res = simulate(
        Experiment(
            arm=arm,
            reference=CASE1,
            t_final=1.0,
            q0=CASE1_Q0,
            v0=CASE1_V0,
            dt=1e-3,
            sampling=Sampling(rate=50.0),
            solver=Solver(integrator=integrator),
        ),
        ComputedTorque([100.0, 60.0], [20.0, 15.0]),
    )
    assert not res.diverged.any()
    tau = res.tau[0]
    n_periods = (res.t.size - 1) // ratio
    for j in range(n_periods):
        block = tau[j * ratio : (j + 1) * ratio]
        np.testing.assert_array_equal(block, np.broadcast_to(block[0], block.shape))
    jumps = np.abs(np.diff(tau[: n_periods * ratio], axis=0)).max(axis=1)
    assert np.all(jumps[ratio - 1 :: ratio] > 0)  # it changes at every sampling instant
    np.testing.assert_array_equal(tau[-1], tau[-2])  # no sample at t_final: still the held one
    # the held value is the control law evaluated at the sampling instant
    idx = np.arange(0, n_periods * ratio, ratio)
    ts = res.t[idx]
    qd, vd, ad = CASE1(ts)
    q, v = res.q[0, idx], res.v[0, idx]
    acc = ad + np.array([100.0, 60.0]) * (qd - q) + np.array([20.0, 15.0]) * (vd - v)
    np.testing.assert_allclose(tau[idx], arm.inverse_dynamics(q, v, acc), atol=1e-6)


def test_sampled_control_converges_to_continuous(arm):
    kw = {"t_final": 1.0, "q0": CASE1_Q0, "v0": CASE1_V0, "dt": 1e-3}
    ctrl = ComputedTorque([100.0, 60.0], [20.0, 15.0])
    cont = simulate(Experiment(arm=arm, reference=CASE1, **kw), ctrl).q[0]
    slow = np.abs(
        simulate(Experiment(arm=arm, reference=CASE1, **kw, sampling=Sampling(rate=50.0)), ctrl).q[
            0
        ]
        - cont
    ).max()
    fast = np.abs(
        simulate(Experiment(arm=arm, reference=CASE1, **kw, sampling=Sampling(rate=500.0)), ctrl).q[
            0
        ]
        - cont
    ).max()
    assert fast < slow / 5


def test_disturbance_copies_its_inputs(arm):
    """STYLE rule 8: changing the caller's array later must not change the disturbance."""
    amplitude = np.array([0.4, 0.6])
    dist = SineDisturbance(amplitude, omega=5 * np.pi)
    amplitude[:] = 100.0
    torque = dist(np.array([0.1]), np.zeros((1, 2)), np.zeros((1, 2)))
    np.testing.assert_allclose(torque[0], np.array([0.4, 0.6]) * np.sin(0.5 * np.pi))


def test_strided_arrays_reach_pinocchio_correctly():
    """Pinocchio's batched calls get (B, n) views of wider arrays right, inputs and outputs."""
    arm = pdpso.paper_arm()
    rng = np.random.default_rng(7)
    wide = rng.normal(size=(3, 9, 2))[:, ::2]  # strided views of shape (3, 5, 2)
    out = np.zeros((5, 4))[:, 1:3]  # a strided output
    arm.aba_into(wide[0], wide[1], wide[2], out)
    expect = arm.forward_dynamics(np.array(wide[0]), np.array(wide[1]), np.array(wide[2]))
    np.testing.assert_allclose(out, expect, rtol=0, atol=1e-12)


@pytest.mark.parametrize("integrator", ["rk4", "adaptive"])
def test_sampled_control_with_diverging_items(integrator):
    """Items leave the batch while others go on: the survivors equal their single runs."""
    arm = pdpso.paper_arm().with_locked({"joint2": 0.0})
    kp = np.geomspace(1e2, 1e5, 8)[:, None]
    run = dict(
        t_final=1.0, sampling=Sampling(rate=200), solver=Solver(integrator=integrator, bound=1e3)
    )
    batch = pdpso.simulate(
        pdpso.Experiment(arm=arm, reference=pdpso.sim.Step([0.05]), **run),
        pdpso.ComputedTorque(kp, 0.2 * np.sqrt(kp)),
    )
    assert batch.diverged.any() and not batch.diverged.all()
    for i in np.flatnonzero(~batch.diverged):
        one = pdpso.simulate(
            pdpso.Experiment(arm=arm, reference=pdpso.sim.Step([0.05]), **run),
            pdpso.ComputedTorque(kp[i], 0.2 * np.sqrt(kp[i])),
        )
        np.testing.assert_allclose(batch.q[i], one.q[0], rtol=0, atol=1e-12)


def test_large_batch_marks_samples_after_divergence_as_nan():
    """Past the point where an item stopped, its series hold NaN, whatever the batch size."""
    arm = pdpso.paper_arm().with_locked({"joint2": 0.0})
    kp = np.geomspace(1e2, 1e5, 80)[:, None]
    res = pdpso.simulate(
        pdpso.Experiment(
            arm=arm,
            reference=pdpso.sim.Step([0.05]),
            t_final=1.0,
            sampling=Sampling(rate=200),
            solver=Solver(bound=1e3),
        ),
        pdpso.ComputedTorque(kp, 0.2 * np.sqrt(kp)),
    )
    assert res.batch_size == 80 and res.diverged.any()
    for i in np.flatnonzero(res.diverged):
        assert np.isnan(res.q[i, -1]).all()
    for i in np.flatnonzero(~res.diverged):
        assert np.isfinite(res.q[i]).all()


def test_a_long_simulation_shows_its_progress(arm, monkeypatch, capsys):
    """progress=True: a bar over simulated time on stderr once the run has taken
    PROGRESS_DELAY seconds (0 here), ending at t_final; without it, nothing."""
    from pdpso.sim import simulator

    exp = Experiment(arm=arm, reference=CASE1, t_final=0.5, q0=CASE1_Q0, v0=CASE1_V0)
    simulate(exp, ComputedTorque(100.0, 20.0))
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(simulator, "PROGRESS_DELAY", 0.0)
    for solver in (Solver(), Solver(integrator="rk4")):
        simulate(exp.replace(solver=solver), ComputedTorque(100.0, 20.0), progress=True)
        last = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
        assert last.startswith("simulate: 100%") and "0.5/0.5 s simulated" in last, last
