"""One closed-loop run's settings, except the gains: the :class:`Experiment`.

An experiment says which arm the controller believes in and which arm is really there, what it
should track from which state, what else pushes on it, how its actuators saturate, how often the
controller samples, how long to run and how to integrate. :func:`pdpso.simulate`,
:func:`pdpso.tune`, :func:`pdpso.ziegler_nichols`, experiment files and the command line all
take one. It is validated once, when it is built; :meth:`Experiment.replace` derives variants;
:meth:`Experiment.to_dict` / :meth:`Experiment.from_dict` round-trip it through ``summary.json``
(and the same dict, written as TOML, is an experiment file), so any saved result can be re-run.

The defaults, stated once:

==================  ==========================================================================
``reference``       :func:`pdpso.sim.tasks.default_task`: for an arm with position limits,
                    moves from home to two seeded targets inside the limits and back; for
                    one without (the paper's arm), ``Step(final=1)`` on every joint, from rest
``t_final``         the reference's ``t_end`` where it has one (the default task's), else 5 s
``dt``              1 ms (the sample grid of the RMS error, eqs. (17)–(18); RK4's step)
``q0``, ``v0``      the reference's initial state (a :class:`~pdpso.sim.Step`: its
                    ``initial``, at rest)
``plant``           the arm itself (an exact model)
``disturbance``     none; ``friction`` none
``torque_limit``    ``"urdf"``: the plant's URDF effort limits (unlimited where it gives none,
                    as for the paper's arm); None, a number or one per joint
``control_rate``    ``"arm"``: the arm's own rate (:attr:`pdpso.Arm.control_rate`: UR 500 Hz,
                    other robots 1 kHz, the paper's arm continuous); None: continuous
``delay_samples``   0 (latency of the sampled controller, in periods)
``encoder``         none (``encoder_resolution``: quantised positions, filtered velocities;
                    ``encoder_noise``: white noise on them, seeded by ``noise_seed``)
``urdf_friction``   True: the plant feels the URDF's ``<dynamics damping friction>``
``check_limits``    ``"error"``: a reference leaving a position or velocity limit is refused
``integrator``      ``"adaptive"`` (Verner 7(6), one step size per item, dense output on the grid)
``rtol``, ``atol``  3e-5, 1e-8 (tracking costs within about 2e-6 of a 1 ms RK4 run); rtol 3e-6
                    where continuous control meets a torque limit (see below)
``error_control``   ``"position"`` (the step size follows the positions: what costs depend on);
                    ``"state"`` where continuous control meets a torque limit
``max_step``        none; ``substeps`` 1 (RK4 steps per grid interval); ``bound`` 1e4
==================  ==========================================================================

Saturation under continuous control puts kinks in the closed loop's right-hand side. The adaptive
integrator locates them (a step that crosses one is shortened to end on it); with that, and the
tighter default tolerance above, saturating runs' costs agree with an rtol 1e-10 reference to
about 1e-6 (measured on the paper's arm at torque_limit 150; at rtol 3e-5 without location they
erred by 8e-4). Sampled control clips only at the sampling instants, which steps end on.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pdpso.checks import choice, flag, integer, jsonable, numbers, positive, strict_keywords
from pdpso.exceptions import ConfigError, ShapeError
from pdpso.model.arm import Arm
from pdpso.sim import integrators
from pdpso.sim.loads import (
    Friction,
    SineDisturbance,
    as_load,
    check_width,
    disturbance_from_dict,
    friction_from_dict,
    load_to_dict,
)
from pdpso.sim.references import (
    as_reference,
    initial_state,
    reference_from_dict,
    reference_to_dict,
)
from pdpso.sim.tasks import default_task

Array = np.ndarray

#: integrator names: fixed-step RK4, and the adaptive pairs ("adaptive" is Verner 7(6))
INTEGRATORS = ("rk4", "adaptive", *integrators.TABLEAUS)
ERROR_CONTROLS = ("position", "state")
LIMIT_CHECKS = ("error", "warn", "off")
#: the tanh velocity scale [rad/s] of the URDF's Coulomb friction on the plant, and the
#: stiffness c / (s · M_jj) [1/s] it is widened to stay below on light links
FRICTION_SMOOTHING = 1e-2
FRICTION_RATE = 3e4
#: the length of a run [s] whose reference has no ``t_end``
DEFAULT_T_FINAL = 5.0
#: the default tolerance where continuous control meets a torque limit (kinks, located)
KINK_RTOL = 3e-6
#: the encoder's velocity filter cutoff [Hz] when ``velocity_cutoff`` is None (libfranka's
#: default low-pass cutoff), at most a fifth of the control rate
VELOCITY_CUTOFF = 100.0
#: the fields of the [simulation] table of :meth:`Experiment.to_dict`
SIMULATION_FIELDS = (
    "t_final",
    "dt",
    "q0",
    "v0",
    "torque_limit",
    "control_rate",
    "delay_samples",
    "encoder_resolution",
    "encoder_noise",
    "noise_seed",
    "velocity_cutoff",
    "urdf_friction",
    "check_limits",
    "integrator",
    "rtol",
    "atol",
    "error_control",
    "max_step",
    "substeps",
    "bound",
)
#: the tables of :meth:`Experiment.to_dict` (and of an experiment file's run)
SECTIONS = ("arm", "plant", "reference", "simulation", "disturbance", "friction")


@strict_keywords
@dataclass(frozen=True, eq=False)
class Experiment:
    """Everything that defines a closed-loop run except the gains (see the module for defaults).

    Attributes:
        arm: the arm the controller's model is (and the plant, unless ``plant`` is given).
        reference: the desired trajectory (a pdpso reference, any object with ``n`` and
            ``__call__``, or a callable t -> (q_d, q̇_d, q̈_d)); None: the arm's
            :func:`~pdpso.sim.tasks.default_task`.
        t_final: simulated time [s], > 0, a multiple of ``dt``; None: the reference's
            ``t_end`` where it has one, else 5 s.
        dt: the output grid's spacing [s] (where the RMS error is sampled), and the RK4 step.
        q0: initial positions [rad], (n,) or (B, n); None: the reference's initial state.
        v0: initial velocities [rad/s], (n,) or (B, n); None: the reference's initial state.
        plant: the arm that is really there, if it differs from ``arm`` (same joints).
        disturbance: torque on the plant only, d(t, q, v) -> (B, n) [N·m] (e.g.
            :class:`~pdpso.sim.SineDisturbance`), or a list of them; the controller does not know
            it.
        friction: friction on the plant only (:class:`~pdpso.sim.Friction`).
        torque_limit: the actuators' saturation [N·m or N]: ``"urdf"`` (the plant's effort
            limits; a joint whose URDF gives none is unlimited), None (no saturation;
            ``"none"`` in a file or a dict), a number or (n,) (inf: unlimited).
        control_rate: zero-order-hold sampling rate of the controller [Hz] (its period a
            multiple of ``dt``); ``"arm"``: the arm's :attr:`~pdpso.Arm.control_rate`; None:
            continuous control (``"continuous"`` in a file or a dict).
        delay_samples: latency of the sampled controller [periods], an integer >= 0: the torque
            computed at sampling instant k is applied from instant k + delay_samples (the
            torque computed at t = 0 is applied until then, as if the controller had been
            running). Needs sampled control.
        encoder_resolution: position quantisation of the controller's measurements [rad or m];
            its velocity is then a first-order low-pass filtered finite difference of the
            quantised positions (cutoff ``velocity_cutoff``), as on hardware. None: the
            controller measures the true state. Needs sampled control.
        encoder_noise: the standard deviation [rad or m] of white Gaussian noise on every
            measured position, before the quantisation (if any): the controller reads
            q̂_k = q(t_k) + n_k at sampling instant k, its velocity from the filtered finite
            difference as above. None: no noise. Needs sampled control.
        noise_seed: the noise's seed, an integer >= 0: n_k is row k of
            ``numpy.random.default_rng(noise_seed).normal(0, encoder_noise, (K + 1, n))``
            (K sampling instants), the same for every batch item, so gain sets are compared
            on the same noise and a run does not depend on its batch.
        velocity_cutoff: that velocity filter's cutoff [Hz], below half the control rate; None:
            :data:`VELOCITY_CUTOFF` or a fifth of the rate, whichever is lower.
        urdf_friction: add the plant's URDF ``<dynamics damping friction>`` (viscous and
            Coulomb; :attr:`~pdpso.Arm.damping`, :attr:`~pdpso.Arm.coulomb_friction`) to the
            plant's friction; the controller does not know it. Coulomb friction is smoothed as
            c · tanh(q̇ / s) with s = :data:`FRICTION_SMOOTHING`, widened on a light link to
            c / (:data:`FRICTION_RATE` · M_jj(home)) so that it stays integrable.
        check_limits: a reference whose q_d leaves a joint's position limits or whose q̇_d
            exceeds its velocity limit (on the sample grid) is an error (``"error"``, naming
            joint, time, value and limit), a warning (``"warn"``) or allowed (``"off"``).
        integrator: ``"adaptive"`` (= ``"vern7"``, Verner's 7(6) pair), ``"dopri5"``
            (Dormand–Prince 5(4)) or ``"rk4"`` (fixed step ``dt / substeps``).
        rtol: relative tolerance of the adaptive integrator, > 0; None: 3e-5, or
            :data:`KINK_RTOL` where continuous control meets a torque limit.
        atol: absolute tolerance of the adaptive integrator, > 0.
        error_control: what the adaptive step control measures: ``"position"`` (positions,
            and a continuous PID's error integral, but not velocities: about half the steps for
            the same position accuracy) or ``"state"`` (positions, velocities and the integral);
            None: ``"position"``, or ``"state"`` where continuous control meets a torque limit.
        max_step: the largest adaptive step [s], > 0; None: no limit.
        substeps: RK4 steps per grid interval, an integer >= 1.
        bound: |q| [rad] or |q̇| [rad/s] beyond this marks an item diverged, > 0.
    """

    arm: Arm
    reference: Any = None
    t_final: float | None = None
    dt: float = 1e-3
    q0: Any = None
    v0: Any = None
    plant: Arm | None = None
    disturbance: Any = None
    friction: Friction | None = None
    torque_limit: Any = "urdf"
    control_rate: float | str | None = "arm"
    delay_samples: int = 0
    encoder_resolution: float | None = None
    encoder_noise: float | None = None
    noise_seed: int = 0
    velocity_cutoff: float | None = None
    urdf_friction: bool = True
    check_limits: str = "error"
    integrator: str = "adaptive"
    rtol: float | None = None
    atol: float = 1e-8
    error_control: str | None = None
    max_step: float | None = None
    substeps: int = 1
    bound: float = 1e4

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
        ref = default_task(self.arm) if self.reference is None else self.reference
        put("reference", as_reference(ref, n))
        put("dt", positive("dt", self.dt))
        if self.t_final is None:
            put("t_final", float(getattr(self.reference, "t_end", DEFAULT_T_FINAL)))
        put("t_final", positive("t_final", self.t_final))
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
                _check_width(label, part, n)
        if isinstance(self.disturbance, list):
            put("disturbance", tuple(self.disturbance))
        q_start = d_q if self.q0 is None else self.q0
        v_start = d_v if self.v0 is None else self.v0
        _check_load("disturbance", as_load(self.disturbance, "disturbance"), q_start, v_start)
        put("torque_limit", _torque_limit(self.torque_limit, n))
        rate = self.control_rate
        if isinstance(rate, str):
            if rate != "arm":
                raise ConfigError("control_rate", "'arm', None or a rate > 0 [Hz]", rate)
            rate = self.arm.control_rate
        if rate is not None:
            rate = positive("control_rate", rate)
            ratio = round(1.0 / (rate * self.dt))
            if ratio < 1 or abs(ratio * self.dt * rate - 1.0) > 1e-9:
                whose = " (the arm's own rate; control_rate=None: continuous)"
                raise ConfigError(
                    "control_rate",
                    f"a rate whose period is a multiple of dt = {self.dt}"
                    + (whose if self.control_rate == "arm" else ""),
                    rate,
                )
            if self.control_rate != "arm":
                put("control_rate", rate)
        put("_rate", rate)
        self._check_measurement(rate)
        put("urdf_friction", flag("urdf_friction", self.urdf_friction))
        choice("check_limits", self.check_limits, LIMIT_CHECKS)
        choice("integrator", self.integrator, INTEGRATORS)
        if self.rtol is not None:
            put("rtol", positive("rtol", self.rtol))
        put("atol", positive("atol", self.atol))
        if self.error_control is not None:
            choice("error_control", self.error_control, ERROR_CONTROLS)
        if self.max_step is not None:
            put("max_step", positive("max_step", self.max_step))
        put("substeps", integer("substeps", self.substeps, 1))
        bound = self.bound
        if not (isinstance(bound, int | float) and not isinstance(bound, bool) and bound > 0):
            raise ConfigError("bound", "a number > 0 (inf: never)", bound)
        put("bound", float(bound))
        put("_initial", (d_q, d_v))
        put("_n_samples", n_samples)
        if self.check_limits != "off":
            _check_reference_limits(self, self.check_limits)

    def _check_measurement(self, rate: float | None) -> None:
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        put("delay_samples", integer("delay_samples", self.delay_samples, 0))
        put("noise_seed", integer("noise_seed", self.noise_seed, 0))
        for name in ("delay_samples", "encoder_resolution", "encoder_noise"):
            if getattr(self, name) not in (None, 0) and rate is None:
                raise ConfigError(name, "sampled control (a control_rate)", getattr(self, name))
        for name in ("encoder_resolution", "encoder_noise"):
            if getattr(self, name) is not None:
                put(name, positive(name, getattr(self, name)))
        if self.velocity_cutoff is not None:
            cutoff = positive("velocity_cutoff", self.velocity_cutoff)
            if rate is not None and cutoff >= rate / 2:
                raise ConfigError(
                    "velocity_cutoff",
                    f"a cutoff below half the control rate ({rate / 2:g} Hz)",
                    cutoff,
                )
            put("velocity_cutoff", cutoff)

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
        """The controller's sampling rate [Hz] (``control_rate`` resolved); None: continuous."""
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
        if not self.measured:
            return None
        if self.velocity_cutoff is not None:
            return self.velocity_cutoff
        return min(VELOCITY_CUTOFF, self.rate / 5)

    @property
    def measured(self) -> bool:
        """Whether the controller reads an encoder model (quantised or noisy positions, filtered
        velocities) rather than the true state."""
        sensed = self.encoder_resolution is not None or self.encoder_noise is not None
        return sensed and self.rate is not None

    @property
    def kinks(self) -> bool:
        """Continuous control meets a torque limit: the right-hand side has kinks."""
        limit = self.actuator_limit()
        return self.rate is None and limit is not None and bool(np.isfinite(limit).any())

    @property
    def tolerance(self) -> tuple[float, str]:
        """The adaptive integrator's (rtol, error control) in use (None fields resolved)."""
        rtol = self.rtol if self.rtol is not None else (KINK_RTOL if self.kinks else 3e-5)
        control = self.error_control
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

    def solver(self) -> dict[str, Any]:
        """The solver settings in use (recorded in every result)."""
        adaptive = self.integrator != "rk4"
        return {
            "integrator": self.integrator,
            "method": "fixed-step RK4"
            if not adaptive
            else integrators.tableau(self.integrator).title,
            "dt": self.dt,
            "rtol": self.tolerance[0] if adaptive else None,
            "atol": self.atol if adaptive else None,
            "error_control": self.tolerance[1] if adaptive else None,
            "max_step": self.max_step if adaptive else None,
            "substeps": None if adaptive else self.substeps,
            "bound": self.bound,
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
        """JSON-ready description: the tables ``arm``, ``plant``, ``reference``, ``simulation``,
        ``disturbance``, ``friction`` (None where unused).

        The same dict, written as TOML, is an experiment file; :meth:`from_dict` rebuilds it.
        A reference or load given as a bare callable is recorded as ``{"kind": "callable"}`` and
        cannot be rebuilt.
        """
        sim = {name: getattr(self, name) for name in SIMULATION_FIELDS}
        limit = sim["torque_limit"]
        # None is not the default of these two, and a file has no null: say it in words
        sim["torque_limit"] = "none" if limit is None else _json_limit(limit)
        if sim["control_rate"] is None:
            sim["control_rate"] = "continuous"
        for key in ("q0", "v0"):
            sim[key] = None if sim[key] is None else sim[key].tolist()
        sim["bound"] = _json_float(sim["bound"])
        return jsonable(
            {
                "arm": self.arm.describe(),
                "plant": None if self.plant is None else self.plant.describe(),
                "reference": reference_to_dict(self.reference),
                "simulation": sim,
                "disturbance": _disturbance_dict(self.disturbance),
                "friction": load_to_dict(self.friction),
            }
        )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "experiment") -> Experiment:
        """Rebuild an experiment from :meth:`to_dict`'s dict (or an experiment file's tables).

        Every table is optional: ``arm`` defaults to the paper's arm, the rest to the defaults.
        Numbers may be π strings (``"5*pi"``).

        Raises:
            ConfigError: an unknown table or field, or a value of the wrong type, width or
                range; the message names ``where: table.field``.
        """
        if not isinstance(d, Mapping):
            raise ConfigError(where, f"a mapping with tables among {SECTIONS}", d)
        for key in d:
            if key not in SECTIONS:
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
        sim = d.get("simulation") or {}
        if not isinstance(sim, Mapping):
            raise ConfigError(at("simulation"), "a table", sim)
        for key, value in sim.items():
            if key not in SIMULATION_FIELDS:
                raise ConfigError(
                    f"{at('simulation')}.{key}", f"a field among {list(SIMULATION_FIELDS)}", key
                )
            if value is None:
                continue
            label = f"{at('simulation')}.{key}"
            if key in ("integrator", "error_control", "check_limits"):
                if not isinstance(value, str):
                    raise ConfigError(label, "a string", value)
                kwargs[key] = value
            elif key == "urdf_friction":
                kwargs[key] = flag(label, value)
            elif (key, value) in (("torque_limit", "urdf"), ("control_rate", "arm")):
                kwargs[key] = value
            elif (key, value) in (("torque_limit", "none"), ("control_rate", "continuous")):
                kwargs[key] = None
            else:
                kwargs[key] = numbers(value, label)
        try:
            return cls(**kwargs)
        except ConfigError as e:
            if e.name.startswith(where):
                raise
            table = "simulation" if e.name in SIMULATION_FIELDS else e.name.split(".")[0]
            name = e.name if e.name.startswith(table) else f"{table}.{e.name}"
            raise ConfigError(f"{where}: {name}", e.expected, e.got) from e

    def fingerprint(self) -> str:
        """A SHA-256 of the canonical :meth:`to_dict` (guards checkpoints against another
        problem)."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def __repr__(self) -> str:
        changed = [
            f"{f.name}={getattr(self, f.name)!r}"
            for f in dataclasses.fields(self)
            if f.name not in ("arm", "reference") and not _same(getattr(self, f.name), f.default)
        ]
        return (
            f"Experiment({self.arm.name!r}, {self.reference!r}"
            + "".join(f", {c}" for c in changed)
            + ")"
        )


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return False
    return a is b or (type(a) is type(b) and a == b)


def _state(name: str, value: Any, n: int) -> Array | None:
    if value is None:
        return None
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ConfigError(name, f"numbers, shape ({n},) or (B, {n})", value) from e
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
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ConfigError("torque_limit", "None, 'urdf', a number or one per joint", value) from e
    if arr.ndim > 1 or arr.size not in (1, n):
        raise ShapeError("torque_limit", f"a number or {n} limits [N·m]", arr.shape)
    if np.any(np.isnan(arr)) or np.any(arr <= 0):
        raise ConfigError("torque_limit", "limits > 0 [N·m] (inf: unlimited)", value)
    arr = np.broadcast_to(arr, (n,)).copy()
    arr.flags.writeable = False
    return arr


def _check_reference_limits(exp: Experiment, mode: str) -> None:
    """The reference's q_d inside the plant's position limits and |q̇_d| within its velocity
    limits on the sample grid (a relative slack of 1e-9); the first violation is reported."""
    plant = exp.true_plant
    lower, upper = plant.position_limits
    vmax = plant.velocity_limits
    bounds = np.r_[lower, upper]
    if not (np.isfinite(bounds).any() or np.isfinite(vmax).any()):
        return
    t = exp.times
    q, v, _ = exp.reference(t)
    units = [u.position for u in plant.joint_units]
    slack = 1e-9 * np.abs(bounds[np.isfinite(bounds)]).max(initial=1.0)
    problems = []
    bad = (q < lower - slack) | (q > upper + slack)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        problems.append(
            f"joint {plant.joint_names[j]!r}: q_d = {q[k, j]:.6g} {units[j]} at t = {t[k]:g} s, "
            f"outside its position limits [{lower[j]:.6g}, {upper[j]:.6g}] {units[j]}"
        )
    fast = np.abs(v) > vmax * (1 + 1e-9)
    if fast.any():
        k, j = np.argwhere(fast)[0]
        unit = plant.joint_units[j].velocity
        problems.append(
            f"joint {plant.joint_names[j]!r}: q̇_d = {v[k, j]:.6g} {unit} at t = {t[k]:g} s, "
            f"beyond its velocity limit {vmax[j]:.6g} {unit}"
        )
    if not problems:
        return
    message = "; ".join(problems)
    if mode == "error":
        raise ConfigError(
            "reference",
            "a trajectory inside the plant's limits (pdpso.sim.tasks builds one; "
            "check_limits='warn' or 'off' allows it)",
            message,
        )
    warnings.warn(f"reference leaves the limits: {message}", UserWarning, stacklevel=4)


def _json_limit(limit: Any) -> Any:
    if isinstance(limit, np.ndarray):
        return [_json_float(x) for x in limit]
    return limit


def _json_float(x: Any) -> Any:
    """inf as the string "inf", which :func:`~pdpso.checks.number` reads back (JSON has no inf)."""
    return "inf" if isinstance(x, float) and math.isinf(x) else x


def _check_width(name: str, load: Any, n: int) -> None:
    """A load is callable, with 1 or n of each per-joint coefficient."""
    if load is None:
        return
    if not callable(load):
        raise ConfigError(name, "a callable d(t, q, v) -> torque, or a list of them", load)
    check_width(name, load, n)


def _check_load(name: str, load: Any, q0: Array, v0: Array) -> None:
    """Call a load once at t = 0 on the initial state: it must give one finite torque per joint
    (a callable of the wrong width would otherwise fail deep inside the integrator)."""
    if load is None:
        return
    q, v = np.atleast_2d(q0), np.atleast_2d(v0)
    q, v = np.broadcast_arrays(q, v)
    try:
        tau = np.asarray(load(np.zeros(q.shape[0]), q.copy(), v.copy()), dtype=float)
    except (TypeError, ValueError) as e:
        raise ConfigError(name, "a callable d(t (B,), q (B, n), v (B, n)) -> (B, n)", str(e)) from e
    try:
        np.broadcast_to(tau, q.shape)
    except ValueError as e:
        raise ShapeError(name, f"torques of shape {q.shape} (one per joint)", tau.shape) from e
    if not np.all(np.isfinite(tau)):
        raise ConfigError(name, "finite torques at t = 0", tau.tolist())


def _disturbance_dict(d: Any) -> dict | None:
    if d is None:
        return None
    if isinstance(d, tuple) and len(d) == 1:
        d = d[0]
    if isinstance(d, SineDisturbance):
        return d.to_dict()
    return {"kind": "callable", "repr": repr(d)}


def _refuse_callable(d: Any, where: str) -> None:
    if isinstance(d, Mapping) and d.get("kind") == "callable":
        raise ConfigError(
            where,
            "a description pdpso can rebuild (this one was a Python callable, recorded as "
            f"{d.get('repr')!r})",
            "callable",
        )
