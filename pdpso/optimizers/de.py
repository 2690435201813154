"""Differential evolution: scipy's ``differential_evolution`` generation, run by pdpso's driver.

One generation is scipy's ``updating="deferred"`` (vectorised) step, reproduced draw for draw
(a test checks it against ``scipy.optimize.differential_evolution(vectorized=True)`` bit for
bit): a dither factor F drawn per generation from ``mutation``, a mutant per target vector
(``best1``: best + F·(r0 − r1); ``rand1``: r0 + F·(r1 − r2), with r0, r1, r2 distinct random
members other than the target), binomial crossover with probability ``recombination`` (one
coordinate always from the mutant), mutant coordinates outside the box redrawn uniformly, and
every trial that costs no more than its target replacing it; the best member is then swapped
to the front. pdpso runs it itself rather than through scipy so that it can be checkpointed and
resumed, and stop early exactly: a trial's threshold is just above its target's cost.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError
from pdpso.optimizers.base import (
    DEFAULT_EVALUATIONS,
    check_array,
    check_population,
    check_stopping,
    choice,
    fraction,
    integer,
    real,
    settings_dict,
)

Strategy = Literal["best1bin", "rand1bin"]
_STRATEGIES = ("best1bin", "rand1bin")
_INITS = ("lhs", "uniform")
#: scipy's default population: this many members per dimension
POPSIZE_PER_DIMENSION = 15


@strict_keywords
@dataclass(frozen=True)
class DEConfig:
    """Settings of a differential evolution run (scipy's defaults); validated on construction.

    Attributes:
        population_size: members, >= 5; None for scipy's ``popsize=15`` per dimension
            (15 · D: 30 for D = 2, 180 for D = 12).
        strategy: ``"best1bin"`` (scipy's default) or ``"rand1bin"``.
        mutation: the differential weight F in [0, 2], or a pair ``(lo, hi)``: F drawn
            uniformly in it once per generation (dithering; scipy's default (0.5, 1)).
        recombination: crossover probability CR in [0, 1]; scipy's default 0.7.
        init: ``"lhs"`` (Latin hypercube, scipy's default) or ``"uniform"``.
        tol: scipy's convergence test, stop (reason ``"converged"``) when the population's
            costs have std <= ``tol`` · |mean| after a generation; 0 (default) stops only when
            they are all equal, so the budget decides (scipy's own default is 0.01).
        iterations: population evaluations, the first included; None: the budget decides.
        max_evaluations: largest number of objective evaluations, default 15 000 (the paper's
            50 × 300); a generation is evaluated whole, so the run stops before one that
            would exceed it.
        time_limit: stop after this many seconds of wall time [s]; None for no limit.
        stall_iterations: stop after this many generations without a significant
            improvement of the best (see ``ftol``); None disables it.
        ftol: relative and absolute tolerance of a significant improvement.
        seed: seed of the run's generator; None draws fresh entropy.
        record_positions: keep every generation's trials and costs in the result.
    """

    method: ClassVar[str] = "de"

    population_size: int | None = None
    strategy: Strategy = "best1bin"
    mutation: float | tuple[float, float] = (0.5, 1.0)
    recombination: float = 0.7
    init: Literal["lhs", "uniform"] = "lhs"
    tol: float = 0.0
    iterations: int | None = None
    max_evaluations: int | None = DEFAULT_EVALUATIONS
    time_limit: float | None = None
    stall_iterations: int | None = None
    ftol: float = 0.0
    seed: int | None = None
    record_positions: bool = False

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        put("population_size", integer("population_size", self.population_size, 5, none=True))
        put("strategy", choice("strategy", self.strategy, _STRATEGIES))
        put("mutation", _mutation(self.mutation))
        put("recombination", fraction("recombination", self.recombination))
        put("init", choice("init", self.init, _INITS))
        put("tol", real("tol", self.tol))
        check_stopping(self, 5 if self.population_size is None else self.population_size)
        if self.population_size is not None:
            check_population(self, "population_size", self.population_size)

    def members(self, d: int) -> int:
        """The population size for D dimensions."""
        if self.population_size is not None:
            return self.population_size
        return max(5, POPSIZE_PER_DIMENSION * d)

    def to_dict(self, *, stopping: bool = True) -> dict[str, Any]:
        """The settings as JSON types; ``stopping=False`` leaves out the stopping fields."""
        return settings_dict(self, stopping=stopping)

    def start(
        self, lo: NDArray[np.float64], hi: NDArray[np.float64], rng: np.random.Generator
    ) -> Evolution:
        """A new population (scipy's initialisation), nothing evaluated yet."""
        check_population(self, "population_size", self.members(len(lo)), len(lo))
        run = Evolution(self, lo, hi, rng)
        p, d = run.p, len(lo)
        if self.init == "lhs":
            # scipy's init_population_lhs, draw for draw
            segment = 1.0 / p
            samples = (
                segment * rng.uniform(size=(p, d))
                + np.linspace(0.0, 1.0, p, endpoint=False)[:, None]
            )
            run.population = np.zeros_like(samples)
            for j in range(d):
                order = rng.permutation(range(p))
                run.population[:, j] = samples[order, j]
        else:
            run.population = rng.uniform(size=(p, d))
        return run

    def restore(
        self,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        rng: np.random.Generator,
        arrays: dict[str, NDArray[Any]],
        meta: dict[str, Any],
        path: Path,
    ) -> Evolution:
        """The population a checkpoint saved (see :meth:`Evolution.state`)."""
        from pdpso.optimizers.checkpoint import damaged

        run = Evolution(self, lo, hi, rng)
        p, d = run.p, len(lo)
        unit = (np.zeros(d), np.ones(d))
        run.population = check_array(path, arrays, "population", (p, d), finite=True, box=unit)
        run.energies = check_array(path, arrays, "energies", (p,), costs=True)
        order = arrays.get("member_order")
        if order is None or order.shape != (p,) or sorted(order.tolist()) != list(range(p)):
            raise damaged(path, f"member_order is not a permutation of 0 … {p - 1}")
        run.order = order.astype(np.int64)
        generations = meta.get("generations")
        if not isinstance(generations, int) or generations < 0:
            raise damaged(path, f"generations is {generations!r}, expected an integer >= 0")
        run.generations = generations
        run.evaluated = True  # a checkpoint is written after a completed evaluation
        return run


class Evolution:
    """A differential evolution run in progress (:class:`~pdpso.optimizers.base.Population`).

    The population lives in the unit cube, as scipy's does; positions are scaled with scipy's
    formula.
    """

    def __init__(
        self,
        cfg: DEConfig,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        rng: np.random.Generator,
    ) -> None:
        self.cfg, self.rng, self.lo, self.hi = cfg, rng, lo, hi
        self.p = cfg.members(len(lo))
        self.centre = 0.5 * (lo + hi)
        self.width = np.fabs(lo - hi)
        self.population = np.empty((self.p, len(lo)))
        self.energies = np.full(self.p, np.inf)
        self.order = np.arange(self.p)  # scipy shuffles one index array in place, for ever
        self.generations = 0  # generations after the first evaluation
        self.evaluated = False  # whether the initial population has costs
        self._trials: NDArray[np.float64] | None = None

    def scale(self, unit: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.clip(self.centre + (unit - 0.5) * self.width, self.lo, self.hi)

    def size(self) -> int:
        return self.p

    def ask(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if not self.evaluated:
            self._trials = self.population
            return self.scale(self.population), np.full(self.p, np.inf)
        cfg, rng, p, d = self.cfg, self.rng, self.p, self.population.shape[1]
        if isinstance(cfg.mutation, tuple):
            f = rng.uniform(cfg.mutation[0], cfg.mutation[1])
        else:
            f = cfg.mutation
        samples = np.array([self._select_samples(c) for c in range(p)])
        pop = self.population
        if cfg.strategy == "best1bin":
            r0, r1 = samples[:, :2].T
            mutant = pop[0] + f * (pop[r0] - pop[r1])
        else:
            r0, r1, r2 = samples[:, :3].T
            mutant = pop[r0] + f * (pop[r1] - pop[r2])
        fill = rng.integers(d, size=p, dtype="int64")
        crossovers = rng.uniform(size=(p, d)) < cfg.recombination
        crossovers[np.arange(p), fill] = True
        trial = np.where(crossovers, mutant, np.copy(pop))
        mask = (trial > 1) | (trial < 0)
        if oob := np.count_nonzero(mask):
            trial[mask] = rng.uniform(size=oob)
        self._trials = trial
        # a trial replaces its target when it costs no more: its cost matters below just above
        return self.scale(trial), np.nextafter(self.energies, np.inf)

    def tell(self, x: NDArray[np.float64], costs: NDArray[np.float64]) -> None:
        if not self.evaluated:
            self.energies = np.array(costs)
            self.evaluated = True
        else:
            accept = costs <= self.energies
            self.population = np.where(accept[:, None], self._trials, self.population)
            self.energies = np.where(accept, costs, self.energies)
            self.generations += 1
        best = int(np.argmin(self.energies))
        self.energies[[0, best]] = self.energies[[best, 0]]
        self.population[[0, best], :] = self.population[[best, 0], :]

    def best(self) -> tuple[NDArray[np.float64], float]:
        return self.scale(self.population[0]), float(self.energies[0])

    def kept_costs(self) -> NDArray[np.float64]:
        return self.energies

    def converged(self) -> bool:
        if self.generations == 0 or not np.all(np.isfinite(self.energies)):
            return False
        spread = np.std(self.energies)
        return bool(spread <= self.cfg.tol * np.abs(np.mean(self.energies)))

    def state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        arrays = {
            "population": self.population,
            "energies": self.energies,
            "member_order": self.order,
        }
        return arrays, {"generations": self.generations}  # saved after the first evaluation

    def _select_samples(self, candidate: int) -> NDArray[np.int64]:
        """Five distinct members other than ``candidate`` (scipy's ``_select_samples``)."""
        self.rng.shuffle(self.order)
        chosen = self.order[:6]
        return chosen[chosen != candidate][:5]


def _mutation(value: Any) -> float | tuple[float, float]:
    if isinstance(value, tuple | list):
        if len(value) != 2:
            raise ConfigError("mutation", "a number in [0, 2] or a pair (lo, hi)", value)
        lo, hi = sorted(real(f"mutation[{i}]", v) for i, v in enumerate(value))
        if hi > 2:
            raise ConfigError("mutation", "values in [0, 2]", value)
        return (lo, hi)
    f = real("mutation", value)
    if f > 2:
        raise ConfigError("mutation", "a number in [0, 2]", value)
    return f
