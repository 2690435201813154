"""CMA-ES (the ``cmaes`` package's ask/tell ``CMA``) with optional IPOP restarts.

The search runs in the unit cube (each coordinate divided by its range), so one step size
``sigma`` fits every dimension; ``cmaes`` keeps samples inside the box by resampling (and clips
after 100 tries). Every start's mean is drawn uniformly in the box. With ``restarts > 0`` a run
whose distribution has converged (``CMA.should_stop()``: flat costs, a vanished step size, an
ill-conditioned covariance) starts again from a new random mean with a population
``popsize_factor`` times larger (IPOP-CMA-ES, Auger & Hansen 2005), until the restarts or the
budget are spent; without restarts left, the run stops with reason ``"converged"``.

CMA-ES ranks every candidate of a generation, so it asks for exact costs (thresholds +inf): an
early-stopping objective stops nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError
from pdpso.optimizers.base import (
    DEFAULT_EVALUATIONS,
    check_array,
    check_population,
    check_stopping,
    fraction,
    integer,
    real,
    settings_dict,
)


@strict_keywords
@dataclass(frozen=True)
class CMAESConfig:
    """Settings of a CMA-ES run; validated on construction.

    Attributes:
        population_size: λ, candidates per generation of the first start, >= 2; None for
            CMA-ES's default 4 + ⌊3 ln D⌋ (6 for D = 2, 11 for D = 12). A batched objective
            (``tune``) costs little more per generation for a larger λ.
        sigma: initial step size as a fraction of each coordinate's range, in (0, 1].
        restarts: IPOP restarts after convergence, >= 0 (0: plain CMA-ES).
        popsize_factor: each restart's population over the previous one's, >= 1.
        iterations: generations in all, restarts included; None: the budget decides.
        max_evaluations: largest number of objective evaluations; a generation is always
            evaluated whole, so the run stops before one that would exceed it. Default 15 000
            (the paper's 50 × 300).
        time_limit: stop after this many seconds of wall time [s]; None for no limit.
        stall_iterations: stop after this many generations without a significant
            improvement of the best (see ``ftol``); None disables it.
        ftol: relative and absolute tolerance of a significant improvement (as
            :class:`~pdpso.PSOConfig`'s).
        seed: seed of the run's generator (the starts' means and ``cmaes``' seeds are drawn
            from it); None draws fresh entropy.
        record_positions: keep every generation's candidates and costs (not with restarts,
            whose generations differ in size).
    """

    method: ClassVar[str] = "cmaes"

    population_size: int | None = None
    sigma: float = 0.3
    restarts: int = 0
    popsize_factor: float = 2.0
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

        put("population_size", integer("population_size", self.population_size, 2, none=True))
        put("sigma", fraction("sigma", self.sigma, closed=False))
        put("restarts", integer("restarts", self.restarts, 0))
        factor = real("popsize_factor", self.popsize_factor)
        if factor < 1:
            raise ConfigError("popsize_factor", "a number >= 1", self.popsize_factor)
        put("popsize_factor", factor)
        check_stopping(self, 2 if self.population_size is None else self.population_size)
        if self.population_size is not None:
            check_population(self, "population_size", self.population_size)
        if self.record_positions and self.restarts:
            raise ConfigError(
                "record_positions", "False with restarts (generations differ in size)", True
            )

    def to_dict(self, *, stopping: bool = True) -> dict[str, Any]:
        """The settings as JSON types; ``stopping=False`` leaves out the stopping fields."""
        return settings_dict(self, stopping=stopping)

    def start(
        self, lo: NDArray[np.float64], hi: NDArray[np.float64], rng: np.random.Generator
    ) -> Strategy:
        """A new run: the first start's distribution (nothing evaluated)."""
        strategy = Strategy(self, lo, hi, rng)
        strategy.cma = strategy.new_start(self.population_size)
        return strategy

    def restore(
        self,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        rng: np.random.Generator,
        arrays: dict[str, NDArray[Any]],
        meta: dict[str, Any],
        path: Path,
    ) -> Strategy:
        """The run a checkpoint saved (see :meth:`Strategy.state`)."""
        from pdpso.optimizers.checkpoint import damaged

        strategy = Strategy(self, lo, hi, rng)
        try:
            attrs = dict(meta["cma"])
            for key in meta["cma_arrays"]:
                attrs[key] = arrays[f"cma.{key}"]
            random = meta["cma_random"]
            state = ("MT19937", arrays["cma.rng_key"], *random)
            from cmaes import CMA  # cmaes (and scipy.stats) load when CMA-ES runs

            cma = CMA.__new__(CMA)
            cma.__setstate__(attrs)
            # cmaes pickles the covariance's upper triangle only; the full matrix (symmetric
            # only to rounding after an eigendecomposition) is what makes a resume bit-exact
            cma._C = np.array(arrays["cma.covariance"])
            cma._rng.set_state(state)
            strategy.restarts_done = int(meta["restarts_done"])
            strategy.last_costs = check_array(
                path, arrays, "last_costs", (cma.population_size,), costs=True
            )
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise damaged(path, "its CMA-ES state is not valid") from e
        d = len(lo)
        for key in ("_mean", "_c_1d", "_p_sigma", "_pc"):
            a = arrays.get(f"cma.{key}")
            if a is None or a.dtype != np.float64 or not np.isfinite(a).all():
                raise damaged(path, f"cma.{key} is missing, not float64, or holds NaN or inf")
        check_array(path, arrays, "cma._mean", (d,), box=(np.zeros(d), np.ones(d)))
        if not (math.isfinite(cma._sigma) and cma._sigma > 0):
            raise damaged(path, f"its CMA-ES step size is {cma._sigma!r}, expected > 0")
        strategy.cma = cma
        strategy.best_x = check_array(
            path, arrays, "best_position", (d,), finite=True, box=(lo, hi)
        )
        strategy.best_cost = float(check_array(path, arrays, "best_cost", (), costs=True))
        return strategy


