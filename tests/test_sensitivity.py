"""Tests of ``pdpso.tuning.sensitivity``: the cost's gradient by forward sensitivities.

Reference answers used here:
- central finite differences of the returned cost (the gradient is that of the discrete cost);
- the cost tune evaluates, ``Cost.of(simulate(...))``, and the simulator's own RK4 run;
- exact model, continuous control: every joint's error obeys ë + Kd ė + Kp e = 0, whose
  sensitivities to the gains solve linear ODEs (scipy at tight tolerances).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pdpso
from pdpso import ComputedTorque, ConfigError, Experiment, simulate
from pdpso.exceptions import ShapeError, UnknownOptionError
from pdpso.paper import PAPER_PSO, tuning_experiment
from pdpso.sim import Friction, Sampling, SineDisturbance, Step
from pdpso.tuning.cost import Cost
from pdpso.tuning.sensitivity import CostGradient, check_supported, cost_gradient

KP, KD = PAPER_PSO.kp, PAPER_PSO.kd  # Table 1: 645.477 /s², 43.905 /s
#: Kp = ω², Kd = 2ζω at ω = 20 rad/s, ζ = 1: inside UR5's 500 Hz loop's margins
UR5_GAINS = (400.0, 40.0)


@pytest.fixture(scope="module")
def ur5() -> pdpso.Arm:
    return pdpso.Arm.from_robot_data("ur5")


def paper_step(t_final: float = 5.0, **changes) -> Experiment:
    """The paper's tuning experiment (the step to [1, 1] from rest), possibly shortened."""
    return tuning_experiment().replace(t_final=t_final, **changes)


def ur5_experiment(ur5: pdpso.Arm, sampling: Sampling | None = None, **changes) -> Experiment:
    """UR5's default task, started 0.02 rad off it on every joint (an exact model would
    otherwise follow it perfectly and the cost would be round-off); continuous control unless
    ``sampling`` says otherwise."""
    exp = Experiment(arm=ur5, sampling=sampling or Sampling(rate=None), **changes)
    return exp.replace(q0=exp.initial_q + 0.02)


def gains_of(exp: Experiment, kp, kd, ki) -> np.ndarray:
    return np.concatenate([np.broadcast_to(np.asarray(g, float), (exp.n,)) for g in (kp, kd, ki)])


def finite_differences(exp: Experiment, kp, kd, ki, rel: float = 1e-5, **options):
    """Central differences of the cost in each gain (step rel · θ); at θ = 0 (a Ki of a PD),
    the second-order one-sided difference with step 1e-3. Also the forward and backward
    differences, to tell whether the interval lies on one smooth piece."""
    n = exp.n
    theta = gains_of(exp, kp, kd, ki)

    def cost(x):
        return cost_gradient(exp, x[:n], x[n : 2 * n], x[2 * n :], **options).cost

    f0 = cost(theta)
    central, forward, backward = (np.zeros(3 * n) for _ in range(3))
    for i in range(3 * n):
        step = np.zeros(3 * n)
        if theta[i] > 0:
            step[i] = rel * theta[i]
            up, down = cost(theta + step), cost(theta - step)
            central[i] = (up - down) / (2 * step[i])
            forward[i], backward[i] = (up - f0) / step[i], (f0 - down) / step[i]
        else:
            step[i] = 1e-3
            one, two = cost(theta + step), cost(theta + 2 * step)
            central[i] = forward[i] = backward[i] = (-3 * f0 + 4 * one - two) / (2 * step[i])
    return central, forward, backward


def assert_close_to(gradient: np.ndarray, reference: np.ndarray, tol: float) -> None:
    """Every component within tol of the reference, relative to the reference's norm."""
    scale = np.linalg.norm(reference)
    assert scale > 0
    error = np.abs(gradient - reference)
    assert error.max() <= tol * scale, (error / scale, gradient, reference)


