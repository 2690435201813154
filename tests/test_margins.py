"""The sampled loop's stability, gain and phase margins (pdpso.tuning.margins): exact against the
companion matrix's eigenvalues and a frequency grid for short delays (reference implementations
here, not in the library), independent of the delay's size beyond, and against simulations of
UR5: a plant of half the modelled inertia doubles the loop gain, so gains that keep a margin of 2
survive it and gains just short of it do not."""

from __future__ import annotations

import numpy as np
import pytest

import pdpso
from pdpso.exceptions import ConfigError
from pdpso.sim import Sampling
from pdpso.sim.sampling import MAX_DELAY
from pdpso.tuning.cost import PENALTY
from pdpso.tuning.margins import (
    gain_margin,
    loop_gain,
    margin_violation,
    phase_margin,
    stable,
    stable_bandwidth,
)
from tests.clirun import one_error

T = 1 / 500
SHORT_DELAYS = range(7)


def radius(delay, kp, kd, ki=None):
    """Reference: the spectral radius of the delayed loop's s(d + 1)-state companion matrix,
    x_{k+1} = A x_k − B K x_{k−d} (an item without integral gain is a PD loop)."""
    kp, kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
    if ki is None or not np.any(np.asarray(ki) != 0):
        return _radius(delay, [kp, kd])
    ki = np.broadcast_to(np.asarray(ki, dtype=float), kp.shape)
    return np.where(ki == 0, _radius(delay, [kp, kd]), _radius(delay, [kp, kd, ki]))


def _radius(delay, gains):
    s = len(gains)
    a = np.eye(s)
    a[0, 1] = T
    b = np.zeros(s)
    b[:2] = T * T / 2, T
    if s == 3:
        a[2, 0] = T
    k = np.stack(np.broadcast_arrays(*gains), axis=-1)
    m = s * (delay + 1)
    big = np.zeros((*k.shape[:-1], m, m))
    big[..., :s, :s] = a
    big[..., :s, m - s :] -= b[:, None] * k[..., None, :]
    if delay:
        big[..., s:, :-s] = np.eye(m - s)
    return np.max(np.abs(np.linalg.eigvals(big)), axis=-1)


def grid_phase_margin(delay, kp, kd, ki=None, points=8192):
    """Reference: the phase of L unwrapped on a logarithmic grid of (0, π], each crossing of
    |L| = 1 downwards bisected on L itself, the smallest 180° + phase over them."""
    theta = np.pi * np.logspace(-6, 0, points)
    g = (kp, kd, ki)
    L = loop_gain(theta, delay, T, *(None if x is None else x[:, None] for x in g))
    phase = np.unwrap(np.angle(L), axis=-1)
    phase -= 2 * np.pi * np.ceil(phase[:, :1] / (2 * np.pi))  # start in (−2π, 0]
    above = np.abs(L) >= 1
    out = np.full(len(kp), -180.0)
    for i, j in zip(*np.nonzero(above[:, :-1] & ~above[:, 1:]), strict=True):
        lo, hi = theta[j], theta[j + 1]
        gi = tuple(None if x is None else x[i] for x in g)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if abs(loop_gain(mid, delay, T, *gi)) >= 1 else (lo, mid)
        wrapped = np.angle(loop_gain(lo, delay, T, *gi))
        value = wrapped + 2 * np.pi * np.round((phase[i, j] - wrapped) / (2 * np.pi))
        margin = 180 + np.degrees(value)
        out[i] = margin if out[i] == -180.0 else min(out[i], margin)
    return out


def random_gains(rng, n, delay, pid):
    """Natural frequencies up to well past the stability limit, ζ in [0.05, 2.5], κ in [0, 0.8]
    (a quarter of the PID sets without integral: PD items in a PID batch)."""
    w = rng.uniform(1.0, 2.5 / T / (1 + delay), n)
    zeta = rng.uniform(0.05, 2.5, n)
    kp, kd = w**2, 2 * zeta * w
    if not pid:
        return kp, kd, None
    kappa = np.where(rng.random(n) < 0.25, 0.0, rng.uniform(0.0, 0.8, n))
    return kp, kd, kappa * w**3


def scaled(g, factor):
    return tuple(None if x is None else factor * x for x in g)


@pytest.fixture(scope="module")
def ur5():
    return pdpso.Arm.from_robot_data("ur5")


