"""The sampled loop's stability and gain margin (pdpso.tuning.margins), against simulations of UR5:
a plant of half the modelled inertia doubles the loop gain, so gains that keep a margin of 2
survive it and gains just short of it do not."""

from __future__ import annotations

import numpy as np
import pytest

import pdpso
from pdpso.exceptions import ConfigError
from pdpso.sim import Sampling
from pdpso.tuning.cost import PENALTY
from pdpso.tuning.margins import margin_violation, phase_margin, spectral_radius, stable_bandwidth

T = 1 / 500


@pytest.fixture(scope="module")
def ur5():
    return pdpso.Arm.from_robot_data("ur5")


def test_spectral_radius_is_one_on_the_stability_limit():
    for delay in (0, 1, 2):
        for zeta in (0.3, 0.7, 1.5):
            w = stable_bandwidth(T, delay, zeta)
            inside = spectral_radius(T, delay, (0.99 * w) ** 2, 2 * zeta * 0.99 * w)
            outside = spectral_radius(T, delay, (1.01 * w) ** 2, 2 * zeta * 1.01 * w)
            assert inside < 1 < outside


def test_the_pd_limit_without_latency_is_known_in_closed_form():
    """Jury's test on z² − (2 − Kp T²/2 − Kd T) z + 1 − Kd T + Kp T²/2: stable iff Kd T < 2 and
    Kp T² < 2 Kd T, i.e. ωT < min(1/ζ, 4ζ) (largest, 2, at ζ = 1/2)."""
    for zeta in (0.3, 0.5, 1.0, 1.7):
        limit = min(1 / zeta, 4 * zeta)
        assert stable_bandwidth(T, 0, zeta) * T == pytest.approx(limit, abs=1e-9)


def test_an_integral_gain_moves_the_loop_towards_instability():
    kp, kd = 0.9 / T**2 * np.ones(3), 1.2 / T * np.ones(3)
    ki = np.array([0.0, 0.05, 1.0]) / T**3
    rho = spectral_radius(T, 0, kp, kd, ki)
    # z² − 0.35 z + 0.25 without the integral (|z| = 0.5); a PD item's idle integral is no mode
    assert rho[0] == pytest.approx(0.5) == spectral_radius(T, 0, kp[0], kd[0])
    assert rho[0] < rho[1] < 1 < rho[2]


def test_margin_violation_is_zero_exactly_when_double_gains_are_stable():
    w = np.linspace(50, 900, 40)[:, None] * np.ones((1, 2))
    kp, kd, ki = w**2, 2 * 0.6 * w, np.zeros_like(w)
    short = margin_violation(T, 0, kp, kd, ki)
    doubled = spectral_radius(T, 0, 2 * kp, 2 * kd).max(axis=1)
    assert np.array_equal(short == 0, doubled < 1)
    assert np.all(np.diff(short) >= 0) and short[0] == 0 and short[-1] > 0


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
    np.testing.assert_array_equal(stands, spectral_radius(T, delay, kp, kd) < 1)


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
