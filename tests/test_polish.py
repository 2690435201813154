"""The exact-gradient polish after the swarm: it lowers an interior optimum's cost below the
swarm's best and ends at a local minimum, keeps the sampled loop's margins, maps gradients to
the search's coordinates exactly, and is refused before the search where it cannot work."""

from __future__ import annotations

import json

import numpy as np
import pytest
from clirun import run_cli

import pdpso
from pdpso import paper
from pdpso.exceptions import ConfigError
from pdpso.tuning.margins import margin_violation
from pdpso.tuning.polish import chain
from pdpso.tuning.sensitivity import cost_gradient
from pdpso.tuning.space import GainLayout


@pytest.fixture(scope="module")
def priced() -> pdpso.TuningResult:
    """The paper's arm with a price on torque: an interior optimum (continuous control)."""
    step = paper.tuning_experiment().replace(t_final=2.0)
    return pdpso.tune(
        step,
        pdpso.SearchSpace(bounds=paper.TUNING_BOUNDS),
        pdpso.Cost(effort_weight=1e-3),
        pdpso.PSOConfig(n_particles=12, iterations=10, seed=0),
        polish=True,
    )


@pytest.mark.slow
def test_polish_lowers_an_interior_optimum_below_the_swarm(priced):
    report = priced.polish
    assert report.method == "L-BFGS-B" and report.accepted
    assert report.cost_after < report.cost_before == priced.search.cost
    assert priced.cost == report.cost_after
    assert 0 < report.gradient_simulations < 60 < report.search_simulations
    assert report.simulations == report.gradient_simulations + 1  # one verification run
    # an interior point of the box ...
    lo, hi = np.array(paper.TUNING_BOUNDS["kp"]), np.array(paper.TUNING_BOUNDS["kd"])
    kp, kd = priced.gains["kp"][0], priced.gains["kd"][0]
    assert lo[0] < kp < lo[1] and hi[0] < kd < hi[1]
    # ... where the search's own cost is a local minimum: every nearby gain set costs more
    exp, cost = priced.experiment, pdpso.Cost("rms", effort_weight=1e-3)
    for dkp, dkd in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, -1)]:
        near = pdpso.ComputedTorque(kp * (1 + 1e-3 * dkp), kd * (1 + 1e-3 * dkd))
        run = pdpso.simulate(exp, near, integrals=cost.integrals, record=False)
        assert cost.of(run)[0] > priced.cost
    assert report.gradient_norm < 1e-4
    summary = json.loads(json.dumps(priced.to_dict()))
    assert summary["polish"]["cost_after"] == priced.cost
    assert summary["config"]["polish"] is True


@pytest.mark.slow
def test_sampled_polish_keeps_the_margins():
    exp = pdpso.Experiment(arm=pdpso.Arm.from_robot_data("ur5")).replace(t_final=0.5)
    result = pdpso.tune(
        exp, optimizer=pdpso.PSOConfig(n_particles=16, iterations=12, seed=0), polish=True
    )
    report = result.polish
    assert report.method == "SLSQP"
    assert report.cost_after <= report.cost_before
    g = {k: v[None] for k, v in result.gains.items()}
    assert (
        margin_violation(exp.control_period, exp.sampling.delay, **g, margin=2.0, phase=45.0) == 0
    )
    assert result.limits.within()
    # with an exact model the error falls with the gains up to a margin: polished gains sit on one
    if report.accepted:
        assert report.cost_after < 0.9 * report.cost_before


def test_chain_rule_to_natural_coordinates():
    # ∂cost/∂(ω, ζ) from the sensitivities equals central differences of the sensitivity cost
    exp = paper.tuning_experiment().replace(t_final=0.5)
    layout = GainLayout(("omega", "zeta"), exp.n, per_joint=True)
    x = np.array([20.0, 25.0, 0.7, 0.9])

    def cost(y: np.ndarray) -> tuple[float, np.ndarray]:
        g = layout.gains(y)
        r = cost_gradient(exp, g["kp"], g["kd"], g["ki"])
        return r.cost, chain(layout, y, r.kp, r.kd, r.ki)

    value, grad = cost(x)
    for i in range(len(x)):
        h = 1e-5 * x[i]
        up, down = x.copy(), x.copy()
        up[i] += h
        down[i] -= h
        fd = (cost(up)[0] - cost(down)[0]) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=1e-5, abs=1e-9 * abs(value))
    shared = GainLayout(("kp", "kd"), exp.n, per_joint=False)
    r = cost_gradient(exp, 400.0, 30.0)
    assert np.allclose(chain(shared, np.array([400.0, 30.0]), r.kp, r.kd, r.ki),
                       [r.kp.sum(), r.kd.sum()])  # fmt: skip


