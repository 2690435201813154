"""Gain tuning: a particle swarm (the paper's method), CMA-ES or differential evolution over
batched closed-loop simulations, and optionally an exact-gradient polish
(:mod:`pdpso.tuning.polish`).

``tune(experiment, bounds)`` searches the gains of a :class:`~pdpso.ComputedTorque` controller
for one :class:`~pdpso.sim.experiment.Experiment`. Each iteration of the optimiser is one batched
:func:`pdpso.simulate` of that experiment over its whole population, keeping running costs only
(no trajectories). The objective is the sum over joints of the paper's RMS error
(eqs. (17)–(18)) or of IAE / ISE / ITAE, plus ``effort_weight`` · Σ_j RMS(τ_j). Diverged runs cost
inf. Because every objective only grows as the simulation advances, a candidate whose partial cost
already reaches its threshold (a particle's personal best, a DE target's cost) is stopped early
without changing the search.

A checkpoint of a tuning run records the whole problem (:func:`tuning_problem`), so resuming it
under another arm, reference, objective, bounds or search space is refused; Ctrl-C raises
:class:`~pdpso.exceptions.TuningInterrupted` with the best gains found so far.
"""

from __future__ import annotations

import importlib.metadata
import inspect
import json
import platform
import re
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pdpso.checks import choice, flag, jsonable, real, strict_keywords
from pdpso.exceptions import (
    ConfigError,
    SearchInterrupted,
    ShapeError,
    TuningInterrupted,
    UnknownOptionError,
)
from pdpso.files import atomic_write, check_writable
from pdpso.model.arm import Arm
from pdpso.optimizers import METHODS, Optimizer, PSOConfig, SearchResult, minimize
from pdpso.optimizers.checkpoint import problem_fingerprint
from pdpso.optimizers.driver import resolve
from pdpso.sim.controllers import ComputedTorque
from pdpso.sim.experiment import Experiment
from pdpso.sim.limits import LimitReport
from pdpso.sim.result import SimResult
from pdpso.sim.simulator import _refuse_settings, simulate
from pdpso.tuning import batch as robust
from pdpso.tuning.batch import Aggregate, Batch, RobustReport
from pdpso.tuning.cost import PENALTY, Objective
from pdpso.tuning.executors import get_executor
from pdpso.tuning.margins import GAIN_MARGIN, PHASE_MARGIN, margin_violation, stable_bandwidth
from pdpso.tuning.polish import PolishReport, refine
from pdpso.tuning.scenarios import Scenarios
from pdpso.tuning.sensitivity import check_supported, cost_gradient

Array = np.ndarray
GAIN_NAMES = ("kp", "kd", "ki")
#: the natural coordinates of a joint's gains: Kp = ω², Kd = 2ζω, Ki = κω³
NATURAL_NAMES = ("omega", "zeta", "kappa")