class Strategy:
    """A CMA-ES run in progress (:class:`~pdpso.optimizers.base.Population`)."""

    def __init__(
        self,
        cfg: CMAESConfig,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        rng: np.random.Generator,
    ) -> None:
        self.cfg, self.rng, self.lo, self.span = cfg, rng, lo, hi - lo
        self.restarts_done = 0
        self.best_x = lo + 0.5 * self.span
        self.best_cost = math.inf
        self.last_costs = np.full(1, np.inf)
        self.cma: Any = None

    def new_start(self, population_size: int | None) -> Any:
        d = len(self.lo)
        if population_size is not None:  # cmaes's own default, 4 + 3 ln D, is small
            check_population(self.cfg, "population_size", population_size, d)
        mean = self.rng.random(d)
        seed = int(self.rng.integers(2**31 - 1))
        unit = np.stack([np.zeros(d), np.ones(d)], axis=1)
        from cmaes import CMA

        return CMA(
            mean=mean,
            sigma=self.cfg.sigma,
            bounds=unit,
            seed=seed,
            population_size=population_size,
        )

    def size(self) -> int:
        return int(self.cma.population_size)

    def ask(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        unit = np.array([self.cma.ask() for _ in range(self.size())])
        x = np.clip(self.lo + np.clip(unit, 0.0, 1.0) * self.span, self.lo, self.lo + self.span)
        self._asked = unit
        return x, np.full(len(x), np.inf)

    def tell(self, x: NDArray[np.float64], costs: NDArray[np.float64]) -> None:
        # cmaes ranks the costs; +inf as the largest float keeps its flat-cost test defined
        ranked = np.minimum(costs, np.finfo(float).max)
        self.cma.tell([(u, float(c)) for u, c in zip(self._asked, ranked, strict=True)])
        i = int(np.argmin(costs))
        if costs[i] < self.best_cost:
            self.best_x, self.best_cost = np.array(x[i]), float(costs[i])
        self.last_costs = np.array(costs)
        if self.cma.should_stop() and self.restarts_done < self.cfg.restarts:
            self.restarts_done += 1
            grown = self.cma.population_size * self.cfg.popsize_factor
            self.cma = self.new_start(max(round(grown), self.cma.population_size))

    def best(self) -> tuple[NDArray[np.float64], float]:
        return self.best_x, self.best_cost

    def kept_costs(self) -> NDArray[np.float64]:
        return self.last_costs

    def converged(self) -> bool:
        return self.restarts_done >= self.cfg.restarts and bool(self.cma.should_stop())

    def state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        attrs = self.cma.__getstate__()
        scalars, names = {}, []
        arrays: dict[str, NDArray[Any]] = {}
        for key, value in attrs.items():
            if isinstance(value, np.ndarray):
                arrays[f"cma.{key}"] = value
                names.append(key)
            elif isinstance(value, np.generic):
                scalars[key] = value.item()
            else:
                scalars[key] = value
        _, key, pos, has_gauss, cached = self.cma._rng.get_state()
        arrays["cma.rng_key"] = key
        arrays["cma.covariance"] = np.array(self.cma._C)
        arrays["best_position"] = np.asarray(self.best_x, dtype=float)
        arrays["best_cost"] = np.array(self.best_cost)
        arrays["last_costs"] = self.last_costs
        meta = {
            "cma": scalars,
            "cma_arrays": names,
            "cma_random": [int(pos), int(has_gauss), float(cached)],
            "restarts_done": self.restarts_done,
        }
        return arrays, meta
