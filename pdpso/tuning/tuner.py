"""Gain tuning: :func:`tune` searches computed-torque gains over batched closed-loop simulations.

An optimiser (the paper's particle swarm by default, CMA-ES or differential evolution) proposes a
population of points of a :class:`~pdpso.tuning.space.SearchSpace` per iteration; each point is a
gain set, and the whole population is one batched :func:`pdpso.simulate` of the experiment (or of
every scenario's plant) keeping running costs only, scored by a :class:`~pdpso.tuning.cost.Cost`.
Every cost only grows as a simulation advances, so a candidate whose partial cost already reaches
its threshold is stopped early without changing the search. Optionally an exact-gradient polish
(:mod:`pdpso.tuning.polish`) refines the best gains.

A checkpoint of a tuning run records the whole problem (:func:`tuning_problem`, format
:data:`TUNING_FORMAT`), so resuming it under another experiment, search space, cost or optimiser
is refused, and so is a checkpoint of an earlier format; Ctrl-C raises
:class:`~pdpso.exceptions.TuningInterrupted` with the best gains found so far.
"""

from __future__ import annotations

import dataclasses
import re
import time
from pathlib import Path
from typing import Any

import numpy as np

from pdpso.checks import flag, jsonable, strict_keywords
from pdpso.exceptions import ConfigError, SearchInterrupted, TuningInterrupted
from pdpso.optimizers import METHODS, Optimizer, PSOConfig, SearchResult, minimize
from pdpso.optimizers.checkpoint import problem_fingerprint
from pdpso.optimizers.driver import resolve
from pdpso.sim.controllers import ComputedTorque
from pdpso.sim.experiment import Experiment, setting_hints
from pdpso.sim.simulator import simulate
from pdpso.tuning import batch as batches
from pdpso.tuning.batch import Batch, RobustReport
from pdpso.tuning.cost import PENALTY, Cost
from pdpso.tuning.executors import get_executor
from pdpso.tuning.margins import margin_violation
from pdpso.tuning.polish import refine
from pdpso.tuning.result import TuningResult, versions
from pdpso.tuning.run import RunOptions
from pdpso.tuning.scenarios import Scenarios
from pdpso.tuning.sensitivity import check_supported, cost_gradient
from pdpso.tuning.space import GAIN_NAMES, GainLayout, SearchSpace

Array = np.ndarray
#: the layout of the problem a tuning checkpoint records (1: before it recorded a format, with
#: flat search settings and PSO's settings under ``"pso"``)
TUNING_FORMAT = "pdpso.tuning.problem/2"


def _hints() -> dict[str, str]:
    """Where a setting given to :func:`tune` as a keyword belongs: the experiment or one of
    tune's value objects."""
    hints = setting_hints()
    for cls, call in (
        (SearchSpace, "tune(experiment, pdpso.SearchSpace({}=...))"),
        (Cost, "tune(experiment, cost=pdpso.Cost({}=...))"),
        (RunOptions, "tune(experiment, run=pdpso.RunOptions({}=...))"),
    ):
        for f in dataclasses.fields(cls):
            hints[f.name] = f"{f.name} is a field of pdpso.{cls.__name__}: " + call.format(f.name)
    return hints


