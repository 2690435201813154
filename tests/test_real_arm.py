"""The real-arm defaults of an Experiment against independent computations.

Sampled control with delay and an encoder is re-computed period by period with scipy; URDF
friction against an explicit Friction and a closed-form-free scalar ODE; the limit checks and
the LimitReport against numbers taken from the series themselves.
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pdpso
from pdpso.exceptions import ConfigError
from pdpso.sim import Sampling, Solver

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def pendulum(tmp_path_factory) -> pdpso.Arm:
    """A 1-DOF pendulum (1 kg at 1 m, gravity acting: q = 0 is horizontal), no limits."""
    path = tmp_path_factory.mktemp("pendulum") / "one.urdf"
    pdpso.model.write_planar_arm(path, masses=[1.0], lengths=[1.0])
    return pdpso.Arm.from_urdf(path)


@pytest.fixture(scope="module")
def ur5() -> pdpso.Arm:
    return pdpso.Arm.from_robot_data("ur5")


def sampled_loop(
    arm, ref, kp, kd, q0, v0, rate, t_final, dt, delay=0, resolution=None, cutoff=0.0, noise=None
):
    """q on the grid (N + 1, n) of a zero-order-hold computed-torque loop, computed here:
    τ_k = M(q̂_k)(q̈_d + kp (q_d − q̂_k) + kd (q̇_d − v̂_k)) + h(q̂_k, v̂_k) at t_k = k T, the
    plant driven by τ_max(k−delay, 0) over [t_k, t_k+1) (solve_ivp, rtol 1e-12). With an
    encoder, q̂ = round(q / res) · res and v̂ is the low-pass filtered finite difference of q̂
    (α = exp(−2π cutoff T), starting at the true v0); otherwise q̂, v̂ = q, v. With ``noise``
    ((K + 1, n)), q̂ = round((q + noise[k]) / res) · res (no rounding without a resolution)."""
    period, n = 1.0 / rate, len(q0)
    per = round(period / dt)
    q, v = np.array(q0, float), np.array(v0, float)
    alpha = np.exp(-2 * np.pi * cutoff * period)
    computed, qs = [], [q.copy()]
    q_prev = v_hat = None
    for k in range(round(t_final * rate)):
        t = k * period
        q_hat, v_now = q, v
        if resolution is not None or noise is not None:
            q_hat = q if noise is None else q + noise[k]
            if resolution is not None:
                q_hat = np.round(q_hat / resolution) * resolution
            v_hat = v.copy() if k == 0 else alpha * v_hat + (1 - alpha) * (q_hat - q_prev) / period
            q_prev, v_now = q_hat, v_hat
        qd, vd, ad = (np.asarray(x, float).reshape(n) for x in ref(np.array([t])))
        acc = ad + kp * (qd - q_hat) + kd * (vd - v_now)
        computed.append(arm.mass_matrix(q_hat) @ acc + arm.nonlinear_effects(q_hat, v_now))
        tau = computed[max(k - delay, 0)]

        def f(_, y, tau=tau):
            return np.r_[y[n:], arm.forward_dynamics(y[:n], y[n:], tau)]

        grid = t + dt * np.arange(1, per + 1)
        sol = solve_ivp(
            f, (t, t + period), np.r_[q, v], method="DOP853", t_eval=grid, rtol=1e-12, atol=1e-12
        )
        qs.extend(sol.y[:n].T)
        q, v = sol.y[:n, -1], sol.y[n:, -1]
    return np.array(qs)


# ---------------------------------------------------------------------------- 1. sampled loop
CASES = [(0, None), (2, None), (1, 1e-3)]
PENDULUM_REF = pdpso.sim.Sine(amplitude=0.5, omega=3.0, offset=0.2, n=1)
PENDULUM_RUN = (400.0, 30.0, [0.0], [0.5])  # kp, kd, q0, v0


def pendulum_experiment(pendulum, **sampling) -> pdpso.Experiment:
    """The pendulum tracking a sine for 0.5 s under 100 Hz sampled control (``sampling``: the
    other fields of its :class:`~pdpso.sim.Sampling`)."""
    _, _, q0, v0 = PENDULUM_RUN
    return pdpso.Experiment(
        arm=pendulum,
        reference=PENDULUM_REF,
        t_final=0.5,
        q0=q0,
        v0=v0,
        sampling=Sampling(rate=100, **sampling),
    )


@pytest.mark.parametrize("resolution", [None, 1e-3])
def test_encoder_noise_enters_as_the_documented_seeded_sequence(pendulum, resolution):
    """q̂_k = q(t_k) + n_k with n = default_rng(noise_seed).normal(0, σ, (K + 1, n)), before the
    quantisation; the same sequence for every batch item; another seed is another run."""
    exp = pendulum_experiment(
        pendulum, encoder_resolution=resolution, encoder_noise=2e-3, noise_seed=7
    )
    ref, kp, kd, q0, v0 = PENDULUM_REF, *PENDULUM_RUN
    noise = np.random.default_rng(7).normal(0.0, 2e-3, (52, 1))
    want = sampled_loop(
        pendulum, ref, kp, kd, q0, v0, 100, 0.5, 1e-3, 0, resolution, exp.cutoff, noise
    )
    got = pdpso.simulate(exp, pdpso.ComputedTorque([[kp]] * 3, [[kd]] * 3))
    np.testing.assert_allclose(got.q[0], want, rtol=0, atol=1e-7)
    np.testing.assert_array_equal(got.q[1], got.q[0])  # every item meets the same noise
    quiet = sampled_loop(pendulum, ref, kp, kd, q0, v0, 100, 0.5, 1e-3, 0, resolution, exp.cutoff)
    assert np.abs(quiet - want).max() > 1e-4  # the noise shows
    other = pdpso.simulate(
        exp.replace(sampling=exp.sampling.replace(noise_seed=8)), pdpso.ComputedTorque(kp, kd)
    )
    assert np.abs(other.q[0] - got.q[0]).max() > 1e-5
    with pytest.raises(pdpso.ConfigError, match="encoder_noise"):
        exp.replace(sampling=exp.sampling.replace(rate=None, encoder_resolution=None))
    with pytest.raises(pdpso.ConfigError, match="noise_seed"):
        exp.replace(sampling=exp.sampling.replace(noise_seed=-1))
    assert pdpso.Experiment.from_dict(exp.to_dict()).fingerprint() == exp.fingerprint()


@pytest.mark.parametrize(("delay", "resolution"), CASES)
def test_sampled_delayed_loop_matches_a_period_by_period_computation(pendulum, delay, resolution):
    exp = pendulum_experiment(pendulum, delay=delay, encoder_resolution=resolution)
    ref, kp, kd, q0, v0 = PENDULUM_REF, *PENDULUM_RUN
    assert exp.rate == 100.0 and exp.control_period == pytest.approx(0.01)
    cutoff = 0.0 if resolution is None else exp.cutoff
    if resolution is not None:
        assert cutoff == pytest.approx(20.0)  # min(100 Hz, rate / 5)
    want = sampled_loop(pendulum, ref, kp, kd, q0, v0, 100, 0.5, 1e-3, delay, resolution, cutoff)
    got = pdpso.simulate(exp, pdpso.ComputedTorque(kp, kd))
    assert not got.diverged.any()
    np.testing.assert_allclose(got.q[0], want, rtol=0, atol=1e-7)
    # the comparison can tell: the neighbouring model (one period less delay; the true state
    # instead of the encoder's) is far off
    other = sampled_loop(
        pendulum, ref, kp, kd, q0, v0, 100, 0.5, 1e-3, max(delay - 1, 0), None, cutoff
    )
    if delay or resolution:
        assert np.abs(other - want).max() > 1e-3


def test_sampled_delayed_loop_on_two_joints_matches(arm):
    """The paper's arm: M(q) and h(q, q̇) couple the joints (the 1-DOF case cannot mix them)."""
    ref = pdpso.sim.Sine(amplitude=[0.4, 0.6], omega=[2.0, 3.0], offset=[0.1, -0.3])
    kp, kd = np.array([300.0, 500.0]), np.array([25.0, 35.0])
    q0, v0 = [0.2, -0.1], [0.0, 1.0]
    exp = pdpso.Experiment(
        arm=arm, reference=ref, t_final=0.3, q0=q0, v0=v0, sampling=Sampling(rate=100, delay=1)
    )
    want = sampled_loop(arm, ref, kp, kd, q0, v0, 100, 0.3, 1e-3, delay=1)
    got = pdpso.simulate(exp, pdpso.ComputedTorque(kp, kd))
    np.testing.assert_allclose(got.q[0], want, rtol=0, atol=1e-7)


