"""tune(): the paper's method — PSO over batched closed-loop simulations."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import minimize_scalar

import pdpso
from pdpso import Cost, RunOptions, SearchSpace
from pdpso.tuning.space import GainLayout

STEP = pdpso.sim.Step([1.0, 1.0])
BOUNDS = {"kp": (1.0, 1000.0), "kd": (1.0, 100.0)}
SPACE = SearchSpace(bounds=BOUNDS)


@pytest.fixture(scope="module")
def arm():
    return pdpso.paper_arm()


def step(arm, **settings) -> pdpso.Experiment:
    """The step response to [1, 1] rad on ``arm``, with the experiment's ``settings``."""
    return pdpso.Experiment(arm=arm, reference=STEP, **settings)


def analytic_step_cost(kp: float, kd: float, t_final: float = 5.0, dt: float = 1e-3) -> float:
    """Σ_j RMS_j of the step response from the exact linear error ODE ë + kd ė + kp e = 0.

    Both joints have e(0) = 1, ė(0) = 0 and the same gains, so the sum is twice one joint's RMS.
    """
    step = expm(np.array([[0.0, 1.0], [-kp, -kd]]) * dt)
    n = round(t_final / dt)
    x = np.array([1.0, 0.0])
    sq = 0.0
    for _ in range(n):
        x = step @ x
        sq += x[0] ** 2
    return 2 * np.sqrt(sq / n)


def test_recovers_the_pure_rms_optimum(arm):
    """Kp at its upper bound, Kd at the optimum of the exact error dynamics there."""
    kp_max = BOUNDS["kp"][1]
    best = minimize_scalar(
        lambda kd: analytic_step_cost(kp_max, kd),
        bounds=BOUNDS["kd"],
        method="bounded",
        options={"xatol": 1e-4},
    )
    assert abs(best.x / np.sqrt(kp_max) - 1) < 0.05  # damping ratio near 1/2
    res = pdpso.tune(
        step(arm, t_final=5.0),
        SPACE,
        optimizer=pdpso.PSOConfig(n_particles=20, iterations=40, seed=1),
    )
    assert res.gains["kp"][0] == pytest.approx(kp_max, rel=2e-3)
    assert res.gains["kd"][0] == pytest.approx(best.x, rel=0.02)
    assert res.cost == pytest.approx(best.fun, rel=1e-3)
    # the recorded simulation of the best gains gives the same cost
    assert res.simulation.rms()[0].sum() == pytest.approx(res.cost, rel=1e-6)


def test_early_stopping_changes_nothing(arm):
    cfg = pdpso.PSOConfig(n_particles=12, iterations=8, seed=4)
    exp = step(arm, t_final=2.0)
    on = pdpso.tune(exp, SPACE, optimizer=cfg, run=RunOptions(early_stopping=True))
    off = pdpso.tune(exp, SPACE, optimizer=cfg, run=RunOptions(early_stopping=False))
    assert on.early_stopped > 0 and off.early_stopped == 0
    np.testing.assert_array_equal(on.search.position, off.search.position)
    assert on.search.cost == off.search.cost
    np.testing.assert_array_equal(on.search.history.best, off.search.history.best)
    np.testing.assert_array_equal(on.search.history.mean, off.search.history.mean)


@pytest.mark.parametrize("criterion", ["iae", "ise", "itae"])
def test_integral_criteria_with_early_stopping(arm, criterion):
    cfg = pdpso.PSOConfig(n_particles=10, iterations=5, seed=2)
    exp, cost = step(arm, t_final=1.0), Cost(criterion=criterion)
    on = pdpso.tune(exp, SPACE, cost, cfg)
    off = pdpso.tune(exp, SPACE, cost, cfg, run=RunOptions(early_stopping=False))
    np.testing.assert_array_equal(on.search.position, off.search.position)
    final = on.simulation.integrals[criterion].sum()
    assert final == pytest.approx(on.cost, rel=1e-9)


def test_effort_weight_makes_the_optimum_interior(arm):
    res = pdpso.tune(
        step(arm, t_final=5.0),
        SPACE,
        Cost(effort_weight=1e-3),
        pdpso.PSOConfig(n_particles=16, iterations=30, seed=0),
    )
    assert res.gains["kp"][0] < 0.9 * BOUNDS["kp"][1]
    m = res.simulation.metrics()
    expect = (
        res.simulation.rms()[0].sum()
        + 1e-3 * np.sqrt(res.simulation.integrals["effort"][0] / 5.0).sum()
    )
    assert res.cost == pytest.approx(expect, rel=1e-9)
    assert np.all(m.rms_torque[0] > 0)


def test_per_joint_pid_search(arm):
    bounds = {"kp": [(10, 500), (10, 800)], "kd": (1, 60), "ki": (0, 50)}
    res = pdpso.tune(
        step(arm, t_final=1.0),
        SearchSpace(bounds=bounds, sharing="per_joint", terms="pid"),
        optimizer=pdpso.PSOConfig(n_particles=8, iterations=3, seed=0),
    )
    assert res.search.position.shape == (6,)
    assert res.config["search_space"] == ["kp[0]", "kp[1]", "kd[0]", "kd[1]", "ki[0]", "ki[1]"]
    assert 10 <= res.gains["kp"][1] <= 800 and 0 <= res.gains["ki"][0] <= 50
    json.dumps(res.to_dict())  # JSON-ready