def test_polish_is_refused_before_the_search():
    step = paper.tuning_experiment()
    calls = []
    space = pdpso.SearchSpace(bounds=paper.TUNING_BOUNDS)
    with pytest.raises(ConfigError, match="criterion"):
        pdpso.tune(step, space, pdpso.Cost(criterion="iae"), polish=True,
                   run=pdpso.RunOptions(callback=calls.append))  # fmt: skip
    assert calls == []  # refused before the first iteration
    with pytest.raises(ConfigError, match="polish"):
        pdpso.tune(step, space, polish="yes")


def test_cli_polish(tmp_path, capsys):
    out = tmp_path / "polished"
    status, err, text = run_cli(
        capsys, "tune", "--particles", "6", "--iterations", "4", "--t-final", "0.5",
        "--effort-weight", "0.001", "--polish", "--no-figures", "--no-progress", "--seed", "0",
        "--out", out,
    )  # fmt: skip
    assert status == 0, err
    assert "polish (L-BFGS-B): cost " in text
    summary = json.loads((out / "summary.json").read_text())
    report = summary["tuning"]["polish"]
    assert report["cost_after"] <= report["cost_before"]
    assert summary["tuning"]["cost"] == report["cost_after"]


class _Quadratic:
    """A smooth stand-in for the sensitivity run: cost (kp − 600)² + (kd − 40)², exact gradient."""

    def __init__(self) -> None:
        self.calls = 0

    def __call__(self, g):
        from types import SimpleNamespace

        self.calls += 1
        kp, kd = g["kp"][0], g["kd"][0]
        zero = np.zeros(2)
        return SimpleNamespace(
            cost=(kp - 600.0) ** 2 + (kd - 40.0) ** 2,
            kp=np.array([2 * (kp - 600.0), 0.0]),  # on joint 0 only: the chain sums them
            kd=np.array([2 * (kd - 40.0), 0.0]),
            ki=zero,
            saturated=False,
        )


def _verified(penalised_above: float):
    """The search's own cost: the quadratic, plus a penalty where kp > penalised_above."""

    def evaluate(x: np.ndarray) -> np.ndarray:
        kp, kd = x[:, 0], x[:, 1]
        return (kp - 600.0) ** 2 + (kd - 40.0) ** 2 + np.where(kp > penalised_above, 1e6, 0.0)

    return evaluate


def test_the_verification_keeps_or_backtracks():
    from pdpso.tuning.polish import refine

    layout = GainLayout(("kp", "kd"), 2, per_joint=False)
    box = [(1.0, 1000.0), (1.0, 100.0)]
    x0 = np.array([200.0, 10.0])
    cost0 = float(_verified(np.inf)(x0[None])[0])
    options = dict(period=None, delay=0, margin=None, phase=None, search_simulations=100)
    gradient = _Quadratic()
    x, cost, report = refine(gradient, _verified(np.inf), layout, box, x0, cost0, **options)
    assert np.allclose(x, [600.0, 40.0], atol=1e-4) and report.accepted
    assert (
        report.gradient_simulations == gradient.calls and report.simulations == gradient.calls + 1
    )
    # the polished point is infeasible for the search: halfway back (kp = 400) is kept instead
    x, cost, report = refine(_Quadratic(), _verified(450.0), layout, box, x0, cost0, **options)
    assert report.accepted and x[0] == pytest.approx(400.0, abs=1e-3)
    assert report.simulations == report.gradient_simulations + 2
    # nothing on the way back is better: the search's point stays
    x, cost, report = refine(_Quadratic(), _verified(150.0), layout, box, x0, cost0, **options)
    assert not report.accepted and np.array_equal(x, x0) and cost == cost0
    assert report.cost_after == report.cost_before == cost0


def test_ctrl_c_during_the_polish_keeps_the_search_s_answer(monkeypatch):
    """The search is complete when the polish starts: an interrupt there carries its best."""
    from pdpso.exceptions import TuningInterrupted
    from pdpso.tuning import tuner

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(tuner, "refine", interrupted)
    step = paper.tuning_experiment().replace(t_final=0.5)
    space = pdpso.SearchSpace(bounds={"kp": (1, 1000), "kd": (1, 100)})
    search = pdpso.PSOConfig(n_particles=4, iterations=3, seed=0)
    with pytest.raises(TuningInterrupted) as info:
        pdpso.tune(step, space, optimizer=search, polish=True)
    plain = pdpso.tune(step, space, optimizer=search)
    assert info.value.n_iterations == 3 and info.value.cost == plain.search.cost
    assert info.value.gains == {k: v.tolist() for k, v in plain.gains.items()}