@pytest.mark.parametrize("pid", [False, True], ids=["pd", "pid"])
@pytest.mark.parametrize("delay", SHORT_DELAYS)
def test_stability_and_gain_margin_match_the_eigenvalues(delay, pid):
    """On random gain sets and on sets a relative 1e-7 either side of their gain margin: stable
    exactly where the companion matrix's spectral radius is below 1, and the margin is where
    it crosses 1."""
    rng = np.random.default_rng(10 * delay + pid)
    g = random_gains(rng, 600, delay, pid)
    ok = stable(T, delay, *g)
    np.testing.assert_array_equal(ok, radius(delay, *g) < 1)
    assert 0.1 < ok.mean() < 0.6
    gm = gain_margin(T, delay, *g)
    assert np.all((gm > 1) == ok) and np.all(gm[~ok] == 0)
    inside, outside = scaled(g, gm * (1 - 1e-7)), scaled(g, gm * (1 + 1e-7))
    assert np.all(radius(delay, *inside)[ok] < 1) and np.all(radius(delay, *outside)[ok] >= 1)
    np.testing.assert_array_equal(stable(T, delay, *inside)[ok], True)
    np.testing.assert_array_equal(stable(T, delay, *outside)[ok], False)


@pytest.mark.parametrize("pid", [False, True], ids=["pd", "pid"])
@pytest.mark.parametrize("delay", SHORT_DELAYS)
def test_phase_margin_matches_a_grid_search(delay, pid):
    rng = np.random.default_rng(100 + 10 * delay + pid)
    g = random_gains(rng, 60, delay, pid)
    pm, wc = phase_margin(T, delay, *g)
    np.testing.assert_allclose(pm, grid_phase_margin(delay, *g), atol=1e-6)
    crossed = pm > -180
    assert 0 < crossed.sum() < crossed.size
    L = loop_gain(wc * T, delay, T, *g)
    np.testing.assert_allclose(np.abs(L[crossed]), 1.0, rtol=1e-9)


def test_long_delays_are_exact_without_the_companion_matrix():
    """A PD loop's only crossover does not move with the delay, whose d samples take d ω_c T
    of its phase: the loop stands d samples exactly when its delay-free phase margin is more
    (checked against the eigenvalues at 20, and up to the longest delay accepted)."""
    rng = np.random.default_rng(7)
    for delay in (20, 100, MAX_DELAY):
        w, zeta = rng.uniform(0.05, 3, 400) / (T * delay), rng.uniform(0.2, 2.0, 400)
        kp, kd = w**2, 2 * zeta * w
        pm, wc = phase_margin(T, 0, kp, kd)
        stands = pm > np.degrees(delay * wc * T)
        assert 0 < stands.sum() < stands.size
        np.testing.assert_array_equal(stable(T, delay, kp, kd), stands)
        late, _ = phase_margin(T, delay, kp, kd)
        np.testing.assert_allclose(late, pm - np.degrees(delay * wc * T), atol=1e-6)
        if delay == 20:
            np.testing.assert_array_equal(radius(delay, kp, kd) < 1, stands)


def test_stable_bandwidth_is_the_stability_limit():
    for delay in (0, 1, 2):
        zeta = np.array([0.3, 0.7, 1.5])
        w = stable_bandwidth(T, delay, zeta)
        assert w.shape == (3,) and stable_bandwidth(T, delay, 0.7) == w[1]
        assert np.all(radius(delay, (0.99 * w) ** 2, 2 * zeta * 0.99 * w) < 1)
        assert np.all(radius(delay, (1.01 * w) ** 2, 2 * zeta * 1.01 * w) > 1)


def test_the_pd_limit_without_latency_is_known_in_closed_form():
    """Jury's test on z² − (2 − Kp T²/2 − Kd T) z + 1 − Kd T + Kp T²/2: stable iff Kd T < 2 and
    Kp T² < 2 Kd T, i.e. ωT < min(1/ζ, 4ζ) (largest, 2, at ζ = 1/2)."""
    for zeta in (0.3, 0.5, 1.0, 1.7):
        limit = min(1 / zeta, 4 * zeta)
        assert stable_bandwidth(T, 0, zeta) * T == pytest.approx(limit, abs=1e-9)


def test_an_integral_gain_moves_the_loop_towards_instability():
    kp, kd = 0.9 / T**2 * np.ones(3), 1.2 / T * np.ones(3)
    ki = np.array([0.0, 0.05, 1.0]) / T**3
    # z² − 0.35 z + 0.25 without the integral (|z| = 0.5); a PD item's idle integral is no mode
    rho = radius(0, kp, kd, ki)
    assert rho[0] == pytest.approx(0.5) and rho[0] < rho[1] < 1 < rho[2]
    np.testing.assert_array_equal(stable(T, 0, kp, kd, ki), [True, True, False])
    gm = gain_margin(T, 0, kp, kd, ki)
    assert gm[0] == pytest.approx(gain_margin(T, 0, kp[0], kd[0]), rel=1e-12)
    # both lose stability at z = −1 when Kd T reaches 2 (the held integral adds nothing there)
    assert gm[0] == pytest.approx(2 / 1.2, rel=1e-12) and gm[1] == pytest.approx(gm[0], rel=1e-9)
    assert gm[2] == 0


