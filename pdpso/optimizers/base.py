"""What every optimiser shares: the result of a run, its history, and the contract between
:func:`~pdpso.optimizers.minimize` and an optimiser.

An optimiser is two objects. Its *settings* (:class:`Optimizer`: :class:`~pdpso.PSOConfig`,
:class:`~pdpso.CMAESConfig`, :class:`~pdpso.DEConfig`, or a user's own) are a frozen dataclass
that validates itself, round-trips through JSON and starts a run. The *run* (:class:`Population`)
proposes a whole population per iteration (``ask``) with one threshold per candidate, and takes
the costs back (``tell``). Everything else — the box, the evaluation in one batched call of the
objective, the best so far, the stopping rules, checkpoints, the progress bar, the callback —
is the driver's, and so is the same for every method.

Exact early stopping (``minimize(thresholds=True)``): a candidate's threshold is the cost it must
beat to change the run. An objective may stop a candidate whose cost is not below its
threshold and return any value >= it; the run is then the same as with the full costs. A method
that needs every cost exactly (CMA-ES ranks the whole population) asks with thresholds +inf.

Counting: one *iteration* is one evaluation of a whole population; iteration 0 is the first.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from pdpso import memory
from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError

StopReason = Literal[
    "iterations",
    "stall",
    "max_evaluations",
    "time_limit",
    "callback",
    "interrupted",
    "converged",
]
#: the budget paper's search spends (50 particles × 300 iterations), every method's default
DEFAULT_EVALUATIONS = 15_000
#: fields that only decide when to stop; a resumed run may change them (all others must match)
STOPPING_FIELDS = ("iterations", "stall_iterations", "ftol", "max_evaluations", "time_limit")


@runtime_checkable
class Population(Protocol):
    """A run of an optimiser in progress (see the module). Positions are in the box's units."""

    def size(self) -> int:
        """How many candidates the next :meth:`ask` proposes (no random draws)."""
        ...

    def ask(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The next population, shape (P, D), inside the box, and each candidate's threshold,
        shape (P,) (+inf: its exact cost is needed)."""
        ...

    def tell(self, x: NDArray[np.float64], costs: NDArray[np.float64]) -> None:
        """The costs of the population just asked, shape (P,); finite or +inf."""
        ...

    def kept_costs(self) -> NDArray[np.float64]:
        """The costs the run keeps (personal bests, a DE population's energies, a CMA-ES
        generation's costs); the history's mean and median are over them."""
        ...

    def converged(self) -> bool:
        """Whether the method's own convergence test says stop (reason ``"converged"``)."""
        ...

    def state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        """Everything needed to continue the run: arrays (for the NPZ) and JSON metadata. The
        driver's random generator is saved by the driver."""
        ...


@runtime_checkable
class UserState(Protocol):
    """State a caller of :func:`~pdpso.optimizers.minimize` keeps beside the search (say,
    counters its objective updates), saved in checkpoints and restored on resume with the
    search's own, so that it covers the whole run however often the run was resumed.

    The driver takes :meth:`state` at the end of every completed iteration, so what a
    checkpoint holds is the caller's state at that iteration even if an interrupt lands while
    the objective is updating it.
    """

    def state(self) -> dict[str, Any]:
        """The state now, JSON-ready (dicts, lists, strings, numbers, booleans, None)."""
        ...

    def restore(self, state: dict[str, Any]) -> None:
        """Take back a state :meth:`state` gave; raise ValueError, TypeError or KeyError if it
        is not one (the driver names the checkpoint)."""
        ...


@runtime_checkable
class Optimizer(Protocol):
    """An optimiser's settings (see the module); a frozen, validated dataclass.

    Besides its own options it has the stopping fields every method shares: ``iterations``,
    ``max_evaluations``, ``time_limit``, ``stall_iterations``, ``ftol``, and ``seed`` and
    ``record_positions`` (see :class:`~pdpso.PSOConfig` for their meaning).
    """

    method: ClassVar[str]
    iterations: int | None
    max_evaluations: int | None
    time_limit: float | None
    stall_iterations: int | None
    ftol: float
    seed: int | None
    record_positions: bool

    def to_dict(self, *, stopping: bool = True) -> dict[str, Any]:
        """The settings as JSON types; ``stopping=False`` leaves out :data:`STOPPING_FIELDS`."""
        ...

    def start(
        self, lo: NDArray[np.float64], hi: NDArray[np.float64], rng: np.random.Generator
    ) -> Population:
        """A new run over the box [lo, hi] drawing from ``rng``."""
        ...

    def restore(
        self,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        rng: np.random.Generator,
        arrays: dict[str, NDArray[Any]],
        meta: dict[str, Any],
        path: Path,
    ) -> Population:
        """The run a checkpoint saved (:meth:`Population.state`); a damaged one raises
        :class:`~pdpso.exceptions.CheckpointError` naming ``path``."""
        ...


@strict_keywords
@dataclass(frozen=True)
class IterationInfo:
    """What ``minimize``'s callback sees after each iteration (read-only).

    Attributes:
        iteration: index of the iteration just completed; 0 is the first population.
        best_cost: best cost so far (inf while no finite cost was found).
        best_position: its position, shape (D,), read-only.
        n_evaluations: objective evaluations so far.
        elapsed: wall time of the run so far [s], time before a resumed checkpoint included.
    """

    iteration: int
    best_cost: float
    best_position: NDArray[np.float64]
    n_evaluations: int
    elapsed: float


@strict_keywords
@dataclass(frozen=True)
class SearchHistory:
    """Per-iteration statistics, each an array of shape (I,) with I = number of iterations.

    Mean and median are over the costs the method keeps (:meth:`Population.kept_costs`: PSO's
    personal bests, DE's population, CMA-ES's latest generation), so for PSO and DE they do not
    depend on what an early-stopping objective returns.

    Attributes:
        best: best cost after each iteration (non-increasing).
        mean: mean of the kept costs (inf while any is inf).
        median: median of the kept costs.
        diversity: mean over the population just evaluated of the root-mean-square, over
            dimensions, of the distance to its centroid, each dimension divided by its range
            ``hi - lo``. 0 when the population has collapsed to a point; about 0.29 for a
            uniform one; at most 1.
    """

    best: NDArray[np.float64]
    mean: NDArray[np.float64]
    median: NDArray[np.float64]
    diversity: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.best)

    def to_dict(self) -> dict[str, list[float | None]]:
        """The four series as lists; non-finite values become None (valid JSON)."""
        return {
            name: [json_float(v) for v in getattr(self, name)]
            for name in ("best", "mean", "median", "diversity")
        }


@strict_keywords
@dataclass(frozen=True)
class SearchResult:
    """Outcome of :func:`~pdpso.optimizers.minimize`, whatever the method.

    Attributes:
        position: best position found, shape (D,).
        cost: its cost; inf if no finite cost was ever returned.
        history: per-iteration statistics.
        n_evaluations: objective evaluations (candidates evaluated, all iterations).
        n_iterations: population evaluations, the first included.
        stop_reason: ``"iterations"``, ``"stall"``, ``"max_evaluations"``, ``"time_limit"``,
            ``"callback"``, ``"converged"`` (the method's own test, e.g. CMA-ES with no restart
            left), or ``"interrupted"`` (the partial result of a :class:`SearchInterrupted`).
        wall_time: wall time [s], time spent before a resumed checkpoint included.
        positions: every iteration's positions, shape (I, P, D), if ``record_positions``.
        costs: every iteration's costs as returned by the objective (non-finite → inf), shape
            (I, P), if ``record_positions``. With ``thresholds=True`` these may be partial costs.
        method: the optimiser, ``"pso"``, ``"cmaes"``, ``"de"`` or a user optimiser's name.
    """

    position: NDArray[np.float64]
    cost: float
    history: SearchHistory
    n_evaluations: int
    n_iterations: int
    stop_reason: StopReason
    wall_time: float
    positions: NDArray[np.float64] | None = None
    costs: NDArray[np.float64] | None = None
    method: str = "pso"

    def is_finite(self) -> bool:
        """True when a finite cost was found."""
        return math.isfinite(self.cost)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (no recorded positions); non-finite numbers become None."""
        return {
            "method": self.method,
            "position": [float(v) for v in self.position],
            "cost": json_float(self.cost),
            "n_evaluations": self.n_evaluations,
            "n_iterations": self.n_iterations,
            "stop_reason": self.stop_reason,
            "wall_time": self.wall_time,
            "history": self.history.to_dict(),
        }


def settings_dict(config: Any, *, stopping: bool = True) -> dict[str, Any]:
    """A settings dataclass as JSON types (tuples become lists), optionally without the
    stopping fields."""
    settings = json.loads(json.dumps(dataclasses.asdict(config)))
    return {k: v for k, v in settings.items() if stopping or k not in STOPPING_FIELDS}


def check_stopping(config: Any, population: int | None = None) -> None:
    """Validate (and normalise in place) the stopping fields every settings class has.

    Args:
        config: the frozen settings being constructed.
        population: the smallest population it evaluates, the least ``max_evaluations`` can be
            (None: 1).
    """

    def put(name: str, value: Any) -> None:
        object.__setattr__(config, name, value)

    put("iterations", integer("iterations", config.iterations, 1, none=True))
    put("seed", integer("seed", config.seed, 0, none=True))
    put("stall_iterations", integer("stall_iterations", config.stall_iterations, 1, none=True))
    put("ftol", real("ftol", config.ftol))
    least = 1 if population is None else population
    put("max_evaluations", integer("max_evaluations", config.max_evaluations, least, none=True))
    put("time_limit", real("time_limit", config.time_limit, strict=True, none=True))
    if not isinstance(config.record_positions, bool | np.bool_):
        raise ConfigError("record_positions", "True or False", config.record_positions)
    put("record_positions", bool(config.record_positions))
    if config.iterations is None and config.max_evaluations is None:
        raise ConfigError(
            "iterations", "a number of iterations, or a max_evaluations budget", "neither"
        )


#: (P, D) arrays a population's step holds at its peak: positions, velocities, personal bests,
#: the random draws and the terms of an update, the positions asked and the confined ones
POPULATION_ARRAYS = 12


def check_population(config: Any, setting: str, p: int, d: int = 1) -> None:
    """Refuse a population whose arrays would not fit in memory (:mod:`pdpso.memory`) before
    they are allocated: P × D floats per array, and with ``record_positions`` every iteration's
    positions and costs. Called with ``d=1`` where the box is not known yet (the settings).

    Args:
        config: the optimiser's settings (its ``record_positions`` and ``iterations``).
        setting: the field P comes from (``"n_particles"``, ``"population_size"``).
        p: the population size P.
        d: the dimensions D.

    Raises:
        MemoryCapError: naming ``setting``, or ``iterations`` when the recorded positions are
            the larger part.
    """
    population = memory.FLOAT * p * (d * POPULATION_ARRAYS + 2)
    iterations = config.iterations if config.record_positions else None
    history = 0.0 if iterations is None else memory.FLOAT * iterations * p * (d + 1)
    arrays = f"the population ({p} × {d} dimension{'s' if d > 1 else ''})"
    if history:
        arrays += f" and its positions over {iterations} iterations (record_positions)"
    name, value = (setting, p) if population >= history else ("iterations", iterations)
    memory.check(name, value, population + history, arrays)


def integer(name: str, value: Any, minimum: int, *, none: bool = False) -> int | None:
    if value is None and none:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(name, f"an integer >= {minimum}" + (" or None" if none else ""), value)
    return int(value)


def real(name: str, value: Any, *, strict: bool = False, none: bool = False) -> float | None:
    if value is None and none:
        return None
    number = not isinstance(value, bool) and isinstance(
        value, int | float | np.integer | np.floating
    )
    if not (number and math.isfinite(value) and (value > 0 if strict else value >= 0)):
        expected = f"a finite number {'>' if strict else '>='} 0" + (" or None" if none else "")
        raise ConfigError(name, expected, value)
    return float(value)


def fraction(name: str, value: Any, *, closed: bool = True) -> float:
    """A number in [0, 1] (``closed``) or (0, 1]."""
    x = real(name, value)
    if x > 1 or (not closed and x == 0):
        raise ConfigError(name, f"a number in {'[' if closed else '('}0, 1]", value)
    return x


def choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(name, "one of " + ", ".join(repr(c) for c in choices), value)
    return value


def json_float(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def latin_hypercube(rng: np.random.Generator, p: int, d: int) -> NDArray[np.float64]:
    """P points in the unit cube, one in each of P equal strata along every dimension."""
    strata = rng.permuted(np.tile(np.arange(p), (d, 1)), axis=1).T
    return (strata + rng.random((p, d))) / p


def check_array(
    path: Path,
    arrays: dict[str, NDArray[Any]],
    name: str,
    shape: tuple[int, ...],
    *,
    finite: bool = False,
    costs: bool = False,
    box: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> NDArray[np.float64]:
    """One float64 array of a checkpoint, checked; every failure names the file."""
    from pdpso.optimizers.checkpoint import damaged

    if name not in arrays:
        raise damaged(path, f"it has no {name!r} array")
    a = arrays[name]
    if a.dtype != np.float64 or a.shape != shape:
        raise damaged(path, f"{name} is {a.dtype} {a.shape}, expected float64 {shape}")
    if finite and not np.isfinite(a).all():
        raise damaged(path, f"{name} holds NaN or inf")
    if costs and (np.isnan(a) | (a == -np.inf)).any():
        raise damaged(path, f"{name} holds NaN or -inf (costs are finite or +inf)")
    if box is not None:
        lo, hi = box
        outside = np.argwhere((a < lo) | (a > hi))
        if len(outside):
            at, j = tuple(int(i) for i in outside[0]), int(outside[0][-1])
            where = f"{name}[{', '.join(map(str, at))}] = {float(a[at])!r}"
            raise damaged(path, f"{where} lies outside bounds[{j}] = [{lo[j]}, {hi[j]}]")
    return a
