"""Optimisers side by side at equal evaluation budgets: test functions and tuning problems.

Run: ``python benchmarks/bench_optimisers.py`` (needs the ``bench`` extra for pyswarms;
``--quick`` for a small smoke run; ``--part functions`` or ``--part tuning`` for one half;
``--workers`` processes, default 2). It prints the tables of the guide's "Choosing an optimiser"
section and writes every run's numbers to ``--out`` (JSON).

Methods, each with the same budget of objective evaluations:

- ``pso-paper``: ``PSOConfig.paper()`` (50 particles, c1 1.5, c2 0.75, inertia 0.9 → 0.4,
  velocities flipped at a wall) — the paper's settings;
- ``pso``: ``PSOConfig()``, pdpso's defaults (the same, with the position mirrored at a wall and
  the velocity kept);
- ``pso-constriction``: ``PSOConfig.constriction()`` (Clerc–Kennedy, 50 particles);
- ``pyswarms``: pyswarms' ``GlobalBestPSO`` with its usual c1 0.5, c2 0.3, w 0.9 (its own
  operators, step by step, through pdpso's optimiser interface; pyswarms draws from numpy's
  global generator, seeded per run);
- ``cmaes``: CMA-ES, default population 4 + ⌊3 ln D⌋, no restarts;
- ``ipop-cmaes``: the same with up to 9 IPOP restarts (``minimize``'s default);
- ``de``: differential evolution, scipy's best1bin defaults (15·D members).

Test functions: shifted Sphere, Rosenbrock, Rastrigin and Ackley in 2, 10 and 30 dimensions,
each seed with its own shift, the optimum at 60–90 % of the way from the box's centre to a wall
on every axis (near the walls, where wall rules matter); success = best cost <= 1e-4 (every
minimum is 0). Tuning problems (``pdpso.tune``): the paper's (shared Kp, Kd, continuous
control); the paper's arm per joint with a 100 N·m torque limit; UR5 per joint on its default
task (500 Hz sampled control, its limits, the default margins) with a tenth of the budget; 3
seeds each, every method but the constricted swarm. For each: the median and 10th/90th
percentile of the best cost at 10 %, 30 % and 100 % of the budget, the cost after the
exact-gradient polish (``tune(polish=True)``) of the 100 % run and of a separate 10 % run, with
the simulations the polish took, and the search's wall time. pyswarms writes its ``report.log``
into the working folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

FRACTIONS = (0.1, 0.3, 1.0)
BUDGET = 15_000  # the paper's 50 × 300
SUCCESS = 1e-4
DIMENSIONS = (2, 10, 30)
FUNCTIONS = {  # name: (half-width of the box, centred on 0)
    "sphere": 5.12,
    "rosenbrock": 5.0,
    "rastrigin": 5.12,
    "ackley": 32.768,
}
METHODS = ("pso-paper", "pso", "pso-constriction", "pyswarms", "cmaes", "ipop-cmaes", "de")
#: the tuning problems' methods (the constricted swarm only on the test functions, for time)
TUNING_METHODS = ("pso-paper", "pso", "pyswarms", "cmaes", "ipop-cmaes", "de")
TUNING = ("paper", "paper-per-joint-limited", "ur5-per-joint")
TUNING_BUDGET = {"paper": BUDGET, "paper-per-joint-limited": BUDGET, "ur5-per-joint": 1_500}
TORQUE_LIMIT = 100.0  # N·m, the limited paper-arm problem
PENALTY = 1e3  # pdpso.tuning.cost.PENALTY: every feasible cost is below it


# --- the test functions ---------------------------------------------------------------------


def test_function(name: str, z: np.ndarray) -> np.ndarray:
    """The unshifted function at z (P, D); minimum 0 at z = 0."""
    d = z.shape[1]
    if name == "sphere":
        return (z**2).sum(axis=1)
    if name == "rosenbrock":
        y = z + 1.0  # its minimum is at y = 1
        return (100.0 * (y[:, 1:] - y[:, :-1] ** 2) ** 2 + (1.0 - y[:, :-1]) ** 2).sum(axis=1)
    if name == "rastrigin":
        return 10.0 * d + (z**2 - 10.0 * np.cos(2.0 * np.pi * z)).sum(axis=1)
    if name == "ackley":
        a = -20.0 * np.exp(-0.2 * np.sqrt((z**2).mean(axis=1)))
        return a - np.exp(np.cos(2.0 * np.pi * z).mean(axis=1)) + 20.0 + math.e
    raise ValueError(name)


class Shifted:
    """f(x − s), the optimum s drawn per seed at 60–90 % of the way to a wall on every axis."""

    def __init__(self, name: str, d: int, seed: int) -> None:
        half = FUNCTIONS[name]
        rng = np.random.default_rng(10_000 + seed)
        self.name = name
        self.shift = rng.choice([-1.0, 1.0], d) * rng.uniform(0.6, 0.9, d) * half
        self.bounds = [(-half, half)] * d

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return test_function(self.name, np.asarray(x) - self.shift)


# --- pyswarms through pdpso's optimiser interface -------------------------------------------


@dataclasses.dataclass(frozen=True)
class PyswarmsConfig:
    """pyswarms' GlobalBestPSO (its operators, one iteration per ask/tell) as a pdpso optimiser."""

    method: ClassVar[str] = "pyswarms"
    n_particles: int = 50
    c1: float = 0.5
    c2: float = 0.3
    w: float = 0.9
    iterations: int | None = None
    max_evaluations: int | None = BUDGET
    time_limit: float | None = None
    stall_iterations: int | None = None
    ftol: float = 0.0
    seed: int | None = 0
    record_positions: bool = False

    def to_dict(self, *, stopping: bool = True) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def start(self, lo, hi, rng):
        return _Pyswarms(self, lo, hi)

    def restore(self, lo, hi, rng, arrays, meta, path):
        raise NotImplementedError("the benchmark's pyswarms adapter is not resumable")


