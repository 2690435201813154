"""Robust tuning of UR5 spread over workers: local, 2 processes, a 2-worker Dask LocalCluster.

Run: ``python benchmarks/bench_scaleout.py`` (``--quick``: 10 particles × 4 scenarios × 2
iterations on the first 0.5 s of the task). It tunes UR5 on its default task (sampled control at
500 Hz, the URDF's effort limits and friction) over ``pdpso.Scenarios`` around it (payload up to
the rated 5 kg, link masses within 10 %): 50 particles × 20 scenarios × 3 iterations, the same
seed on every executor, every particle simulated (``Cost(gain_margin=None, phase_margin=None)``:
with the default margins, the gain sets short of them are not), and prints

- the search's wall time on each executor (``TuningResult.timings["search"]``), the speed-up
  over one process, and whether the best gains and cost are bit-identical to the local run's;
- the time of the same Pinocchio work alone: every ``rneaInParallel`` / ``abaInParallel`` call
  of the local run (counted by wrapping ``Arm.rnea_into`` / ``Arm.aba_into``), replayed with the
  same batch sizes and nothing in between;
- the per-chunk overhead of each executor: the wall time of mapping empty chunks (a round trip
  to a worker and back, no simulation), divided by the chunks.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np
from bench_robots import replay

import pdpso
from pdpso.model.arm import Arm
from pdpso.tuning.batch import Batch, run_chunk
from pdpso.tuning.executors import get_executor

FULL = dict(particles=50, scenarios=20, iterations=3)
QUICK = dict(particles=10, scenarios=4, iterations=2)
QUICK_T_FINAL = 0.5


def problem(quick: bool) -> tuple[pdpso.Experiment, pdpso.Scenarios, pdpso.PSOConfig]:
    size = QUICK if quick else FULL
    exp = pdpso.Experiment(arm=Arm.from_robot_data("ur5"))
    if quick:
        exp = exp.replace(t_final=QUICK_T_FINAL)
    scenarios = pdpso.Scenarios(exp, n=size["scenarios"], seed=0)
    pso = pdpso.PSOConfig(n_particles=size["particles"], iterations=size["iterations"], seed=0)
    return exp, scenarios, pso


def run(exp, scenarios, pso, executor) -> pdpso.TuningResult:
    # the comparison with nominal-tuned gains is left out: only the robust search is timed
    nominal = {"kp": np.full(exp.n, 1e4), "kd": np.full(exp.n, 200.0)}
    # without the gain and phase margins every particle is simulated: the work the benchmark names
    return pdpso.tune(
        exp,
        cost=pdpso.Cost(gain_margin=None, phase_margin=None),
        optimizer=pso,
        scenarios=scenarios,
        executor=executor,
        run=pdpso.RunOptions(nominal_gains=nominal),
    )


def counted(exp, scenarios, pso) -> tuple[pdpso.TuningResult, list[tuple]]:
    """The local run with every batched Pinocchio call recorded: (arm, kind, rows)."""
    calls: list[tuple] = []
    originals = Arm.rnea_into, Arm.aba_into

    def wrap(fn, kind):
        def call(arm, q, *rest):
            calls.append((arm, kind, q.shape[0]))
            fn(arm, q, *rest)

        return call

    Arm.rnea_into, Arm.aba_into = wrap(originals[0], "rnea"), wrap(originals[1], "aba")
    try:
        result = run(exp, scenarios, pso, "local")
    finally:
        Arm.rnea_into, Arm.aba_into = originals
    return result, calls


def chunk_overhead(executor, batch: Batch, chunks: int = 20, repeat: int = 3) -> float:
    """Seconds per chunk of a map over empty chunks (after a first map that ships ``batch``)."""
    executor.map(run_chunk, batch, [[] for _ in range(chunks)])
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        executor.map(run_chunk, batch, [[] for _ in range(chunks)])
        best = min(best, time.perf_counter() - start)
    return best / chunks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small problem (a smoke run)")
    args = parser.parse_args()
    exp, scenarios, pso = problem(args.quick)
    print(
        f"UR5 default task ({exp.t_final:g} s at {exp.rate:g} Hz), {pso.n_particles} particles x "
        f"{len(scenarios)} scenarios x {pso.iterations} iterations"
    )
    local, calls = counted(exp, scenarios, pso)
    kinds = Counter(kind for _, kind, _ in calls)
    floor = replay(calls)
    base = local.timings["search"]
    print(f"{'executor':>22} {'search [s]':>11} {'speed-up':>9} {'identical':>9}")
    print(f"{'local (1 process)':>22} {base:>11.2f} {1.0:>9.2f} {'-':>9}")
    from dask.distributed import Client, LocalCluster

    batch = Batch(tuple(scenarios.experiments()), pdpso.Cost())
    overheads = {}

    def measure(label: str, spec) -> None:
        with get_executor(spec, workers=2 if spec == "processes" else None) as ex:
            overheads[label] = chunk_overhead(ex, batch)
            result = run(exp, scenarios, pso, ex)
        same = (
            result.cost == local.cost
            and all(np.array_equal(result.gains[k], local.gains[k]) for k in local.gains)
            and np.array_equal(result.search.history.best, local.search.history.best)
        )
        wall = result.timings["search"]
        print(f"{label:>22} {wall:>11.2f} {base / wall:>9.2f} {same!s:>9}")

    measure("2 processes", "processes")
    # the cluster starts only now: its idle workers' event loops would slow the run above
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cluster:
        with Client(cluster) as client:
            measure("Dask LocalCluster x 2", client)
    print(
        f"Pinocchio's batched calls alone: {floor:.2f} s ({kinds['rnea']} RNEA, "
        f"{kinds['aba']} ABA calls); local search / Pinocchio = {base / floor:.2f}"
    )
    for label, seconds in overheads.items():
        print(f"per-chunk overhead, {label}: {seconds * 1e3:.2f} ms")
    print(f"best cost {local.cost:.6g}, {local.early_stopped} runs stopped early")


if __name__ == "__main__":
    main()
