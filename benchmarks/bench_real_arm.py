"""The real-arm workload: UR5's default experiment (its default task, 500 Hz zero-order hold,
URDF torque limits), pdpso against loops written by hand.

Run: ``python benchmarks/bench_real_arm.py`` (``--quick`` for a short check). For B = 1, 10 and
50 gain sets (the same sets for every contender) it times, in interleaved rounds (the minimum
of ``--repeat`` rounds): pdpso with the adaptive Verner 7(6) pair (the default before the
``"zoh"`` integrator), pdpso's default (``"zoh"``: one RK4 step per control period, dense output
on the grid), and a plain Python loop of ``pin.rnea``/``pin.aba`` RK4 at the control period with
cubic Hermite interpolation onto the 1 ms grid (measured on ``--loop-items`` items, scaled to
B). A MuJoCo loop is not among the contenders yet (the table says so). Every contender's
cost (Σ e² on the grid) is
compared with a tight adaptive reference. Issue 22's target: pdpso at B = 50 <= 0.5x the
fastest other contender, and at B = 1 no slower than the plain loops.
"""

from __future__ import annotations

import argparse
import os
import platform

import numpy as np
import pinocchio as pin
from common import timed

import pdpso
from pdpso.sim import Solver

BEFORE = Solver(integrator="adaptive")
TIGHT = Solver(integrator="adaptive", rtol=1e-11, atol=1e-13, max_step=5e-4)


def gains(n: int, batch: int, seed: int = 0) -> pdpso.ComputedTorque:
    """Gain sets around the ones tuning visits: kp in [50, 400] /s², damping ratio 0.7-1.2."""
    rng = np.random.default_rng(seed)
    kp = rng.uniform(50.0, 400.0, (batch, n))
    return pdpso.ComputedTorque(kp, 2 * rng.uniform(0.7, 1.2, (batch, n)) * np.sqrt(kp))


def pin_loop(exp: pdpso.Experiment, kp: np.ndarray, kd: np.ndarray) -> float:
    """One item by hand: τ_k = clip(M(q)(q̈_d + kp e + kd ė) + h(q, q̇)) at each sampling instant,
    one RK4 step of ``pin.aba`` per period, q on the grid by cubic Hermite; returns Σ e²."""
    model = exp.true_plant.model
    data = model.createData()
    period, dt = exp.control_period, exp.dt
    per, n_periods = round(period / dt), round(exp.t_final / period)
    limit = exp.actuator_limit()
    qd, vd, ad = exp.reference(np.arange(n_periods + 1) * period)
    grid_qd = exp.reference(exp.times)[0]
    theta = np.arange(1, per + 1)[:, None] / per
    h00, h10 = (1 + 2 * theta) * (1 - theta) ** 2, theta * (1 - theta) ** 2
    h01, h11 = theta**2 * (3 - 2 * theta), theta**2 * (theta - 1)
    q, v = exp.initial_q.copy(), exp.initial_v.copy()
    sq = 0.0
    for k in range(n_periods):
        acc = ad[k] + kp * (qd[k] - q) + kd * (vd[k] - v)
        tau = pin.rnea(model, data, q, v, acc)
        if limit is not None:
            tau = np.clip(tau, -limit, limit)
        k1v = pin.aba(model, data, q, v, tau)
        k2v = pin.aba(model, data, q + period / 2 * v, v + period / 2 * k1v, tau)
        k2q = v + period / 2 * k1v
        k3v = pin.aba(model, data, q + period / 2 * k2q, v + period / 2 * k2v, tau)
        k3q = v + period / 2 * k2v
        k4q = v + period * k3v
        k4v = pin.aba(model, data, q + period * k3q, k4q, tau)
        q1 = q + period / 6 * (v + 2 * (k2q + k3q) + k4q)
        v1 = v + period / 6 * (k1v + 2 * (k2v + k3v) + k4v)
        on_grid = h00 * q + h01 * q1 + period * (h10 * v + h11 * v1)
        e = grid_qd[k * per + 1 : (k + 1) * per + 1] - on_grid
        sq += float((e * e).sum())
        q, v = q1, v1
    return sq


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.2 s of the task, B = 1 and 2")
    parser.add_argument("--repeat", type=int, default=5, help="interleaved rounds (minimum kept)")
    parser.add_argument("--loop-items", type=int, default=3, help="items timed in the pin loop")
    args = parser.parse_args()
    arm = pdpso.Arm.from_robot_data("ur5")
    exp = pdpso.Experiment(arm=arm)
    batches = (1, 10, 50)
    if args.quick:
        exp, batches, args.repeat, args.loop_items = exp.replace(t_final=0.2), (1, 2), 1, 1
    print(f"UR5 default experiment: {exp.t_final} s, {exp.rate:g} Hz ZOH, dt {exp.dt} s")
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load {os.getloadavg()[0]:.2f}"
    )
    print("MuJoCo loop: not timed (this benchmark has no MuJoCo contender yet)")
    before, after = exp.replace(solver=BEFORE), exp
    print(f"\n{'B':>4} {'contender':<34} {'wall [s]':>9} {'÷ before':>9} {'cost err':>9}")
    for batch in batches:
        ctrl = gains(arm.nq, batch)
        want = pdpso.simulate(exp.replace(solver=TIGHT), ctrl, record=False).sq_error.sum(-1)
        pdpso.simulate(after, ctrl, record=False)  # the accuracy check runs once per experiment
        walls = {"before": np.inf, "after": np.inf, "loop": np.inf}
        costs = {}
        items = min(batch, args.loop_items)
        for _ in range(args.repeat):  # interleaved: the machine's load falls on every contender
            for key, e in (("before", before), ("after", after)):
                wall, res = timed(pdpso.simulate, e, ctrl, record=False)
                walls[key], costs[key] = min(walls[key], wall), res.sq_error.sum(-1)
            loop_wall, loop_costs = 0.0, []
            for i in range(items):
                wall, c = timed(pin_loop, exp, ctrl.kp[i], ctrl.kd[i])
                loop_wall += wall
                loop_costs.append(c)
            walls["loop"] = min(walls["loop"], loop_wall / items * batch)
            costs["loop"] = np.array(loop_costs)
        names = {
            "before": "pdpso adaptive Verner 7(6) (before)",
            "after": "pdpso default: zoh, 1 RK4/period",
            "loop": "Python pin.aba RK4/period + Hermite",
        }
        for key, label in names.items():
            err = np.max(np.abs(costs[key] / want[: costs[key].size] - 1))
            ratio = walls[key] / walls["before"]
            print(f"{batch:>4} {label:<34} {walls[key]:>9.3f} {ratio:>9.2f} {err:>9.1e}")
        print(f"{'':>4} {'pdpso default ÷ pin loop':<34} {walls['after'] / walls['loop']:>9.2f}")


if __name__ == "__main__":
    main()