def test_the_torque_held_over_the_last_period_is_recorded_at_t_final(arm):
    """No sample is taken at t_final: the grid's last torque is the one held since the last
    sampling instant (not 0, which pulled every real-arm torque figure to 0 and biased RMS τ)."""
    ref = pdpso.sim.Sine(amplitude=[0.4, 0.6], omega=[2.0, 3.0], offset=[0.1, -0.3])
    exp = pdpso.Experiment(arm=arm, reference=ref, t_final=0.3, sampling=Sampling(rate=100))
    res = pdpso.simulate(exp, pdpso.ComputedTorque([[300.0, 500.0]] * 2, [[25.0, 35.0]] * 2))
    held = res.tau[:, -11:]  # t = 0.29 ... 0.30 s: the period of the last sample, and t_final
    assert np.all(np.abs(held[:, 0]) > 1.0)
    np.testing.assert_array_equal(held, np.broadcast_to(held[:, :1], held.shape))


# ---------------------------------------------------------------------------- 2. check_limits
def ur5_quintic(joint: int, end: float, duration: float = 2.0) -> pdpso.sim.Quintic:
    target = np.zeros(6)
    target[joint] = end
    return pdpso.sim.Quintic(np.zeros(6), target, duration)


# elbow_joint spans [−π, π]: 0 → 4 rad over 3 s crosses π (its peak speed 1.875 · 4 / 3 = 2.5
# rad/s stays within 3.15); shoulder_pan_joint's ±2π holds 4 rad, but over 2 s it peaks at 3.75
LIMIT_CASES = [
    (2, 3.0, "position", "q_d = {q:.6g} rad at t = {t:g} s", "[-3.14159, 3.14159] rad", "velocity"),
    (0, 2.0, "velocity", "q̇_d = {v:.6g} rad/s at t = {t:g} s", "limit 3.15 rad/s", "position"),
]


