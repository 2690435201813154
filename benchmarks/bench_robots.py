"""Per-robot speed on each arm's default task, side by side with Pinocchio's batched calls alone.

Run: ``python benchmarks/bench_robots.py`` (``--quick``: the first 0.5 s of each task;
``--robots ur5,panda``: some robots only). For the paper's arm, UR5, Panda and xArm7 it builds
``pdpso.Experiment(arm=arm)`` — the default task, sampled control at the arm's own rate, the
URDF's effort limits and friction — and simulates B = 50 gain sets drawn per joint in the paper's
bounds (Kp in [1, 1000], Kd in [1, 100]) in one batch with ``record=False``: exactly the work of
one 50-particle PSO iteration of ``pdpso.tune``. It prints

- item-steps per second: integrator steps summed over the batch (``res.info["steps"]``) per
  second of wall time;
- the wall time of that batch, i.e. of one PSO iteration;
- the time of the same Pinocchio work alone: the ``rneaInParallel`` / ``abaInParallel`` calls the
  simulation made (counted by wrapping ``Arm.rnea_into`` / ``Arm.aba_into``), replayed through
  the arm's ``ModelPool`` with the same batch sizes and nothing else in between;
- their ratio: how close the simulation runs to that floor (1.0 = nothing but Pinocchio).
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np
from common import BOUNDS, timed

import pdpso

ROBOTS = ("paper", "ur5", "panda", "xarm7")
BATCH = 50
QUICK_T_FINAL = 0.5


def per_joint_gains(batch: int, n: int, seed: int = 0) -> pdpso.ComputedTorque:
    """B gain sets, one Kp and Kd per joint, uniform in the paper's bounds."""
    rng = np.random.default_rng(seed)
    kp = rng.uniform(*BOUNDS["kp"], size=(batch, n))
    kd = rng.uniform(*BOUNDS["kd"], size=(batch, n))
    return pdpso.ComputedTorque(kp, kd)


def count_calls(exp: pdpso.Experiment, ctrl: pdpso.ComputedTorque) -> list[tuple]:
    """Run the batch once with Arm.rnea_into / Arm.aba_into wrapped: (arm, kind, rows) per call."""
    calls: list[tuple] = []
    arms = {id(a): a for a in (exp.arm, exp.true_plant)}.values()

    def wrap(arm, kind):
        fn = getattr(arm, f"{kind}_into")

        def call(q, *rest):
            calls.append((arm, kind, q.shape[0]))
            fn(q, *rest)

        return call

    for arm in arms:
        arm.rnea_into, arm.aba_into = wrap(arm, "rnea"), wrap(arm, "aba")
    try:
        pdpso.simulate(exp, ctrl, record=False)
    finally:
        for arm in arms:
            del arm.rnea_into, arm.aba_into
    return calls


def replay(calls: list[tuple], seed: int = 0) -> float:
    """Wall time [s] of the same batched Pinocchio calls, one after another, on states near home."""
    rng = np.random.default_rng(seed)
    inputs = {}
    for arm, _, _ in calls:
        if id(arm) not in inputs:
            shape = (max(rows for a, _, rows in calls if a is arm), arm.nq)
            q = arm.home + rng.uniform(-0.1, 0.1, shape)
            v, x = rng.uniform(-0.5, 0.5, shape), rng.uniform(-1.0, 1.0, shape)
            inputs[id(arm)] = (q, v, x, np.empty(shape))
    start = time.perf_counter()
    for arm, kind, rows in calls:
        q, v, x, out = inputs[id(arm)]
        fn = arm.rnea_into if kind == "rnea" else arm.aba_into
        fn(q[:rows], v[:rows], x[:rows], out[:rows])
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_T_FINAL} s of each task")
    parser.add_argument("--robots", default=",".join(ROBOTS), help="comma-separated names")
    parser.add_argument("--repeat", type=int, default=2, help="best of this many timed batches")
    args = parser.parse_args()
    header = (
        f"{'robot':>6} {'n':>2} {'rate Hz':>8} {'T [s]':>6} {'item-steps':>10} "
        f"{'item-steps/s':>12} {'PSO iter [s]':>12} {'RNEA':>6} {'ABA':>7} "
        f"{'Pinocchio [s]':>13} {'ratio':>6}  diverged"
    )
    print(f"B = {BATCH} gain sets per joint in Kp {BOUNDS['kp']}, Kd {BOUNDS['kd']}, record=False")
    print(header)
    for name in args.robots.split(","):
        arm = pdpso.Arm.from_robot_data(name)
        exp = pdpso.Experiment(arm=arm)
        if args.quick:
            exp = exp.replace(t_final=min(exp.t_final, QUICK_T_FINAL))
        ctrl = per_joint_gains(BATCH, arm.nq)
        calls = count_calls(exp, ctrl)  # also the warm-up run
        wall, res = timed(pdpso.simulate, exp, ctrl, record=False, repeat=args.repeat)
        item_steps = int(np.sum(res.info["steps"]))
        kinds = Counter(kind for _, kind, _ in calls)
        floor = min(replay(calls) for _ in range(args.repeat))
        rate = "cont." if exp.rate is None else f"{exp.rate:g}"
        print(
            f"{name:>6} {arm.nq:>2} {rate:>8} {exp.t_final:>6.2f} {item_steps:>10d} "
            f"{item_steps / wall:>12.3e} {wall:>12.3f} {kinds['rnea']:>6d} {kinds['aba']:>7d} "
            f"{floor:>13.3f} {wall / floor:>6.2f}  {int(res.diverged.sum())}/{BATCH}"
        )
        reasons = Counter(r.split(" by ")[0] for r in res.divergence_reason if r)
        for reason, count in reasons.items():
            print(f"{'':>8}{count} items: {reason}")


if __name__ == "__main__":
    main()
