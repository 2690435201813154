"""Gain tuning: a particle swarm over batched closed-loop simulations (the paper's method).

Each PSO iteration is one batched :func:`pdpso.simulate` over all particles, keeping running
costs only (no trajectories). The objective is the sum over joints of the paper's RMS error
(eqs. (17)–(18)) or of IAE / ISE / ITAE, plus ``effort_weight`` · Σ_j RMS(τ_j). Diverged runs cost
inf. Because every objective only grows as the simulation advances, a particle whose partial cost
already reaches its personal best is stopped early without changing the search.
"""

from __future__ import annotations

import importlib.metadata
import platform
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pdpso.checks import jsonable
from pdpso.control import ComputedTorque
from pdpso.exceptions import ConfigError, ShapeError
from pdpso.metrics import Objective
from pdpso.model import Arm
from pdpso.pso import PSOConfig, PSOResult, minimize
from pdpso.references import Reference, as_reference
from pdpso.result import SimResult
from pdpso.simulate import simulate

Array = np.ndarray
GAIN_NAMES = ("kp", "kd", "ki")


@dataclass
class TuningResult:
    """Outcome of :func:`tune`.

    Attributes:
        gains: the best gains, ``{"kp", "kd", "ki"}`` arrays of shape (n,).
        cost: their objective value (as evaluated inside the search).
        pso: the optimiser's :class:`~pdpso.pso.PSOResult` (history, evaluations, stop reason).
        simulation: the best gains' closed loop, recorded, with the tuning's settings.
        config: every setting of the run (JSON-ready).
        versions: pdpso, Pinocchio, numpy, scipy and Python versions.
        timings: wall times [s] of the search and of the final simulation.
        early_stopped: how many simulations stopped early because they could not win.
    """

    gains: dict[str, Array]
    cost: float
    pso: PSOResult
    simulation: SimResult
    config: dict[str, Any]
    versions: dict[str, str]
    timings: dict[str, float] = field(default_factory=dict)
    early_stopped: int = 0

    def controller(self, **kwargs) -> ComputedTorque:
        """A :class:`ComputedTorque` with the tuned gains (and the tuning's torque limit)."""
        kwargs.setdefault("torque_limit", self.config.get("torque_limit"))
        return ComputedTorque(self.gains["kp"], self.gains["kd"], self.gains["ki"], **kwargs)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no time series)."""
        return {
            "gains": {k: v.tolist() for k, v in self.gains.items()},
            "cost": _finite_or_none(self.cost),
            "rms": self.simulation.rms()[0].tolist(),
            "pso": self.pso.to_dict(),
            "early_stopped_simulations": self.early_stopped,
            "config": self.config,
            "versions": self.versions,
            "timings": self.timings,
        }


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
    ``"per_joint"``: kp_1 … kp_n, kd_1 … kd_n (, ki_1 … ki_n).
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

    def split(self, x: Array) -> dict[str, Array]:
        """Particles (P, D) -> gains (P, n) per name (ki = 0 when not searched)."""
        x = np.atleast_2d(x)
        width = self.n if self.per_joint else 1
        out = {}
        for i, name in enumerate(self.names):
            block = x[:, i * width : (i + 1) * width]
            out[name] = np.ascontiguousarray(np.broadcast_to(block, (x.shape[0], self.n)))
        out.setdefault("ki", np.zeros((x.shape[0], self.n)))
        return out

    def box(self, bounds: Mapping[str, Any]) -> list[tuple[float, float]]:
        """Bounds dict -> list of (lo, hi) per coordinate, validated."""
        if not isinstance(bounds, Mapping):
            raise ConfigError("bounds", "a mapping like {'kp': (lo, hi), 'kd': (lo, hi)}", bounds)
        unknown = sorted(set(bounds) - set(GAIN_NAMES))
        if unknown:
            raise ConfigError("bounds", f"keys among {', '.join(self.names)}", unknown)
        missing = [name for name in self.names if name not in bounds]
        if missing:
            raise ConfigError("bounds", f"a range for each of {', '.join(self.names)}", missing)
        extra = [name for name in bounds if name not in self.names]
        if extra:
            raise ConfigError("bounds", f"only {', '.join(self.names)} for this controller", extra)
        box: list[tuple[float, float]] = []
        for name in self.names:
            arr = np.asarray(bounds[name], dtype=float)
            if arr.shape == (2,):
                pairs = np.tile(arr, (self.n if self.per_joint else 1, 1))
            elif self.per_joint and arr.shape == (self.n, 2):
                pairs = arr
            else:
                want = f"(lo, hi) or {self.n} such pairs" if self.per_joint else "(lo, hi)"
                raise ShapeError(f"bounds[{name!r}]", want, arr.shape)
            for lo, hi in pairs:
                if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
                    raise ConfigError(f"bounds[{name!r}]", "finite 0 <= lo < hi", (lo, hi))
                box.append((float(lo), float(hi)))
        return box


def tune(
    arm: Arm,
    reference: Reference | Callable,
    bounds: Mapping[str, Any],
    objective: str = "rms",
    gains: str = "shared",
    controller: str = "pd",
    pso: PSOConfig | None = None,
    t_final: float = 5.0,
    q0=None,
    v0=None,
    disturbance=None,
    plant: Arm | None = None,
    torque_limit=None,
    effort_weight: float = 0.0,
    integrator: str = "adaptive",
    *,
    dt: float = 1e-3,
    rtol: float = 3e-5,
    atol: float = 1e-8,
    error_control: str = "position",
    control_rate: float | None = None,
    friction=None,
    model: Arm | None = None,
    early_stopping: bool = True,
    progress: bool = False,
    checkpoint=None,
    checkpoint_every: int = 10,
    resume=None,
    callback=None,
) -> TuningResult:
    """Tune computed-torque gains by PSO over closed-loop simulations.

    Args:
        arm: the arm (the controller's model, and the plant unless ``plant`` is given).
        reference: the trajectory the cost is measured on (the paper: ``Step([1, 1])``).
        bounds: search ranges, ``{"kp": (lo, hi), "kd": (lo, hi)}`` (+ ``"ki"`` for PID); with
            ``gains="per_joint"`` a range may also be n pairs, one per joint.
        objective: ``"rms"`` (the paper's eqs. (17)–(18), summed over joints), ``"iae"``,
            ``"ise"`` or ``"itae"``.
        gains: ``"shared"`` (same gains on every joint: the paper's 2-D search) or
            ``"per_joint"`` (2n dimensions, 3n for PID).
        controller: ``"pd"`` or ``"pid"``.
        pso: optimiser settings (default: the paper's 50 particles, 300 iterations, c1 = 1.5,
            c2 = 0.75, inertia 0.9 → 0.4).
        t_final: simulated time per evaluation [s].
        q0, v0: initial state (default the reference's initial state).
        disturbance: torque on the plant only (e.g. :class:`pdpso.SineDisturbance`).
        plant: the true arm when it differs from ``arm`` (robust tuning against mismatch).
        torque_limit: controller saturation (None, ``"urdf"``, scalar or (n,) [N·m]).
        effort_weight: weight of Σ_j RMS(τ_j) in the cost [rad/(N·m)].
        integrator: ``"adaptive"`` (default, Verner 7(6)), ``"dopri5"`` or ``"rk4"``.
        dt: grid of the RMS samples and the RK4 step [s].
        rtol, atol, error_control: adaptive integrator settings (see :func:`pdpso.simulate`);
            the defaults keep random step-response costs within about 2e-6 of a 1 ms RK4
            evaluation (``benchmarks/bench_simulate.py`` measures it).
        control_rate: zero-order-hold controller rate [Hz] (None: continuous).
        friction: friction on the plant (e.g. :class:`pdpso.Friction`).
        model: the controller's own model if it differs from ``arm``.
        early_stopping: stop simulations whose partial cost reaches their particle's personal
            best (exact: the search is unchanged).
        progress: show a progress bar over PSO iterations.
        checkpoint, checkpoint_every, resume: see :func:`pdpso.minimize`.
        callback: called after every PSO iteration with its :class:`~pdpso.pso.IterationInfo`.

    Returns:
        A :class:`TuningResult`.
    """
    if not isinstance(arm, Arm):
        raise ConfigError("arm", "a pdpso.Arm", type(arm).__name__)
    if controller not in ("pd", "pid"):
        raise ConfigError("controller", "'pd' or 'pid'", controller)
    if gains not in ("shared", "per_joint"):
        raise ConfigError("gains", "'shared' or 'per_joint'", gains)
    cost_fn = Objective(objective, effort_weight)
    pso = pso or PSOConfig()
    if not isinstance(pso, PSOConfig):
        raise ConfigError("pso", "a pdpso.PSOConfig", type(pso).__name__)
    layout = GainLayout(
        ("kp", "kd", "ki") if controller == "pid" else ("kp", "kd"), arm.nq, gains == "per_joint"
    )
    box = layout.box(bounds)
    ref = as_reference(reference, arm.nq)
    sim_kwargs = dict(
        t_final=t_final,
        q0=q0,
        v0=v0,
        dt=dt,
        integrator=integrator,
        disturbance=disturbance,
        plant=plant,
        control_rate=control_rate,
        friction=friction,
        rtol=rtol,
        atol=atol,
        error_control=error_control,
    )
    # Check every setting once, with the centre of the box, before the swarm starts.
    centre = layout.split(np.mean(np.asarray(box), axis=1)[None, :])
    template = ComputedTorque(
        centre["kp"][0], centre["kd"][0], centre["ki"][0], model=model, torque_limit=torque_limit
    )
    simulate(arm, template, ref, record=False, **{**sim_kwargs, "t_final": dt})
    counters = {"stopped": 0, "simulations": 0}

    def evaluate(x: Array, pbest: Array | None = None) -> Array:
        g = layout.split(x)
        ctrl = ComputedTorque(g["kp"], g["kd"], g["ki"], model=model, torque_limit=torque_limit)
        res = simulate(
            arm,
            ctrl,
            ref,
            record=False,
            objective=cost_fn,
            thresholds=pbest if early_stopping else None,
            batch=x.shape[0],
            **sim_kwargs,
        )
        counters["stopped"] += int(res.stopped.sum())
        counters["simulations"] += x.shape[0]
        cost = cost_fn.partial(res.sq_error, res.integrals, res.n_samples, res.t[-1])
        cost[res.diverged] = np.inf
        return cost

    started = time.perf_counter()
    found = minimize(
        evaluate,
        box,
        pso,
        callback=callback,
        checkpoint=checkpoint,
        checkpoint_every=checkpoint_every,
        resume=resume,
        progress=progress,
        thresholds=early_stopping,
    )
    search_time = time.perf_counter() - started
    best = {k: v[0] for k, v in layout.split(found.position[None, :]).items()}
    started = time.perf_counter()
    final = simulate(
        arm,
        ComputedTorque(best["kp"], best["kd"], best["ki"], model=model, torque_limit=torque_limit),
        ref,
        integrals=cost_fn.integrals,
        **sim_kwargs,
    )
    final.info["gains"] = {k: v.tolist() for k, v in best.items()}
    config = {
        "arm": arm.name,
        "reference": repr(ref),
        "bounds": {name: np.asarray(bounds[name], dtype=float).tolist() for name in layout.names},
        "search_space": layout.labels(),
        "objective": objective,
        "effort_weight": effort_weight,
        "gains": gains,
        "controller": controller,
        "pso": {k: (list(v) if isinstance(v, tuple) else v) for k, v in pso.__dict__.items()},
        "t_final": t_final,
        "dt": dt,
        "q0": None if q0 is None else np.asarray(q0).tolist(),
        "v0": None if v0 is None else np.asarray(v0).tolist(),
        "disturbance": repr(disturbance) if disturbance is not None else None,
        "friction": repr(friction) if friction is not None else None,
        "plant": None if plant is None else plant.name,
        "torque_limit": torque_limit
        if not isinstance(torque_limit, np.ndarray)
        else torque_limit.tolist(),
        "integrator": integrator,
        "rtol": rtol,
        "atol": atol,
        "error_control": error_control,
        "control_rate": control_rate,
        "early_stopping": early_stopping,
    }
    return TuningResult(
        gains=best,
        cost=float(found.cost),
        pso=found,
        simulation=final,
        config=jsonable(config),
        versions=versions(),
        timings={
            "search": search_time,
            "final_simulation": time.perf_counter() - started,
            "per_iteration": search_time / max(found.n_iterations, 1),
        },
        early_stopped=counters["stopped"],
    )
