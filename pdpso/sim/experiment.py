"""One closed-loop run's settings, except the gains: the :class:`Experiment`.

An experiment says which arm the controller believes in and which arm is really there, what it
should track from which state, what else pushes on it, how its actuators saturate, how the
controller samples and senses (:class:`~pdpso.sim.sampling.Sampling`), how long to run and how
to integrate (:class:`~pdpso.sim.solver.Solver`). :func:`pdpso.simulate`, :func:`pdpso.tune`,
:func:`pdpso.ziegler_nichols`, experiment files and the command line all take one. It is
validated once, when it is built; :meth:`Experiment.replace` derives variants;
:meth:`Experiment.to_dict` / :meth:`Experiment.from_dict` round-trip it through ``summary.json``
(and the same dict, written as TOML, is an experiment file), so any saved result can be re-run.

Defaults are stated once, on the fields (see :class:`Experiment`, :class:`Sampling`,
:class:`Solver`); the guide's "The experiment" lists them all.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pdpso.checks import choice, flag, floats, jsonable, numbers, positive, strict_keywords
from pdpso.display import experiment_html
from pdpso.exceptions import ConfigError, ShapeError, UnknownOptionError
from pdpso.memory import ENV
from pdpso.model.arm import Arm
from pdpso.sim.limits import check_reference
from pdpso.sim.loads import (
    Friction,
    as_load,
    check_at_start,
    check_callable,
    disturbance_from_dict,
    disturbance_to_dict,
    friction_from_dict,
    load_to_dict,
)
from pdpso.sim.references import (
    as_reference,
    initial_state,
    reference_from_dict,
    reference_to_dict,
)
from pdpso.sim.sampling import Sampling
from pdpso.sim.sizes import DEFAULT_DT, check_grid
from pdpso.sim.solver import KINK_RTOL, RTOL, Solver, method, zoh_steps
from pdpso.sim.tasks import default_task

Array = np.ndarray

LIMIT_CHECKS = ("error", "warn", "off")
#: the tanh velocity scale [rad/s] of the URDF's Coulomb friction on the plant, and the
#: stiffness c / (s · M_jj) [1/s] it is widened to stay below on light links
FRICTION_SMOOTHING = 1e-2
FRICTION_RATE = 3e4
#: the length of a run [s] whose reference has no ``t_end``
DEFAULT_T_FINAL = 5.0
#: the version of :meth:`Experiment.to_dict`'s layout (its ``format`` key); version 1 had no
#: such key and kept the sampling and solver fields in [simulation]
FORMAT = "pdpso.experiment/2"
#: the fields of the [simulation] table of :meth:`Experiment.to_dict`
SIMULATION_FIELDS = ("t_final", "dt", "q0", "v0", "torque_limit", "urdf_friction", "check_limits")
#: the tables of :meth:`Experiment.to_dict` (and of an experiment file's run)
SECTIONS = (
    "arm",
    "plant",
    "reference",
    "simulation",
    "sampling",
    "solver",
    "disturbance",
    "friction",
)
#: the [simulation] fields of format 1 that moved to [sampling] and [solver]
_MOVED = {
    "control_rate": "sampling.rate",
    "delay_samples": "sampling.delay",
    "encoder_resolution": "sampling.encoder_resolution",
    "encoder_noise": "sampling.encoder_noise",
    "noise_seed": "sampling.noise_seed",
    "velocity_cutoff": "sampling.velocity_cutoff",
    **{k: f"solver.{k}" for k in ("integrator", "rtol", "atol", "error_control")},
    **{k: f"solver.{k}" for k in ("max_step", "substeps", "bound")},
}


@strict_keywords
@dataclass(frozen=True, eq=False)
class Experiment:
    """Everything that defines a closed-loop run except the gains.

    Attributes:
        arm: the arm the controller's model is (and the plant, unless ``plant`` is given).
        reference: the desired trajectory (a pdpso reference, any object with ``n`` and
            ``__call__``, or a callable t -> (q_d, q̇_d, q̈_d)); None: the arm's
            :func:`~pdpso.sim.tasks.default_task` (for an arm with position limits, moves from
            home to two seeded targets inside the limits and back; for one without, the
            paper's arm, ``Step(final=1)`` on every joint, from rest).
        t_final: simulated time [s], > 0, a multiple of ``dt``; None: the reference's
            ``t_end`` where it has one (the default task's), else :data:`DEFAULT_T_FINAL`.
        dt: the output grid's spacing [s] (where the RMS error of eqs. (17)–(18) is sampled),
            and RK4's step.
        q0: initial positions [rad], (n,) or (B, n); None: the reference's initial state.
        v0: initial velocities [rad/s], (n,) or (B, n); None: the reference's initial state.
        plant: the arm that is really there, if it differs from ``arm`` (same joints); None:
            the arm itself (an exact model).
        disturbance: torque on the plant only, d(t, q, v) -> (B, n) [N·m] (e.g.
            :class:`~pdpso.sim.SineDisturbance`), or a list of them; the controller does not know
            it.
        friction: friction on the plant only (:class:`~pdpso.sim.Friction`).
        torque_limit: the actuators' saturation [N·m or N]: ``"urdf"`` (the plant's effort
            limits; a joint whose URDF gives none is unlimited, as on the paper's arm), None
            (no saturation; ``"none"`` in a file or a dict), a number or (n,) (inf: unlimited).
        urdf_friction: add the plant's URDF ``<dynamics damping friction>`` (viscous and
            Coulomb; :attr:`~pdpso.Arm.damping`, :attr:`~pdpso.Arm.coulomb_friction`) to the
            plant's friction; the controller does not know it. Coulomb friction is smoothed as
            c · tanh(q̇ / s) with s = :data:`FRICTION_SMOOTHING`, widened on a light link to
            c / (:data:`FRICTION_RATE` · M_jj(home)) so that it stays integrable.
        check_limits: a reference whose q_d leaves a joint's position limits or whose q̇_d
            exceeds its velocity limit (on the sample grid) is an error (``"error"``, naming
            joint, time, value and limit), a warning (``"warn"``) or allowed (``"off"``).
        sampling: the controller's sampling rate, delay and sensing
            (:class:`~pdpso.sim.sampling.Sampling`; default: the arm's rate, no delay, the true
            state).
        solver: the integrator and its tolerances (:class:`~pdpso.sim.solver.Solver`; default:
            :attr:`integrator` ``"zoh"`` under sampled control, Verner 7(6) under continuous
            control with rtol and error control resolved by :attr:`tolerance`).
    """

    arm: Arm
    reference: Any = None
    t_final: float | None = None
    dt: float = DEFAULT_DT
    q0: Any = None
    v0: Any = None
    plant: Arm | None = None
    disturbance: Any = None
    friction: Friction | None = None
    torque_limit: Any = "urdf"
    urdf_friction: bool = True
    check_limits: str = "error"
    sampling: Sampling = field(default_factory=Sampling)
    solver: Solver = field(default_factory=Solver)

    def __post_init__(self) -> None:
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        if not isinstance(self.arm, Arm):
            raise ConfigError("arm", "a pdpso.Arm", type(self.arm).__name__)
        n = self.arm.nq
        if self.plant is not None:
            if not isinstance(self.plant, Arm):
                raise ConfigError("plant", "a pdpso.Arm", type(self.plant).__name__)
            if self.plant.joint_names != self.arm.joint_names:
                raise ShapeError(
                    "plant", f"an arm with joints {self.arm.joint_names}", self.plant.joint_names
                )
        if not isinstance(self.sampling, Sampling):
            raise ConfigError("sampling", "a pdpso.sim.Sampling", type(self.sampling).__name__)
        if not isinstance(self.solver, Solver):
            raise ConfigError("solver", "a pdpso.sim.Solver", type(self.solver).__name__)
        ref = default_task(self.arm) if self.reference is None else self.reference
        put("reference", as_reference(ref, n))
        put("dt", positive("dt", self.dt))
        if self.t_final is None:
            put("t_final", float(getattr(self.reference, "t_end", DEFAULT_T_FINAL)))
        put("t_final", positive("t_final", self.t_final))
        check_grid(self.t_final, self.dt, n, self.sampling)
        n_samples = round(self.t_final / self.dt)
        if n_samples < 1 or abs(n_samples * self.dt - self.t_final) > 1e-9 * self.t_final:
            raise ConfigError("t_final", f"a multiple of dt = {self.dt}", self.t_final)
        d_q, d_v = initial_state(self.reference)
        put("q0", _state("q0", self.q0, n))
        put("v0", _state("v0", self.v0, n))
        sizes = {a.shape[0] for a in (self.q0, self.v0) if a is not None and a.ndim == 2}
        if len(sizes) > 1:
            raise ShapeError("q0, v0", "the same batch size", sorted(sizes))
        if self.friction is not None and not isinstance(self.friction, Friction):
            raise ConfigError("friction", "a pdpso.sim.Friction or None", self.friction)
        for label, load in (("disturbance", self.disturbance), ("friction", self.friction)):
            for part in load if isinstance(load, list | tuple) else (load,):
                check_callable(label, part, n)
        if isinstance(self.disturbance, list):
            put("disturbance", tuple(self.disturbance))
        q_start = d_q if self.q0 is None else self.q0
        v_start = d_v if self.v0 is None else self.v0
        check_at_start("disturbance", as_load(self.disturbance, "disturbance"), q_start, v_start)
        put("torque_limit", _torque_limit(self.torque_limit, n))
        put("urdf_friction", flag("urdf_friction", self.urdf_friction))
        choice("check_limits", self.check_limits, LIMIT_CHECKS)
        put("_rate", self._resolved_rate())
        if self.solver.integrator == "zoh" and self._rate is None:
            raise ConfigError("solver.integrator", "'zoh' with sampling.rate set", "zoh")
        put("_initial", (d_q, d_v))
        put("_n_samples", n_samples)
        if self.check_limits != "off":
            check_reference(self.true_plant, self.reference, self.times, self.check_limits)

    def _resolved_rate(self) -> float | None:
        """``sampling.rate`` with ``"arm"`` resolved, checked against ``dt``."""
        given = self.sampling.rate
        rate = self.arm.control_rate if given == "arm" else given
        if rate is not None:
            ratio = round(1.0 / (rate * self.dt))
            if ratio < 1 or abs(ratio * self.dt * rate - 1.0) > 1e-9:
                whose = " (the arm's own rate; sampling.rate=None: continuous)"
                raise ConfigError(
                    "sampling.rate",
                    f"a rate whose period is a multiple of dt = {self.dt}"
                    + (whose if given == "arm" else ""),
                    rate,
                )
        self.sampling.check_rate(rate)
        return rate

    # ------------------------------------------------------------------ derived values
    @property
    def n(self) -> int:
        """Number of joints."""
        return self.arm.nq

    @property
    def true_plant(self) -> Arm:
        """The arm that is simulated: ``plant``, or ``arm`` when no plant is given."""
        return self.arm if self.plant is None else self.plant

    @property
    def n_samples(self) -> int:
        """N: grid intervals, t_k = k · dt for k = 0 … N."""
        return self._n_samples  # type: ignore[attr-defined]

    @property
    def times(self) -> Array:
        """The sample grid t_k = k · dt [s], (N + 1,)."""
        return np.arange(self.n_samples + 1) * self.dt

    @property
    def initial_q(self) -> Array:
        """Initial positions [rad], (n,) or (B, n): ``q0``, or the reference's."""
        return (self.q0 if self.q0 is not None else self._initial[0]).copy()  # type: ignore[attr-defined]

    @property
    def initial_v(self) -> Array:
        """Initial velocities [rad/s], (n,) or (B, n): ``v0``, or the reference's."""
        return (self.v0 if self.v0 is not None else self._initial[1]).copy()  # type: ignore[attr-defined]

    @property
    def state_batch(self) -> int:
        """Batch size the initial states ask for (1 when both are (n,))."""
        sizes = [a.shape[0] for a in (self.q0, self.v0) if a is not None and a.ndim == 2]
        return sizes[0] if sizes else 1

    @property
    def rate(self) -> float | None:
        """The controller's sampling rate [Hz] (``sampling.rate`` resolved); None: continuous."""
        return self._rate  # type: ignore[attr-defined]

    @property
    def control_period(self) -> float | None:
        """The sampling period [s], a multiple of ``dt``; None for continuous control."""
        if self.rate is None:
            return None
        return round(1.0 / (self.rate * self.dt)) * self.dt

    @property
    def cutoff(self) -> float | None:
        """The encoder velocity filter's cutoff [Hz] (None without an encoder)."""
        return self.sampling.cutoff(self.rate) if self.measured else None  # type: ignore[arg-type]

    @property
    def measured(self) -> bool:
        """Whether the controller reads an encoder model (quantised or noisy positions, filtered
        velocities) rather than the true state."""
        return self.sampling.sensed and self.rate is not None

    @property
    def kinks(self) -> bool:
        """Continuous control meets a torque limit: the right-hand side has kinks."""
        limit = self.actuator_limit()
        return self.rate is None and limit is not None and bool(np.isfinite(limit).any())

    @property
    def integrator(self) -> str:
        """The integrator in use: ``solver.integrator``, or ``"zoh"`` under sampled control and
        ``"adaptive"`` under continuous control."""
        return self.solver.integrator or ("adaptive" if self.rate is None else "zoh")

    @property
    def steps_per_period(self) -> int | None:
        """``"zoh"``'s RK4 steps per control period: ``solver.steps_per_period``, or
        :func:`~pdpso.sim.solver.zoh_steps` of the period and the plant's fastest friction
        rate (viscous + coulomb / smoothing) / M_jj at home; None under continuous control."""
        if self.rate is None:
            return None
        if self.solver.steps_per_period is not None:
            return self.solver.steps_per_period
        inertia = np.diag(self.true_plant.mass_matrix(self.true_plant.home))
        frictions = [f for f in (self.plant_friction, self.friction) if isinstance(f, Friction)]
        rates = [np.max((f.viscous + f.coulomb / f.smoothing) / inertia) for f in frictions]
        return zoh_steps(self.control_period, max(rates, default=0.0))

    @property
    def tolerance(self) -> tuple[float, str]:
        """The adaptive integrator's (rtol, error control) in use (the solver's None fields
        resolved: :data:`~pdpso.sim.solver.KINK_RTOL` and ``"state"`` where continuous control
        meets a torque limit, else :data:`~pdpso.sim.solver.RTOL` and ``"position"``)."""
        rtol = self.solver.rtol
        if rtol is None:
            rtol = KINK_RTOL if self.kinks else RTOL
        control = self.solver.error_control
        if control is None:
            control = "state" if self.kinks else "position"
        return rtol, control

    @property
    def plant_friction(self) -> Friction | None:
        """The URDF's damping and Coulomb friction of the plant (with ``urdf_friction``), or
        None when it has none."""
        plant = self.true_plant
        if not self.urdf_friction:
            return None
        viscous, coulomb = plant.damping, plant.coulomb_friction
        if not (np.any(viscous > 0) or np.any(coulomb > 0)):
            return None
        # tanh(q̇/s) makes Coulomb friction a spring in velocity of stiffness c / (s · M_jj):
        # on a light link (xArm7's wrist: 1 N·m on 1.4e-4 kg·m²) s = 0.01 rad/s is a mode of
        # 7e5 /s that no explicit step survives; s is widened to keep it below FRICTION_RATE
        inertia = np.diag(plant.mass_matrix(plant.home))
        smoothing = np.maximum(FRICTION_SMOOTHING, coulomb / (FRICTION_RATE * inertia))
        return Friction(viscous=viscous, coulomb=coulomb, smoothing=smoothing)

    @property
    def loads(self):
        """Disturbance, friction and the URDF's friction as one load on the plant, or None."""
        parts = [d for d in (self.disturbance, self.friction, self.plant_friction) if d is not None]
        return as_load(parts or None, "disturbance")

    def actuator_limit(self) -> Array | None:
        """The saturation per joint [N·m], (n,) (inf: unlimited), or None when there is none."""
        limit = self.torque_limit
        if limit is None:
            return None
        if isinstance(limit, str):  # "urdf": inf where the URDF gives none
            return self.true_plant.effort_limits
        return np.broadcast_to(np.asarray(limit, dtype=float), (self.n,)).copy()

    def solver_used(self) -> dict[str, Any]:
        """The solver settings in use, resolved (recorded in every result's ``info["solver"]``)."""
        solver, name = self.solver, self.integrator
        adaptive = name not in ("rk4", "zoh")
        return {
            "integrator": name,
            "method": method(name),
            "dt": self.dt,
            "rtol": self.tolerance[0] if adaptive else None,
            "atol": solver.atol if adaptive else None,
            "error_control": self.tolerance[1] if adaptive else None,
            "max_step": solver.max_step if adaptive else None,
            "substeps": solver.substeps if name == "rk4" else None,
            "steps_per_period": self.steps_per_period if name == "zoh" else None,
            "bound": solver.bound,
        }

    # ------------------------------------------------------------------ variants
    def replace(self, **changes: Any) -> Experiment:
        """A copy with some settings changed, validated like a new experiment.

        Raises:
            UnknownOptionError: a name that is not a setting of an experiment.
        """
        return type(self)(**{**self._fields(), **changes})

    def _fields(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    # ------------------------------------------------------------------ persistence
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description: ``format`` (:data:`FORMAT`) and the tables ``arm``,
        ``plant``, ``reference``, ``simulation``, ``sampling``, ``solver``, ``disturbance``,
        ``friction`` (None where unused).

        The same dict, written as TOML, is an experiment file; :meth:`from_dict` rebuilds it.
        A reference or load given as a bare callable is recorded as ``{"kind": "callable"}`` and
        cannot be rebuilt.
        """
        sim = {name: getattr(self, name) for name in SIMULATION_FIELDS}
        limit = sim["torque_limit"]
        # None is not the default, and a file has no null: say it in words
        sim["torque_limit"] = "none" if limit is None else _json_limit(limit)
        for key in ("q0", "v0"):
            sim[key] = None if sim[key] is None else sim[key].tolist()
        return jsonable(
            {
                "format": FORMAT,
                "arm": self.arm.describe(),
                "plant": None if self.plant is None else self.plant.describe(),
                "reference": reference_to_dict(self.reference),
                "simulation": sim,
                "sampling": self.sampling.to_dict(),
                "solver": self.solver.to_dict(),
                "disturbance": disturbance_to_dict(self.disturbance),
                "friction": load_to_dict(self.friction),
            }
        )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "experiment") -> Experiment:
        """Rebuild an experiment from :meth:`to_dict`'s dict (or an experiment file's tables).

        Every table is optional: ``arm`` defaults to the paper's arm, the rest to the defaults;
        so is ``format`` (a file written by hand need not state it). Numbers may be π strings
        (``"5*pi"``).

        Raises:
            ConfigError: a dict of another format (naming the version that wrote it), an
                unknown table or field, or a value of the wrong type, width or range; the
                message names ``where: table.field``.
        """
        if not isinstance(d, Mapping):
            raise ConfigError(where, f"a mapping with tables among {SECTIONS}", d)
        _check_format(d, where)
        for key in d:
            if key not in (*SECTIONS, "format"):
                raise ConfigError(f"{where}: [{key}]", f"a table among {list(SECTIONS)}", key)
        at = lambda table: f"{where}: {table}"  # noqa: E731
        arm = Arm.from_description(d.get("arm") or {"robot": "paper"}, at("arm"))
        plant = None if not d.get("plant") else Arm.from_description(d["plant"], at("plant"))
        n = arm.nq
        kwargs: dict[str, Any] = {"arm": arm, "plant": plant}
        ref = d.get("reference")
        if ref is not None:
            _refuse_callable(ref, at("reference"))
            kwargs["reference"] = reference_from_dict(ref, n, at("reference"))
        if d.get("disturbance") is not None:
            _refuse_callable(d["disturbance"], at("disturbance"))
            kwargs["disturbance"] = disturbance_from_dict(d["disturbance"], n, at("disturbance"))
        if d.get("friction") is not None:
            _refuse_callable(d["friction"], at("friction"))
            kwargs["friction"] = friction_from_dict(d["friction"], n, at("friction"))
        try:
            for table, kind in (("sampling", Sampling), ("solver", Solver)):
                try:
                    kwargs[table] = kind.from_dict(_table(d, table, where))
                except UnknownOptionError as e:
                    expected = f"a field among {e.known}"
                    raise ConfigError(f"{at(table)}.{e.name}", expected, e.name) from e
            kwargs.update(_simulation(_table(d, "simulation", where), at("simulation")))
            return cls(**kwargs)
        except ConfigError as e:
            if e.name.startswith(where) or e.name == ENV:
                raise
            table = "simulation" if e.name in SIMULATION_FIELDS else e.name.split(".")[0]
            name = e.name if e.name.startswith(table) else f"{table}.{e.name}"
            raise type(e)(f"{where}: {name}", e.expected, e.got) from e

    def fingerprint(self) -> str:
        """A SHA-256 of the canonical :meth:`to_dict` (guards checkpoints against another
        problem)."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    _repr_html_ = experiment_html

    def __repr__(self) -> str:
        changed = [
            f"{f.name}={getattr(self, f.name)!r}"
            for f in dataclasses.fields(self)
            if f.name not in ("arm", "reference") and not _same(getattr(self, f.name), _default(f))
        ]
        return (
            f"Experiment({self.arm.name!r}, {self.reference!r}"
            + "".join(f", {c}" for c in changed)
            + ")"
        )


def setting_hints() -> dict[str, str]:
    """Where each setting of a run lives, for the error of a function given one as a keyword:
    ``t_final`` is a field of :class:`Experiment`, ``rate`` of its :class:`Sampling`, ..."""
    hints = {
        f.name: f"{f.name} is a field of the pdpso.Experiment: experiment.replace({f.name}=...)"
        for f in dataclasses.fields(Experiment)
    }
    for table, cls in (("sampling", Sampling), ("solver", Solver)):
        for f in dataclasses.fields(cls):
            hints[f.name] = (
                f"{f.name} is a field of the experiment's {table} (pdpso.sim.{cls.__name__}): "
                f"experiment.replace({table}=experiment.{table}.replace({f.name}=...))"
            )
    return hints


def _check_format(d: Mapping[str, Any], where: str) -> None:
    """Refuse a dict of another layout than :data:`FORMAT`, naming the version that wrote it."""
    version = d.get("format")
    sim = d.get("simulation")
    moved = [k for k in sim if k in _MOVED] if isinstance(sim, Mapping) else []
    if version is None and moved:
        version = "pdpso.experiment/1"
    if version is not None and version != FORMAT:
        raise ConfigError(
            f"{where}: format",
            f"{FORMAT} (sampling and solver settings in [sampling] and [solver]); "
            "re-create the file with this pdpso",
            f"{version}" + (f" ({moved[0]} in [simulation])" if moved else ""),
        )


def _table(d: Mapping[str, Any], table: str, where: str) -> Mapping[str, Any]:
    body = d.get(table) or {}
    if not isinstance(body, Mapping):
        raise ConfigError(f"{where}: {table}", "a table", body)
    return body


def _simulation(sim: Mapping[str, Any], label: str) -> dict[str, Any]:
    """The [simulation] table as keyword arguments of :class:`Experiment`."""
    kwargs: dict[str, Any] = {}
    for key, value in sim.items():
        if key not in SIMULATION_FIELDS:
            raise ConfigError(f"{label}.{key}", f"a field among {list(SIMULATION_FIELDS)}", key)
        if value is None:
            continue
        if key == "check_limits":
            if not isinstance(value, str):
                raise ConfigError(f"{label}.{key}", "a string", value)
            kwargs[key] = value
        elif key == "urdf_friction":
            kwargs[key] = flag(f"{label}.{key}", value)
        elif key == "torque_limit" and value in ("urdf", "none"):
            kwargs[key] = None if value == "none" else value
        else:
            kwargs[key] = numbers(value, f"{label}.{key}")
    return kwargs


def _default(f: dataclasses.Field) -> Any:
    return f.default_factory() if f.default is dataclasses.MISSING else f.default  # type: ignore[misc]


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return False
    return a is b or (type(a) is type(b) and a == b)


def _state(name: str, value: Any, n: int) -> Array | None:
    if value is None:
        return None
    arr = floats(name, value, f"numbers, shape ({n},) or (B, {n})")
    if arr.ndim not in (1, 2) or arr.shape[-1] != n:
        raise ShapeError(name, f"shape ({n},) or (B, {n})", arr.shape)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, "finite values", value)
    arr.flags.writeable = False
    return arr


