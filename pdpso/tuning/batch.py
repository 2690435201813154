"""Costs of gain sets over several experiments at once: every tuning evaluation's batch.

A tuning evaluation is a batch of P gain sets × S experiments (the nominal one alone, or the
perturbed plants of a :class:`~pdpso.tuning.scenarios.Scenarios`). :func:`evaluate` splits it
into chunks, runs them where an :class:`~pdpso.tuning.executors.Executor` says (in this process,
in worker processes, on a Dask cluster) and returns the (P, S) costs, which
:attr:`Cost.combine <pdpso.tuning.cost.Cost.combine>` reduces to one cost per gain set.

Every chunk is a set of (scenario, particles) pieces; a piece is one batched
:func:`pdpso.simulate` of that scenario's experiment over those particles' gains. A batch item's
numbers do not depend on the items beside it (each has its own step size), and an item's
early-stopping threshold depends only on its own particle's personal best (see
:meth:`~pdpso.tuning.cost.Aggregate.scenario_threshold`), so the costs are bit-identical
whatever the executor and the chunking.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pdpso.checks import strict_keywords
from pdpso.optimizers import DEConfig, PSOConfig
from pdpso.sim.controllers import ComputedTorque
from pdpso.sim.costs import EarlyStop
from pdpso.sim.experiment import Experiment
from pdpso.sim.simulator import simulate
from pdpso.sim.sizes import check_memory as check_simulation
from pdpso.tuning.cost import AGGREGATES, Aggregate, Cost

Array = np.ndarray


@dataclass(frozen=True)
class Batch:
    """What every chunk of an evaluation shares (sent to each worker once).

    Attributes:
        experiments: the S experiments (the nominal one, or a scenario set's).
        cost: the cost of one run.
    """

    experiments: tuple[Experiment, ...]
    cost: Cost


@dataclass(frozen=True)
class Piece:
    """Particles ``rows`` on scenario ``scenario``: their gains (p, n) and thresholds (p,)."""

    scenario: int
    rows: Array
    kp: Array
    kd: Array
    ki: Array
    thresholds: Array | None


@dataclass(frozen=True)
class ChunkCosts:
    """A chunk's answer: each piece's costs (p,), in order, and how many runs stopped early."""

    costs: list[Array]
    stopped: int


def run_chunk(batch: Batch, chunk: Sequence[Piece]) -> ChunkCosts:
    """Simulate a chunk's pieces (the function executors run on workers)."""
    costs, stopped = [], 0
    for piece in chunk:
        stop = None if piece.thresholds is None else EarlyStop(batch.cost, piece.thresholds)
        res = simulate(
            batch.experiments[piece.scenario],
            ComputedTorque(piece.kp, piece.kd, piece.ki),
            record=False,
            early_stop=stop,
            batch=piece.rows.size,
            integrals=batch.cost.integrals,
        )
        costs.append(batch.cost.of(res))
        stopped += int(res.stopped.sum())
    return ChunkCosts(costs, stopped)


def chunked(n_particles: int, n_scenarios: int, n_chunks: int) -> list[list[tuple[int, slice]]]:
    """The P × S items, scenario-major, cut into at most ``n_chunks`` runs of nearly equal
    length; each chunk is a list of (scenario, particle slice)."""
    total = n_particles * n_scenarios
    n_chunks = max(1, min(n_chunks, total))
    edges = np.linspace(0, total, n_chunks + 1).round().astype(int)
    out = []
    for lo, hi in itertools.pairwise(edges.tolist()):
        pieces = []
        for s in range(lo // n_particles, (hi - 1) // n_particles + 1):
            a, b = max(lo, s * n_particles), min(hi, (s + 1) * n_particles)
            pieces.append((s, slice(a - s * n_particles, b - s * n_particles)))
        out.append(pieces)
    return out


def evaluate(
    executor,
    batch: Batch,
    gains: dict[str, Array],
    thresholds: Array | None = None,
    chunks_per_worker: int = 2,
) -> tuple[Array, int]:
    """Costs (P, S) of P gain sets on every experiment of ``batch``, and the early stops.

    Args:
        executor: a :class:`~pdpso.tuning.executors.Executor` (its ``workers`` sets the chunking).
        batch: the experiments and the cost.
        gains: ``{"kp", "kd", "ki"}`` arrays (P, n).
        thresholds: per-scenario early-stopping thresholds (P,), or None (run every item to the
            end).
        chunks_per_worker: chunks per worker (more balance the load when runs stop early).
    """
    n_particles = gains["kp"].shape[0]
    n_scenarios = len(batch.experiments)
    if executor.workers == 1:  # one chunk: each scenario's particles in one batch
        plan = [[(s, slice(0, n_particles)) for s in range(n_scenarios)]]
    else:
        plan = chunked(n_particles, n_scenarios, executor.workers * chunks_per_worker)
    chunks = [
        [
            Piece(
                s,
                np.arange(n_particles)[rows],
                gains["kp"][rows],
                gains["kd"][rows],
                gains["ki"][rows],
                None if thresholds is None else thresholds[rows],
            )
            for s, rows in pieces
        ]
        for pieces in plan
    ]
    costs = np.full((n_particles, n_scenarios), np.inf)
    stopped = 0
    for chunk, answer in zip(chunks, executor.map(run_chunk, batch, chunks), strict=True):
        for piece, c in zip(chunk, answer.costs, strict=True):
            costs[piece.rows, piece.scenario] = c
        stopped += answer.stopped
    return costs, stopped


def check_memory(batch: Batch, search: Any, dimensions: int) -> None:
    """Refuse, before a search starts, a tuning whose simulations would not fit in memory: a
    batch of the search's whole population on each experiment (as one worker runs it), and
    the best gains' recorded run at the end.

    Args:
        batch: the experiments and the cost.
        search: the optimiser's settings (a population that grows, CMA-ES's, is checked by
            each simulation as it comes).
        dimensions: the search space's coordinates D.

    Raises:
        MemoryCapError: naming the optimiser's population field (``n_particles``,
            ``population_size``) or the experiment's field.
    """
    if isinstance(search, PSOConfig):
        population, setting = search.n_particles, "n_particles"
    elif isinstance(search, DEConfig):
        population, setting = search.members(dimensions), "population_size"
    else:
        population, setting = getattr(search, "population_size", None), "population_size"
    integrals = len(batch.cost.integrals)
    for exp in batch.experiments:
        check_simulation(exp, 1, record=True, n_integrals=integrals)
        if population is not None:
            check_simulation(
                exp, population, record=False, n_integrals=integrals, batch_setting=setting
            )


def statistics(costs: Array, alpha: float = 0.9) -> dict[str, float]:
    """One gain set's costs over the scenarios (S,) under every aggregate: mean, worst, CVaR."""
    row = np.asarray(costs, dtype=float)[None]
    return {kind: float(Aggregate(kind, alpha)(row)[0]) for kind in AGGREGATES}


@strict_keywords
@dataclass(frozen=True)
class RobustReport:
    """How the robust-tuned gains and the nominal-tuned ones fare on every scenario.

    Attributes:
        scenarios: each scenario's parameters (:attr:`pdpso.Scenarios.samples`).
        aggregate: how the costs were combined in the search.
        gains: the robust-tuned gains, ``{"kp", "kd", "ki"}`` (n,).
        costs: their cost on each scenario (S,) (inf: diverged).
        nominal_gains: the gains tuned on the nominal experiment alone.
        nominal_costs: their cost on each scenario (S,).
    """

    scenarios: tuple[dict, ...]
    aggregate: Aggregate
    gains: dict[str, Array]
    costs: Array
    nominal_gains: dict[str, Array]
    nominal_costs: Array

    @property
    def cost(self) -> float:
        """The robust-tuned gains' aggregate cost (the search's best)."""
        return float(self.aggregate(self.costs[None])[0])

    @property
    def nominal_cost(self) -> float:
        """The nominal-tuned gains' aggregate cost over the same scenarios."""
        return float(self.aggregate(self.nominal_costs[None])[0])

    def summary(self) -> dict[str, dict[str, float | None]]:
        """Mean, worst and CVaR (at the aggregate's alpha) of both gain sets' costs."""
        alpha = self.aggregate.alpha
        return {
            name: {kind: _finite(x) for kind, x in statistics(c, alpha).items()}
            for name, c in (("robust", self.costs), ("nominal", self.nominal_costs))
        }

    def to_dict(self) -> dict:
        return {
            "aggregate": self.aggregate.to_dict(),
            "cost": _finite(self.cost),
            "nominal_cost": _finite(self.nominal_cost),
            "summary": self.summary(),
            "gains": {k: v.tolist() for k, v in self.gains.items()},
            "nominal_gains": {k: v.tolist() for k, v in self.nominal_gains.items()},
            "scenarios": [
                {**sample, "cost": _finite(a), "nominal_cost": _finite(b)}
                for sample, a, b in zip(self.scenarios, self.costs, self.nominal_costs, strict=True)
            ],
        }


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None