@pytest.mark.parametrize(("joint", "duration", "kind", "value", "limit", "absent"), LIMIT_CASES)
def test_reference_beyond_a_limit_is_refused_naming_joint_time_value_limit(
    ur5, joint, duration, kind, value, limit, absent
):
    t = np.arange(round(duration * 1000) + 1) * 1e-3
    s = t / duration
    q = 4.0 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    v = 4.0 * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    k = int(np.flatnonzero(q > np.pi if kind == "position" else v > 3.15)[0])
    with pytest.raises(ConfigError) as info:
        pdpso.Experiment(arm=ur5, reference=ur5_quintic(joint, 4.0, duration), t_final=duration)
    message = str(info.value)
    assert f"joint {ur5.joint_names[joint]!r}: " + value.format(q=q[k], v=v[k], t=t[k]) in message
    assert limit in message
    assert absent not in message


def test_a_reference_just_inside_the_limits_passes_and_warn_off_modes(ur5):
    # 3.1 rad on the elbow at 3.1 rad/s peak (1.875 · 3.1 / 1.875): inside both limits
    inside = pdpso.Experiment(arm=ur5, reference=ur5_quintic(2, 3.1, 1.875), t_final=2.0)
    assert inside.check_limits == "error"
    outside = ur5_quintic(2, 4.0, 3.0)
    with pytest.warns(UserWarning, match=r"reference leaves the limits: joint 'elbow_joint'"):
        pdpso.Experiment(arm=ur5, reference=outside, t_final=3.0, check_limits="warn")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        exp = pdpso.Experiment(arm=ur5, reference=outside, t_final=3.0, check_limits="off")
    assert exp.check_limits == "off"


