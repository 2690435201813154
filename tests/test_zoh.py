"""The ``"zoh"`` integrator (RK4 per control period), the default under sampled control: its
cost against a tight adaptive reference on real arms, saturated or not, batched against single
runs, its step rule and its accuracy check."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import pdpso
from pdpso.exceptions import ConfigError, PdpsoWarning
from pdpso.sim import Experiment, Sampling, Solver, simulator
from pdpso.sim.solver import ZOH_MAX_STEP, zoh_steps

#: an adaptive run far tighter than the costs compared (Verner 7(6), four steps per period)
TIGHT = {"integrator": "adaptive", "rtol": 1e-11, "atol": 1e-13}


def gains(n: int, batch: int, seed: int, scale: float) -> pdpso.ComputedTorque:
    """kp in [1, 4] · scale /s² per joint, damping ratios 0.6-1.3."""
    rng = np.random.default_rng(seed)
    kp = scale * rng.uniform(1.0, 4.0, (batch, n))
    return pdpso.ComputedTorque(kp, 2 * rng.uniform(0.6, 1.3, (batch, n)) * np.sqrt(kp))


@pytest.mark.parametrize("robot", ["ur5", "panda", "paper"])
@pytest.mark.parametrize("saturated", [False, True], ids=["free", "saturated"])
def test_cost_within_1e5_of_a_tight_reference_at_1khz(robot, saturated):
    arm = pdpso.Arm.from_robot_data(robot)
    limit = 0.3 * arm.effort_limits if np.isfinite(arm.effort_limits).all() else 20.0
    exp = Experiment(
        arm=arm,
        t_final=0.6,
        q0=arm.home + 0.2 if robot != "paper" else None,
        sampling=Sampling(rate=1000),
        torque_limit=limit if saturated else None,
        check_limits="off",
    )
    assert exp.integrator == "zoh" and exp.steps_per_period == 1
    ctrl = gains(arm.nq, 3, seed=len(robot), scale=400.0 if saturated else 100.0)
    res = pdpso.simulate(exp, ctrl, record=saturated, integrals=["effort"])
    tight_exp = exp.replace(solver=Solver(max_step=exp.control_period / 4, **TIGHT))
    tight = pdpso.simulate(tight_exp, ctrl, record=False, integrals=["effort"])
    assert not res.diverged.any() and not tight.diverged.any()
    if saturated:  # the batch really meets the limit
        assert (res.limits().saturated.max(axis=-1) > 0.01).all()
    np.testing.assert_allclose(res.sq_error.sum(-1), tight.sq_error.sum(-1), rtol=1e-5)
    effort = res.integrals["effort"].sum(-1)
    np.testing.assert_allclose(effort, tight.integrals["effort"].sum(-1), rtol=1e-5)
    assert 0 <= res.info["zoh_error"] < 1e-5


def test_batched_equals_single_runs_and_recorded_equals_unrecorded():
    arm = pdpso.Arm.from_robot_data("ur5")
    exp = Experiment(arm=arm, t_final=0.4, sampling=Sampling(rate=500, delay=1))
    ctrl = gains(arm.nq, 3, seed=2, scale=100.0)
    batch = pdpso.simulate(exp, ctrl, integrals=["ise"])
    quiet = pdpso.simulate(exp, ctrl, record=False, integrals=["ise"])
    np.testing.assert_allclose(quiet.sq_error, batch.sq_error, rtol=1e-12)
    for i in range(3):
        one = ctrl.with_gains(ctrl.kp[i], ctrl.kd[i])
        single = pdpso.simulate(exp, one, integrals=["ise"])
        np.testing.assert_allclose(single.sq_error[0], batch.sq_error[i], rtol=1e-12)
        np.testing.assert_allclose(single.q[0], batch.q[i], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(single.integrals["ise"][0], batch.integrals["ise"][i], 1e-12)
    # 500 Hz on a 1 ms grid: a grid point inside every period, from the dense output
    assert batch.info["solver"]["integrator"] == "zoh"
    assert batch.info["solver"]["steps_per_period"] == 1
    assert batch.info["steps"] == [200] * 3


def test_defaults_and_the_step_rule(arm):
    assert Experiment(arm=arm).integrator == "adaptive"
    assert Experiment(arm=arm).steps_per_period is None
    sampled = Experiment(arm=arm, sampling=Sampling(rate=100))
    assert sampled.integrator == "zoh"
    assert sampled.steps_per_period == 5 == zoh_steps(0.01, 0.0)  # 10 ms / ZOH_MAX_STEP
    assert ZOH_MAX_STEP == 2e-3 and zoh_steps(0.002, 0.0) == 1
    assert zoh_steps(1e-3, 3e4) == 15  # h · rate <= 2 for a friction mode of 3e4 /s
    given = sampled.replace(solver=Solver(steps_per_period=3))
    assert given.steps_per_period == 3 and given.solver_used()["steps_per_period"] == 3
    other = sampled.replace(solver=Solver(integrator="adaptive"))
    assert other.integrator == "adaptive" and other.solver_used()["steps_per_period"] is None
    with pytest.raises(ConfigError, match=r"solver\.integrator"):
        Experiment(arm=arm, solver=Solver(integrator="zoh"))
    with pytest.raises(ConfigError, match=r"solver\.steps_per_period"):
        Solver(steps_per_period=0)
    assert Solver.from_dict(Solver(integrator="zoh", steps_per_period=2).to_dict()) == Solver(
        integrator="zoh", steps_per_period=2
    )


def test_the_accuracy_check_estimates_the_error_and_warns(arm, monkeypatch):
    """Twenty-five 40 ms periods at one step each (the rule would take 20): the estimate is near
    the true error, and warns beyond CHECK_RTOL."""
    from pdpso.sim import experiment

    exp = Experiment(arm=arm, t_final=1.0, sampling=Sampling(rate=25))
    ctrl = pdpso.ComputedTorque(20.0, 8.0)
    tight = exp.replace(solver=Solver(max_step=1e-3, **TIGHT))
    want = pdpso.simulate(tight, ctrl, record=False).sq_error.sum()
    coarse = exp.replace(solver=Solver(steps_per_period=1))
    error = abs(pdpso.simulate(coarse, ctrl, record=False).sq_error.sum() / want - 1)
    assert error > 1e-7
    monkeypatch.setattr(experiment, "zoh_steps", lambda period, rate: 1)
    monkeypatch.setattr(simulator, "CHECK_RTOL", error / 10)
    monkeypatch.setattr(simulator, "_CHECKED", {})
    with pytest.warns(PdpsoWarning, match="'zoh' integrator's cost error"):
        res = pdpso.simulate(exp, ctrl, record=False)
    assert res.info["solver"]["steps_per_period"] == 1
    assert error / 3 < res.info["zoh_error"] < 3 * error
    with warnings.catch_warnings():  # checked once per experiment
        warnings.simplefilter("error")
        assert pdpso.simulate(exp, ctrl, record=False).info["zoh_error"] == res.info["zoh_error"]