@strict_keywords
@dataclass
class TuningResult:
    """Outcome of :func:`tune`.

    Attributes:
        gains: the best gains, ``{"kp", "kd", "ki"}`` arrays of shape (n,).
        cost: their objective value (as evaluated inside the search).
        pso: the optimiser's :class:`~pdpso.optimizers.base.SearchResult` (history,
            evaluations, stop reason, ``method``), whichever optimiser ran (also
            :attr:`search`).
        simulation: the best gains' closed loop, recorded, on the same experiment.
        experiment: the experiment tuned on; ``simulate(result.experiment,
            result.controller())`` re-runs the best gains.
        config: every setting of the run (JSON-ready): the experiment's dict and the search's.
        versions: pdpso, Pinocchio, numpy, scipy and Python versions.
        timings: wall times [s] of the search and of the final simulation.
        early_stopped: how many simulations stopped early because they could not win.
        robust: with ``scenarios``: the best and the nominal-tuned gains' costs on every
            scenario (:class:`pdpso.tuning.batch.RobustReport`); None otherwise.
        polish: with ``polish=True``: the exact-gradient refinement's
            :class:`~pdpso.tuning.polish.PolishReport` (the cost before and after, the simulations
            each took); None otherwise.
    """

    gains: dict[str, Array]
    cost: float
    pso: SearchResult
    simulation: SimResult
    experiment: Experiment
    config: dict[str, Any]
    versions: dict[str, str]
    timings: dict[str, float] = field(default_factory=dict)
    early_stopped: int = 0
    robust: RobustReport | None = None
    polish: PolishReport | None = None

    @property
    def search(self) -> SearchResult:
        """The optimiser's result (the same object as :attr:`pso`)."""
        return self.pso

    def controller(self) -> ComputedTorque:
        """A :class:`ComputedTorque` with the tuned gains (the experiment's torque limit applies
        when it is simulated on :attr:`experiment`)."""
        return ComputedTorque(self.gains["kp"], self.gains["kd"], self.gains["ki"])

    @property
    def diverged(self) -> bool:
        """Whether no gain set in the search gave a finite cost."""
        return not np.isfinite(self.cost)

    @property
    def limits(self) -> LimitReport:
        """How the best gains' run used the plant's limits (:meth:`SimResult.limits`)."""
        return self.simulation.limits()

    def joints(self) -> dict[str, dict[str, Any]]:
        """Per joint (name → values, JSON-ready): the gains, RMS and peak tracking error
        [rad or m], peak |τ| [N·m or N] and its ratio to the effort limit, the fraction of time
        saturated, peak |q̇| over the velocity limit and the worst position-limit excursion."""
        sim = self.simulation
        rms = sim.rms()[0]
        peak_e = np.nanmax(np.abs(sim.error[0]), axis=0)
        peak_tau = np.nanmax(np.abs(sim.tau[0]), axis=0)
        use = sim.limits().item(0)
        out = {}
        for j, name in enumerate(sim.joint_names):
            out[name] = {
                **{k: float(v[j]) for k, v in self.gains.items()},
                "rms_error": _finite_or_none(rms[j]),
                "peak_error": _finite_or_none(peak_e[j]),
                "peak_torque": _finite_or_none(peak_tau[j]),
                "torque_ratio": use[name]["effort"],
                "saturated": use[name]["saturated"],
                "velocity_ratio": use[name]["velocity"],
                "position_excursion": use[name]["excursion"],
            }
        return out

    @strict_keywords
    def save_gains(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write the gains, keyed by joint name, to a small file for a robot's controller
        configuration: YAML for a ``.yaml``/``.yml`` path, JSON otherwise; written atomically.

        Args:
            path: the file.
            overwrite: replace an existing file (otherwise that is an error).

        Raises:
            ConfigError: the file exists (without ``overwrite``) or cannot be written.
        """
        path = Path(path)
        if path.exists() and not overwrite:
            raise ConfigError(str(path), "a new file (or overwrite=True)", "an existing file")
        check_writable(path.parent, "path")
        names = self.simulation.joint_names
        table = {
            name: {k: float(v[j]) for k, v in self.gains.items()} for j, name in enumerate(names)
        }
        if path.suffix in (".yaml", ".yml"):
            lines = ["# computed-torque gains tuned by pdpso: kp [1/s²], kd [1/s], ki [1/s³]"]
            for name, gains in table.items():
                lines.append(f"{name}:")
                lines += [f"  {k}: {v!r}" for k, v in gains.items()]
            text = "\n".join(lines) + "\n"
        else:
            text = json.dumps(table, indent=2) + "\n"
        try:
            return atomic_write(path, text)
        except OSError as e:
            raise ConfigError(str(path), "a writable file path", e.strerror or str(e)) from e

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no time series)."""
        return {
            "gains": {k: v.tolist() for k, v in self.gains.items()},
            "joints": self.joints() if self.simulation.recorded else None,
            "controller": self.controller().to_dict(),
            "cost": _finite_or_none(self.cost),
            "rms": [_finite_or_none(x) for x in self.simulation.rms()[0]],
            "pso": self.pso.to_dict(),
            "early_stopped_simulations": self.early_stopped,
            "robust": None if self.robust is None else self.robust.to_dict(),
            "polish": None if self.polish is None else self.polish.to_dict(),
            "config": self.config,
            "versions": self.versions,
            "timings": self.timings,
        }


def _robust_report(
    exp: Experiment,
    bounds: Any,
    scenarios: Scenarios,
    combine: Aggregate,
    nominal_gains: Mapping[str, Any] | None,
    best: dict[str, Array],
    ex: Any,
    batch: Batch,
    search: dict[str, Any],
) -> RobustReport:
    """The best gains beside the nominal-tuned ones, on every scenario (no early stopping)."""
    if nominal_gains is None:
        nominal = tune(exp, bounds, executor=ex, **search).gains
    else:
        nominal = _given_gains(nominal_gains, exp.n)
    both = {k: np.stack([best[k], nominal[k]]) for k in GAIN_NAMES}
    costs, _ = robust.evaluate(ex, batch, both)
    return RobustReport(
        scenarios=scenarios.samples,
        aggregate=combine,
        gains={k: v.copy() for k, v in best.items()},
        costs=costs[0],
        nominal_gains=nominal,
        nominal_costs=costs[1],
    )


def _given_gains(gains: Mapping[str, Any], n: int) -> dict[str, Array]:
    """``nominal_gains`` as (n,) arrays per name (ki = 0 when absent)."""
    if not isinstance(gains, Mapping) or not {"kp", "kd"} <= set(gains):
        raise ConfigError("nominal_gains", "a mapping with 'kp' and 'kd' (and 'ki')", gains)
    out = {}
    for k in GAIN_NAMES:
        try:
            value = np.broadcast_to(np.asarray(gains.get(k, 0.0), dtype=float), (n,)).copy()
        except (TypeError, ValueError) as e:
            raise ShapeError(
                f"nominal_gains[{k!r}]", f"a number or ({n},) numbers", gains[k]
            ) from e
        if not np.all(np.isfinite(value)):
            raise ConfigError(f"nominal_gains[{k!r}]", "finite gains", gains[k])
        out[k] = value
    return out


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def versions() -> dict[str, str]:
    """Versions of the libraries a result depends on."""
    out = {"python": platform.python_version()}
    for dist in ("pdpso", "pin", "numpy", "scipy"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = "unknown"
    return out


@dataclass(frozen=True)
class GainLayout:
    """How a particle's coordinates map to gains.

    ``"shared"``: one kp, kd (, ki) for every joint — the paper's 2-dimensional search;
    ``"per_joint"``: kp_1 … kp_n, kd_1 … kd_n (, ki_1 … ki_n). With the natural names
    (``omega``, ``zeta``, ``kappa``) the coordinates are each joint's error-loop natural
    frequency ω [rad/s], damping ratio ζ and integral ratio κ: Kp = ω², Kd = 2ζω, Ki = κω³.
    """

    names: tuple[str, ...]
    n: int
    per_joint: bool

    @property
    def dim(self) -> int:
        return len(self.names) * (self.n if self.per_joint else 1)

    def labels(self) -> list[str]:
        if not self.per_joint:
            return list(self.names)
        return [f"{g}[{j}]" for g in self.names for j in range(self.n)]

    @property
    def natural(self) -> bool:
        """Whether the coordinates are (ω, ζ, κ) rather than (Kp, Kd, Ki)."""
        return self.names[0] == "omega"

    def split(self, x: Array) -> dict[str, Array]:
        """Particles (P, D) -> gains (P, n) per name (ki = 0 when not searched)."""
        x = np.atleast_2d(x)
        width = self.n if self.per_joint else 1
        out = {}
        for i, name in enumerate(self.names):
            block = x[:, i * width : (i + 1) * width]
            out[name] = np.ascontiguousarray(np.broadcast_to(block, (x.shape[0], self.n)))
        if self.natural:
            w, zeta = out.pop("omega"), out.pop("zeta")
            kappa = out.pop("kappa", None)
            out = {"kp": w * w, "kd": 2 * zeta * w}
            if kappa is not None:
                out["ki"] = kappa * w**3
        out.setdefault("ki", np.zeros((x.shape[0], self.n)))
        return out

    def gains(self, position: Array) -> dict[str, Array]:
        """One position (D,) -> gains (n,) per name (``kp``, ``kd``, ``ki``)."""
        return {k: v[0] for k, v in self.split(np.asarray(position)[None, :]).items()}

    def box(self, bounds: Mapping[str, Any]) -> list[tuple[float, float]]:
        """Bounds dict -> list of (lo, hi) per coordinate, validated."""
        if not isinstance(bounds, Mapping):
            raise ConfigError("bounds", "a mapping like {'kp': (lo, hi), 'kd': (lo, hi)}", bounds)
        unknown = sorted(set(bounds) - set(GAIN_NAMES) - set(NATURAL_NAMES))
        if unknown:
            raise ConfigError("bounds", f"keys among {', '.join(self.names)}", unknown)
        missing = [name for name in self.names if name not in bounds]
        if missing:
            raise ConfigError(
                "bounds", f"a range for each of {', '.join(self.names)}", f"no {missing[0]!r}"
            )
        extra = [name for name in bounds if name not in self.names]
        if extra:
            raise ConfigError(
                "bounds", f"only {', '.join(self.names)} for these terms", f"also {extra[0]!r}"
            )
        box: list[tuple[float, float]] = []
        for name in self.names:
            try:
                arr = np.asarray(bounds[name], dtype=float)
            except (TypeError, ValueError) as e:
                raise ConfigError(f"bounds[{name!r}]", "numbers (lo, hi)", bounds[name]) from e
            if arr.shape == (2,):
                pairs = np.tile(arr, (self.n if self.per_joint else 1, 1))
            elif self.per_joint and arr.shape == (self.n, 2):
                pairs = arr
            else:
                want = f"(lo, hi) or {self.n} such pairs" if self.per_joint else "(lo, hi)"
                raise ShapeError(f"bounds[{name!r}]", want, arr.shape)
            for lo, hi in pairs:
                if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
                    raise ConfigError(
                        f"bounds[{name!r}]", "finite 0 <= lo < hi", (float(lo), float(hi))
                    )
                box.append((float(lo), float(hi)))
        return box


#: the positional parameters of the older form ``tune(arm, reference, bounds, ...)`` after bounds
LEGACY_POSITIONAL = (
    "objective",
    "gains",
    "controller",
    "pso",
    "t_final",
    "q0",
    "v0",
    "disturbance",
    "plant",
    "torque_limit",
    "effort_weight",
    "integrator",
)
#: the older form's names for ``sharing``, ``terms`` (and ``model``: the controller's own arm)
LEGACY_NAMES = {"gains": "sharing", "controller": "terms"}


@strict_keywords(
    options=[*(f for f in Experiment.__dataclass_fields__ if f != "arm"), *LEGACY_NAMES, "model"]
)
def tune(
    experiment: Experiment | Arm,
    bounds: Mapping[str, Any] | Any = None,
    *args: Any,
    objective: str = "rms",
    effort_weight: float = 0.0,
    sharing: str | None = None,
    terms: str = "pd",
    constraints: str = "penalty",
    max_saturation: float = 0.01,
    stability_margin: float | None = GAIN_MARGIN,
    phase_margin: float | None = PHASE_MARGIN,
    scenarios: Scenarios | None = None,
    aggregate: str = "mean",
    alpha: float = 0.9,
    nominal_gains: Mapping[str, Any] | None = None,
    executor: Any = "local",
    workers: int | None = None,
    optimizer: str | Optimizer = "pso",
    pso: PSOConfig | None = None,
    polish: bool = False,
    early_stopping: bool = True,
    progress: bool = False,
    checkpoint=None,
    checkpoint_every: int = 10,
    resume=None,
    callback=None,
    **settings: Any,
) -> TuningResult:
    """Tune computed-torque gains by PSO (or another optimiser) over closed-loop simulations.

    Every particle is one gain set; each iteration simulates all of them in one batch of
    ``experiment`` (its arm is the controller's model, its plant, loads, torque limit and
    control rate are what the gains meet) and scores them by ``objective``.

    The older form ``tune(arm, reference, bounds, objective, gains, controller, pso, t_final,
    q0, v0, disturbance, plant, torque_limit, effort_weight, integrator, **settings)`` is a thin
    wrapper: it builds the :class:`~pdpso.sim.experiment.Experiment` from those names (and any
    Experiment field given as a keyword; ``model=`` is the controller's own arm, which becomes the
    experiment's arm, with ``arm`` as the plant) and tunes on it. ``gains=`` and ``controller=``
    are its names for ``sharing=`` and ``terms=``.

    Args:
        experiment: the experiment to tune on (or, in the older form, the arm).
        bounds: search ranges, ``{"kp": (lo, hi), "kd": (lo, hi)}`` (+ ``"ki"`` for PID), or
            in natural coordinates ``{"omega": (lo, hi), "zeta": (lo, hi)}`` (+ ``"kappa"``;
            Kp = ω², Kd = 2ζω, Ki = κω³, see :class:`GainLayout`); with
            ``sharing="per_joint"`` a range may also be n pairs, one per joint; None:
            :func:`default_bounds` (natural coordinates from the control rate, the latency and
            the stability margin under sampled control). (In the older form: the reference.)
        *args: the older form's positional arguments after ``reference``.
        objective: ``"rms"`` (the paper's eqs. (17)–(18), summed over joints), ``"iae"``,
            ``"ise"`` or ``"itae"``.
        effort_weight: weight of Σ_j RMS(τ_j) in the cost [rad/(N·m)], >= 0.
        sharing: ``"shared"`` (the same gains on every joint: the paper's 2-D search) or
            ``"per_joint"`` (2n dimensions, 3n for PID); None: shared for an arm of up to 2
            joints, per joint for more.
        terms: ``"pd"`` or ``"pid"`` (which gains are searched; ki = 0 for PD).
        constraints: ``"penalty"``: gain sets whose run leaves a position or velocity limit or
            saturates longer than ``max_saturation`` are infeasible (see
            :mod:`pdpso.tuning.cost` for the penalty); ``"off"``: the limits only saturate.
        max_saturation: the fraction of time an actuator may saturate in a feasible run.
        stability_margin: under sampled control, with ``constraints="penalty"``: a gain set
            whose sampled loop (the zero-order hold, the experiment's latency, an exact model:
            :mod:`pdpso.tuning.margins`) would lose stability with every gain multiplied by this
            factor
            is infeasible, costs :data:`~pdpso.tuning.cost.PENALTY` · (1 + Σ_j (ρ_j − 1)) over
            the joints whose loop at those gains has spectral radius ρ_j >= 1 (plus any phase
            margin shortfall), and is not simulated. The default 2
            (a 6 dB gain margin) keeps the gains stable on a plant of half the modelled
            inertia. None: no margin (the loop only has to be stable in simulation).
        phase_margin: under sampled control, with ``constraints="penalty"``: the phase margin
            [deg] a feasible gain set's sampled loop keeps on every joint
            (:func:`pdpso.tuning.margins.phase_margin`; a joint short of it adds (required − its
            margin) / required to the violation; not simulated), in (0, 180). A gain margin
            alone allows lightly damped loops (a 50 × 300 UR5 search with it alone ended with
            the sampled loop's poles at |z| up to 0.997); 30–60° is the usual requirement, 45°
            the default. None: none.
        scenarios: tune for robustness: every particle runs on each of the scenarios'
            perturbed plants (:meth:`pdpso.Scenarios.experiments`, the controller keeping the
            nominal model) in one batch of P × S items, and its cost is the ``aggregate`` of
            its S costs; the result's :attr:`TuningResult.robust` compares the best gains with
            the nominal-tuned ones scenario by scenario. None: tune on ``experiment`` alone.
            The scenarios must be built around ``experiment``.
        aggregate: ``"mean"``, ``"worst"`` or ``"cvar"`` over the scenarios
            (:class:`pdpso.tuning.batch.Aggregate`); early stopping stays exact for each.
        alpha: the CVaR level (``aggregate="cvar"``: the mean of the worst ⌈(1 − α) S⌉).
        nominal_gains: the nominal-tuned gains to compare the robust ones with
            (``{"kp", "kd"[, "ki"]}``, scalars or (n,)); None: found by a nominal search with
            the same settings (1/S of the robust search's work). Read only with ``scenarios``.
        executor: where the batch's chunks run: ``"local"`` (this process, one batch),
            ``"processes"`` (``workers`` worker processes, one per core by default), a
            ``dask.distributed.Client`` or a scheduler address (``"tcp://host:8786"``), or a
            :class:`pdpso.tuning.executors.Executor`. The results do not depend on it.
        workers: the number of worker processes for ``"processes"`` (None: one per core).
        optimizer: the global search: ``"pso"`` (pdpso's particle swarm, settings ``pso``),
            ``"cmaes"`` (CMA-ES with IPOP restarts, ``CMAESConfig(restarts=9)``), ``"de"``
            (differential evolution, :class:`~pdpso.DEConfig`'s defaults), or the settings
            object of any of them (or of a user's optimiser,
            :class:`~pdpso.optimizers.base.Optimizer`). Every one proposes a population per
            iteration, simulated in one batch, with the same early stopping (exact for
            each), checkpoints, progress bar and result; see the guide's optimiser table for
            how they compare.
        pso: the particle swarm's settings when ``optimizer="pso"``; None:
            :meth:`PSOConfig.paper() <pdpso.PSOConfig.paper>` (50 particles, 300 iterations,
            c1 = 1.5, c2 = 0.75, inertia 0.9 → 0.4, velocities flipped at a wall), which did as
            well as or better than ``PSOConfig()`` on the guide's tuning problems (whose
            optimum may lie on a bound of the box).
        polish: after the global search, refine its best gains by a bounded quasi-Newton
            method whose gradient is exact (the closed loop's forward sensitivities with
            Pinocchio's analytical derivatives, :mod:`pdpso.tuning.polish`): the last digits of an
            interior optimum for a few dozen simulations. The polished gains are simulated as
            the search simulates and kept only if their cost is lower;
            :attr:`TuningResult.polish` records both costs and the simulations each took. Not
            with ``scenarios``.
        early_stopping: stop simulations whose partial cost reaches their particle's personal
            best (exact: the search is unchanged).
        progress: show a progress bar over the optimiser's iterations.
        checkpoint: file to write the optimiser's state to every ``checkpoint_every`` iterations
            (see :func:`pdpso.minimize`); it records the whole problem (see
            :func:`tuning_problem`).
        checkpoint_every: iterations between checkpoints, >= 1.
        resume: a checkpoint file to continue from. It must have been written for the same
            problem: the same experiment (``Experiment.to_dict()``), bounds, objective, effort
            weight, sharing, terms, early stopping and optimiser settings, except its stopping
            fields (``iterations``, ``stall_iterations``, ``ftol``, ``max_evaluations``,
            ``time_limit``), which may change. A checkpoint that does not record its problem
            (written before checkpoints did) is refused.
        callback: called after every iteration with its :class:`~pdpso.pso.IterationInfo`.
        **settings: the older form's keyword settings; not allowed beside an Experiment.

    Returns:
        A :class:`TuningResult`; its ``simulation`` is the best gains' run on the same
        experiment, so its cost is the search's.

    Raises:
        ConfigError: a bad argument, or a ``resume`` checkpoint that is missing, damaged or of
            another problem (a :class:`~pdpso.exceptions.CheckpointError` naming the file and the
            first field that differs, with both values).
        TuningInterrupted: Ctrl-C (a KeyboardInterrupt) during the search or the final
            simulation; it carries the best gains so far (None if no iteration completed),
            their cost, the completed iterations and the checkpoint written, if any.
    """
    exp, bounds, given = _tuning_experiment(experiment, bounds, args, settings)
    objective = given.get("objective", objective)
    effort_weight = given.get("effort_weight", effort_weight)
    sharing = given.get("sharing", sharing)
    terms = given.get("terms", terms)
    pso = given.get("pso", pso)
    choice("terms", terms, ("pd", "pid"))
    if sharing is None:
        sharing = "shared" if exp.n <= 2 else "per_joint"
    choice("sharing", sharing, ("shared", "per_joint"))
    cost_fn = Objective(objective, effort_weight, constraints, max_saturation)
    if stability_margin is not None:
        stability_margin = real("stability_margin", stability_margin, "a factor >= 1 or None")
        if stability_margin < 1:
            raise ConfigError("stability_margin", "a factor >= 1 or None", stability_margin)
    if phase_margin is not None:
        phase_margin = real("phase_margin", phase_margin, "an angle in (0, 180) [deg] or None")
        if not 0 < phase_margin < 180:
            raise ConfigError("phase_margin", "an angle in (0, 180) [deg] or None", phase_margin)
    checked = constraints == "penalty" and exp.rate is not None
    margin = stability_margin if checked else None
    phase = phase_margin if checked else None
    early_stopping = flag("early_stopping", early_stopping)
    polish = flag("polish", polish)
    if polish and scenarios is not None:
        raise ConfigError("polish", "False with scenarios (the polish is for one experiment)", True)
    if polish:
        check_supported(exp, objective)  # before the search, not after it
    search_cfg = _search_settings(optimizer, pso)
    if bounds is None:
        bounds = default_bounds(exp, terms, margin)
    layout = GainLayout(search_names(bounds, terms), exp.n, per_joint=sharing == "per_joint")
    box = layout.box(bounds)
    problem = tuning_problem(
        exp, box, layout, objective, effort_weight, sharing, terms, early_stopping, search_cfg
    )
    if constraints != "penalty" or max_saturation != 0.01:  # older checkpoints stay valid
        problem["constraints"] = {"mode": constraints, "max_saturation": float(max_saturation)}
    if margin is not None:
        problem["stability_margin"] = margin
    if phase is not None:
        problem["phase_margin"] = phase
    combine = Aggregate(aggregate, alpha)
    if scenarios is not None:
        if not isinstance(scenarios, Scenarios):
            raise ConfigError("scenarios", "a pdpso.Scenarios (or None)", type(scenarios).__name__)
        if scenarios.experiment.fingerprint() != exp.fingerprint():
            raise ConfigError(
                "scenarios", "scenarios built around the experiment tuned on", "another experiment"
            )
        problem["scenarios"] = jsonable(scenarios.to_dict())
        problem["aggregate"] = combine.to_dict()
        batch = Batch(tuple(scenarios.experiments()), cost_fn)
    else:
        batch = Batch((exp,), cost_fn)
    counters = {"stopped": 0, "simulations": 0}
    n_scenarios = len(batch.experiments)

    started = time.perf_counter()
    with get_executor(executor, workers=workers) as ex:

        def evaluate(x: Array, pbest: Array | None = None) -> Array:
            gains = layout.split(x)
            out = np.empty(x.shape[0])
            run = np.ones(x.shape[0], bool)
            if margin is not None or phase is not None:
                short = margin_violation(
                    exp.control_period,
                    exp.sampling.delay,
                    **gains,
                    margin=1.0 if margin is None else margin,
                    phase=phase,
                )
                run = short == 0
                out[~run] = PENALTY * (1.0 + short[~run])
            if not run.any():
                return out
            limits = None
            if early_stopping and pbest is not None:
                limits = combine.scenario_threshold(pbest[run], n_scenarios)
            chosen = {k: v[run] for k, v in gains.items()}
            costs, stopped = robust.evaluate(ex, batch, chosen, limits)
            counters["stopped"] += stopped
            counters["simulations"] += costs.size
            out[run] = combine(costs)
            return out

        try:
            found = minimize(
                evaluate,
                box,
                search_cfg,
                callback=callback,
                checkpoint=checkpoint,
                checkpoint_every=checkpoint_every,
                resume=resume,
                progress=progress,
                thresholds=early_stopping,
                problem=problem,
            )
        except SearchInterrupted as e:
            raise _interrupted(layout, e.result, e.checkpoint) from e
        search_time = time.perf_counter() - started
        position, cost, polished = found.position, float(found.cost), None
        if polish:
            position, cost, polished = refine(
                lambda g: cost_gradient(
                    exp,
                    g["kp"],
                    g["kd"],
                    g["ki"],
                    objective=objective,
                    effort_weight=effort_weight,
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
        best = layout.gains(position)
        started = time.perf_counter()
        try:
            final = simulate(
                exp,
                ComputedTorque(best["kp"], best["kd"], best["ki"]),
                integrals=cost_fn.integrals,
            )
            report = None
            if scenarios is not None:
                report = _robust_report(
                    exp,
                    bounds,
                    scenarios,
                    combine,
                    nominal_gains,
                    best,
                    ex,
                    batch,
                    dict(
                        objective=objective,
                        effort_weight=effort_weight,
                        sharing=sharing,
                        terms=terms,
                        constraints=constraints,
                        max_saturation=max_saturation,
                        stability_margin=stability_margin,
                        phase_margin=phase_margin,
                        optimizer=search_cfg,
                        early_stopping=early_stopping,
                        progress=progress,
                    ),
                )
        except KeyboardInterrupt as e:
            # The search is complete (and its last checkpoint written): keep its answer.
            written = None if checkpoint is None else Path(checkpoint)
            raise _interrupted(layout, found, written) from e
    final.info["gains"] = {k: v.tolist() for k, v in best.items()}
    config = {
        "experiment": exp.to_dict(),
        "bounds": {name: np.asarray(bounds[name], dtype=float).tolist() for name in layout.names},
        "search_space": layout.labels(),
        "objective": objective,
        "effort_weight": effort_weight,
        "sharing": sharing,
        "terms": terms,
        "constraints": constraints,
        "max_saturation": max_saturation,
        "stability_margin": margin,
        "phase_margin": phase,
        "optimizer": search_cfg.method,
        search_cfg.method if search_cfg.method == "pso" else "search": search_cfg.to_dict(),
        "early_stopping": early_stopping,
        "polish": polish,
        "scenarios": None if scenarios is None else scenarios.to_dict(),
        "aggregate": combine.to_dict(),
        "executor": executor if isinstance(executor, str) else type(executor).__name__,
        "solver": exp.solver_used(),
        "final_cost": float(cost_fn.of(final)[0]),
        "problem_fingerprint": problem_fingerprint(problem),
    }
    return TuningResult(
        gains=best,
        cost=cost,
        pso=found,
        simulation=final,
        experiment=exp,
        config=jsonable(config),
        versions=versions(),
        timings={
            "search": search_time,
            "final_simulation": time.perf_counter() - started,
            "per_iteration": search_time / max(found.n_iterations, 1),
        },
        early_stopped=counters["stopped"],
        robust=report,
        polish=polished,
    )


#: the default box's top natural frequency, as a multiple of the sampled loop's stability limit
BOX_MARGIN = 1.25
#: the default range of each joint's damping ratio, and of its integral ratio κ = Ki / ω³
ZETA_RANGE = (0.3, 2.0)
KAPPA_RANGE = (0.0, 0.5)
#: the default box under continuous control (no rate to scale from): the paper's ranges
CONTINUOUS_BOUNDS = {"kp": (1.0, 1000.0), "kd": (1.0, 100.0), "ki": (0.0, 1000.0)}
#: the damping ratios over which the default box's top ω is the largest stability limit
_ZETA_GRID = np.linspace(*ZETA_RANGE, 35)


@strict_keywords
def default_bounds(
    experiment: Experiment, terms: str = "pd", stability_margin: float | None = GAIN_MARGIN
) -> dict[str, tuple[float, float]]:
    """The search box :func:`tune` uses when none is given.

    Under sampled control (period T, latency d periods) the search is in each joint's natural
    coordinates (see :class:`GainLayout`): ζ in :data:`ZETA_RANGE`, κ in :data:`KAPPA_RANGE`
    for PID, and ω in [1, :data:`BOX_MARGIN` · ω_m] with ω_m the largest natural frequency at
    which the zero-order-hold, delayed loop keeps the gain margin ``stability_margin`` for some
    ζ of that range (:func:`~pdpso.tuning.margins.stable_bandwidth`; with the default margin 2 and
    no
    latency ω_m ≈ √2/T, at ζ ≈ 1/(2√2); with one period of latency 0.35/T). Every gain set
    that keeps the margin :func:`tune` requires is inside the box, so the search is bounded
    from above by that margin, not by the box: with an exact model the error falls with the
    gains right up to the stability limit, so a search without a margin ends on that limit
    (UR5, 50 × 300 in an earlier box: ω = 625 rad/s, ζ = 0.80, 0.5 % below it), and one with
    margins on their edge (UR5, 50 × 300, gain margin alone: Kd T = 0.99–1.00 on every joint,
    ω = 543–705 rad/s of the box's 875, ζ = 0.36–0.46; with the default phase margin too: five
    joints at 45°, ω = 222–274 rad/s, ζ = 0.85–1.13). Under continuous control the paper's
    (Kp, Kd, Ki) ranges are used (:data:`CONTINUOUS_BOUNDS`).

    Args:
        experiment: the experiment (its resolved control rate and latency).
        terms: ``"pd"`` or ``"pid"``.
        stability_margin: the gain margin the box is drawn for (None: 1, the stability limit).
    """
    if experiment.rate is None:
        names = ("kp", "kd", "ki") if terms == "pid" else ("kp", "kd")
        return {k: CONTINUOUS_BOUNDS[k] for k in names}
    period, delay = experiment.control_period, experiment.sampling.delay
    margin = 1.0 if stability_margin is None else stability_margin
    w = BOX_MARGIN * max(stable_bandwidth(period, delay, z, margin) for z in _ZETA_GRID)
    box = {"omega": (1.0, float(w)), "zeta": ZETA_RANGE}
    if terms == "pid":
        box["kappa"] = KAPPA_RANGE
    return box


def search_names(bounds: Any, terms: str) -> tuple[str, ...]:
    """The coordinates a bounds mapping asks for: natural (omega, zeta[, kappa]) when it names
    them, else the gains (kp, kd[, ki])."""
    natural = isinstance(bounds, Mapping) and any(k in NATURAL_NAMES for k in bounds)
    if natural:
        return NATURAL_NAMES if terms == "pid" else NATURAL_NAMES[:2]
    return GAIN_NAMES if terms == "pid" else GAIN_NAMES[:2]


def tuning_problem(
    experiment: Experiment,
    box: list[tuple[float, float]],
    layout: GainLayout,
    objective: str,
    effort_weight: float,
    sharing: str,
    terms: str,
    early_stopping: bool,
    search: Optimizer,
) -> dict[str, Any]:
    """The description of a tuning problem that its checkpoints record (JSON-ready).

    Everything that decides what a particle costs, or where the swarm goes, is in it; the PSO's
    stopping fields are not (a resumed run may change them), nor are the progress bar or the
    checkpoint's path. A reference or load given as a bare callable is described by its
    ``repr`` without memory addresses (pdpso cannot look inside it), so it is compared by name.

    Args:
        experiment: the experiment tuned on; its :meth:`~pdpso.sim.experiment.Experiment.to_dict`.
        box: the search box, one ``(lo, hi)`` per coordinate (:meth:`GainLayout.box`).
        layout: the gains layout; its labels name the box's coordinates.
        objective: ``"rms"``, ``"iae"``, ``"ise"`` or ``"itae"``.
        effort_weight: weight of the RMS torque [rad/(N·m)].
        sharing: ``"shared"`` or ``"per_joint"``.
        terms: ``"pd"`` or ``"pid"``.
        early_stopping: whether simulations that cannot win are stopped early.
        search: the optimiser's settings.

    Returns:
        ``{"experiment", "objective", "effort_weight", "sharing", "terms", "search_space",
        "bounds", "early_stopping", "pso"}``, with ``bounds`` keyed by coordinate label; for
        another optimiser than PSO, ``"optimizer": {"method", "settings"}`` instead of
        ``"pso"`` (so PSO checkpoints written before there were others stay valid).
    """
    labels = layout.labels()
    return jsonable(
        {
            "experiment": _without_addresses(experiment.to_dict()),
            "objective": objective,
            "effort_weight": float(effort_weight),
            "sharing": sharing,
            "terms": terms,
            "search_space": labels,
            "bounds": {label: [lo, hi] for label, (lo, hi) in zip(labels, box, strict=True)},
            "early_stopping": early_stopping,
            **_search_problem(search),
        }
    )


def _search_problem(search: Optimizer) -> dict[str, Any]:
    settings = search.to_dict(stopping=False)
    if search.method == "pso":
        return {"pso": settings}
    return {"optimizer": {"method": search.method, "settings": settings}}


def _search_settings(optimizer: Any, pso: PSOConfig | None) -> Optimizer:
    """The optimiser settings ``tune(optimizer=, pso=)`` ask for."""
    if pso is not None and not isinstance(pso, PSOConfig):
        raise ConfigError("pso", "a pdpso.PSOConfig", type(pso).__name__)
    if isinstance(optimizer, str):
        if optimizer not in METHODS:
            raise ConfigError(
                "optimizer", "one of " + ", ".join(map(repr, METHODS)) + " or settings", optimizer
            )
        if optimizer == "pso":
            return PSOConfig.paper() if pso is None else pso
        config = None
    else:
        config = optimizer
    if pso is not None:
        raise ConfigError(
            "pso",
            "None unless optimizer='pso' (give another optimiser's settings as optimizer=)",
            "a PSOConfig",
        )
    return resolve(None if config is not None else optimizer, config, name="optimizer")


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


def _tuning_experiment(
    first: Experiment | Arm, bounds: Any, args: tuple, settings: dict[str, Any]
) -> tuple[Experiment, Any, dict[str, Any]]:
    """(experiment, bounds, search options given the older way) of a call to :func:`tune`."""
    if isinstance(first, Experiment):
        options = [p for p in inspect.signature(tune).parameters if p not in ("args", "settings")]
        _refuse_settings("tune", first, settings, options[1:])
        if args:
            raise ConfigError(
                "tune",
                "no positional arguments after bounds beside an Experiment (use keywords)",
                args,
            )
        return first, bounds, {}
    if not isinstance(first, Arm):
        raise ConfigError("experiment", "a pdpso.Experiment (or a pdpso.Arm)", type(first).__name__)
    if not args:
        raise ConfigError("bounds", "the search ranges after the reference (older form)", None)
    reference, bounds, rest = bounds, args[0], args[1:]
    if len(rest) > len(LEGACY_POSITIONAL):
        raise ConfigError(
            "tune", f"at most {3 + len(LEGACY_POSITIONAL)} positional arguments", args
        )
    given = dict(zip(LEGACY_POSITIONAL, rest, strict=False))
    fields = set(Experiment.__dataclass_fields__) - {"arm"}
    for key, value in settings.items():
        if key in given:
            raise ConfigError("tune", "each setting once (positional or keyword)", key)
        if key not in fields | set(LEGACY_NAMES) | {"model"}:
            known = sorted(fields | set(LEGACY_NAMES) | {"model"})
            raise UnknownOptionError("tune", key, known)
        given[key] = value
    search = {LEGACY_NAMES.get(k, k): given.pop(k) for k in list(given) if k in LEGACY_NAMES}
    for key in ("objective", "pso", "effort_weight"):
        if key in given:
            search[key] = given.pop(key)
    model = given.pop("model", None)
    if model is not None:
        given.setdefault("plant", first)
        first = model
    return Experiment(arm=first, reference=reference, **given), bounds, search