def test_asymmetric_limits_panda():
    """Panda's joint 4 spans [−3.0718, −0.0698]: q_d = 0 is outside though |0| < both bounds."""
    panda = pdpso.Arm.from_robot_data("panda")
    _, upper = panda.position_limits
    assert upper[3] < 0
    home = panda.home
    at_zero = home.copy()
    at_zero[3] = 0.0
    with pytest.raises(ConfigError, match=r"'panda_joint4': q_d = 0 rad at t = 0 s"):
        pdpso.Experiment(arm=panda, reference=pdpso.sim.Step(at_zero, at_zero), t_final=0.1)
    pdpso.Experiment(arm=panda, reference=pdpso.sim.Step(home, home), t_final=0.1)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_default_task_passes_its_own_check(name):
    arm = pdpso.Arm.from_robot_data(name)
    exp = pdpso.Experiment(arm=arm)
    lower, upper = arm.position_limits
    q, v, _ = exp.reference(exp.times)
    assert np.all((q >= lower) & (q <= upper))
    assert np.all(np.abs(v) <= arm.velocity_limits)
    assert np.ptp(q, axis=0).max() > 0.1  # it moves


# ---------------------------------------------------------------------------- 3. effort
@pytest.fixture(scope="module")
def ur5_saturating(ur5):
    """UR5's default experiment (500 Hz, URDF limits) from 0.3 rad off on every joint, kp 2500:
    recorded and unrecorded."""
    exp = pdpso.Experiment(arm=ur5, q0=ur5.home + 0.3, t_final=3.0)
    ctrl = pdpso.ComputedTorque(2500.0, 100.0)
    return exp, pdpso.simulate(exp, ctrl), pdpso.simulate(exp, ctrl, record=False)


def test_ur5_default_experiment_saturates_at_its_urdf_limits(ur5_saturating):
    exp, rec, _ = ur5_saturating
    limit = np.array([150, 150, 150, 28, 28, 28.0])
    np.testing.assert_array_equal(exp.actuator_limit(), limit)
    assert exp.rate == 500.0
    assert np.abs(rec.tau).max(axis=1).squeeze() == pytest.approx(limit, rel=1e-12)
    report = rec.limits()
    at_limit = np.abs(rec.tau[0]).max(axis=0) >= limit * (1 - 1e-9)
    assert at_limit.all()
    np.testing.assert_array_equal(report.effort[0][at_limit], 1.0)
    # the fraction of periods whose held torque is at the limit, counted here
    periods = round(exp.t_final * exp.rate)
    held = rec.tau[0, :: round(exp.control_period / exp.dt)][:periods]
    fraction = (np.abs(held) >= limit * (1 - 1e-9)).mean(axis=0)
    assert (fraction > 0).all()
    np.testing.assert_allclose(report.saturated[0], fraction, rtol=0, atol=1e-15)


def test_unrecorded_run_reports_the_same_limits(ur5_saturating):
    _, rec, unrec = ur5_saturating
    a, b = rec.limits(), unrec.limits()
    assert unrec.q is None
    np.testing.assert_array_equal(a.effort, b.effort)
    np.testing.assert_allclose(a.saturated, b.saturated, rtol=0, atol=1e-15)
    np.testing.assert_allclose(a.velocity, b.velocity, rtol=1e-9)
    np.testing.assert_array_equal(a.excursion, b.excursion)


