"""Particle swarm optimisation: the paper's equations (15)–(16), and Clerc–Kennedy constriction.

The inertia-weight swarm (``variant="inertia"``, the paper's)::

    v ← w·v + c1·r1·(pbest − x) + c2·r2·(gbest − x)
    x ← x + v

with ``r1``, ``r2`` drawn uniformly in [0, 1) per particle and per dimension, ``pbest`` each
particle's best position so far and ``gbest`` the best personal best of its neighbourhood (the whole
swarm for the global topology). A personal best is replaced only by a strictly lower cost. The
constricted swarm (``variant="constriction"``, Clerc & Kennedy 2002) is
``v ← χ·(v + c1·r1·(pbest − x) + c2·r2·(gbest − x))`` with χ = 2 / |2 − φ − √(φ² − 4φ)|,
φ = c1 + c2 > 4 (χ ≈ 0.7298 for c1 = c2 = 2.05, :meth:`PSOConfig.constriction`).

Counting: iteration 0 evaluates the initial swarm, so ``iterations=300`` means 300 swarm
evaluations and 299 velocity updates. Early stopping (``minimize(thresholds=True)``): a
particle's threshold is its personal best.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError
from pdpso.optimizers.base import (
    check_array,
    check_population,
    check_stopping,
    choice,
    integer,
    latin_hypercube,
    real,
    settings_dict,
)

Topology = Literal["global", "ring"]
Boundary = Literal["mirror", "reflect", "clip", "random"]
Init = Literal["uniform", "lhs"]
Variant = Literal["inertia", "constriction"]

_TOPOLOGIES = ("global", "ring")
_BOUNDARIES = ("mirror", "reflect", "clip", "random")
_INITS = ("uniform", "lhs")
_VARIANTS = ("inertia", "constriction")
# Initial speed bound, as a fraction of each dimension's range, when velocities are not clamped.
_UNCLAMPED_INITIAL_SPEED = 0.1


@strict_keywords
@dataclass(frozen=True)
class PSOConfig:
    """Settings of a particle swarm run; validated on construction.

    The defaults did best on the guide's test functions; :meth:`paper` gives the paper's
    search, which did better on its tuning problems and is ``tune``'s default;
    :meth:`constriction` the Clerc–Kennedy swarm.

    Attributes:
        n_particles: swarm size P, at least 2. Paper: 50.
        iterations: number of swarm evaluations, the initial one included (so ``iterations - 1``
            velocity updates). Paper: 300.
        c1: cognitive acceleration coefficient (pull towards the particle's own best), >= 0.
            Paper: 1.5.
        c2: social acceleration coefficient (pull towards the neighbourhood best), >= 0.
            Paper: 0.75.
        inertia: inertia weight w >= 0, either a constant or a pair ``(start, end)``: a linear
            schedule whose first velocity update uses ``start`` and whose last (update number
            ``iterations - 1``) uses ``end``. The paper gives no value; default 0.9 → 0.4.
            Not used by the constricted swarm.
        variant: ``"inertia"`` (the paper's update) or ``"constriction"`` (Clerc–Kennedy: the
            whole new velocity times χ, see the module; needs ``c1 + c2 > 4``).
        velocity_clamp: largest |velocity| per dimension as a fraction of that dimension's range
            (``hi - lo``), > 0; None for no clamp. It also bounds the initial velocities.
        topology: ``"global"`` (every particle follows the swarm's best) or ``"ring"`` (particle i
            follows the best of particles i-k … i+k, indices modulo P, itself included).
        neighbors: k, the number of neighbours on *each side* of a particle in the ring (so a
            neighbourhood holds 2k + 1 particles; if 2k + 1 >= P the ring equals the global
            topology). Ignored for the global topology.
        boundary: what happens to a coordinate that leaves its bounds. ``"mirror"`` (default):
            mirror it back inside, velocity unchanged; ``"reflect"`` (the paper's settings):
            mirror it back and flip the sign of that velocity component; ``"clip"``: put it on
            the bound and zero that velocity component; ``"random"``: redraw that coordinate
            uniformly within its bounds (velocity unchanged). On the guide's test functions
            the flip cost accuracy (a particle bounced off a wall keeps flying away from an
            optimum near it) and clipped particles stuck to the walls.
        init: initial positions, ``"uniform"`` in the box or ``"lhs"`` (Latin hypercube: along
            every dimension each of P equal strata holds exactly one particle).
        seed: seed of the run's ``np.random.Generator`` (``minimize(rng=...)`` overrides it);
            None draws fresh entropy.
        stall_iterations: stop with reason ``"stall"`` after this many consecutive iterations
            without a significant improvement of the global best; None disables it.
        ftol: an improvement of the global best from ``ref`` to ``new`` is significant when
            ``ref - new > ftol * (1 + |ref|)`` (relative and absolute tolerance both ``ftol``);
            ``ref`` is the best cost at the last significant improvement. With 0, any strict
            decrease counts. >= 0.
        max_evaluations: largest number of objective evaluations (particles × iterations); the
            swarm is always evaluated whole, so the run stops before an iteration that would
            exceed it. At least ``n_particles``; None for no limit.
        time_limit: stop after this many seconds of wall time [s] (checked after each
            iteration, so one iteration may overrun it); None for no limit.
        record_positions: keep every iteration's positions and costs in the result.
    """

    method: ClassVar[str] = "pso"

    n_particles: int = 50
    iterations: int = 300
    c1: float = 1.5
    c2: float = 0.75
    inertia: float | tuple[float, float] = (0.9, 0.4)
    variant: Variant = "inertia"
    velocity_clamp: float | None = 0.5
    topology: Topology = "global"
    neighbors: int = 2
    boundary: Boundary = "mirror"
    init: Init = "uniform"
    seed: int | None = None
    stall_iterations: int | None = None
    ftol: float = 0.0
    max_evaluations: int | None = None
    time_limit: float | None = None
    record_positions: bool = False

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        put("n_particles", integer("n_particles", self.n_particles, 2))
        put("iterations", integer("iterations", self.iterations, 1))
        put("c1", real("c1", self.c1))
        put("c2", real("c2", self.c2))
        put("inertia", _inertia(self.inertia))
        put("variant", choice("variant", self.variant, _VARIANTS))
        if self.variant == "constriction" and not self.c1 + self.c2 > 4:
            raise ConfigError("c1 + c2", "more than 4 for the constricted swarm", self.c1 + self.c2)
        put("velocity_clamp", real("velocity_clamp", self.velocity_clamp, strict=True, none=True))
        put("topology", choice("topology", self.topology, _TOPOLOGIES))
        put("neighbors", integer("neighbors", self.neighbors, 1))
        put("boundary", choice("boundary", self.boundary, _BOUNDARIES))
        put("init", choice("init", self.init, _INITS))
        check_stopping(self, self.n_particles)
        check_population(self, "n_particles", self.n_particles)

    @classmethod
    @strict_keywords
    def paper(cls, **changes: Any) -> PSOConfig:
        """The paper's search: 50 particles × 300 iterations, c1 = 1.5, c2 = 0.75, inertia
        0.9 → 0.4, velocity clamp 0.5 of the range, velocities flipped at a wall
        (``boundary="reflect"``): what the reproduction and ``tune`` use by default.
        ``changes`` override fields (``seed=0``)."""
        paper = dict(
            n_particles=50,
            iterations=300,
            c1=1.5,
            c2=0.75,
            inertia=(0.9, 0.4),
            variant="inertia",
            velocity_clamp=0.5,
            boundary="reflect",
        )
        return cls(**{**paper, **changes})

    @classmethod
    @strict_keywords
    def constriction(cls, **changes: Any) -> PSOConfig:
        """Clerc and Kennedy's constricted swarm: c1 = c2 = 2.05 (χ ≈ 0.7298), no velocity
        clamp; ``changes`` override fields."""
        base = dict(variant="constriction", c1=2.05, c2=2.05, velocity_clamp=None)
        return cls(**{**base, **changes})

    @property
    def chi(self) -> float:
        """The constriction factor χ (1 for the inertia-weight swarm)."""
        if self.variant != "constriction":
            return 1.0
        phi = self.c1 + self.c2
        return 2.0 / abs(2.0 - phi - math.sqrt(phi * phi - 4.0 * phi))

    def to_dict(self, *, stopping: bool = True) -> dict[str, Any]:
        """The settings as JSON types (the inertia pair as a list).

        Args:
            stopping: include the stopping fields (``iterations``, ``stall_iterations``,
                ``ftol``, ``max_evaluations``, ``time_limit``), which a resumed run may change;
                False gives the fields a checkpoint must match.
        """
        return settings_dict(self, stopping=stopping)

    def inertia_at(self, update: int) -> float:
        """Inertia weight of velocity update number ``update`` (1 … ``iterations - 1``)."""
        if not isinstance(self.inertia, tuple):
            return self.inertia
        start, end = self.inertia
        if self.iterations <= 2:
            return start
        fraction = min(max((update - 1) / (self.iterations - 2), 0.0), 1.0)
        return start + (end - start) * fraction

    def start(
        self, lo: NDArray[np.float64], hi: NDArray[np.float64], rng: np.random.Generator
    ) -> Swarm:
        """A new swarm: positions and velocities drawn, nothing evaluated yet."""
        check_population(self, "n_particles", self.n_particles, len(lo))
        swarm = Swarm(self, lo, hi, rng)
        p, d = self.n_particles, len(lo)
        unit = latin_hypercube(rng, p, d) if self.init == "lhs" else rng.random((p, d))
        swarm.positions = np.clip(lo + unit * swarm.span, lo, hi)
        swarm.pbest_positions = swarm.positions  # every particle's first position is its best
        speed = swarm.span * _UNCLAMPED_INITIAL_SPEED if swarm.vmax is None else swarm.vmax
        swarm.velocities = rng.uniform(-speed, speed, size=(p, d))
        return swarm

    def restore(
        self,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        rng: np.random.Generator,
        arrays: dict[str, NDArray[Any]],
        meta: dict[str, Any],
        path: Path,
    ) -> Swarm:
        """The swarm a checkpoint saved (see :meth:`Swarm.state`)."""
        swarm = Swarm(self, lo, hi, rng)
        p, d = self.n_particles, len(lo)
        box = (lo, hi)
        swarm.positions = check_array(path, arrays, "positions", (p, d), finite=True, box=box)
        swarm.velocities = check_array(path, arrays, "velocities", (p, d), finite=True)
        swarm.pbest_positions = check_array(
            path, arrays, "pbest_positions", (p, d), finite=True, box=box
        )
        swarm.pbest_costs = check_array(path, arrays, "pbest_costs", (p,), costs=True)
        swarm.updates = int(meta["n_iterations"])
        return swarm


class Swarm:
    """A particle swarm in progress (:class:`~pdpso.optimizers.base.Population`)."""

    def __init__(
        self,
        cfg: PSOConfig,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        rng: np.random.Generator,
    ) -> None:
        self.cfg, self.rng = cfg, rng
        self.lo, self.hi, self.span = lo, hi, hi - lo
        self.vmax = None if cfg.velocity_clamp is None else cfg.velocity_clamp * self.span
        p = cfg.n_particles
        self.positions = np.empty((p, len(lo)))
        self.velocities = np.empty((p, len(lo)))
        self.pbest_positions = self.positions
        self.pbest_costs = np.full(p, np.inf)
        self.updates = 0  # swarm evaluations so far (the next velocity update's number)
        self._pending: NDArray[np.float64] | None = None  # velocities of the positions asked

    def size(self) -> int:
        return self.cfg.n_particles

    def ask(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if self.updates == 0:
            self._pending = self.velocities
            return self.positions, self.pbest_costs.copy()
        cfg = self.cfg
        shape = self.positions.shape
        r1 = self.rng.random(shape)
        r2 = self.rng.random(shape)
        guide = self.pbest_positions[self._neighbourhood_best()]
        pull = cfg.c1 * r1 * (self.pbest_positions - self.positions) + cfg.c2 * r2 * (
            guide - self.positions
        )
        if cfg.variant == "constriction":
            v = cfg.chi * (self.velocities + pull)
        else:
            v = cfg.inertia_at(self.updates) * self.velocities + pull
        if self.vmax is not None:
            v = np.clip(v, -self.vmax, self.vmax)
        x, self._pending = self._confine(self.positions + v, v)
        return x, self.pbest_costs.copy()

    def tell(self, x: NDArray[np.float64], costs: NDArray[np.float64]) -> None:
        better = costs < self.pbest_costs
        self.pbest_costs = np.where(better, costs, self.pbest_costs)
        self.pbest_positions = np.where(better[:, None], x, self.pbest_positions)
        self.positions, self.velocities = x, self._pending
        self.updates += 1

    def best(self) -> tuple[NDArray[np.float64], float]:
        i = int(np.argmin(self.pbest_costs))
        return self.pbest_positions[i], float(self.pbest_costs[i])

    def kept_costs(self) -> NDArray[np.float64]:
        return self.pbest_costs

    def converged(self) -> bool:
        return False

    def state(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        arrays = {
            "positions": self.positions,
            "velocities": self.velocities,
            "pbest_positions": self.pbest_positions,
            "pbest_costs": self.pbest_costs,
        }
        return arrays, {}

    def _neighbourhood_best(self) -> NDArray[np.intp]:
        """Index of the best personal best in each particle's neighbourhood, shape (P,)."""
        costs = self.pbest_costs
        p = len(costs)
        if self.cfg.topology == "global":
            return np.full(p, np.argmin(costs))
        k = self.cfg.neighbors
        shifts = np.array([0] + [s for j in range(1, k + 1) for s in (j, -j)])
        # np.roll(a, s)[i] == a[i - s], so row r holds the cost of particle i - shifts[r].
        rolled = np.stack([np.roll(costs, s) for s in shifts])
        return (np.arange(p) - shifts[np.argmin(rolled, axis=0)]) % p

    def _confine(
        self, x: NDArray[np.float64], v: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Bring coordinates outside the box back in, per ``config.boundary``."""
        lo, hi, span = self.lo, self.hi, self.span
        out = (x < lo) | (x > hi)
        if not out.any():
            return x, v
        if self.cfg.boundary in ("mirror", "reflect"):
            # Folding with period 2·span handles steps longer than the box (no velocity clamp).
            folded = np.mod(x - lo, 2 * span)
            folded = np.where(folded > span, 2 * span - folded, folded)
            x = np.where(out, lo + folded, x)
            if self.cfg.boundary == "reflect":
                v = np.where(out, -v, v)
        elif self.cfg.boundary == "clip":
            v = np.where(out, 0.0, v)
        else:
            rows, cols = np.nonzero(out)
            x = x.copy()
            x[rows, cols] = self.rng.uniform(lo[cols], hi[cols])
        # Rounding in lo + folded may land one ulp outside; the box is a hard guarantee.
        return np.clip(x, lo, hi), v


def _inertia(value: Any) -> float | tuple[float, float]:
    if isinstance(value, tuple | list):
        if len(value) != 2:
            raise ConfigError("inertia", "a number >= 0 or a pair (start, end)", value)
        return (real("inertia[0]", value[0]), real("inertia[1]", value[1]))
    return real("inertia", value)