class _Pyswarms:
    def __init__(self, cfg: PyswarmsConfig, lo: np.ndarray, hi: np.ndarray) -> None:
        import pyswarms

        np.random.seed(cfg.seed)  # noqa: NPY002 - pyswarms draws from numpy's global generator
        self.opt = pyswarms.single.GlobalBestPSO(
            n_particles=cfg.n_particles,
            dimensions=len(lo),
            options={"c1": cfg.c1, "c2": cfg.c2, "w": cfg.w},
            bounds=(lo, hi),
        )
        self.lo, self.hi = lo, hi
        self.swarm = self.opt.swarm
        self.swarm.pbest_cost = np.full(cfg.n_particles, np.inf)
        self.opt.bh.memory = self.swarm.position
        self.opt.vh.memory = self.swarm.position
        self.first = True

    def size(self) -> int:
        return len(self.swarm.position)

    def ask(self):
        from pyswarms.backend.operators import compute_position, compute_velocity

        if not self.first:  # GlobalBestPSO.optimize's update, after the previous evaluation
            self.swarm.velocity = compute_velocity(
                self.swarm, self.opt.velocity_clamp, self.opt.vh, self.opt.bounds
            )
            self.swarm.position = compute_position(self.swarm, self.opt.bounds, self.opt.bh)
        self.first = False
        x = np.clip(self.swarm.position, self.lo, self.hi)
        return x, np.full(len(x), np.inf)

    def tell(self, x, costs):
        from pyswarms.backend.operators import compute_pbest

        self.swarm.current_cost = np.asarray(costs, dtype=float)
        self.swarm.pbest_pos, self.swarm.pbest_cost = compute_pbest(self.swarm)
        self.swarm.best_pos, self.swarm.best_cost = self.opt.top.compute_gbest(self.swarm)

    def best(self):
        i = int(np.argmin(self.swarm.pbest_cost))
        return np.clip(self.swarm.pbest_pos[i], self.lo, self.hi), float(self.swarm.pbest_cost[i])

    def kept_costs(self):
        return self.swarm.pbest_cost

    def converged(self) -> bool:
        return False

    def state(self):
        return {}, {}


