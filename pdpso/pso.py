"""Particle swarm optimisation over a box: minimise ``f(X)`` for a swarm ``X`` of shape (P, D).

The optimiser knows nothing about robots. It follows the paper's equations (15)–(16)::

    v ← w·v + c1·r1·(pbest − x) + c2·r2·(gbest − x)
    x ← x + v

with ``r1``, ``r2`` drawn uniformly in [0, 1) per particle and per dimension, ``pbest`` each
particle's best position so far and ``gbest`` the best personal best of its neighbourhood (the whole
swarm for the global topology). A personal best is replaced only by a strictly lower cost.

Counting: one *iteration* is one evaluation of the whole swarm. Iteration 0 evaluates the initial
swarm, so ``iterations=300`` means 300 swarm evaluations (``300 * n_particles`` calls of the
objective per particle) and 299 velocity updates.

Non-finite costs (nan, ±inf) are treated as +inf: worse than every finite cost, so they never
become a personal or global best.

A run can be checkpointed and resumed bit for bit; a checkpoint may carry a JSON description of
the problem it was written for (``minimize(problem=...)``), and a resume under another problem, a
damaged file or one of an unknown format is refused with a :class:`CheckpointError` naming the
file. Ctrl-C raises :class:`SearchInterrupted`, which carries the best found so far.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm import tqdm

from . import checkpoint as checkpoint_file
from .checkpoint import (
    canonical_problem,
    check_problem,
    damaged,
    from_json,
    is_int,
    is_number,
    problem_fingerprint,
    refuse_difference,
    to_json,
)
from .checks import strict_keywords
from .exceptions import ConfigError, SearchInterrupted, ShapeError

Topology = Literal["global", "ring"]
Boundary = Literal["reflect", "clip", "random"]
Init = Literal["uniform", "lhs"]
StopReason = Literal[
    "iterations", "stall", "max_evaluations", "time_limit", "callback", "interrupted"
]

_TOPOLOGIES = ("global", "ring")
_BOUNDARIES = ("reflect", "clip", "random")
_INITS = ("uniform", "lhs")
# Fields that only decide when to stop; a resumed run may change them (all others must match).
_STOPPING_FIELDS = ("iterations", "stall_iterations", "ftol", "max_evaluations", "time_limit")
_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")
# Initial speed bound, as a fraction of each dimension's range, when velocities are not clamped.
_UNCLAMPED_INITIAL_SPEED = 0.1


@strict_keywords
@dataclass(frozen=True)
class PSOConfig:
    """Settings of a particle swarm run; validated on construction.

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
        velocity_clamp: largest |velocity| per dimension as a fraction of that dimension's range
            (``hi - lo``), > 0; None for no clamp. It also bounds the initial velocities.
        topology: ``"global"`` (every particle follows the swarm's best) or ``"ring"`` (particle i
            follows the best of particles i-k … i+k, indices modulo P, itself included).
        neighbors: k, the number of neighbours on *each side* of a particle in the ring (so a
            neighbourhood holds 2k + 1 particles; if 2k + 1 >= P the ring equals the global
            topology). Ignored for the global topology.
        boundary: what happens to a coordinate that leaves its bounds. ``"reflect"``: mirror it
            back inside and flip the sign of that velocity component; ``"clip"``: put it on the
            bound and zero that velocity component; ``"random"``: redraw that coordinate
            uniformly within its bounds (velocity unchanged).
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

    n_particles: int = 50
    iterations: int = 300
    c1: float = 1.5
    c2: float = 0.75
    inertia: float | tuple[float, float] = (0.9, 0.4)
    velocity_clamp: float | None = 0.5
    topology: Topology = "global"
    neighbors: int = 2
    boundary: Boundary = "reflect"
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

        put("n_particles", _integer("n_particles", self.n_particles, 2))
        put("iterations", _integer("iterations", self.iterations, 1))
        put("c1", _real("c1", self.c1))
        put("c2", _real("c2", self.c2))
        put("inertia", _inertia(self.inertia))
        put("velocity_clamp", _real("velocity_clamp", self.velocity_clamp, strict=True, none=True))
        put("topology", _choice("topology", self.topology, _TOPOLOGIES))
        put("neighbors", _integer("neighbors", self.neighbors, 1))
        put("boundary", _choice("boundary", self.boundary, _BOUNDARIES))
        put("init", _choice("init", self.init, _INITS))
        put("seed", _integer("seed", self.seed, 0, none=True))
        put("stall_iterations", _integer("stall_iterations", self.stall_iterations, 1, none=True))
        put("ftol", _real("ftol", self.ftol))
        put(
            "max_evaluations",
            _integer("max_evaluations", self.max_evaluations, self.n_particles, none=True),
        )
        put("time_limit", _real("time_limit", self.time_limit, strict=True, none=True))
        if not isinstance(self.record_positions, bool | np.bool_):
            raise ConfigError("record_positions", "True or False", self.record_positions)
        put("record_positions", bool(self.record_positions))

    def to_dict(self, *, stopping: bool = True) -> dict[str, Any]:
        """The settings as JSON types (the inertia pair as a list).

        Args:
            stopping: include the stopping fields (``iterations``, ``stall_iterations``,
                ``ftol``, ``max_evaluations``, ``time_limit``), which a resumed run may change;
                False gives the fields a checkpoint must match.
        """
        settings = json.loads(json.dumps(dataclasses.asdict(self)))
        return {k: v for k, v in settings.items() if stopping or k not in _STOPPING_FIELDS}

    def inertia_at(self, update: int) -> float:
        """Inertia weight of velocity update number ``update`` (1 … ``iterations - 1``)."""
        if not isinstance(self.inertia, tuple):
            return self.inertia
        start, end = self.inertia
        if self.iterations <= 2:
            return start
        fraction = min(max((update - 1) / (self.iterations - 2), 0.0), 1.0)
        return start + (end - start) * fraction


