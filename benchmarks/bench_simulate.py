"""Batched simulation speed, side by side with a per-item Python RK4 loop.

Run: ``python benchmarks/bench_simulate.py`` (``make bench`` runs all benchmarks). Prints
item-steps per second (grid samples advanced per second, summed over the batch) for B = 1, 50,
1000 and both integrators, and the time of the paper's 50-item, 5 s step-response batch with
random gains in the paper's bounds, against a hand-written per-item loop measured in the same run.
Target (issue 2): the 50-item batch, adaptive, costs within 1e-5 relative of RK4 at 1 ms, in
<= 0.1 s on the 2-core machine and >= 60x faster than the loop. The adaptive run uses the
Experiment defaults (Verner 7(6), rtol 3e-5, position error control); Dormand–Prince 5(4) at the
tighter rtol it needs for the same accuracy is printed beside it.
"""

from __future__ import annotations

import argparse
import resource

import numpy as np
from common import DT, STEP, T_FINAL, loop_rk4_rms, random_gains, timed

import pdpso
from pdpso.sim import Solver

# the Experiment defaults, spelled out: Verner 7(6), position error control
ADAPTIVE = Solver(integrator="adaptive", rtol=3e-5, atol=1e-8, error_control="position")
RK4 = Solver(integrator="rk4")
# Dormand–Prince 5(4) needs a tighter tolerance for the same cost accuracy
DOPRI5 = Solver(integrator="dopri5", rtol=1e-6, atol=1e-8, error_control="position")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--loop-items", type=int, default=3, help="items timed in the loop")
    args = parser.parse_args()
    arm = pdpso.paper_arm()
    step = pdpso.Experiment(arm=arm, reference=STEP, t_final=T_FINAL, dt=DT)

    print("== item-steps per second (grid samples x items / wall time) ==")
    print(f"{'B':>6} {'integrator':>10} {'t_final':>8} {'wall [s]':>9} {'item-steps/s':>13}")
    for batch in (1, 50, 1000):
        kp, kd = random_gains(batch, seed=1)
        ctrl = pdpso.ComputedTorque(kp, kd)
        t_final = T_FINAL if batch <= 50 else 1.0
        for name, kw in (("rk4", RK4), ("adaptive", ADAPTIVE)):
            exp = step.replace(t_final=t_final, solver=kw)
            wall, _ = timed(pdpso.simulate, exp, ctrl, record=False, repeat=2 if batch <= 50 else 1)
            rate = batch * round(t_final / DT) / wall
            print(f"{batch:>6} {name:>10} {t_final:>8.1f} {wall:>9.3f} {rate:>13.3e}")

    print("\n== the paper's step response: 50 random gain sets, 5 s, costs = sum of joint RMS ==")
    kp, kd = random_gains(50, seed=0)
    ctrl = pdpso.ComputedTorque(kp, kd)
    t_rk4, ref = timed(pdpso.simulate, step.replace(solver=RK4), ctrl, record=False)
    t_ad, res = timed(pdpso.simulate, step.replace(solver=ADAPTIVE), ctrl, record=False, repeat=5)
    t_dp, res_dp = timed(pdpso.simulate, step.replace(solver=DOPRI5), ctrl, record=False, repeat=5)
    cost_rk4 = ref.rms().sum(axis=1)
    rel = np.max(np.abs(res.rms().sum(axis=1) / cost_rk4 - 1))
    rel_dp = np.max(np.abs(res_dp.rms().sum(axis=1) / cost_rk4 - 1))
    n_loop = args.loop_items
    t_loop = 0.0
    loop_costs = []
    for i in range(n_loop):
        t, c = timed(loop_rk4_rms, arm.model, float(kp[i, 0]), float(kd[i, 0]))
        t_loop += t
        loop_costs.append(c)
    loop_50 = t_loop / n_loop * 50
    loop_err = np.max(np.abs(np.array(loop_costs) / cost_rk4[:n_loop] - 1))
    print(
        f"per-item Python RK4 loop : {loop_50:8.3f} s  (measured {n_loop} items, x 50;"
        f" agrees with batched RK4 to {loop_err:.1e})"
    )
    print(f"pdpso batched RK4 (1 ms) : {t_rk4:8.3f} s  ratio {loop_50 / t_rk4:6.1f}x")
    print(
        f"pdpso adaptive (Vern7)   : {t_ad:8.3f} s  ratio {loop_50 / t_ad:6.1f}x"
        f"  ({res.info['n_rhs']} batched stages; max rel. cost diff to RK4 {rel:.1e})"
    )
    print(
        f"pdpso dopri5, rtol 1e-6  : {t_dp:8.3f} s  ratio {loop_50 / t_dp:6.1f}x"
        f"  ({res_dp.info['n_rhs']} batched stages; max rel. cost diff to RK4 {rel_dp:.1e})"
    )
    # where the adaptive batch spends its time: the Pinocchio calls alone
    calls = _pinocchio_share(arm, ctrl)
    print(f"  of which batched RNEA + ABA calls: {calls:.3f} s for {res.info['n_rhs']} stages")
    print(f"  (this machine: one pin.aba call from Python takes {_aba_call_us(arm):.2f} µs)")

    print("\n== memory: a 10 000-item batch keeps running costs only (record=False) ==")
    kp, kd = random_gains(10_000, seed=2)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    big_exp = pdpso.Experiment(arm=arm, reference=STEP, t_final=0.5, dt=DT, solver=ADAPTIVE)
    wall, big = timed(pdpso.simulate, big_exp, pdpso.ComputedTorque(kp, kd), record=False)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"10 000 items, 0.5 s: {wall:.2f} s, peak resident memory {peak:.0f} MB "
        f"(was {before:.0f} MB before), {int(big.diverged.sum())} diverged"
    )
    met = t_ad <= 0.1 and loop_50 / t_ad >= 60 and rel <= 1e-5
    print(f"target (<= 0.1 s, >= 60x, within 1e-5): {'met' if met else 'NOT met'}")


def _aba_call_us(arm) -> float:
    """Microseconds per single pin.aba call: how fast this machine runs Pinocchio."""
    import pinocchio as pin

    data = arm.model.createData()
    q, v, tau = np.full(arm.nq, 0.3), np.full(arm.nv, 0.1), np.ones(arm.nv)
    wall, _ = timed(lambda: [pin.aba(arm.model, data, q, v, tau) for _ in range(20_000)], repeat=3)
    return wall / 20_000 * 1e6


def _pinocchio_share(arm, ctrl) -> float:
    """Time spent inside Arm.rnea_into / Arm.aba_into during one adaptive batch."""
    import time

    spent = [0.0]
    rnea, aba = arm.rnea_into, arm.aba_into

    def timed_call(fn):
        def call(*a):
            start = time.perf_counter()
            fn(*a)
            spent[0] += time.perf_counter() - start

        return call

    arm.rnea_into, arm.aba_into = timed_call(rnea), timed_call(aba)
    try:
        exp = pdpso.Experiment(arm=arm, reference=STEP, t_final=T_FINAL, dt=DT, solver=ADAPTIVE)
        pdpso.simulate(exp, ctrl, record=False)
    finally:
        del arm.rnea_into, arm.aba_into
    return spent[0]


if __name__ == "__main__":
    main()
