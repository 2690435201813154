"""The paper's full PSO tuning run, timed end to end, against the usual hand-written ways.

Run: ``python benchmarks/bench_tune.py`` (needs the ``bench`` extra for pyswarms). The paper's
run: 50 particles x 300 iterations, step to q_d = [1, 1] from rest, 5 s, Kp in [1, 1000],
Kd in [1, 100], cost = sum of the joints' RMS errors. Compared in the same run with
(a) a per-particle Python RK4 loop over ``pin.rnea``/``pin.aba`` and (b) pyswarms with a
per-particle ``scipy.integrate.solve_ivp``; both are timed on a few iterations and extrapolated
to 300. Target (issue 3): the full run in <= 30 s on the 2-core machine, >= 80x the loop, its
best cost within 1 % of a 1 ms RK4 evaluation of the same gains.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from common import BOUNDS, DT, STEP, T_FINAL, loop_rk4_rms, solve_ivp_rms

import pdpso
from pdpso.sim import Solver

ITERATIONS, PARTICLES = 300, 50


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=ITERATIONS)
    parser.add_argument(
        "--loop-particles",
        type=int,
        default=2,
        help="particles of one iteration timed for the per-particle loop",
    )
    parser.add_argument("--pyswarms-iterations", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    arm = pdpso.paper_arm()
    cfg = pdpso.PSOConfig(
        n_particles=PARTICLES, iterations=args.iterations, c1=1.5, c2=0.75, seed=args.seed
    )
    rows = []
    step = pdpso.Experiment(arm=arm, reference=STEP, t_final=T_FINAL, dt=DT)

    for early in (True, False):
        start = time.perf_counter()
        run = pdpso.RunOptions(early_stopping=early)
        res = pdpso.tune(step, pdpso.SearchSpace(bounds=BOUNDS), optimizer=cfg, run=run)
        wall = time.perf_counter() - start
        rows.append((f"pdpso.tune (early stopping {'on' if early else 'off'})", wall, res))
    best = rows[0][2]
    check = pdpso.simulate(
        step.replace(solver=Solver(integrator="rk4")), best.controller(), record=False
    )
    rk4_cost = float(check.rms().sum())
    same = np.array_equal(rows[0][2].search.position, rows[1][2].search.position)

    # (a) per-particle loop: time a few particle simulations, extrapolate to 50 x iterations
    rng = np.random.default_rng(1)
    start = time.perf_counter()
    for _ in range(args.loop_particles):
        loop_rk4_rms(arm.model, rng.uniform(*BOUNDS["kp"]), rng.uniform(*BOUNDS["kd"]))
    per_sim = (time.perf_counter() - start) / args.loop_particles
    loop_total = per_sim * PARTICLES * args.iterations

    # (b) pyswarms + per-particle solve_ivp
    try:
        import pyswarms
    except ImportError:
        pyswarms_total = None
    else:
        lo = np.array([BOUNDS["kp"][0], BOUNDS["kd"][0]])
        hi = np.array([BOUNDS["kp"][1], BOUNDS["kd"][1]])
        opt = pyswarms.single.GlobalBestPSO(
            n_particles=PARTICLES,
            dimensions=2,
            options={"c1": 1.5, "c2": 0.75, "w": 0.65},
            bounds=(lo, hi),
        )

        def cost(x):
            return np.array([solve_ivp_rms(arm.model, p[0], p[1]) for p in x])

        start = time.perf_counter()
        opt.optimize(cost, iters=args.pyswarms_iterations, verbose=False)
        pyswarms_total = (time.perf_counter() - start) / args.pyswarms_iterations * args.iterations

    print(
        f"paper run: {PARTICLES} particles x {args.iterations} iterations, "
        f"{T_FINAL:g} s step response, Kp in {BOUNDS['kp']}, Kd in {BOUNDS['kd']}"
    )
    for label, wall, res in rows:
        print(
            f"{label:42s} {wall:8.1f} s   best Kp {res.gains['kp'][0]:.3f} "
            f"Kd {res.gains['kd'][0]:.3f} cost {res.cost:.6f} "
            f"({res.early_stopped} simulations stopped early)"
        )
    print(
        f"{'(a) per-particle Python RK4 loop (extrap.)':42s} {loop_total:8.1f} s   "
        f"ratio {loop_total / rows[0][1]:6.1f}x"
    )
    if pyswarms_total is not None:
        print(
            f"{'(b) pyswarms + solve_ivp (extrapolated)':42s} {pyswarms_total:8.1f} s   "
            f"ratio {pyswarms_total / rows[0][1]:6.1f}x"
        )
    else:
        print("(b) pyswarms not installed: pip install -e '.[bench]'")
    rel = abs(best.cost / rk4_cost - 1)
    print(
        f"best cost {best.cost:.6f} vs 1 ms RK4 of the same gains {rk4_cost:.6f}: "
        f"rel. diff {rel:.1e}; early stopping changed nothing: {same}"
    )
    ok = rows[0][1] <= 30 and loop_total / rows[0][1] >= 80 and rel <= 0.01
    print(f"target (<= 30 s, >= 80x the loop, within 1 %): {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