@strict_keywords
@dataclass(frozen=True)
class IterationInfo:
    """What ``minimize``'s callback sees after each iteration (read-only).

    Attributes:
        iteration: index of the iteration just completed; 0 is the initial swarm.
        best_cost: global best cost so far (inf while no finite cost was found).
        best_position: position of the global best, shape (D,), read-only.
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
class PSOHistory:
    """Per-iteration statistics, each an array of shape (I,) with I = number of iterations.

    Mean and median are over the particles' *personal-best* costs (not the raw costs of the
    current positions), so they do not depend on what an early-stopping objective returns.

    Attributes:
        best: global best cost after each iteration (non-increasing).
        mean: mean of the personal-best costs (inf while any particle has no finite best).
        median: median of the personal-best costs.
        diversity: mean over particles of the root-mean-square, over dimensions, of the distance
            to the swarm's centroid, each dimension divided by its range ``hi - lo``. 0 when the
            swarm has collapsed to a point; about 0.29 for a uniform swarm; at most 1.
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
            name: [_json_float(v) for v in getattr(self, name)]
            for name in ("best", "mean", "median", "diversity")
        }


@strict_keywords
@dataclass(frozen=True)
class PSOResult:
    """Outcome of :func:`minimize`.

    Attributes:
        position: best position found, shape (D,).
        cost: its cost; inf if no finite cost was ever returned.
        history: per-iteration statistics.
        n_evaluations: objective evaluations (``n_iterations * n_particles``).
        n_iterations: swarm evaluations, the initial one included.
        stop_reason: ``"iterations"``, ``"stall"``, ``"max_evaluations"``, ``"time_limit"``,
            ``"callback"``, or ``"interrupted"`` (the partial result of a
            :class:`SearchInterrupted`).
        wall_time: wall time [s], time spent before a resumed checkpoint included.
        positions: every iteration's positions, shape (I, P, D), if ``record_positions``.
        costs: every iteration's costs as returned by the objective (non-finite → inf), shape
            (I, P), if ``record_positions``. With ``thresholds=True`` these may be partial costs.
    """

    position: NDArray[np.float64]
    cost: float
    history: PSOHistory
    n_evaluations: int
    n_iterations: int
    stop_reason: StopReason
    wall_time: float
    positions: NDArray[np.float64] | None = None
    costs: NDArray[np.float64] | None = None

    def is_finite(self) -> bool:
        """True when a finite cost was found."""
        return math.isfinite(self.cost)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (no recorded positions); non-finite numbers become None."""
        return {
            "position": [float(v) for v in self.position],
            "cost": _json_float(self.cost),
            "n_evaluations": self.n_evaluations,
            "n_iterations": self.n_iterations,
            "stop_reason": self.stop_reason,
            "wall_time": self.wall_time,
            "history": self.history.to_dict(),
        }


CostFunction = Callable[..., ArrayLike]
Callback = Callable[[IterationInfo], bool | None]


@strict_keywords
def minimize(
    f: CostFunction,
    bounds: Sequence[tuple[float, float]] | ArrayLike,
    config: PSOConfig | None = None,
    *,
    rng: np.random.Generator | None = None,
    callback: Callback | None = None,
    checkpoint: str | os.PathLike[str] | None = None,
    checkpoint_every: int = 10,
    resume: str | os.PathLike[str] | None = None,
    progress: bool = False,
    thresholds: bool = False,
    problem: Mapping[str, Any] | None = None,
) -> PSOResult:
    """Minimise ``f`` over the box ``bounds`` with a particle swarm.

    Args:
        f: objective. Called ``f(X)`` with the swarm's positions ``X``, a read-only float array of
            shape (P, D); returns the costs, shape (P,). With ``thresholds=True`` it is called
            ``f(X, pbest_costs)``, see below.
        bounds: the box, a sequence of D ``(lo, hi)`` pairs or an array of shape (D, 2), finite,
            ``lo < hi``. Positions never leave it.
        config: the swarm's settings; default ``PSOConfig()`` (the paper's values).
        rng: random generator to use instead of ``np.random.default_rng(config.seed)``; it is
            advanced by the run. Ignored when resuming (the checkpoint's RNG state is restored).
        callback: called after every iteration (the initial one included) with an
            :class:`IterationInfo`; returning True stops the run with reason ``"callback"``.
        checkpoint: file to write the full optimiser state to (NPZ, no pickle) every
            ``checkpoint_every`` iterations, at the end, and when a KeyboardInterrupt stops the
            run (the state of the last completed iteration; a :class:`SearchInterrupted` is
            then raised). Written atomically: a temporary file in the same folder, then
            ``os.replace``. Not a folder.
        checkpoint_every: iterations between checkpoint writes, >= 1.
        resume: checkpoint file to continue from. The result is bit-for-bit that of an
            uninterrupted run. ``problem``, ``config`` and ``bounds`` must match the
            checkpoint's, except for the stopping fields of ``config`` (``iterations``,
            ``stall_iterations``, ``ftol``, ``max_evaluations``, ``time_limit``), so a larger
            ``iterations`` continues a finished run; a linear inertia schedule is then
            recomputed over the new ``iterations``. The saved state is checked (shapes,
            finite values, positions inside ``bounds``) before the run goes on. May be the same
            path as ``checkpoint``.
        progress: show a tqdm bar over iterations with the best cost.
        thresholds: early-stopping contract. ``f`` is called ``f(X, pbest_costs)`` where
            ``pbest_costs`` (P,) are the particles' current personal-best costs (inf before the
            first evaluation). For a particle whose true cost is not below its threshold, ``f``
            may stop early and return any value >= the threshold (a partial running cost, inf).
            Because a personal best is only replaced by a strictly lower cost, and every
            statistic (global best, history, stall detection) is computed from personal bests,
            the run is exactly the same as with the full costs. Only ``PSOResult.costs`` shows
            the values returned.
        problem: what ``f`` computes, as a JSON-ready mapping (nested dicts, lists, strings,
            numbers, booleans, None), for example the settings of a simulation ``f`` runs. The
            optimiser does not read it: it is stored in the checkpoint's metadata with its
            :func:`~pdpso.checkpoint.problem_fingerprint`, and a resume compares it with the
            checkpoint's, so that a run is never continued under another problem. A resume
            with a problem refuses a checkpoint that records none (written without
            ``problem``, or by an older pdpso) and the other way round. None: nothing beyond
            ``config`` and ``bounds`` is checked.

    Returns:
        The best position and cost, the history and the reason for stopping.

    Raises:
        ConfigError: bad ``bounds`` (named ``bounds`` or ``bounds[i]``), bad arguments, ``f``
            returning something that is not P finite-or-not floats (named
            ``return value of f``).
        CheckpointError: a ``resume`` file that is missing, a folder, damaged (unreadable,
            missing entries, NaN, positions outside the bounds), of an unknown format, or
            written for another ``problem``, ``config`` or ``bounds``; the message names the
            file and, for a mismatch, the first field that differs with both values.
        SearchInterrupted: a KeyboardInterrupt (Ctrl-C) stopped the run; it carries the
            result up to the last completed iteration.
    """
    cfg = PSOConfig() if config is None else config
    if not isinstance(cfg, PSOConfig):
        raise ConfigError("config", "a PSOConfig", config)
    if not callable(f):
        raise ConfigError("f", "a callable f(X) -> costs", f)
    if callback is not None and not callable(callback):
        raise ConfigError("callback", "a callable or None", callback)
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise ConfigError("rng", "a numpy.random.Generator or None", rng)
    checkpoint_every = _integer("checkpoint_every", checkpoint_every, 1)
    lo, hi = _check_bounds(bounds)
    described = None if problem is None else canonical_problem(problem)
    checkpoint_path = None if checkpoint is None else Path(checkpoint)
    if checkpoint_path is not None and not checkpoint_path.parent.is_dir():
        raise ConfigError("checkpoint", "a file path in an existing folder", str(checkpoint))
    if checkpoint_path is not None and checkpoint_path.is_dir():
        raise ConfigError("checkpoint", "a file path, not a folder", f"{checkpoint} (a folder)")

    began = time.perf_counter()
    if resume is not None:
        state, trace, generator, elapsed_before = _load_checkpoint(
            Path(resume), cfg, lo, hi, described
        )
    else:
        generator = rng if rng is not None else np.random.default_rng(cfg.seed)
        state, trace, elapsed_before = None, _Trace(cfg.record_positions), 0.0
    swarm = _Swarm(f, lo, hi, cfg, generator, thresholds)

    def elapsed() -> float:
        return elapsed_before + (time.perf_counter() - began)

    def save(s: _State) -> None:
        if checkpoint_path is not None:
            _save_checkpoint(checkpoint_path, swarm, s, trace, elapsed(), described)

    bar = tqdm(
        total=cfg.iterations,
        initial=0 if state is None else state.n_iterations,
        disable=not progress,
        desc="pso",
        unit="it",
    )

    def after_iteration(s: _State) -> StopReason | None:
        best = int(np.argmin(s.pbest_costs))
        if progress:
            bar.update(1)
            bar.set_postfix(best=f"{s.pbest_costs[best]:.6g}")
        if s.n_iterations % checkpoint_every == 0:
            save(s)
        if callback is not None:
            position = s.pbest_positions[best].copy()
            position.flags.writeable = False
            info = IterationInfo(
                iteration=s.n_iterations - 1,
                best_cost=float(s.pbest_costs[best]),
                best_position=position,
                n_evaluations=s.n_iterations * cfg.n_particles,
                elapsed=elapsed(),
            )
            if callback(info) is True:
                return "callback"
        return swarm.stop_reason(s, elapsed())

    try:
        if state is None:
            state = swarm.start(trace)
            reason = after_iteration(state)
        else:
            reason = swarm.stop_reason(state, elapsed())
        while reason is None:
            state = swarm.step(state, trace)
            reason = after_iteration(state)
    except KeyboardInterrupt as e:
        # `state` is only ever rebound to a completed iteration, so this is a consistent snapshot.
        if state is None:
            raise SearchInterrupted(None) from e
        written = None
        try:
            save(state)
            written = checkpoint_path
        except KeyboardInterrupt:
            pass  # a second Ctrl-C during the write: the best so far still reaches the caller
        raise SearchInterrupted(_result(state, trace, "interrupted", elapsed()), written) from e
    finally:
        bar.close()
    save(state)
    return _result(state, trace, reason, elapsed())


# --- the swarm -----------------------------------------------------------------------------


@dataclass(frozen=True)
class _State:
    """Optimiser state after a completed iteration; replaced, never mutated."""

    positions: NDArray[np.float64]  # (P, D)
    velocities: NDArray[np.float64]  # (P, D)
    pbest_positions: NDArray[np.float64]  # (P, D)
    pbest_costs: NDArray[np.float64]  # (P,), +inf for "nothing finite yet"
    n_iterations: int
    stall_reference: float  # best cost at the last significant improvement
    stall_count: int  # iterations since then
    rng_state: dict[str, Any]  # bit-generator state after this iteration's draws


class _Trace:
    """Per-iteration series. May run one entry ahead of the state if interrupted; read up to n."""

    def __init__(self, record_positions: bool) -> None:
        self.record_positions = record_positions
        self.series: dict[str, list[float]] = {k: [] for k in ("best", "mean", "median")}
        self.series["diversity"] = []
        self.positions: list[NDArray[np.float64]] = []
        self.costs: list[NDArray[np.float64]] = []

    def append(self, s: _State, costs: NDArray[np.float64], span: NDArray[np.float64]) -> None:
        deviation = (s.positions - s.positions.mean(axis=0)) / span
        self.series["diversity"].append(float(np.sqrt((deviation**2).mean(axis=1)).mean()))
        self.series["best"].append(float(s.pbest_costs.min()))
        self.series["mean"].append(float(s.pbest_costs.mean()))
        self.series["median"].append(float(np.median(s.pbest_costs)))
        if self.record_positions:
            self.positions.append(s.positions)
            self.costs.append(costs)

    def history(self, n: int) -> PSOHistory:
        return PSOHistory(**{k: np.array(v[:n], dtype=float) for k, v in self.series.items()})


class _Swarm:
    """The update rules; holds the objective, the box, the config and the generator."""

    def __init__(
        self,
        f: CostFunction,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        cfg: PSOConfig,
        rng: np.random.Generator,
        thresholds: bool,
    ) -> None:
        self.f = f
        self.lo, self.hi, self.span = lo, hi, hi - lo
        self.cfg = cfg
        self.rng = rng
        self.thresholds = thresholds
        self.vmax = None if cfg.velocity_clamp is None else cfg.velocity_clamp * self.span

    def start(self, trace: _Trace) -> _State:
        p, d = self.cfg.n_particles, len(self.lo)
        if self.cfg.init == "lhs":
            strata = self.rng.permuted(np.tile(np.arange(p), (d, 1)), axis=1).T
            unit = (strata + self.rng.random((p, d))) / p
        else:
            unit = self.rng.random((p, d))
        x = np.clip(self.lo + unit * self.span, self.lo, self.hi)
        speed = self.span * _UNCLAMPED_INITIAL_SPEED if self.vmax is None else self.vmax
        v = self.rng.uniform(-speed, speed, size=(p, d))
        costs = self._evaluate(x, np.full(p, np.inf))
        best = float(costs.min())
        s = _State(x, v, x, costs, 1, best, 0, self.rng.bit_generator.state)
        trace.append(s, costs, self.span)
        return s

    def step(self, s: _State, trace: _Trace) -> _State:
        cfg = self.cfg
        shape = s.positions.shape
        w = cfg.inertia_at(s.n_iterations)
        r1 = self.rng.random(shape)
        r2 = self.rng.random(shape)
        guide = s.pbest_positions[self._neighbourhood_best(s.pbest_costs)]
        v = (
            w * s.velocities
            + cfg.c1 * r1 * (s.pbest_positions - s.positions)
            + cfg.c2 * r2 * (guide - s.positions)
        )
        if self.vmax is not None:
            v = np.clip(v, -self.vmax, self.vmax)
        x, v = self._confine(s.positions + v, v)
        costs = self._evaluate(x, s.pbest_costs)
        better = costs < s.pbest_costs
        pbest_costs = np.where(better, costs, s.pbest_costs)
        pbest_positions = np.where(better[:, None], x, s.pbest_positions)
        reference, count = _stall_update(s.stall_reference, s.stall_count, pbest_costs.min(), cfg)
        new = _State(
            x,
            v,
            pbest_positions,
            pbest_costs,
            s.n_iterations + 1,
            reference,
            count,
            self.rng.bit_generator.state,
        )
        trace.append(new, costs, self.span)
        return new

    def stop_reason(self, s: _State, elapsed: float) -> StopReason | None:
        cfg = self.cfg
        if s.n_iterations >= cfg.iterations:
            return "iterations"
        if cfg.stall_iterations is not None and s.stall_count >= cfg.stall_iterations:
            return "stall"
        if (
            cfg.max_evaluations is not None
            and (s.n_iterations + 1) * cfg.n_particles > cfg.max_evaluations
        ):
            return "max_evaluations"
        if cfg.time_limit is not None and elapsed >= cfg.time_limit:
            return "time_limit"
        return None

    def _neighbourhood_best(self, pbest_costs: NDArray[np.float64]) -> NDArray[np.intp]:
        """Index of the best personal best in each particle's neighbourhood, shape (P,)."""
        p = len(pbest_costs)
        if self.cfg.topology == "global":
            return np.full(p, np.argmin(pbest_costs))
        k = self.cfg.neighbors
        shifts = np.array([0] + [s for j in range(1, k + 1) for s in (j, -j)])
        # np.roll(a, s)[i] == a[i - s], so row r holds the cost of particle i - shifts[r].
        rolled = np.stack([np.roll(pbest_costs, s) for s in shifts])
        return (np.arange(p) - shifts[np.argmin(rolled, axis=0)]) % p

    def _confine(
        self, x: NDArray[np.float64], v: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Bring coordinates outside the box back in, per ``config.boundary``."""
        lo, hi, span = self.lo, self.hi, self.span
        out = (x < lo) | (x > hi)
        if not out.any():
            return x, v
        if self.cfg.boundary == "reflect":
            # Folding with period 2·span handles steps longer than the box (no velocity clamp).
            folded = np.mod(x - lo, 2 * span)
            folded = np.where(folded > span, 2 * span - folded, folded)
            x = np.where(out, lo + folded, x)
            v = np.where(out, -v, v)
        elif self.cfg.boundary == "clip":
            v = np.where(out, 0.0, v)
        else:
            rows, cols = np.nonzero(out)
            x = x.copy()
            x[rows, cols] = self.rng.uniform(lo[cols], hi[cols])
        # Rounding in lo + folded may land one ulp outside; the box is a hard guarantee.
        return np.clip(x, lo, hi), v

    def _evaluate(
        self, x: NDArray[np.float64], pbest_costs: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        p = len(x)
        view = x.view()
        view.flags.writeable = False
        if self.thresholds:
            limits = pbest_costs.copy()
            limits.flags.writeable = False
            returned = self.f(view, limits)
        else:
            returned = self.f(view)
        name, expected = "return value of f", f"{p} costs as an array of shape ({p},)"
        try:
            costs = np.asarray(returned, dtype=float)
        except (TypeError, ValueError) as e:
            raise ConfigError(name, expected, returned) from e
        if costs.shape != (p,):
            raise ShapeError(name, expected, f"shape {costs.shape}")
        return np.where(np.isfinite(costs), costs, np.inf)


def _stall_update(reference: float, count: int, best: float, cfg: PSOConfig) -> tuple[float, int]:
    if math.isinf(reference):
        significant = best < reference
    else:
        significant = reference - best > cfg.ftol * (1.0 + abs(reference))
    return (float(best), 0) if significant else (reference, count + 1)


def _result(s: _State, trace: _Trace, reason: StopReason, wall_time: float) -> PSOResult:
    n = s.n_iterations
    best = int(np.argmin(s.pbest_costs))
    recorded = trace.record_positions
    return PSOResult(
        position=s.pbest_positions[best].copy(),
        cost=float(s.pbest_costs[best]),
        history=trace.history(n),
        n_evaluations=n * len(s.pbest_costs),
        n_iterations=n,
        stop_reason=reason,
        wall_time=wall_time,
        positions=np.array(trace.positions[:n]) if recorded else None,
        costs=np.array(trace.costs[:n]) if recorded else None,
    )


# --- checkpoints ---------------------------------------------------------------------------

_HISTORY = ("best", "mean", "median", "diversity")


def _save_checkpoint(
    path: Path,
    swarm: _Swarm,
    s: _State,
    trace: _Trace,
    elapsed: float,
    problem: dict[str, Any] | None,
) -> None:
    n = s.n_iterations
    history = trace.history(n)
    arrays: dict[str, NDArray[Any]] = {
        "positions": s.positions,
        "velocities": s.velocities,
        "pbest_positions": s.pbest_positions,
        "pbest_costs": s.pbest_costs,
        "stall_reference": np.array(s.stall_reference),
        "bounds": np.stack([swarm.lo, swarm.hi], axis=1),
        **{f"history_{k}": getattr(history, k) for k in _HISTORY},
    }
    if trace.record_positions:
        arrays["record_positions"] = np.array(trace.positions[:n])
        arrays["record_costs"] = np.array(trace.costs[:n])
    meta = {
        "problem": problem,
        "problem_fingerprint": None if problem is None else problem_fingerprint(problem),
        "config": swarm.cfg.to_dict(),
        "n_iterations": n,
        "n_evaluations": n * swarm.cfg.n_particles,
        "stall_count": s.stall_count,
        "elapsed": elapsed,
        "rng_state": to_json(s.rng_state),
    }
    checkpoint_file.write(path, arrays, meta)


def _load_checkpoint(
    path: Path,
    cfg: PSOConfig,
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    problem: dict[str, Any] | None,
) -> tuple[_State, _Trace, np.random.Generator, float]:
    """Read, check and restore a checkpoint; every way it can fail is a CheckpointError."""
    arrays, meta = checkpoint_file.read(path)
    _check_same_problem(path, meta, arrays, cfg, lo, hi, problem)
    return _restore(path, meta, arrays, cfg, lo, hi)


def _check_same_problem(
    path: Path,
    meta: dict[str, Any],
    arrays: dict[str, NDArray[Any]],
    cfg: PSOConfig,
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    problem: dict[str, Any] | None,
) -> None:
    check_problem(path, meta, problem)
    config = meta.get("config")
    if not isinstance(config, dict):
        raise damaged(path, "it records no PSO settings ('config')")
    kept = {k: v for k, v in config.items() if k not in _STOPPING_FIELDS}
    refuse_difference(
        path, "other PSO settings", {"config": kept}, {"config": cfg.to_dict(stopping=False)}
    )
    if "bounds" not in arrays:
        raise damaged(path, "it has no 'bounds' array")
    here = np.stack([lo, hi], axis=1).tolist()
    refuse_difference(path, "other bounds", {"bounds": arrays["bounds"].tolist()}, {"bounds": here})


def _restore(
    path: Path,
    meta: dict[str, Any],
    arrays: dict[str, NDArray[Any]],
    cfg: PSOConfig,
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
) -> tuple[_State, _Trace, np.random.Generator, float]:
    n, stall_count, elapsed = (meta.get(k) for k in ("n_iterations", "stall_count", "elapsed"))
    if not is_int(n) or n < 1:
        raise damaged(path, f"n_iterations is {n!r}, expected an integer >= 1")
    if not is_int(stall_count) or not 0 <= stall_count < n:
        raise damaged(path, f"stall_count is {stall_count!r}, expected 0 … {n - 1}")
    if not is_number(elapsed) or not (math.isfinite(elapsed) and elapsed >= 0):
        raise damaged(path, f"elapsed is {elapsed!r}, expected a time >= 0 [s]")
    p, d = cfg.n_particles, len(lo)
    shapes = {
        "positions": (p, d),
        "velocities": (p, d),
        "pbest_positions": (p, d),
        "pbest_costs": (p,),
        "stall_reference": (),
        **{f"history_{k}": (n,) for k in _HISTORY},
    }
    if cfg.record_positions:
        shapes.update(record_positions=(n, p, d), record_costs=(n, p))
    for name, shape in shapes.items():
        if name not in arrays:
            raise damaged(path, f"it has no {name!r} array")
        a = arrays[name]
        if a.dtype != np.float64 or a.shape != shape:
            raise damaged(path, f"{name} is {a.dtype} {a.shape}, expected float64 {shape}")
    for name in ("positions", "velocities", "pbest_positions", "record_positions"):
        if name in shapes and not np.isfinite(arrays[name]).all():
            raise damaged(path, f"{name} holds NaN or inf")
    costs = ("pbest_costs", "stall_reference", "history_best", "history_mean", "history_median")
    for name in (*costs, "record_costs"):
        if name in shapes and (np.isnan(arrays[name]) | (arrays[name] == -np.inf)).any():
            raise damaged(path, f"{name} holds NaN or -inf (costs are finite or +inf)")
    if not np.isfinite(arrays["history_diversity"]).all():
        raise damaged(path, "history_diversity holds NaN or inf")
    for name in ("positions", "pbest_positions", "record_positions"):
        if name in shapes:
            outside = np.argwhere((arrays[name] < lo) | (arrays[name] > hi))
            if len(outside):
                at, j = tuple(int(i) for i in outside[0]), int(outside[0][-1])
                where = f"{name}[{', '.join(map(str, at))}] = {float(arrays[name][at])!r}"
                raise damaged(path, f"{where} lies outside bounds[{j}] = [{lo[j]}, {hi[j]}]")
    if arrays["history_best"][-1] != arrays["pbest_costs"].min():
        raise damaged(path, "its history does not end at the best of its personal bests")
    try:
        rng_state = from_json(meta["rng_state"])
        name = rng_state["bit_generator"]
        if name not in _BIT_GENERATORS:
            raise ValueError(name)
        generator = np.random.Generator(getattr(np.random, name)())
        generator.bit_generator.state = rng_state
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise damaged(path, "its random generator state is not valid") from e

    state = _State(
        positions=arrays["positions"],
        velocities=arrays["velocities"],
        pbest_positions=arrays["pbest_positions"],
        pbest_costs=arrays["pbest_costs"],
        n_iterations=n,
        stall_reference=float(arrays["stall_reference"]),
        stall_count=stall_count,
        rng_state=rng_state,
    )
    trace = _Trace(cfg.record_positions)
    for k in trace.series:
        trace.series[k] = [float(v) for v in arrays[f"history_{k}"]]
    if cfg.record_positions:
        trace.positions = list(arrays["record_positions"])
        trace.costs = list(arrays["record_costs"])
    return state, trace, generator, float(elapsed)


# --- validation ----------------------------------------------------------------------------


def _check_bounds(bounds: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    expected = "a non-empty sequence of (lo, hi) pairs or an array of shape (D, 2)"
    try:
        box = np.array(bounds, dtype=float)
    except (TypeError, ValueError) as e:
        raise ConfigError("bounds", expected, bounds) from e
    if box.ndim != 2 or box.shape[1] != 2 or box.shape[0] == 0:
        raise ShapeError("bounds", expected, bounds)
    with np.errstate(over="ignore", invalid="ignore"):
        span = box[:, 1] - box[:, 0]
    for i, (lo, hi) in enumerate(box):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi and np.isfinite(span[i])):
            raise ConfigError(f"bounds[{i}]", "finite (lo, hi) with lo < hi", (lo, hi))
    return box[:, 0].copy(), box[:, 1].copy()


def _integer(name: str, value: Any, minimum: int, *, none: bool = False) -> int | None:
    if value is None and none:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(name, f"an integer >= {minimum}" + (" or None" if none else ""), value)
    return int(value)


def _real(name: str, value: Any, *, strict: bool = False, none: bool = False) -> float | None:
    if value is None and none:
        return None
    number = not isinstance(value, bool) and isinstance(
        value, int | float | np.integer | np.floating
    )
    if not (number and math.isfinite(value) and (value > 0 if strict else value >= 0)):
        expected = f"a finite number {'>' if strict else '>='} 0" + (" or None" if none else "")
        raise ConfigError(name, expected, value)
    return float(value)


def _inertia(value: Any) -> float | tuple[float, float]:
    if isinstance(value, tuple | list):
        if len(value) != 2:
            raise ConfigError("inertia", "a number >= 0 or a pair (start, end)", value)
        return (_real("inertia[0]", value[0]), _real("inertia[1]", value[1]))
    return _real("inertia", value)


def _choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ConfigError(name, "one of " + ", ".join(repr(c) for c in choices), value)
    return value


def _json_float(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None