def test_margin_violation_is_zero_exactly_when_double_gains_are_stable():
    w = np.linspace(50, 900, 40)[:, None] * np.ones((1, 2))
    kp, kd, ki = w**2, 2 * 0.6 * w, np.zeros_like(w)
    short = margin_violation(T, 0, kp, kd, ki)
    doubled = radius(0, 2 * kp, 2 * kd).max(axis=1)
    assert np.array_equal(short == 0, doubled < 1)
    assert np.all(np.diff(short) >= 0) and short[0] == 0 and short[-1] > 0
    # short of it, each joint adds (2 − its gain margin) / 2
    gm = gain_margin(T, 0, kp, kd)
    np.testing.assert_allclose(short, np.where(gm < 2, (2 - gm) / 2 + 1e-9, 0).sum(axis=1))


def test_a_delay_beyond_the_bounds_is_refused_naming_it(capsys, ur5):
    """At most MAX_DELAY periods (at construction) and MAX_LATENCY = 0.25 s at the resolved
    rate (by the experiment when the rate is the arm's)."""
    assert Sampling(delay=MAX_DELAY).delay == MAX_DELAY
    for value in (MAX_DELAY + 1, 1e9, float("inf")):
        with pytest.raises(ConfigError, match=r"^sampling\.delay: expected"):
            Sampling(delay=value)
    with pytest.raises(ConfigError, match=r"^sampling\.delay: .* 0\.25 s \(125 periods\)"):
        Sampling(rate=500.0, delay=126)
    assert pdpso.Experiment(arm=ur5, sampling=Sampling(delay=125)).sampling.delay == 125
    with pytest.raises(ConfigError, match=r"^sampling\.delay: .* at 500 Hz, got 250"):
        pdpso.Experiment(arm=ur5, sampling=Sampling(delay=250))
    one_error(capsys, ["tune", "--delay-samples", "1000000000"], "--delay-samples", "1000")


def test_a_long_delay_tunes_like_a_short_one(monkeypatch):
    """Delay 100 at 500 Hz: the box and the margins follow the delay (ω_m (d + ½) T is about
    0.5, as for one period), and no eigenvalue problem the tune solves is larger than the
    3 × 3 of a PID's crossovers (the companion matrix would be 303 × 303); bench_margins.py
    times it against delay 1."""
    sizes = []
    eigvals = np.linalg.eigvals

    def recorded(a):
        sizes.append(np.shape(a)[-1])
        return eigvals(a)

    monkeypatch.setattr(np.linalg, "eigvals", recorded)
    arm = pdpso.paper_arm()
    exp = pdpso.Experiment(arm=arm, t_final=0.3, sampling=Sampling(rate=500.0, delay=100))
    cfg = pdpso.PSOConfig(n_particles=8, iterations=3, seed=0)
    result = pdpso.tune(exp, pdpso.SearchSpace(terms="pid"), optimizer=cfg)
    assert sizes and max(sizes) <= 3
    top = result.config["space"]["bounds"]["omega"][1]
    one = pdpso.tuning.default_bounds(exp.replace(sampling=Sampling(rate=500.0, delay=1)))
    assert top * 100.5 == pytest.approx(one["omega"][1] * 1.5, rel=0.2)
    assert result.cost < PENALTY
    g = {k: v[None] for k, v in result.gains.items()}
    assert margin_violation(T, 100, **g, margin=2.0, phase=45.0) == 0