def optimiser(method: str, budget: int, seed: int, d: int):
    """The settings of ``method`` for a budget of ``budget`` evaluations."""
    import pdpso

    iterations = max(budget // 50, 1)
    if method == "pso-paper":
        return pdpso.PSOConfig.paper(iterations=iterations, seed=seed)
    if method == "pso":
        return pdpso.PSOConfig(iterations=iterations, seed=seed)
    if method == "pso-constriction":
        return pdpso.PSOConfig.constriction(iterations=iterations, seed=seed)
    if method == "pyswarms":
        return PyswarmsConfig(max_evaluations=budget, seed=seed)
    if method == "cmaes":
        return pdpso.CMAESConfig(max_evaluations=budget, seed=seed)
    if method == "ipop-cmaes":
        return pdpso.CMAESConfig(restarts=9, max_evaluations=budget, seed=seed)
    if method == "de":
        return pdpso.DEConfig(max_evaluations=budget, seed=seed)
    raise ValueError(method)


class Trace:
    """The best cost after each iteration, by evaluations spent (a minimize/tune callback)."""

    def __init__(self) -> None:
        self.points: list[tuple[int, float]] = []

    def __call__(self, info) -> None:
        self.points.append((info.n_evaluations, info.best_cost))

    def at(self, evaluations: float) -> float:
        best = math.inf
        for n, cost in self.points:
            if n <= evaluations * (1 + 1e-12):
                best = cost
        return best


# --- one run --------------------------------------------------------------------------------


def run_function(job: tuple[str, int, int, str, int]) -> dict[str, Any]:
    import pdpso

    name, d, seed, method, budget = job
    f = Shifted(name, d, seed)
    trace = Trace()
    started = time.perf_counter()
    found = pdpso.minimize(f, f.bounds, optimiser(method, budget, seed, d), callback=trace)
    return {
        "kind": "function",
        "problem": f"{name}-{d}",
        "seed": seed,
        "method": method,
        "budget": budget,
        "best": {str(q): trace.at(q * budget) for q in FRACTIONS},
        "evaluations": found.n_evaluations,
        "wall": time.perf_counter() - started,
    }


def tuning_problem(name: str, quick: bool):
    """(experiment, search space) of a tuning problem."""
    import pdpso
    from pdpso import paper

    if name.startswith("paper"):
        exp = paper.tuning_experiment()
        if quick:
            exp = exp.replace(t_final=1.0)
        if name == "paper":
            return exp, pdpso.SearchSpace(paper.TUNING_BOUNDS, sharing="shared")
        limited = exp.replace(torque_limit=TORQUE_LIMIT)
        return limited, pdpso.SearchSpace(paper.TUNING_BOUNDS, sharing="per_joint")
    exp = pdpso.Experiment(arm=pdpso.Arm.from_robot_data("ur5"))
    if quick:
        exp = exp.replace(t_final=0.5)
    return exp, pdpso.SearchSpace()


def run_tuning(job: tuple[str, int, str, int, bool, bool]) -> dict[str, Any]:
    import pdpso

    name, seed, method, budget, quick, polish = job
    exp, space = tuning_problem(name, quick)
    d = 2 if name == "paper" else 2 * exp.n
    out: dict[str, Any] = {
        "kind": "tuning",
        "problem": name,
        "seed": seed,
        "method": method,
        "budget": budget,
    }
    trace = Trace()
    started = time.perf_counter()
    result = pdpso.tune(
        exp,
        space,
        optimizer=optimiser(method, budget, seed, d),
        polish=polish,
        run=pdpso.RunOptions(callback=trace),
    )
    out["wall"] = result.timings["search"]
    out["best"] = {str(q): trace.at(q * budget) for q in FRACTIONS}
    out["evaluations"] = result.search.n_evaluations
    if polish:
        out["polish_1.0"] = _polished(result)
        short = pdpso.tune(
            exp, space, optimizer=optimiser(method, max(budget // 10, 50), seed, d), polish=True
        )
        out["polish_0.1"] = _polished(short)
    out["total_wall"] = time.perf_counter() - started
    return out


def _polished(result) -> dict[str, Any]:
    report = result.polish
    return {
        "before": report.cost_before,
        "after": report.cost_after,
        "accepted": report.accepted,
        "simulations": report.simulations,
        "search_simulations": result.search.n_evaluations,
        "method": report.method,
        "wall": report.wall_time,
    }


# --- tables ---------------------------------------------------------------------------------


def spread(values: list[float]) -> str:
    a = np.array(values, dtype=float)
    if not np.isfinite(a).any():
        return "inf"
    p10, p50, p90 = np.nanpercentile(np.where(np.isfinite(a), a, np.nan), [10, 50, 90])
    if not np.isfinite(a).all():
        p90 = math.inf
    return f"{p50:.3g} ({p10:.2g}–{p90:.2g})"


def function_tables(rows: list[dict[str, Any]], methods: tuple[str, ...]) -> str:
    problems = sorted(
        {r["problem"] for r in rows}, key=lambda p: (p.split("-")[0], int(p.split("-")[1]))
    )
    lines = ["| problem | " + " | ".join(methods) + " |", "|---" * (len(methods) + 1) + "|"]
    for p in problems:
        cells = [
            spread([r["best"]["1.0"] for r in rows if r["problem"] == p and r["method"] == m])
            for m in methods
        ]
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("| successes (best <= 1e-4) at | " + " | ".join(methods) + " |")
    lines.append("|---" * (len(methods) + 1) + "|")
    for q in FRACTIONS:
        counts = []
        for m in methods:
            mine = [r for r in rows if r["method"] == m]
            counts.append(f"{sum(r['best'][str(q)] <= SUCCESS for r in mine)} / {len(mine)}")
        lines.append(f"| {q:.0%} of the budget | " + " | ".join(counts) + " |")
    return "\n".join(lines)


def excess(values: list[float], best: float) -> str:
    """Median (10th–90th percentile) of (cost − best) / best; ≥ 1000 (the penalty) is infeasible."""
    a = np.array(values, dtype=float)
    a = np.where(a >= PENALTY, np.inf, (a - best) / best)
    p10, p50, p90 = np.percentile(a, [10, 50, 90], method="nearest")

    def show(x: float) -> str:
        return "infeasible" if not np.isfinite(x) else "0" if x == 0 else f"{x:.1e}"

    return f"{show(p50)} ({show(p10)} – {show(p90)})"


def tuning_tables(rows: list[dict[str, Any]], methods: tuple[str, ...]) -> str:
    lines = [
        "| problem (best cost found) | method | 10 % | 30 % | 100 % | 10 % + polish "
        "| 100 % + polish | search [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in TUNING:
        mine_all = [r for r in rows if r["problem"] == p]
        if not mine_all:
            continue
        seen = [r["best"][str(q)] for r in mine_all for q in FRACTIONS]
        seen += [r[k]["after"] for r in mine_all for k in ("polish_0.1", "polish_1.0") if k in r]
        best = min(seen)
        for m in methods:
            mine = [r for r in mine_all if r["method"] == m]
            if not mine:
                continue
            cells = [excess([r["best"][str(q)] for r in mine], best) for q in FRACTIONS]
            for q in ("0.1", "1.0"):
                key = f"polish_{q}"
                if all(key in r for r in mine):
                    sims = int(np.median([r[key]["simulations"] for r in mine]))
                    cells.append(f"{excess([r[key]['after'] for r in mine], best)} +{sims}")
                else:
                    cells.append("–")
            wall = np.median([r["wall"] for r in mine])
            lines.append(f"| {p} ({best:.8g}) | {m} | " + " | ".join(cells) + f" | {wall:.1f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a small smoke run")
    parser.add_argument("--part", choices=("functions", "tuning", "all"), default="all")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per test function (20)")
    parser.add_argument("--tuning-seeds", type=int, default=None, help="seeds per tuning problem")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-polish", action="store_true", help="skip the polish runs")
    parser.add_argument("--out", type=Path, default=Path("bench_optimisers.json"))
    parser.add_argument("--tables", type=Path, help="print the tables of a saved --out file")
    args = parser.parse_args()
    if args.tables is not None:
        rows = json.loads(args.tables.read_text())["rows"]
        functions = [r for r in rows if r["kind"] == "function"]
        tuning = [r for r in rows if r["kind"] == "tuning"]
        if functions:
            print(function_tables(functions, METHODS))
        if tuning:
            print(tuning_tables(tuning, TUNING_METHODS))
        return
    if args.out.exists():
        sys.exit(f"{args.out} exists; give another --out or remove it")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    seeds = args.seeds if args.seeds is not None else (2 if args.quick else 20)
    tuning_seeds = args.tuning_seeds if args.tuning_seeds is not None else (1 if args.quick else 3)
    budget = 1_500 if args.quick else BUDGET
    rows: list[dict[str, Any]] = []
    pool = ProcessPoolExecutor(args.workers, mp_context=get_context("spawn"))
    with pool:
        if args.part in ("functions", "all"):
            dims = (2, 10) if args.quick else DIMENSIONS
            jobs = [
                (name, d, seed, method, budget)
                for name in FUNCTIONS
                for d in dims
                for seed in range(seeds)
                for method in METHODS
            ]
            started = time.perf_counter()
            rows += list(pool.map(run_function, jobs, chunksize=4))
            print(f"test functions: {len(jobs)} runs in {time.perf_counter() - started:.0f} s")
            print(function_tables([r for r in rows if r["kind"] == "function"], METHODS))
        if args.part in ("tuning", "all"):
            jobs = []
            for name in TUNING:
                b = TUNING_BUDGET[name] // (10 if args.quick else 1)
                for seed in range(tuning_seeds):
                    for method in TUNING_METHODS:
                        jobs.append((name, seed, method, b, args.quick, not args.no_polish))
            started = time.perf_counter()
            # the longest jobs first, so that the two workers finish together
            jobs.sort(key=lambda job: TUNING.index(job[0]) != 1)
            rows += list(pool.map(run_tuning, jobs))
            print(f"tuning problems: {len(jobs)} runs in {time.perf_counter() - started:.0f} s")
            print(tuning_tables([r for r in rows if r["kind"] == "tuning"], TUNING_METHODS))
    text = json.dumps({"budget": budget, "rows": rows}, indent=1, default=float)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(text)
    tmp.replace(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main()