def test_diverging_particles_cost_inf_and_never_win(arm):
    """Sampled control at 20 Hz makes high gains unstable: those cost inf, the best is finite
    (without the margins, which would keep such gain sets from being simulated at all)."""
    exp = pdpso.Experiment(
        arm=arm,
        reference=STEP,
        t_final=2.0,
        sampling=pdpso.sim.Sampling(rate=20.0),
        solver=pdpso.sim.Solver(integrator="rk4"),
    )
    res = pdpso.tune(
        exp,
        SPACE,
        Cost(gain_margin=None, phase_margin=None),
        pdpso.PSOConfig(n_particles=12, iterations=3, seed=0, record_positions=True),
    )
    assert np.isinf(res.search.costs).any()
    assert np.isfinite(res.cost)


def test_result_records_configuration_and_versions(arm):
    cfg = pdpso.PSOConfig(n_particles=4, iterations=2, seed=0)
    res = pdpso.tune(step(arm, t_final=0.5), SPACE, optimizer=cfg)
    d = res.to_dict()
    assert d["format"] == "pdpso.tuning.result/2" and "pso" not in d
    assert d["search"]["method"] == "pso"
    assert d["config"]["optimizer"] == {"method": "pso", "settings": cfg.to_dict()}
    assert d["config"]["optimizer"]["settings"]["c1"] == 1.5
    # the config is made from the value objects: they rebuild from it
    assert SearchSpace.from_dict(d["config"]["space"]) == SearchSpace(BOUNDS, "shared")
    assert Cost.from_dict(d["config"]["cost"]) == Cost()
    assert RunOptions.from_dict(d["config"]["run"]) == RunOptions()
    assert d["config"]["experiment"]["simulation"]["t_final"] == 0.5
    # the experiment round-trips: the tuned gains re-run on it give the search's cost
    again = pdpso.Experiment.from_dict(d["config"]["experiment"])
    rerun = pdpso.simulate(again, res.controller(), record=False)
    assert rerun.rms().sum() == pytest.approx(res.cost, rel=1e-12)
    assert {"pdpso", "pin", "numpy"} <= set(d["versions"])
    assert res.timings["search"] > 0
    ctrl = res.controller()
    assert np.allclose(ctrl.kp, res.gains["kp"])


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: SearchSpace(bounds={"kp": (1, 10)}), "bounds"),
        (lambda: SearchSpace(bounds={"kp": (1, 10), "kd": (1, 5), "kx": (0, 1)}), "bounds['kx']"),
        (lambda: SearchSpace(bounds={"kp": (10, 1), "kd": (1, 5)}), "bounds['kp']"),
        (lambda: SearchSpace(bounds={"kp": (1, np.inf), "kd": (1, 5)}), "bounds['kp']"),
        (lambda: SearchSpace(bounds={"kp": (1, 2, 3), "kd": (1, 5)}), "bounds['kp']"),
        (lambda: SearchSpace(bounds={"kp": (1, 10), "kd": (1, 5), "ki": (0, 1)}), "bounds['ki']"),
        (lambda: SearchSpace(sharing="each"), "sharing"),
        (lambda: SearchSpace(terms="lqr"), "terms"),
        (lambda: Cost(criterion="mse"), "criterion"),
        (lambda: Cost(effort_weight=-1.0), "effort_weight"),
    ],
)
def test_bad_value_objects(make, name):
    with pytest.raises(pdpso.ConfigError) as err:
        make()
    assert err.value.name == name


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda arm: pdpso.tune(arm), "experiment"),
        (lambda arm: pdpso.tune(step(arm), BOUNDS), "space"),
        (lambda arm: pdpso.tune(step(arm), SPACE, {"criterion": "rms"}), "cost"),
        (lambda arm: pdpso.tune(step(arm), SPACE, optimizer="fast"), "optimizer"),
        (lambda arm: pdpso.tune(step(arm), SPACE, optimizer=object()), "optimizer"),
        (lambda arm: pdpso.tune(step(arm), SPACE, run={"progress": True}), "run"),
        (lambda arm: pdpso.tune(step(arm), SPACE, polish="yes"), "polish"),
        (lambda arm: pdpso.tune(step(arm), SPACE, scenarios=[step(arm)]), "scenarios"),
        # a per-joint range of the wrong width is found against the arm
        (
            lambda arm: pdpso.tune(
                step(arm), SearchSpace({"kp": [(1, 2)] * 3, "kd": (1, 5)}, "per_joint")
            ),
            "bounds['kp']",
        ),
    ],
)
def test_bad_input(arm, call, name):
    with pytest.raises(pdpso.ConfigError) as err:
        call(arm)
    assert err.value.name == name


def test_layout_split():
    layout = GainLayout(("kp", "kd"), 2, per_joint=True)
    g = layout.split(np.array([[1.0, 2.0, 3.0, 4.0]]))
    np.testing.assert_array_equal(g["kp"], [[1.0, 2.0]])
    np.testing.assert_array_equal(g["kd"], [[3.0, 4.0]])
    np.testing.assert_array_equal(g["ki"], [[0.0, 0.0]])


@pytest.mark.parametrize(("sharing", "dim"), [("shared", 2), ("per_joint", 4)])
def test_sharing_sets_the_search_space(arm, sharing, dim):
    res = pdpso.tune(
        step(arm, t_final=0.2),
        SearchSpace(BOUNDS, sharing=sharing),
        optimizer=pdpso.PSOConfig(n_particles=4, iterations=2, seed=0),
    )
    assert res.search.position.shape == (dim,)
    assert len(res.config["search_space"]) == dim
    if sharing == "shared":
        assert res.gains["kp"][0] == res.gains["kp"][1] and res.gains["kd"][0] == res.gains["kd"][1]