def _torque_limit(value: Any, n: int) -> Any:
    """None, ``"urdf"`` or a read-only (n,) array of limits > 0 (inf allowed)."""
    if value is None:
        return None
    if isinstance(value, str):
        if value != "urdf":
            raise ConfigError("torque_limit", "None, 'urdf', a number or one per joint", value)
        return value
    arr = floats("torque_limit", value, "None, 'urdf', a number or one per joint")
    if arr.ndim > 1 or arr.size not in (1, n):
        raise ShapeError("torque_limit", f"a number or {n} limits [N·m]", arr.shape)
    if np.any(np.isnan(arr)) or np.any(arr <= 0):
        raise ConfigError("torque_limit", "limits > 0 [N·m] (inf: unlimited)", value)
    arr = np.broadcast_to(arr, (n,)).copy()
    arr.flags.writeable = False
    return arr


def _json_limit(limit: Any) -> Any:
    if isinstance(limit, np.ndarray):
        return [_json_float(x) for x in limit]
    return limit


def _json_float(x: Any) -> Any:
    """inf as the string "inf", which :func:`~pdpso.checks.number` reads back (JSON has no inf)."""
    return "inf" if isinstance(x, float) and math.isinf(x) else x


def _refuse_callable(d: Any, where: str) -> None:
    if isinstance(d, Mapping) and d.get("kind") == "callable":
        raise ConfigError(
            where,
            "a description pdpso can rebuild (this one was a Python callable, recorded as "
            f"{d.get('repr')!r})",
            "callable",
        )
