"""``minimize``: one loop that runs any optimiser over a box, with the same early stopping,
checkpoints, progress bar, callback, seeds and result for every method.

Non-finite costs (nan, ±inf) are treated as +inf: worse than every finite cost, so they never
become a best.

A run can be checkpointed and resumed bit for bit; a checkpoint may carry a JSON description of
the problem it was written for (``minimize(problem=...)``), and a resume under another problem,
method or settings, a damaged file or one of an unknown format is refused with a
:class:`CheckpointError` naming the file. Ctrl-C raises :class:`SearchInterrupted`, which
carries the best found so far.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm.auto import tqdm  # a notebook bar under Jupyter, else the terminal one

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError, SearchInterrupted, ShapeError
from pdpso.optimizers import checkpoint as checkpoint_file
from pdpso.optimizers.base import (
    STOPPING_FIELDS,
    IterationInfo,
    Optimizer,
    Population,
    SearchHistory,
    SearchResult,
    StopReason,
    UserState,
    check_array,
    integer,
)
from pdpso.optimizers.checkpoint import (
    canonical_problem,
    check_problem,
    clip,
    damaged,
    from_json,
    is_int,
    is_number,
    problem_fingerprint,
    refuse_difference,
    to_json,
)
from pdpso.optimizers.cmaes import CMAESConfig
from pdpso.optimizers.de import DEConfig
from pdpso.optimizers.pso import PSOConfig

#: the methods known by name, and their settings classes
METHODS: dict[str, type] = {"pso": PSOConfig, "cmaes": CMAESConfig, "de": DEConfig}
#: what :func:`minimize` uses when given neither ``method`` nor ``config`` (see the guide's
#: optimiser table: IPOP-CMA-ES found the optimum of the test functions most often)
DEFAULT_METHOD = "cmaes"
_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")

CostFunction = Callable[..., ArrayLike]
Callback = Callable[[IterationInfo], bool | None]


def default_config(method: str) -> Optimizer:
    """The default settings of a method named in :data:`METHODS` (CMA-ES with IPOP restarts
    for ``minimize``'s default)."""
    if method == "cmaes":
        return CMAESConfig(restarts=9)
    return METHODS[method]()


def resolve(method: str | None, config: Any, *, name: str = "config") -> Optimizer:
    """The settings a ``(method, config)`` pair asks for; both may be None.

    Raises:
        ConfigError: an unknown method, a config that is no optimiser's settings, or a method
            name that disagrees with the config's.
    """
    if method is not None and (not isinstance(method, str) or method not in METHODS):
        raise ConfigError("method", "one of " + ", ".join(map(repr, METHODS)), method)
    if config is None:
        return default_config(DEFAULT_METHOD if method is None else method)
    if not isinstance(config, Optimizer):
        raise ConfigError(
            name,
            "optimiser settings (PSOConfig, CMAESConfig, DEConfig or an object with start, "
            "restore, to_dict, method and the stopping fields)",
            type(config).__name__,
        )
    if method is not None and config.method != method:
        raise ConfigError(
            "method", f"{config.method!r} (the method of {type(config).__name__})", method
        )
    return config


@strict_keywords
def minimize(
    f: CostFunction,
    bounds: Sequence[tuple[float, float]] | ArrayLike,
    config: Optimizer | None = None,
    *,
    method: str | None = None,
    rng: np.random.Generator | None = None,
    callback: Callback | None = None,
    checkpoint: str | os.PathLike[str] | None = None,
    checkpoint_every: int = 10,
    resume: str | os.PathLike[str] | None = None,
    progress: bool = False,
    thresholds: bool = False,
    problem: Mapping[str, Any] | None = None,
    user_state: UserState | None = None,
) -> SearchResult:
    """Minimise ``f`` over the box ``bounds`` with a population-based optimiser.

    Args:
        f: objective. Called ``f(X)`` with a population's positions ``X``, a read-only float
            array of shape (P, D); returns the costs, shape (P,). With ``thresholds=True`` it
            is called ``f(X, limits)``, see below.
        bounds: the box, a sequence of D ``(lo, hi)`` pairs or an array of shape (D, 2), finite,
            ``lo < hi``. Positions never leave it.
        config: the optimiser's settings: :class:`~pdpso.PSOConfig`,
            :class:`~pdpso.CMAESConfig`, :class:`~pdpso.DEConfig` or an object that follows
            :class:`~pdpso.optimizers.base.Optimizer`. Default: ``method``'s defaults.
        method: ``"pso"``, ``"cmaes"`` or ``"de"``; with ``config`` it must name the config's
            method. Neither given: :data:`DEFAULT_METHOD`, CMA-ES with IPOP restarts
            (``CMAESConfig(restarts=9)``), chosen from the guide's optimiser table.
        rng: random generator to use instead of ``np.random.default_rng(config.seed)``; it is
            advanced by the run. Ignored when resuming (the checkpoint's state is restored).
        callback: called after every iteration (the first included) with an
            :class:`IterationInfo`; returning True stops the run with reason ``"callback"``.
        checkpoint: file to write the optimiser's full state to (NPZ, no pickle) every
            ``checkpoint_every`` iterations, at the end, and when a KeyboardInterrupt stops the
            run (a :class:`SearchInterrupted` is then raised). Every write holds the last
            completed iteration, wherever the interrupt lands, and is atomic (a temporary file
            in the same folder, then ``os.replace``): an interrupted write leaves the previous
            file. Not a folder.
        checkpoint_every: iterations between checkpoint writes, >= 1.
        resume: checkpoint file to continue from. The result is bit-for-bit that of an
            uninterrupted run. ``problem``, the method, ``config`` and ``bounds`` must match
            the checkpoint's, except for the stopping fields of ``config`` (``iterations``,
            ``stall_iterations``, ``ftol``, ``max_evaluations``, ``time_limit``), so a larger
            budget continues a finished run (PSO's linear inertia schedule is then recomputed
            over the new ``iterations``). The saved state is checked (shapes, finite values,
            positions inside ``bounds``) before the run goes on. May be the same path as
            ``checkpoint``.
        progress: show a tqdm bar over iterations (over evaluations when the settings give
            only a ``max_evaluations`` budget) with the best cost.
        thresholds: early-stopping contract. ``f`` is called ``f(X, limits)`` where ``limits``
            (P,) are the candidates' thresholds: the cost each must beat to change the run
            (PSO: the particle's personal best; DE: just above its target's cost; CMA-ES: +inf,
            it ranks every candidate). For a candidate whose true cost is not below its
            threshold, ``f`` may stop early and return any value >= the threshold (a partial
            running cost, inf); the run is then exactly the same as with the full costs. Only
            ``SearchResult.costs`` shows the values returned.
        problem: what ``f`` computes, as a JSON-ready mapping (nested dicts, lists, strings,
            numbers, booleans, None), for example the settings of a simulation ``f`` runs. The
            optimiser does not read it: it is stored in the checkpoint's metadata with its
            :func:`~pdpso.optimizers.checkpoint.problem_fingerprint`, and a resume compares it
            with the checkpoint's, so that a run is never continued under another problem. A
            resume with a problem refuses a checkpoint that records none (written without
            ``problem``) and the other way round. None: nothing beyond
            the settings and ``bounds`` is checked.
        user_state: state of the caller's own that goes with the run, such as counters ``f``
            keeps (see :class:`~pdpso.optimizers.base.UserState`): its ``state()`` is taken
            after every completed iteration and saved with it, and a resume hands the saved one
            to its ``restore()``, so the caller's counters cover the whole run. None: none.

    Returns:
        The best position and cost, the history and the reason for stopping.

    Raises:
        ConfigError: bad ``bounds`` (named ``bounds`` or ``bounds[i]``), bad arguments, ``f``
            returning something that is not P finite-or-not floats (named
            ``return value of f``).
        CheckpointError: a ``resume`` file that is missing, a folder, damaged (unreadable,
            missing entries, NaN, positions outside the bounds), of an unknown format, or
            written for another ``problem``, method, ``config`` or ``bounds``, or recording no
            valid state for ``user_state``; the message names the file and, for a mismatch,
            the first field that differs with both values.
        SearchInterrupted: a KeyboardInterrupt (Ctrl-C) stopped the run; it carries the
            result up to the last completed iteration.
    """
    cfg = resolve(method, config)
    if not callable(f):
        raise ConfigError("f", "a callable f(X) -> costs", f)
    if callback is not None and not callable(callback):
        raise ConfigError("callback", "a callable or None", callback)
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise ConfigError("rng", "a numpy.random.Generator or None", rng)
    checkpoint_every = integer("checkpoint_every", checkpoint_every, 1)
    lo, hi = _check_bounds(bounds)
    described = None if problem is None else canonical_problem(problem)
    checkpoint_path = None if checkpoint is None else Path(checkpoint)
    if checkpoint_path is not None and not checkpoint_path.parent.is_dir():
        raise ConfigError("checkpoint", "a file path in an existing folder", str(checkpoint))
    if checkpoint_path is not None and checkpoint_path.is_dir():
        raise ConfigError("checkpoint", "a file path, not a folder", f"{checkpoint} (a folder)")

    if user_state is not None and not isinstance(user_state, UserState):
        raise ConfigError(
            "user_state", "an object with state() and restore(state), or None", user_state
        )

    began = time.perf_counter()
    run = _Run(
        f,
        lo,
        hi,
        cfg,
        thresholds,
        checkpointing=checkpoint_path is not None,
        user_state=user_state,
    )
    if resume is not None:
        run.load(Path(resume), described)
    else:
        run.begin(rng if rng is not None else np.random.default_rng(cfg.seed))

    def elapsed() -> float:
        return run.elapsed_before + (time.perf_counter() - began)

    def save() -> None:
        if checkpoint_path is not None:
            run.save(checkpoint_path, elapsed(), described)

    by_evaluations = cfg.iterations is None
    bar = tqdm(
        total=cfg.max_evaluations if by_evaluations else cfg.iterations,
        initial=run.done.n_evaluations if by_evaluations else run.done.n_iterations,
        disable=not progress,
        desc=cfg.method,
        unit="eval" if by_evaluations else "it",
    )

    def after_iteration(size: int) -> StopReason | None:
        done = run.done
        if progress:
            bar.update(size if by_evaluations else 1)
            bar.set_postfix(best=f"{done.cost:.6g}")
        if done.n_iterations % checkpoint_every == 0:
            save()
        if callback is not None:
            position = done.position.copy()
            position.flags.writeable = False
            info = IterationInfo(
                iteration=done.n_iterations - 1,
                best_cost=done.cost,
                best_position=position,
                n_evaluations=done.n_evaluations,
                elapsed=elapsed(),
            )
            if callback(info) is True:
                return "callback"
        return run.stop_reason(elapsed())

    reason: StopReason | None = None if run.done.n_iterations == 0 else run.stop_reason(elapsed())
    try:
        while reason is None:
            size = run.step()
            reason = after_iteration(size)
        save()
    except KeyboardInterrupt as e:
        # Saves and the result read run.done, the last completed iteration, which an iteration
        # replaces in one assignment at its end: whatever the interrupt cut short is not in it.
        if run.done.n_iterations == 0:
            raise SearchInterrupted(None) from e
        written = None
        try:
            save()
            written = checkpoint_path
        except KeyboardInterrupt:
            pass  # a second Ctrl-C during the write: the best so far still reaches the caller
        raise SearchInterrupted(run.result("interrupted", elapsed()), written) from e
    finally:
        bar.close()
    return run.result(reason, elapsed())


@dataclass(frozen=True)
class _Done:
    """The run after its last completed iteration, what saves, the stopping rules and an
    interrupted run's result read. The live population and generator run ahead of it inside an
    iteration, where an interrupt may land anywhere; it is only replaced whole, by the next.

    Attributes:
        n_iterations: iterations completed; the history's first ``n_iterations`` entries are
            theirs.
        n_evaluations: objective evaluations in them.
        stall_reference: best cost at the last significant improvement.
        stall_count: iterations since then.
        position: the best position, shape (D,) (a copy).
        cost: its cost.
        saved: when a checkpoint will be written, copies of what the live objects cannot give
            back: the method's arrays and JSON state, the generator's state and the user state.
    """

    n_iterations: int
    n_evaluations: int
    stall_reference: float
    stall_count: int
    position: NDArray[np.float64]
    cost: float
    saved: tuple[dict[str, NDArray[Any]], dict[str, Any], Any, Any] | None


class _Run:
    """The driver's state: the method's population and the generator (live, inside an
    iteration), the last completed iteration (:class:`_Done`) and the history."""

    def __init__(
        self,
        f: CostFunction,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        cfg: Optimizer,
        thresholds: bool,
        *,
        checkpointing: bool,
        user_state: UserState | None,
    ) -> None:
        self.f, self.lo, self.hi, self.span, self.cfg = f, lo, hi, hi - lo, cfg
        self.thresholds = thresholds
        self.checkpointing = checkpointing  # whether completed iterations are kept to save
        self.user_state = user_state
        self.elapsed_before = 0.0
        # Only ever appended to; entries past done.n_iterations belong to no completed iteration.
        self.series: dict[str, list[float]] = {k: [] for k in _HISTORY}
        self.positions: list[NDArray[np.float64]] = []
        self.costs: list[NDArray[np.float64]] = []
        self.population: Population
        self.done = _Done(0, 0, math.inf, 0, (lo + hi) / 2, math.inf, None)

    def begin(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.population = self.cfg.start(self.lo, self.hi, rng)

    def _saved(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any], Any, Any] | None:
        """Copies of the live state at the end of an iteration, for the checkpoint (None when
        no checkpoint is written)."""
        if not self.checkpointing:
            return None
        arrays, state = self.population.state()
        user = None if self.user_state is None else self.user_state.state()
        return (
            {k: np.array(v) for k, v in arrays.items()},
            json.loads(json.dumps(state)),
            to_json(self.rng.bit_generator.state),
            None if user is None else json.loads(json.dumps(user)),
        )

    def step(self) -> int:
        """Ask, evaluate and tell one population, then commit the iteration; returns its size."""
        before = self.done
        x, limits = self.population.ask()
        costs = self._evaluate(x, limits)
        self.population.tell(x, costs)
        position, best = self.population.best()
        reference, stalled = before.stall_reference, before.stall_count + 1
        if math.isinf(reference):
            significant = best < reference
        else:
            significant = reference - best > self.cfg.ftol * (1.0 + abs(reference))
        if significant:
            reference, stalled = float(best), 0
        kept = self.population.kept_costs()
        deviation = (x - x.mean(axis=0)) / self.span
        row = {
            "best": float(best),
            "mean": float(kept.mean()),
            "median": float(np.median(kept)),
            "diversity": float(np.sqrt((deviation**2).mean(axis=1)).mean()),
        }
        for name, value in row.items():
            self.series[name].append(value)
        if self.cfg.record_positions:
            self.positions.append(np.array(x))
            self.costs.append(costs)
        self.done = _Done(
            before.n_iterations + 1,
            before.n_evaluations + len(x),
            reference,
            stalled,
            np.array(position, dtype=float),
            float(best),
            self._saved(),
        )
        return len(x)

    def stop_reason(self, elapsed: float) -> StopReason | None:
        cfg, done = self.cfg, self.done
        if cfg.iterations is not None and done.n_iterations >= cfg.iterations:
            return "iterations"
        if cfg.stall_iterations is not None and done.stall_count >= cfg.stall_iterations:
            return "stall"
        if self.population.converged():
            return "converged"
        if (
            cfg.max_evaluations is not None
            and done.n_evaluations + self.population.size() > cfg.max_evaluations
        ):
            return "max_evaluations"
        if cfg.time_limit is not None and elapsed >= cfg.time_limit:
            return "time_limit"
        return None

    def _evaluate(self, x: NDArray[np.float64], limits: NDArray[np.float64]) -> NDArray[np.float64]:
        p = len(x)
        view = x.view()
        view.flags.writeable = False
        if self.thresholds:
            limits = limits.copy()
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

    def history(self) -> SearchHistory:
        n = self.done.n_iterations
        return SearchHistory(**{k: np.array(v[:n], dtype=float) for k, v in self.series.items()})

    def recorded(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The completed iterations' positions (I, P, D) and costs (I, P)."""
        n = self.done.n_iterations
        return np.array(self.positions[:n]), np.array(self.costs[:n])

    def result(self, reason: StopReason, wall_time: float) -> SearchResult:
        done = self.done
        positions, costs = self.recorded() if self.cfg.record_positions else (None, None)
        return SearchResult(
            position=done.position.copy(),
            cost=done.cost,
            history=self.history(),
            n_evaluations=done.n_evaluations,
            n_iterations=done.n_iterations,
            stop_reason=reason,
            wall_time=wall_time,
            positions=positions,
            costs=costs,
            method=self.cfg.method,
        )

    # --- checkpoints -------------------------------------------------------------------

    def save(self, path: Path, elapsed: float, problem: dict[str, Any] | None) -> None:
        """Write the last completed iteration (nothing of one in progress) to ``path``."""
        done = self.done
        arrays, state, rng_state, user = done.saved
        history = self.history()
        arrays = {
            **arrays,
            "stall_reference": np.array(done.stall_reference),
            "bounds": np.stack([self.lo, self.hi], axis=1),
            **{f"history_{k}": getattr(history, k) for k in _HISTORY},
        }
        if self.cfg.record_positions:
            arrays["record_positions"], arrays["record_costs"] = self.recorded()
        meta = {
            "problem": problem,
            "problem_fingerprint": None if problem is None else problem_fingerprint(problem),
            "method": self.cfg.method,
            "config": self.cfg.to_dict(),
            "n_iterations": done.n_iterations,
            "n_evaluations": done.n_evaluations,
            "stall_count": done.stall_count,
            "elapsed": elapsed,
            "rng_state": rng_state,
            "state": state,
            "user_state": user,
        }
        checkpoint_file.write(path, arrays, meta)

    def load(self, path: Path, problem: dict[str, Any] | None) -> None:
        """Read, check and restore a checkpoint; every way it can fail is a CheckpointError."""
        arrays, meta = checkpoint_file.read(path)
        check_problem(path, meta, problem)
        cfg = self.cfg
        saved_method = meta.get("method")
        if not isinstance(saved_method, str):
            raise damaged(path, "it records no method ('method')")
        refuse_difference(path, "another method", {"method": saved_method}, {"method": cfg.method})
        config = meta.get("config")
        if not isinstance(config, dict):
            raise damaged(path, f"it records no {cfg.method} settings ('config')")
        kept = {k: v for k, v in config.items() if k not in STOPPING_FIELDS}
        refuse_difference(
            path,
            f"other {cfg.method} settings",
            {"config": kept},
            {"config": cfg.to_dict(stopping=False)},
        )
        if "bounds" not in arrays:
            raise damaged(path, "it has no 'bounds' array")
        here = np.stack([self.lo, self.hi], axis=1).tolist()
        refuse_difference(
            path, "other bounds", {"bounds": arrays["bounds"].tolist()}, {"bounds": here}
        )
        n, stall_count, elapsed = (meta.get(k) for k in ("n_iterations", "stall_count", "elapsed"))
        if not is_int(n) or n < 1:
            raise damaged(path, f"n_iterations is {n!r}, expected an integer >= 1")
        if not is_int(stall_count) or not 0 <= stall_count < n:
            raise damaged(path, f"stall_count is {stall_count!r}, expected 0 … {n - 1}")
        if not is_number(elapsed) or not (math.isfinite(elapsed) and elapsed >= 0):
            raise damaged(path, f"elapsed is {elapsed!r}, expected a time >= 0 [s]")
        evaluations = meta.get("n_evaluations")
        if not is_int(evaluations) or evaluations < n:
            raise damaged(path, f"n_evaluations is {evaluations!r}, expected an integer >= {n}")
        try:
            rng_state = from_json(meta["rng_state"])
            name = rng_state["bit_generator"]
            if name not in _BIT_GENERATORS:
                raise ValueError(name)
            generator = np.random.Generator(getattr(np.random, name)())
            generator.bit_generator.state = rng_state
        except (KeyError, TypeError, ValueError, AttributeError) as e:
            raise damaged(path, "its random generator state is not valid") from e
        state = meta.get("state", {})
        if not isinstance(state, dict):
            raise damaged(path, "its 'state' is not a JSON object")
        # the driver's count goes with the method's own state (PSO's inertia schedule reads it)
        state = {**state, "n_iterations": n}
        self.population = cfg.restore(self.lo, self.hi, generator, arrays, state, path)
        check_array(path, arrays, "stall_reference", (), costs=True)
        series = {
            k: check_array(path, arrays, f"history_{k}", (n,), costs=k != "diversity")
            for k in _HISTORY
        }
        if not np.isfinite(series["diversity"]).all():
            raise damaged(path, "history_diversity holds NaN or inf")
        if series["best"][-1] != self.population.best()[1]:
            raise damaged(path, "its history does not end at the best of its personal bests")
        if cfg.record_positions:
            p, d = self.population.size(), len(self.lo)
            recorded = check_array(
                path, arrays, "record_positions", (n, p, d), finite=True, box=(self.lo, self.hi)
            )
            self.positions = list(recorded)
            self.costs = list(check_array(path, arrays, "record_costs", (n, p), costs=True))
        if self.user_state is not None:
            user = meta.get("user_state")
            if not isinstance(user, dict):
                raise damaged(path, "it records no user state ('user_state') to restore")
            try:
                self.user_state.restore(user)
            except (KeyError, TypeError, ValueError) as e:
                raise damaged(path, f"its user state is not valid ({clip(str(e))})") from e
        self.rng = generator
        self.elapsed_before = float(elapsed)
        self.series = {k: [float(v) for v in a] for k, a in series.items()}
        position, cost = self.population.best()
        self.done = _Done(
            n,
            evaluations,
            float(arrays["stall_reference"]),
            stall_count,
            np.array(position, dtype=float),
            float(cost),
            self._saved(),
        )


_HISTORY = ("best", "mean", "median", "diversity")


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