@strict_keywords(hints=_hints())
def tune(
    experiment: Experiment,
    space: SearchSpace | None = None,
    cost: Cost | None = None,
    optimizer: str | Optimizer | None = None,
    *,
    scenarios: Scenarios | None = None,
    executor: Any = "local",
    polish: bool = False,
    run: RunOptions | None = None,
) -> TuningResult:
    """Tune computed-torque gains by PSO (or another optimiser) over closed-loop simulations.

    Every point the optimiser proposes is one gain set; each iteration simulates all of them in
    one batch of ``experiment`` (its arm is the controller's model; its plant, loads, torque
    limit and control rate are what the gains meet) and scores them by ``cost``.

    Args:
        experiment: the experiment to tune on.
        space: what is searched: the box (gains or natural coordinates), shared or per-joint
            gains, PD or PID. None: ``SearchSpace()``, whose box is
            :func:`~pdpso.tuning.space.default_bounds` of the experiment and the cost's gain
            margin.
        cost: what a gain set costs: the criterion, the effort weight, the limits and margins
            as constraints, and how scenario costs combine. None: ``Cost()`` (Σ_j RMS_j, the
            paper's eqs. (17)–(18), with the limits, a 6 dB gain margin and a 45° phase margin).
        optimizer: the global search: a :class:`~pdpso.PSOConfig`, :class:`~pdpso.CMAESConfig`
            or :class:`~pdpso.DEConfig` (or a user's :class:`~pdpso.optimizers.base.Optimizer`),
            or a method name (``"pso"``, ``"cmaes"``, ``"de"``: their defaults). None:
            ``PSOConfig()`` (50 particles × 300 iterations, c1 = 1.5, c2 = 0.75, inertia
            0.9 → 0.4, positions mirrored at a wall), the same search the command line's swarm
            options change fields of; the paper's reproduction runs ``PSOConfig.paper()``.
        scenarios: tune for robustness: every gain set runs on each of the scenarios' perturbed
            plants (the controller keeping the nominal model) in one batch of P × S items, its
            cost the cost's ``aggregate`` of its S costs; :attr:`TuningResult.robust` compares
            the best gains with nominal-tuned ones scenario by scenario. The scenarios must be
            built around ``experiment``. None: tune on ``experiment`` alone.
        executor: where the batch's chunks run: ``"local"`` (this process), ``"processes"``
            (one worker process per core), a :class:`pdpso.tuning.executors.Executor` (e.g.
            ``ProcessExecutor(workers=4)``, left open: it is the caller's), a
            ``dask.distributed.Client`` or a scheduler address (``"tcp://host:8786"``). The
            results do not depend on it.
        polish: after the global search, refine its best gains by a bounded quasi-Newton method
            with an exact gradient (:mod:`pdpso.tuning.polish`); the polished gains are kept
            only if they cost less (:attr:`TuningResult.polish`). Not with ``scenarios``.
        run: how the run is carried out and reported: checkpoints, resume, progress bar,
            callback, early stopping, the nominal gains of the robust report. None:
            ``RunOptions()``.

    Returns:
        A :class:`~pdpso.tuning.result.TuningResult`; its ``simulation`` is the best gains' run
        on the same experiment, so its cost is the search's.

    Raises:
        ConfigError: a bad argument, or a ``run.resume`` checkpoint that is missing, damaged, of
            an earlier format or of another problem (a
            :class:`~pdpso.exceptions.CheckpointError` naming the file and, for another problem,
            the first field that differs, with both values).
        MemoryCapError: a batch of the whole population, or the best gains' recorded run,
            would exceed the memory cap (:mod:`pdpso.memory`); refused before the search,
            naming the setting (``n_particles``, ``population_size``, ``dt``, ...).
        TuningInterrupted: Ctrl-C (a KeyboardInterrupt) during the search or the final
            simulation; it carries the best gains so far (None if no iteration completed),
            their cost, the completed iterations and the checkpoint written, if any.
    """
    if not isinstance(experiment, Experiment):
        raise ConfigError("experiment", "a pdpso.Experiment", type(experiment).__name__)
    exp = experiment
    space = _given("space", space, SearchSpace)
    cost = _given("cost", cost, Cost)
    run = _given("run", run, RunOptions)
    search = _search_settings(optimizer)
    polish = flag("polish", polish)
    if polish and scenarios is not None:
        raise ConfigError("polish", "False with scenarios (the polish is for one experiment)", True)
    if polish:
        check_supported(exp, cost.criterion)  # before the search, not after it
    margin, phase = cost.margins(exp)
    space = space.resolve(exp, margin)
    layout = space.layout(exp.n)
    box = space.box(exp.n)
    if scenarios is not None:
        if not isinstance(scenarios, Scenarios):
            raise ConfigError("scenarios", "a pdpso.Scenarios (or None)", type(scenarios).__name__)
        if scenarios.experiment.fingerprint() != exp.fingerprint():
            raise ConfigError(
                "scenarios", "scenarios built around the experiment tuned on", "another experiment"
            )
    problem = tuning_problem(exp, space, cost, search, scenarios, run.early_stopping)
    batch = Batch((exp,) if scenarios is None else tuple(scenarios.experiments()), cost)
    batches.check_memory(batch, search, len(box))
    combine = cost.combine
    counts = _Counts()
    n_scenarios = len(batch.experiments)

    started = time.perf_counter()
    with get_executor(executor) as ex:

        def evaluate(x: Array, pbest: Array | None = None) -> Array:
            gains = layout.split(x)
            out = np.empty(x.shape[0])
            simulated = np.ones(x.shape[0], bool)
            penalty = _margin_penalty(exp, margin, phase, gains)
            if penalty is not None:
                simulated = penalty == 0
                out[~simulated] = penalty[~simulated]
            if not simulated.any():
                return out
            limits = None
            if run.early_stopping and pbest is not None:
                limits = combine.scenario_threshold(pbest[simulated], n_scenarios)
            chosen = {k: v[simulated] for k, v in gains.items()}
            costs, stopped = batches.evaluate(ex, batch, chosen, limits)
            counts.early_stopped += stopped
            out[simulated] = combine(costs)
            return out

        try:
            found = minimize(
                evaluate,
                box,
                search,
                callback=run.callback,
                checkpoint=run.checkpoint,
                checkpoint_every=run.checkpoint_every,
                resume=run.resume,
                progress=run.progress,
                thresholds=run.early_stopping,
                problem=problem,
                user_state=counts,
            )
        except SearchInterrupted as e:
            raise _interrupted(layout, e.result, e.checkpoint) from e
        search_time = time.perf_counter() - started
        position, best_cost, polished = found.position, float(found.cost), None
        if polish:
            try:
                position, best_cost, polished = refine(
                    lambda g: cost_gradient(
                        exp,
                        g["kp"],
                        g["kd"],
                        g["ki"],
                        criterion=cost.criterion,
                        effort_weight=cost.effort_weight,
                    ),
                    evaluate,
                    layout,
                    box,
                    found.position,
                    float(found.cost),
                    period=exp.control_period if exp.rate is not None else None,
                    delay=exp.sampling.delay,
                    margin=margin,
                    phase=phase,
                    search_simulations=found.n_evaluations,
                )
            except KeyboardInterrupt as e:  # the search is complete: keep its answer
                raise _interrupted(layout, found, run.checkpoint_path) from e
        best = layout.gains(position)
        started = time.perf_counter()
        try:
            final = simulate(
                exp,
                ComputedTorque(best["kp"], best["kd"], best["ki"]),
                integrals=cost.integrals,
                progress=run.progress,
            )
            report = None
            if scenarios is not None:
                nominal = run.nominal(exp.n)
                if nominal is None:
                    quiet = RunOptions(progress=run.progress, early_stopping=run.early_stopping)
                    nominal = tune(exp, space, cost, search, executor=ex, run=quiet).gains
                report = _robust_report(scenarios, cost, best, nominal, ex, batch, exp)
        except KeyboardInterrupt as e:
            # The search is complete (and its last checkpoint written): keep its answer.
            raise _interrupted(layout, found, run.checkpoint_path) from e
    final.info["gains"] = {k: v.tolist() for k, v in best.items()}
    config = {
        "experiment": exp.to_dict(),
        "space": space.to_dict(),
        "search_space": layout.labels(),
        "cost": cost.to_dict(),
        "optimizer": {"method": search.method, "settings": search.to_dict()},
        "scenarios": None if scenarios is None else scenarios.to_dict(),
        "executor": executor if isinstance(executor, str) else type(executor).__name__,
        "polish": polish,
        "run": run.to_dict(),
        "solver": exp.solver_used(),
        "final_cost": float(cost.of(final)[0]),
        "problem_fingerprint": problem_fingerprint(problem),
    }
    return TuningResult(
        gains=best,
        cost=best_cost,
        search=found,
        simulation=final,
        experiment=exp,
        config=jsonable(config),
        versions=versions(),
        timings={
            "search": search_time,
            "final_simulation": time.perf_counter() - started,
            "per_iteration": search_time / max(found.n_iterations, 1),
        },
        early_stopped=counts.early_stopped,
        robust=report,
        polish=polished,
    )


