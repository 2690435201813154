"""The gain and phase margins' cost against the controller's delay, alone and in a tune.

Run: ``python benchmarks/bench_margins.py`` (``--quick``: 6 particles × 2 iterations on the first
0.2 s). It prints, for delays from 0 to the longest accepted at 500 Hz
(:data:`pdpso.sim.sampling.MAX_LATENCY`, 125 periods),

- the time of one swarm's margin check (:func:`pdpso.tuning.margins.margin_violation` on 50 gain
  sets × 6 joints, PID, gain margin 2 and phase margin 45°) and of the search box
  (:func:`pdpso.tuning.default_bounds`, a bisection of :func:`~pdpso.tuning.margins.stable`
  over 35 damping ratios) — the work that used to take the eigenvalues of the delayed loop's
  s(d + 1)-state companion matrix;
- the wall time of the same UR5 tune (6 joints × 3 terms: PID per joint, 500 Hz, the default
  margins; 20 particles × 10 iterations on the first 0.5 s of the default task) with
  ``Sampling(delay=1)`` and ``Sampling(delay=100)``, side by side: the part spent in the margin
  checks, the gain sets simulated (those that keep the margins; their number, not the delay,
  sets the rest of the time) and the ratio of the wall times (the best of 3 runs each).

Target (issue 24): the delay-100 tune within 2× of the delay-1 one.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import pdpso
from pdpso.sim import Sampling
from pdpso.sim.sampling import MAX_LATENCY
from pdpso.tuning import tuner
from pdpso.tuning.margins import margin_violation

FULL = dict(particles=20, iterations=10, t_final=0.5, repeat=3)
QUICK = dict(particles=6, iterations=2, t_final=0.2, repeat=1)
PERIOD = 1 / 500
DELAYS = (0, 1, 10, 100, round(MAX_LATENCY / PERIOD))  # the last: the longest accepted


def best_of(repeat: int, fn) -> float:
    """The shortest wall time [s] of ``repeat`` calls (the first one warms up too)."""
    times = []
    for _ in range(repeat + 1):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times[1:])


def margin_times(arm: pdpso.Arm, repeat: int) -> None:
    rng = np.random.default_rng(0)
    w = rng.uniform(1.0, 400.0, (50, 6))
    kp, kd, ki = w**2, 2 * rng.uniform(0.3, 2.0, w.shape) * w, 0.3 * w**3
    print(f"{'delay':>6} {'margin_violation [ms]':>22} {'default_bounds [ms]':>20}")
    for d in DELAYS:
        exp = pdpso.Experiment(arm=arm, sampling=Sampling(rate=1 / PERIOD, delay=d))
        check = best_of(repeat, lambda d=d: margin_violation(PERIOD, d, kp, kd, ki, phase=45.0))
        box = best_of(repeat, lambda exp=exp: pdpso.tuning.default_bounds(exp, terms="pid"))
        print(f"{d:>6} {1e3 * check:>22.1f} {1e3 * box:>20.1f}")


def tune_time(arm: pdpso.Arm, delay: int, size: dict) -> dict:
    """The tune's wall time [s], the part spent in its margin checks [s], how many gain sets it
    simulated (those that kept the margins) and its best cost: the best of ``repeat`` runs."""
    exp = pdpso.Experiment(
        arm=arm, t_final=size["t_final"], sampling=Sampling(rate=1 / PERIOD, delay=delay)
    )
    cfg = pdpso.PSOConfig(n_particles=size["particles"], iterations=size["iterations"], seed=0)
    space = pdpso.SearchSpace(sharing="per_joint", terms="pid")
    runs = []
    for _ in range(size["repeat"]):
        spent = {"margins": 0.0, "simulated": 0}

        def timed(*args, spent=spent, **kwargs):
            start = time.perf_counter()
            short = margin_violation(*args, **kwargs)
            spent["margins"] += time.perf_counter() - start
            spent["simulated"] += int(np.sum(short == 0))
            return short

        tuner.margin_violation = timed
        try:
            start = time.perf_counter()
            result = pdpso.tune(exp, space=space, optimizer=cfg)
            runs.append({**spent, "wall": time.perf_counter() - start, "cost": result.cost})
        finally:
            tuner.margin_violation = margin_violation
    return min(runs, key=lambda run: run["wall"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the smallest run")
    args = parser.parse_args()
    size = QUICK if args.quick else FULL
    arm = pdpso.Arm.from_robot_data("ur5")
    margin_times(arm, size["repeat"])
    tune_time(arm, 1, QUICK)  # warm up (imports, first Pinocchio calls)
    short, long = (tune_time(arm, d, size) for d in (1, 100))
    p, i = size["particles"], size["iterations"]
    print(f"\nUR5 tune, 6 joints × 3 terms, {p} particles × {i} iterations:")
    print(f"{'':>22} {'delay 1':>10} {'delay 100':>10}")
    rows = (("wall time [s]", "wall", ".2f"), ("in the margins [s]", "margins", ".2f"))
    rows += (("gain sets simulated", "simulated", "d"), ("best cost", "cost", ".3g"))
    for label, key, form in rows:
        print(f"{label:>22} {short[key]:>10{form}} {long[key]:>10{form}}")
    ratio = long["wall"] / short["wall"]
    verdict = "met" if ratio <= 2 else "NOT met"
    print(f"ratio delay 100 / delay 1: {ratio:.2f} (target <= 2: {verdict})")


if __name__ == "__main__":
    main()