def test_delayed_saturation_counts_the_torque_applied(ur5):
    """With a delay the period's torque is the one computed delay periods earlier (and the
    first one, repeated): the unrecorded count follows that torque, as the series does."""
    exp = pdpso.Experiment(arm=ur5, q0=ur5.home + 0.3, t_final=1.0, sampling=Sampling(delay=3))
    ctrl = pdpso.ComputedTorque(400.0, 20.0)
    rec, unrec = pdpso.simulate(exp, ctrl), pdpso.simulate(exp, ctrl, record=False)
    held = rec.tau[0, ::2][:500]
    np.testing.assert_array_equal(held[:4], np.broadcast_to(held[0], (4, 6)))  # pre-filled
    fraction = (np.abs(held) >= exp.actuator_limit() * (1 - 1e-9)).mean(axis=0)
    assert fraction[:4].min() > 0
    np.testing.assert_allclose(unrec.limits().saturated[0], fraction, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rec.limits().saturated[0], fraction, rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------- 4. URDF friction
def planar_with_friction(path, n: int, damping: float, friction: float) -> pdpso.Arm:
    """The planar arm of n 1 kg / 1 m links with ``<dynamics damping friction>`` on each joint."""
    pdpso.model.write_planar_arm(path, masses=[1.0] * n, lengths=[1.0] * n)
    text = path.read_text()
    for joint in re.findall(r"<joint name=\"joint\d\"[^>]*>", text):
        text = text.replace(joint, f'{joint}<dynamics damping="{damping}" friction="{friction}"/>')
    path.write_text(text)
    return pdpso.Arm.from_urdf(path)


def test_urdf_friction_enters_the_plant_as_an_explicit_friction_would(tmp_path):
    two = planar_with_friction(tmp_path / "two.urdf", 2, damping=2.0, friction=0.5)
    np.testing.assert_array_equal(two.damping, [2.0, 2.0])
    np.testing.assert_array_equal(two.coulomb_friction, [0.5, 0.5])
    ref = pdpso.sim.Sine(amplitude=[0.5, 0.8], omega=[2.0, 3.0])
    exp = pdpso.Experiment(arm=two, reference=ref, t_final=1.0)
    assert exp.urdf_friction and exp.rate == 1000.0
    ctrl = pdpso.ComputedTorque(100.0, 20.0)
    with_urdf = pdpso.simulate(exp, ctrl)
    without = pdpso.simulate(exp.replace(urdf_friction=False), ctrl)
    explicit = pdpso.sim.Friction(viscous=[2.0, 2.0], coulomb=[0.5, 0.5])
    spelled = pdpso.simulate(exp.replace(urdf_friction=False, friction=explicit), ctrl)
    assert not (with_urdf.diverged | without.diverged | spelled.diverged).any()
    # the controller does not know the friction: it tracks worse with it
    assert np.abs(with_urdf.q - without.q).max() > 1e-3
    assert with_urdf.sq_error.sum() > 1.5 * without.sq_error.sum()
    np.testing.assert_allclose(with_urdf.q, spelled.q, rtol=0, atol=1e-12)


def test_urdf_damping_and_friction_coefficients_on_a_free_pendulum(tmp_path):
    """1 kg at 1 m, no control beyond exact gravity compensation: m l² q̈ = −(2 q̇ + 0.5
    tanh(q̇ / 0.01)), integrated here."""
    arm = planar_with_friction(tmp_path / "one.urdf", 1, damping=2.0, friction=0.5)
    exp = pdpso.Experiment(
        arm=arm,
        reference=pdpso.sim.Step([0.0]),
        t_final=1.0,
        q0=[0.0],
        v0=[3.0],
        sampling=Sampling(rate=None),
        solver=Solver(rtol=1e-10, atol=1e-12),
    )
    got = pdpso.simulate(exp, pdpso.ComputedTorque(0.0, 0.0))
    sol = solve_ivp(
        lambda _, y: [y[1], -(2 * y[1] + 0.5 * np.tanh(y[1] / 0.01))],
        (0, 1),
        [0.0, 3.0],
        method="DOP853",
        t_eval=exp.times,
        rtol=1e-12,
        atol=1e-12,
    )
    np.testing.assert_allclose(got.q[0, :, 0], sol.y[0], rtol=0, atol=1e-8)
    np.testing.assert_allclose(got.v[0, :, 0], sol.y[1], rtol=0, atol=1e-8)


def test_xarm7_default_experiment_runs():
    """xArm7's URDF Coulomb friction (1 N·m) on its 1.4e-4 kg·m² wrist, smoothed over
    0.01 rad/s, is a 7e5 /s mode that stalled every run; the plant widens the smoothing there."""
    xarm = pdpso.Arm.from_robot_data("xarm7")
    exp = pdpso.Experiment(arm=xarm, t_final=0.2)
    smoothing = exp.plant_friction.smoothing
    assert smoothing.min() == 0.01 and smoothing.max() > 0.1
    res = pdpso.simulate(exp, pdpso.ComputedTorque(100.0, 20.0), record=False)
    assert not res.diverged.any(), res.divergence_reason
    # the default "zoh" integrator steps within RK4's stability for that friction mode
    assert 1 < exp.steps_per_period < 50 and res.info["steps"][0] == 200 * exp.steps_per_period
    adaptive = exp.replace(solver=Solver(integrator="adaptive"))
    res = pdpso.simulate(adaptive, pdpso.ComputedTorque(100.0, 20.0), record=False)
    assert not res.diverged.any(), res.divergence_reason
    assert res.info["steps"][0] < 2000  # 200 periods of 1 ms, not a stalled step size


# ---------------------------------------------------------------------------- 5. kink accuracy
def paper_gains(seed: int, batch: int) -> pdpso.ComputedTorque:
    """kp in [100, 1000] /s², damping ratio in [0.6, 1.5], every third item with ki = 2-5 %
    of kp·kd (with ki of 10-50 % of kp·kd the continuous loop chatters along the limit,
    conditional integration switching on and off, and runs out of steps)."""
    rng = np.random.default_rng(seed)
    kp = rng.uniform(100, 1000, (batch, 2))
    kd = 2 * rng.uniform(0.6, 1.5, (batch, 2)) * np.sqrt(kp)
    with_ki = (np.arange(batch) % 3 == 0)[:, None]
    ki = np.where(with_ki, rng.uniform(0.02, 0.05, (batch, 2)) * kp * kd, 0.0)
    return pdpso.ComputedTorque(kp, kd, ki)


@pytest.mark.parametrize(
    "settings",
    [
        {"torque_limit": 150.0},
        {"torque_limit": 60.0, "sampling": Sampling(rate=500, delay=1)},
    ],
    ids=["continuous", "sampled-delayed"],
)
def test_saturating_costs_at_the_defaults_match_a_tight_reference(arm, settings):
    exp = pdpso.Experiment(arm=arm, **settings)
    assert exp.reference.final.tolist() == [1.0, 1.0] and exp.t_final == 5.0  # default task
    assert exp.kinks == ("sampling" not in settings)
    ctrl = paper_gains(11, 9)
    rec = pdpso.simulate(exp, ctrl)
    tight = pdpso.simulate(
        exp.replace(solver=Solver(integrator="adaptive", rtol=1e-10, atol=1e-13)),
        ctrl,
        record=False,
    )
    assert not rec.diverged.any() and not tight.diverged.any()
    # the batch really saturates: most items spend over 1 % of the run at the limit
    saturated = rec.limits().saturated.max(axis=-1)
    assert (saturated > 0.01).mean() >= 0.75
    cost, want = rec.sq_error.sum(-1), tight.sq_error.sum(-1)
    np.testing.assert_allclose(cost, want, rtol=1e-5)
    # tighter than the 1e-5 asked for, so that the kinks' location is what is tested: measured
    # 2e-7 with it, 1.0e-6 without (switching off); sampled control clips only at the sampling
    # instants, which the default "zoh" integrator's steps end on: its one RK4 step per period
    # is what is left (measured 2.1e-7)
    np.testing.assert_allclose(cost, want, rtol=5e-7 if exp.kinks else 1e-6)


# ---------------------------------------------------------------------------- 6. velocity
def test_overshooting_run_reports_velocity_beyond_the_limit(ur5):
    """From 0.6 rad off, kp 400 critically damped: the catch-up peaks near 0.6 · 20 / e = 4.4
    rad/s, beyond UR5's 3.15-3.2 rad/s (the reference itself stays within them)."""
    exp = pdpso.Experiment(arm=ur5, q0=ur5.home + 0.6, t_final=1.0, torque_limit=None)
    ctrl = pdpso.ComputedTorque(400.0, 40.0)
    rec, unrec = pdpso.simulate(exp, ctrl), pdpso.simulate(exp, ctrl, record=False)
    ratio = np.abs(rec.v[0]).max(axis=0) / ur5.velocity_limits
    assert ratio.min() > 1.0
    report = rec.limits()
    np.testing.assert_allclose(report.velocity[0], ratio, rtol=1e-12)
    np.testing.assert_allclose(unrec.limits().velocity[0], ratio, rtol=1e-9)
    assert not report.within().any()
    np.testing.assert_array_equal(report.effort, 0.0)  # no torque limit: nothing to approach