class _Counts:
    """The tuning run's own counters: a :class:`~pdpso.optimizers.base.UserState`, so that a
    checkpoint carries them and a resumed run counts the whole run.

    Attributes:
        early_stopped: simulations stopped early because they could not win.
    """

    def __init__(self) -> None:
        self.early_stopped = 0

    def state(self) -> dict[str, Any]:
        return {"early_stopped": self.early_stopped}

    def restore(self, state: dict[str, Any]) -> None:
        value = state["early_stopped"]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"early_stopped is {value!r}, expected an integer >= 0")
        self.early_stopped = value


def tuning_problem(
    experiment: Experiment,
    space: SearchSpace,
    cost: Cost,
    search: Optimizer,
    scenarios: Scenarios | None,
    early_stopping: bool,
) -> dict[str, Any]:
    """The description of a tuning problem that its checkpoints record (JSON-ready).

    Everything that decides what a gain set costs, or where the search goes, is in it; the
    optimiser's stopping fields are not (a resumed run may change them), nor are the progress
    bar or the checkpoint's path. A reference or load given as a bare callable is described by
    its ``repr`` without memory addresses (pdpso cannot look inside it), so it is compared by
    name.

    Args:
        experiment: the experiment tuned on; its :meth:`~pdpso.sim.experiment.Experiment.to_dict`.
        space: the search space, resolved (:meth:`SearchSpace.resolve`).
        cost: the cost.
        search: the optimiser's settings.
        scenarios: the scenarios, or None.
        early_stopping: whether simulations that cannot win are stopped early.

    Returns:
        ``{"format", "experiment", "space", "search_space", "cost", "optimizer",
        "scenarios", "early_stopping"}``: the value objects' dicts, the box's coordinate labels
        and ``{"method", "settings"}`` for the optimiser.
    """
    return jsonable(
        {
            "format": TUNING_FORMAT,
            "experiment": _without_addresses(experiment.to_dict()),
            "space": space.to_dict(),
            "search_space": space.layout(experiment.n).labels(),
            "cost": cost.to_dict(),
            "optimizer": {"method": search.method, "settings": search.to_dict(stopping=False)},
            "scenarios": None if scenarios is None else scenarios.to_dict(),
            "early_stopping": early_stopping,
        }
    )