@pytest.mark.parametrize("delay", [0, 1])
def test_a_half_inertia_plant_needs_the_margin(ur5, delay):
    """The edge of a margin of 2 is the edge of stability on a plant of half the mass."""
    task = pdpso.sim.tasks.default_task(ur5)
    q0 = task(np.float64(0.0))[0] + 1e-3
    light = ur5.perturbed(mass_scale=0.5)
    exp = pdpso.Experiment(
        arm=ur5,
        plant=light,
        reference=task,
        q0=q0,
        t_final=1.0,
        torque_limit=None,
        urdf_friction=False,
        sampling=Sampling(delay=delay),
    )
    zeta = 0.7
    edge = stable_bandwidth(T, delay, np.sqrt(2) * zeta) / np.sqrt(2)  # the margin-2 limit
    w = np.array([0.9, 1.1])[:, None] * edge * np.ones((1, ur5.nq))
    kp, kd = w**2, 2 * zeta * w
    short = margin_violation(T, delay, kp, kd, np.zeros_like(kp))
    assert short[0] == 0 < short[1]
    res = pdpso.simulate(exp, pdpso.ComputedTorque(kp=kp, kd=kd), record=True)
    late = np.abs(res.error[:, -100:]).max(axis=(1, 2))
    assert late[0] < 1e-2 and (res.diverged[1] or late[1] > 1.0)


def test_the_cost_refuses_a_margin_below_one():
    with pytest.raises(ConfigError, match="gain_margin"):
        pdpso.Cost(gain_margin=0.5)
    with pytest.raises(ConfigError, match="phase_margin"):
        pdpso.Cost(phase_margin=180.0)


def test_phase_margin_tends_to_the_continuous_one_less_half_a_sample():
    """L(s) = (Kd s + Kp)/s²: |L(jω_c)| = 1 at ω_c² = (Kd² + sqrt(Kd⁴ + 4 Kp²))/2, margin
    atan(Kd ω_c / Kp); the zero-order hold costs ω_c T / 2 more (T = 0.1 ms)."""
    kp, kd = np.array([100.0, 400.0, 2500.0]), np.array([20.0, 10.0, 30.0])
    pm, wc = phase_margin(1e-4, 0, kp, kd)
    w = np.sqrt((kd**2 + np.sqrt(kd**4 + 4 * kp**2)) / 2)
    np.testing.assert_allclose(wc, w, rtol=1e-5)
    np.testing.assert_allclose(pm, np.degrees(np.arctan(kd * w / kp) - w * 1e-4 / 2), atol=1e-3)


@pytest.mark.parametrize("delay", [1, 2, 3])
def test_phase_margin_over_crossover_is_the_delay_the_loop_stands(delay):
    """Independent of the spectral radius: a loop with margin φ at ω_c stands φ / ω_c more
    delay, so d more samples destabilise it exactly when φ < d ω_c T."""
    rng = np.random.default_rng(delay)
    w, zeta = rng.uniform(20, 700, 400), rng.uniform(0.3, 2.0, 400)
    kp, kd = w**2, 2 * zeta * w
    pm, wc = phase_margin(T, 0, kp, kd)
    stands = pm > np.degrees(delay * wc * T)
    assert 0 < stands.sum() < stands.size
    np.testing.assert_array_equal(stands, radius(delay, kp, kd) < 1)
    np.testing.assert_array_equal(stands, stable(T, delay, kp, kd))


def test_gain_sets_short_of_the_margin_cost_the_penalty_unsimulated():
    """The paper's arm sampled at 500 Hz (shared gains: ω, ζ): every particle's cost is the
    penalty of its margin shortfall exactly when it has one, and a simulated cost otherwise."""
    exp = pdpso.Experiment(arm=pdpso.paper_arm(), t_final=0.5, sampling=Sampling(rate=500.0))
    cfg = pdpso.PSOConfig(n_particles=12, iterations=3, seed=0, record_positions=True)
    result = pdpso.tune(exp, optimizer=cfg)
    assert result.config["cost"]["gain_margin"] == 2.0
    assert pdpso.tuning.default_bounds(exp)["omega"][1] == pytest.approx(1.25 * 1.4 / T, rel=1e-6)
    w, zeta = result.search.positions.reshape(-1, 2).T  # (omega, zeta) per evaluated particle
    both = np.ones((1, 2))  # the shared gains on both joints: the shortfall is summed over them
    kp, kd = w[:, None] ** 2 * both, 2 * (zeta * w)[:, None] * both
    short = margin_violation(T, 0, kp, kd, 0 * both, phase=45.0)
    assert result.config["cost"]["phase_margin"] == 45.0
    costs = result.search.costs.reshape(-1)
    assert 0 < np.sum(short > 0) < short.size  # the box holds both kinds
    np.testing.assert_array_equal(costs[short > 0], PENALTY * (1 + short[short > 0]))
    assert np.all(costs[short == 0] < PENALTY)
    unchecked = pdpso.tune(exp, cost=pdpso.Cost(gain_margin=None), optimizer=cfg)
    assert unchecked.config["cost"]["gain_margin"] is None
    assert unchecked.config["space"]["bounds"]["omega"][1] == pytest.approx(1.25 * 2 / T, rel=1e-6)
