"""Tests of ``pdpso.sim.result.SimResult``: RMS formula, metrics, item views, save/load."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm, solve_continuous_lyapunov
from scipy.optimize import brentq

import pdpso
from pdpso import ComputedTorque, ConfigError, PdpsoError, SimResult
from pdpso.sim import Sampling, Solver, Step

# Step responses with an exact model: e(0) = 1, ė(0) = 0 and ë + Kd ė + Kp e = 0 per joint.
# Item 0: ζ = 0.25 on both joints (ωn = 10, 20); item 1: ζ = 2 on both joints (ωn = 5, 10).
KP = np.array([[100.0, 400.0], [25.0, 100.0]])
KD = np.array([[5.0, 10.0], [20.0, 40.0]])
T_FINAL, DT = 4.0, 1e-3


@pytest.fixture(scope="module")
def step_result():
    arm = pdpso.paper_arm()
    return pdpso.simulate(
        pdpso.Experiment(
            arm=arm,
            reference=Step(final=[1.0, 1.0]),
            t_final=T_FINAL,
            dt=DT,
            solver=Solver(integrator="rk4"),
        ),
        ComputedTorque(KP, KD),
        integrals=("ise", "iae", "itae", "effort"),
    )


def _zeta(b, j):
    return KD[b, j] / (2 * np.sqrt(KP[b, j]))


def _overdamped_error(t, kp, kd):
    alpha, root = kd / 2, np.sqrt(kd**2 / 4 - kp)
    r1, r2 = -alpha + root, -alpha - root
    c1 = -r2 / (r1 - r2)
    return c1 * np.exp(r1 * t) + (1 - c1) * np.exp(r2 * t)


def test_shapes(step_result):
    res = step_result
    B, T, n = 2, round(T_FINAL / DT) + 1, 2
    assert res.batch_size == B and res.n_samples == T - 1 and res.recorded
    np.testing.assert_allclose(res.t, np.arange(T) * DT)
    for name in ("q", "v", "tau", "q_des", "v_des", "error"):
        assert getattr(res, name).shape == (B, T, n), name
    assert res.tau_load is None
    assert res.diverged.shape == res.stopped.shape == (B,)
    assert res.sq_error.shape == (B, n)
    assert set(res.integrals) == {"ise", "iae", "itae", "effort"}
    assert res.joint_names == ["joint1", "joint2"]


def test_rms_is_the_papers_formula(step_result):
    """RMS_j = sqrt(Σ_{k=1..N} e_j(t_k)² / N): t = 0 excluded."""
    res = step_result
    e = res.q_des - res.q
    manual = np.sqrt(np.sum(e[:, 1:] ** 2, axis=1) / (res.t.size - 1))
    np.testing.assert_allclose(res.rms(), manual, rtol=1e-12)
    with_t0 = np.sqrt(np.mean(e**2, axis=1))
    assert np.all(np.abs(res.rms() - with_t0) > 1e-6)  # e(0) = 1 matters: not this formula
    np.testing.assert_allclose(res.sq_error, np.sum(e[:, 1:] ** 2, axis=1), rtol=1e-12)
    np.testing.assert_allclose(res.metrics().rms, res.rms(), rtol=1e-12)


def test_metrics_shapes_and_sanity(step_result):
    m = step_result.metrics()
    for name, value in m.to_dict().items():
        assert np.shape(value) == (2, 2), name
    assert np.all(m.mse >= 0) and np.all(m.peak_torque > 0) and np.all(m.rms_torque > 0)
    np.testing.assert_allclose(m.mse, m.rms**2, rtol=1e-12)
    assert np.all(m.max_abs_error <= 1.0 + 1e-12)
    assert np.all(np.isfinite(m.settling_time))


def test_overshoot_matches_second_order_formula(step_result):
    m = step_result.metrics()
    for j in range(2):
        z = _zeta(0, j)
        expected = 100 * np.exp(-z * np.pi / np.sqrt(1 - z**2))  # ≈ 44 %
        assert m.overshoot[0, j] == pytest.approx(expected, rel=1e-4)
    np.testing.assert_allclose(m.overshoot[1], 0.0, atol=1e-9)  # overdamped: never passes


def test_settling_time(step_result):
    m = step_result.metrics(settle_fraction=0.02)
    for j in range(2):
        kp, kd = KP[1, j], KD[1, j]
        # overdamped: monotonic, so the 2 % settling time solves e(t) = 0.02
        expected = brentq(lambda t, kp=kp, kd=kd: _overdamped_error(t, kp, kd) - 0.02, 1e-6, 10)
        assert m.settling_time[1, j] == pytest.approx(expected, abs=2 * DT)
    # underdamped: inside the envelope bound 4 / (ζ ωn) and after the first peak
    for j in range(2):
        wn = np.sqrt(KP[0, j])
        z = _zeta(0, j)
        t_peak = np.pi / (wn * np.sqrt(1 - z**2))
        assert t_peak < m.settling_time[0, j] < 4.5 / (z * wn)
    looser = step_result.metrics(settle_fraction=0.1)
    assert np.all(looser.settling_time < m.settling_time)


def test_integral_metrics(step_result):
    """ISE from the Lyapunov equation of the error ODE; IAE/ITAE vs the trapezoid on the grid."""
    res = step_result
    m = res.metrics()
    for b in range(2):
        for j in range(2):
            a = np.array([[0.0, 1.0], [-KP[b, j], -KD[b, j]]])
            p = solve_continuous_lyapunov(a.T, -np.diag([1.0, 0.0]))
            phi = expm(a * T_FINAL)
            finite = p - phi.T @ p @ phi  # ∫_0^T Φ(t)ᵀ Q Φ(t) dt
            assert m.ise[b, j] == pytest.approx(finite[0, 0], rel=1e-6)
    e = np.abs(res.error)
    np.testing.assert_allclose(m.iae, np.trapezoid(e, res.t, axis=1), rtol=1e-5)
    np.testing.assert_allclose(m.itae, np.trapezoid(res.t[:, None] * e, res.t, axis=1), rtol=1e-4)
    effort = np.trapezoid(res.tau**2, res.t, axis=1)
    np.testing.assert_allclose(res.integrals["effort"], effort, rtol=1e-3)


def test_item_view(step_result):
    res = step_result
    view = res.item(1)
    assert isinstance(view, pdpso.sim.RunView)
    for name in ("q", "v", "tau", "q_des", "v_des", "error"):
        assert getattr(view, name).shape == (res.t.size, 2), name
    np.testing.assert_array_equal(view.q, res.q[1])
    np.testing.assert_array_equal(view.error, res.q_des[1] - res.q[1])
    assert view.tau_load is None and view.diverged is False
    np.testing.assert_array_equal(res.item(-1).q, res.q[-1])
    with pytest.raises(ConfigError) as info:
        res.item(2)
    assert info.value.name == "i"


def test_save_load_round_trip(step_result, tmp_path):
    res = step_result
    path = res.save(tmp_path / "run.npz")
    assert path.exists()
    back = SimResult.load(path)
    assert back.dt == res.dt and back.joint_names == res.joint_names
    for name in ("t", "q", "v", "tau", "q_des", "v_des", "diverged", "stopped", "sq_error"):
        np.testing.assert_array_equal(getattr(back, name), getattr(res, name), err_msg=name)
    assert back.tau_load is None
    assert set(back.integrals) == set(res.integrals)
    for name, value in res.integrals.items():
        np.testing.assert_array_equal(back.integrals[name], value)
    assert back.info["solver"] == res.info["solver"]
    assert back.info["solver"]["integrator"] == "rk4"
    assert back.info["batch_size"] == 2
    np.testing.assert_array_equal(back.rms(), res.rms())
    np.testing.assert_array_equal(back.metrics().overshoot, res.metrics().overshoot)


def test_save_load_with_load_and_divergence(tmp_path):
    arm = pdpso.paper_arm()
    ref = pdpso.sim.Sine(amplitude=[1.0, 1.0], omega=[1.0, 1.0], phase=[0.0, np.pi / 2])
    kp = np.array([[20.0, 20.0], [1000.0, 1000.0]])
    kd = np.array([[8.0, 8.0], [60.0, 60.0]])
    res = pdpso.simulate(
        pdpso.Experiment(
            arm=arm,
            reference=ref,
            t_final=2.0,
            dt=1e-2,
            q0=[0.5, 0.0],
            disturbance=pdpso.sim.SineDisturbance([0.4, 0.6], omega=5.0),
            sampling=Sampling(rate=10.0),
            solver=Solver(bound=1e3),
        ),
        ComputedTorque(kp, kd),
    )
    np.testing.assert_array_equal(res.diverged, [False, True])
    back = SimResult.load(res.save(tmp_path / "div.npz"))
    np.testing.assert_array_equal(back.diverged, [False, True])
    np.testing.assert_array_equal(back.tau_load, res.tau_load)
    np.testing.assert_array_equal(back.q, res.q)  # NaN after the blow-up survives too
    assert np.isinf(back.rms()[1]).all() and np.isfinite(back.rms()[0]).all()


def test_load_rejects_other_files(tmp_path):
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(ConfigError) as info:
        SimResult.load(other)
    assert info.value.name == str(other)  # the message names the file
    with pytest.raises(ConfigError):
        SimResult.load(tmp_path / "missing.npz")
    text = tmp_path / "text.npz"
    text.write_text("not a zip")
    with pytest.raises(ConfigError):
        SimResult.load(text)


def test_unrecorded_result_keeps_rms_only():
    arm = pdpso.paper_arm()
    common = {"t_final": 1.0, "dt": 1e-2}
    ctrl = ComputedTorque(KP, KD)
    full = pdpso.simulate(
        pdpso.Experiment(arm=arm, reference=Step(final=[1.0, 1.0]), **common), ctrl
    )
    bare = pdpso.simulate(
        pdpso.Experiment(arm=arm, reference=Step(final=[1.0, 1.0]), **common), ctrl, record=False
    )
    assert not bare.recorded and bare.q is None
    np.testing.assert_allclose(bare.rms(), full.rms(), rtol=1e-12)
    for call in (bare.metrics, bare.item):
        with pytest.raises(PdpsoError):
            call()
    with pytest.raises(PdpsoError):
        _ = bare.error