# ---------------------------------------------------------------------------- finite differences
def _fd_cases(ur5):
    friction = Friction(viscous=0.5, coulomb=0.2)
    plant = pdpso.paper_arm().perturbed(payload=0.5, mass_scale=[1.2, 0.8])
    return {
        "paper PD, rms": (paper_step(1.0), [KP, 500.0], [KD, 40.0], 0.0, {}),
        "paper PID, ise + effort": (
            paper_step(1.0),
            KP,
            KD,
            300.0,
            {"criterion": "ise", "effort_weight": 1e-3},
        ),
        "UR5 continuous, rms": (
            ur5_experiment(ur5, t_final=0.3),
            np.linspace(300.0, 500.0, 6),
            40.0,
            0.0,
            {},
        ),
        "UR5 500 Hz, delay, noise, PID, ise": (
            ur5_experiment(ur5, Sampling(rate=500.0, delay=1, encoder_noise=1e-4)).replace(
                t_final=0.3
            ),
            *UR5_GAINS,
            50.0,
            {"criterion": "ise"},
        ),
        "paper, other plant, friction, disturbance": (
            paper_step(
                1.0,
                plant=plant,
                friction=friction,
                disturbance=SineDisturbance([0.4, 0.6], omega=5 * np.pi),
            ),
            KP,
            KD,
            100.0,
            {"effort_weight": 1e-3},
        ),
    }