def _given(name: str, value: Any, kind: type) -> Any:
    """``value`` if it is a ``kind`` (its defaults if None), else a ConfigError naming ``name``."""
    if value is None:
        return kind()
    if not isinstance(value, kind):
        raise ConfigError(name, f"a pdpso.{kind.__name__} (or None)", type(value).__name__)
    return value


def _search_settings(optimizer: Any) -> Optimizer:
    """The optimiser settings ``tune(optimizer=)`` asks for."""
    if optimizer is None or (isinstance(optimizer, str) and optimizer == "pso"):
        return PSOConfig()
    if isinstance(optimizer, str):
        if optimizer not in METHODS:
            raise ConfigError(
                "optimizer", "one of " + ", ".join(map(repr, METHODS)) + " or settings", optimizer
            )
        return resolve(optimizer, None, name="optimizer")
    return resolve(None, optimizer, name="optimizer")


def _margin_penalty(
    exp: Experiment, margin: float | None, phase: float | None, gains: dict[str, Array]
) -> Array | None:
    """The cost (P,) of gain sets short of the sampled loop's gain or phase margin
    (:data:`PENALTY` · (1 + shortfall); 0 where they keep both), None without margins."""
    if margin is None and phase is None:
        return None
    short = margin_violation(
        exp.control_period,
        exp.sampling.delay,
        **gains,
        margin=1.0 if margin is None else margin,
        phase=phase,
    )
    return np.where(short > 0, PENALTY * (1.0 + short), 0.0)


def _robust_report(
    scenarios: Scenarios,
    cost: Cost,
    best: dict[str, Array],
    nominal: dict[str, Array],
    ex: Any,
    batch: Batch,
    exp: Experiment,
) -> RobustReport:
    """The best gains beside the nominal-tuned ones, on every scenario (no early stopping),
    each cost priced as the search priced it: a gain set short of a margin costs its penalty
    on every scenario, as it did unsimulated in the search (the margins are the nominal
    loop's)."""
    both = {k: np.stack([best[k], nominal[k]]) for k in GAIN_NAMES}
    costs, _ = batches.evaluate(ex, batch, both)
    penalty = _margin_penalty(exp, *cost.margins(exp), both)
    if penalty is not None:
        costs = np.where(penalty[:, None] > 0, penalty[:, None], costs)
    return RobustReport(
        scenarios=scenarios.samples,
        aggregate=cost.combine,
        gains={k: v.copy() for k, v in best.items()},
        costs=costs[0],
        nominal_gains=nominal,
        nominal_costs=costs[1],
    )


_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")


def _without_addresses(d: Any) -> Any:
    """A callable's recorded ``repr`` without ``at 0x…``, which changes from run to run."""
    if isinstance(d, dict):
        if d.get("kind") == "callable" and isinstance(d.get("repr"), str):
            return {**d, "repr": _ADDRESS.sub("", d["repr"])}
        return {k: _without_addresses(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_without_addresses(v) for v in d]
    return d


def _interrupted(
    layout: GainLayout, found: SearchResult | None, checkpoint: Path | None
) -> TuningInterrupted:
    if found is None:
        return TuningInterrupted(None, float("inf"), 0, checkpoint)
    gains = {k: v.tolist() for k, v in layout.gains(found.position).items()}
    return TuningInterrupted(gains, float(found.cost), found.n_iterations, checkpoint)