@pytest.mark.slow
@pytest.mark.parametrize(
    "case",
    [
        "paper PD, rms",
        "paper PID, ise + effort",
        "UR5 continuous, rms",
        "UR5 500 Hz, delay, noise, PID, ise",
        "paper, other plant, friction, disturbance",
    ],
)
def test_gradient_matches_finite_differences(case, ur5):
    exp, kp, kd, ki, options = _fd_cases(ur5)[case]
    result = cost_gradient(exp, kp, kd, ki, **options)
    assert not result.saturated
    central, _, _ = finite_differences(exp, kp, kd, ki, **options)
    assert_close_to(result.vector(("kp", "kd", "ki")), central, 1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("ki", [0.0, 300.0])
def test_saturated_gradient_is_the_smooth_piece_derivative(ki):
    """Clipping makes the discrete cost piecewise smooth, with a kink wherever a stage's torque
    crosses the limit as the gains vary: finite differences agree with the gradient over an
    interval that lies on one piece (forward and backward differences agree), here a relative
    step of 1e-7; at 1e-5 they straddle kinks (by up to 3e-3 of the norm for the PD). The PID
    integrates conditionally (a clipped joint's integral stands still)."""
    exp = paper_step(1.0, torque_limit=150.0)
    result = cost_gradient(exp, KP, KD, ki)
    assert result.saturated
    central, forward, backward = finite_differences(exp, KP, KD, ki, rel=1e-7)
    gradient = result.vector(("kp", "kd", "ki"))
    for reference in (central, forward, backward):
        assert_close_to(gradient, reference, 1e-5)


# ---------------------------------------------------------------------------- the cost itself
def tune_cost(exp: Experiment, kp, kd, ki=0.0, criterion="rms", effort_weight=0.0) -> float:
    """The cost tune evaluates for one gain set (its cost, on the experiment's solver)."""
    fn = Cost(criterion, effort_weight)
    run = simulate(exp, ComputedTorque(kp, kd, ki), integrals=fn.integrals, record=False)
    return float(fn.of(run)[0])


@pytest.mark.slow
@pytest.mark.parametrize(
    ("case", "options"),
    [
        ("paper", {}),
        ("paper", {"criterion": "ise", "effort_weight": 1e-3}),
        ("UR5 continuous", {}),
        ("UR5 500 Hz", {"criterion": "ise"}),
        ("UR5 500 Hz, payload", {"effort_weight": 1e-3}),
    ],
)
def test_cost_agrees_with_tunes_cost(case, options, ur5):
    """To 1e-6 relative at the default step (measured 2e-12 to 5.7e-8 on these cases, the
    adaptive integrator's own error included)."""
    exp = {
        "paper": lambda: tuning_experiment(),
        "UR5 continuous": lambda: ur5_experiment(ur5),
        "UR5 500 Hz": lambda: ur5_experiment(ur5, Sampling(rate=500.0)),
        "UR5 500 Hz, payload": lambda: Experiment(arm=ur5, plant=ur5.perturbed(payload=2.0)),
    }[case]()
    kp, kd = (KP, KD) if case == "paper" else UR5_GAINS
    result = cost_gradient(exp, kp, kd, **options)
    assert result.cost == pytest.approx(tune_cost(exp, kp, kd, **options), rel=1e-6)
    steps_per_interval = 2 if (options.get("criterion") == "ise" and exp.rate) else 1
    assert result.n_steps == steps_per_interval * exp.n_samples


@pytest.mark.parametrize("case", ["continuous, saturated PID", "sampled, saturated PID"])
def test_cost_is_the_simulators_rk4_run(case, ur5):
    """The same loop as the simulator (plant, loads, saturation, anti-windup, hold, delay,
    noise, velocity filter): the simulator's RK4 at the same step gives the same cost."""
    if case.startswith("continuous"):
        exp = paper_step(
            1.0,
            torque_limit=150.0,
            plant=pdpso.paper_arm().perturbed(payload=0.3),
            friction=Friction(viscous=0.2, coulomb=0.5),
            disturbance=SineDisturbance([0.4, 0.6], omega=5 * np.pi),
        )
        kp, kd, ki = KP, KD, 300.0
    else:
        exp = ur5_experiment(
            ur5, Sampling(rate=500.0, delay=2, encoder_noise=1e-4), t_final=1.0
        ).replace(q0=Experiment(arm=ur5).initial_q + 0.1, torque_limit=[150, 150, 150, 5, 5, 5])
        kp, kd, ki = *UR5_GAINS, 50.0
    for options in ({}, {"criterion": "ise", "effort_weight": 1e-3}):
        result = cost_gradient(exp, kp, kd, ki, max_step=exp.dt / 2, **options)
        assert result.saturated
        on_rk4 = exp.replace(solver=exp.solver.replace(integrator="rk4", substeps=2))
        fn = Cost(
            options.get("criterion", "rms"), options.get("effort_weight", 0.0), constraints="off"
        )
        run = simulate(on_rk4, ComputedTorque(kp, kd, ki), integrals=fn.integrals)
        assert result.cost == pytest.approx(float(fn.of(run)[0]), rel=1e-10)
        assert result.n_steps == 2 * exp.n_samples


# ---------------------------------------------------------------------------- linear error ODE
def linear_sensitivities(t: np.ndarray, kp: float, kd: float) -> np.ndarray:
    """e, ∂e/∂Kp, ∂e/∂Kd, ∂e/∂Ki (at Ki = 0) on the grid t, (4, T), for ë + Kd ė + Kp e = 0
    (with Ki: + Ki z, ż = e) from e(0) = 1, ė(0) = 0."""

    def rhs(_, x):
        e, de, z, sp, dsp, sd, dsd, si, dsi = x
        return [
            de,
            -kp * e - kd * de,
            e,
            dsp,
            -kp * sp - kd * dsp - e,
            dsd,
            -kp * sd - kd * dsd - de,
            dsi,
            -kp * si - kd * dsi - z,
        ]

    x0 = [1.0, 0, 0, 0, 0, 0, 0, 0, 0]
    sol = solve_ivp(rhs, (0, t[-1]), x0, t_eval=t, method="DOP853", rtol=1e-12, atol=1e-14)
    assert sol.success
    return sol.y[[0, 3, 5, 7]]


def test_gradient_matches_the_linear_error_odes_sensitivities():
    """The paper's step, exact model, continuous PD: the RMS cost Σ_j sqrt(Σ_k e_j(t_k)² / N)
    and its gradient from the linear error ODE's sensitivities, an independent reference (the
    discrete gradient differs from it by RK4's error at 1 ms, about 1e-8)."""
    exp = tuning_experiment()
    kp, kd = np.array([KP, 300.0]), np.array([KD, 25.0])
    result = cost_gradient(exp, kp, kd)
    t = exp.times
    cost, grad = 0.0, np.zeros((3, 2))
    for j in range(2):
        e, *sens = linear_sensitivities(t, kp[j], kd[j])
        rms = np.sqrt(np.mean(e[1:] ** 2))
        cost += rms
        for g, s in enumerate(sens):
            grad[g, j] = np.mean(e[1:] * s[1:]) / rms
    assert result.cost == pytest.approx(cost, rel=1e-7)
    assert_close_to(result.vector(("kp", "kd", "ki")), grad.ravel(), 1e-6)
    np.testing.assert_allclose(result.kp, grad[0], rtol=1e-6)
    np.testing.assert_allclose(result.kd, grad[1], rtol=1e-6)


# ---------------------------------------------------------------------------- divergence
def test_diverging_gains_cost_inf():
    """A PID with Ki > Kp Kd is unstable: its run leaves the bound and costs inf."""
    exp = tuning_experiment()
    result = cost_gradient(exp, 1.0, 1.0, 1000.0)
    assert result.cost == np.inf
    assert np.isnan(result.vector(("kp", "kd", "ki"))).all()
    assert 0 < result.n_steps < exp.n_samples


def test_gains_rk4_cannot_follow_cost_inf():
    """Kp = 8.18e6 /s², Kd = 92.5 /s is a stable loop whose mode RK4 at 1 ms amplifies (the
    simulator's rk4_instability): no plausible, wrong cost; half the step follows it."""
    exp = paper_step(1.0)
    result = cost_gradient(exp, 8.18e6, 92.5)
    assert result.cost == np.inf and result.n_steps == 0
    finer = cost_gradient(exp, 8.18e6, 92.5, max_step=exp.dt / 8)
    assert np.isfinite(finer.cost) and np.isfinite(finer.kp).all()


# ---------------------------------------------------------------------------- the result
def test_vector_concatenates_in_the_order_asked():
    result = cost_gradient(paper_step(0.2), [KP, 500.0], [KD, 40.0], 10.0)
    assert isinstance(result, CostGradient)
    np.testing.assert_array_equal(result.vector(), np.r_[result.kp, result.kd])
    np.testing.assert_array_equal(result.vector(["ki", "kp"]), np.r_[result.ki, result.kp])
    assert result.kp.shape == result.kd.shape == result.ki.shape == (2,)
    with pytest.raises(ValueError):
        result.kp[0] = 0.0  # read-only
    for names in (("kp", "kx"), ("kp", "kp"), "kp"):
        with pytest.raises(ConfigError) as info:
            result.vector(names)
        assert info.value.name == "names"


def test_max_step_sets_steps_per_grid_interval():
    exp = paper_step(0.1)
    assert cost_gradient(exp, KP, KD).n_steps == 100
    assert cost_gradient(exp, KP, KD, max_step=exp.dt).n_steps == 100
    assert cost_gradient(exp, KP, KD, max_step=0.99 * exp.dt).n_steps == 200
    assert cost_gradient(exp, KP, KD, max_step=exp.dt / 3).n_steps == 300
    assert cost_gradient(exp.replace(solver=exp.solver.replace(substeps=4)), KP, KD).n_steps == 400


# ---------------------------------------------------------------------------- bad inputs
@pytest.mark.parametrize(
    ("kwargs", "name", "error"),
    [
        ({"kp": [1.0, 2.0, 3.0]}, "kp", ShapeError),
        ({"kp": [[1.0, 2.0]]}, "kp", ShapeError),
        ({"kd": np.nan}, "kd", ConfigError),
        ({"kd": "fast"}, "kd", ConfigError),
        ({"ki": -1.0}, "ki", ConfigError),
        ({"max_step": 0.0}, "max_step", ConfigError),
        ({"max_step": np.inf}, "max_step", ConfigError),
        ({"criterion": "iae"}, "criterion", ConfigError),
        ({"criterion": "mse"}, "criterion", ConfigError),
        ({"effort_weight": -1.0}, "effort_weight", ConfigError),
    ],
)
def test_bad_arguments_are_named(kwargs, name, error):
    args = {"kp": KP, "kd": KD, **kwargs}
    with pytest.raises(error) as info:
        cost_gradient(paper_step(0.1), **args)
    assert info.value.name == name


def test_not_an_experiment_and_unknown_keyword():
    with pytest.raises(ConfigError) as info:
        cost_gradient(pdpso.paper_arm(), KP, KD)
    assert info.value.name == "experiment"
    with pytest.raises(UnknownOptionError):
        cost_gradient(paper_step(0.1), KP, KD, integrator="rk4")


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        (
            {"sampling": Sampling(rate=1000.0, encoder_resolution=1e-4)},
            "sampling.encoder_resolution",
        ),
        ({"disturbance": lambda t, q, v: 0.1 * q}, "disturbance"),
        ({"disturbance": [SineDisturbance(0.1, omega=1.0), lambda t, q, v: 0 * q]}, "disturbance"),
        ({"q0": [[0.0, 0.0], [0.1, 0.1]]}, "q0"),
    ],
)
def test_features_without_a_derivative_are_refused(changes, name):
    exp = Experiment(arm=pdpso.paper_arm(), reference=Step([1, 1]), t_final=0.1, **changes)
    for refuse in (lambda: cost_gradient(exp, KP, KD), lambda: check_supported(exp, "rms")):
        with pytest.raises(ConfigError) as info:
            refuse()
        assert info.value.name == name


def test_check_supported_accepts_what_cost_gradient_runs(ur5):
    sampling = Sampling(rate=500.0, delay=1, encoder_noise=1e-4)
    exp = ur5_experiment(ur5, sampling, friction=Friction(0.1))
    for criterion in ("rms", "ise"):
        assert check_supported(exp, criterion) is None
    for criterion in ("iae", "itae", None):
        with pytest.raises(ConfigError) as info:
            check_supported(exp, criterion)
        assert info.value.name == "criterion"
