"""Plant uncertainty around an experiment: :class:`Scenarios`, S perturbed robots to tune against.

The controller keeps the experiment's nominal model (``experiment.arm``); each scenario changes
only what the real robot is: its inertia (a payload at the tool frame, a factor on the links'
masses), friction the controller does not know, a sine torque disturbance, the controller's
latency and the initial positions. Scenarios are sampled from ranges (a Latin hypercube by
default) or given as explicit points; every scenario is a JSON-ready dict of its parameters
(:attr:`Scenarios.samples`) and becomes an :class:`~pdpso.Experiment`
(:meth:`Scenarios.experiments`).

The defaults, stated once, are the robot's default uncertainty; the class lists them and says
how scenarios are drawn, :meth:`Scenarios.experiments` how each becomes an experiment. Friction
and disturbance act on the plant only, like every load of an experiment.
"""

from __future__ import annotations

import copy
import functools
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from pdpso import memory
from pdpso.checks import caller_level, choice, integer, jsonable, strict_keywords
from pdpso.exceptions import ConfigError, PdpsoWarning, ShapeError
from pdpso.model.arm import Arm
from pdpso.model.robots import RATED_PAYLOAD
from pdpso.sim.experiment import FRICTION_RATE, FRICTION_SMOOTHING, Experiment
from pdpso.sim.loads import Friction, SineDisturbance
from pdpso.tuning.draws import (
    DISTURBANCE_KEYS,
    _at_least,
    _disturbance,
    _noise,
    _noise_seeds,
    _range,
    _unit_cube,
    _values,
)

Array = np.ndarray

#: the samplers of the unit cube
SAMPLERS = ("lhs", "sobol", "random")
#: the parameters of a scenario (the keys of a sample or an explicit point), in sampling order
PARAMETERS = (
    "payload",
    "payload_offset",
    "mass_scale",
    "viscous",
    "coulomb",
    "delay",
    "disturbance",
    "q0_offset",
    "encoder_noise",
)
#: the sampled dimensions that are vectors: three axes, or one per joint
VECTORS = ("payload_offset", "disturbance_phase", "q0_offset")
#: scenarios when neither ``n`` nor ``points`` is given
DEFAULT_N = 20
#: the memory one scenario holds, about: its experiment, a perturbed plant (a Pinocchio model,
#: measured at 0.2 MB of Python objects for the paper's arm, besides Pinocchio's own) [bytes]
SCENARIO_BYTES = 1e6


@strict_keywords
@dataclass(frozen=True, eq=False)
class Scenarios:
    """S perturbed plants around a nominal experiment.

    The defaults, stated once (``Scenarios(experiment)`` is the robot's default uncertainty):

    =========================  ===================================================================
    ``n``                      20 scenarios (with ``points``: one per point)
    ``payload``                ``"rated"``: 0 to the robot's rated payload [kg]
                               (:data:`RATED_PAYLOAD`) at the tool frame; no payload for an arm
                               the table does not know
    ``payload_offset``         0 m (the payload's centre of mass on the tool frame's origin)
    ``mass_scale``             0.9 to 1.1, one factor on every link's mass and rotational inertia
    ``viscous``, ``coulomb``   none (no friction beyond the experiment's own)
    ``delay``                  none (the experiment's ``sampling.delay``)
    ``disturbance_*``          none (no disturbance beyond the experiment's own)
    ``q0_offset``              0 (the experiment's initial positions)
    ``encoder_noise``          none (the experiment's encoder); a std [rad or m]: every scenario
                               reads positions with white noise of it, from a seed of its own
    ``sampler``                ``"lhs"`` (Latin hypercube), ``seed`` 0
    =========================  ===================================================================

    Sampling draws one point of the unit cube per scenario, one dimension per sampled number, in
    this order: payload; the payload offset's x, y, z (when ``payload_offset`` > 0); mass scale;
    viscous; Coulomb; delay; the disturbance's amplitude, frequency and one phase per joint; one
    initial-position offset per joint (when ``q0_offset`` > 0). A coordinate u in [0, 1) maps to
    lo + u · (hi − lo); a delay to lo + ⌊u · (hi − lo + 1)⌋, so each of lo … hi is equally
    likely (and an LHS of n = k · (hi − lo + 1) points hits each exactly k times); a phase to
    2π u (:mod:`~pdpso.tuning.draws` draws the unit cube).

    Ranges are ``(lo, hi)`` with lo <= hi, both finite; a range with lo = hi fixes the value.

    Attributes:
        experiment: the nominal experiment; its ``arm`` stays the controller's model.
        n: the number of scenarios, an integer >= 1; None: 20, or ``len(points)``.
        payload: a point mass at the tool frame [kg]: a range with lo >= 0, ``"rated"`` (0 to
            the robot's :data:`RATED_PAYLOAD`; none for an arm the table lacks) or None.
        payload_offset: the largest |offset| [m] of the payload's centre of mass from the tool
            frame's origin, per axis of the tool frame, sampled uniformly in [−x, x]³; >= 0,
            and 0 when there is no payload.
        mass_scale: a range of factors > 0 on every link's mass and rotational inertia (one
            factor per scenario, the same for all links), or None.
        viscous: a range of extra viscous friction on every joint of the plant
            [N·m·s/rad or N·s/m], lo >= 0, or None.
        coulomb: a range of extra Coulomb friction on every joint of the plant [N·m or N],
            lo >= 0, or None.
        delay: a range of integer latencies [control periods], 0 <= lo <= hi, inclusive;
            sampled control only (an error when ``experiment.rate`` is None); None: the
            experiment's ``sampling.delay``.
        disturbance_amplitude: a range of amplitudes [N·m or N] of a sine torque on every
            joint, lo >= 0, or None; given together with ``disturbance_frequency``.
        disturbance_frequency: a range of that sine's frequency [Hz], lo >= 0, or None; its
            phase is sampled in [0, 2π) per joint.
        q0_offset: the largest |Δq0| [rad or m] per joint, sampled uniformly in [−x, x] and
            added to the experiment's initial positions (clipped into the plant's position
            limits); >= 0. Needs an experiment with one initial state q0 (n,).
        encoder_noise: the std [rad or m] of white noise on the controller's measured positions
            in every scenario, > 0, each scenario with a noise seed of its own (sample key
            ``encoder_noise``: ``{"std", "seed"}``); None: the experiment's own encoder. Needs
            sampled control.
        sampler: ``"lhs"`` (:class:`scipy.stats.qmc.LatinHypercube`), ``"sobol"``
            (:class:`scipy.stats.qmc.Sobol`, scrambled) or ``"random"`` (independent
            uniform).
        seed: the seed of the draw (an int >= 0, a ``numpy.random.Generator`` or None): the
            same seed gives the same scenarios.
        points: explicit scenarios instead of a draw, each a mapping of parameters among
            :data:`PARAMETERS` (the form of :attr:`samples`): ``payload`` [kg],
            ``payload_offset`` (3,) [m], ``mass_scale``, ``viscous``, ``coulomb``, ``delay``
            (an integer), ``disturbance`` (``{"amplitude", "frequency"[, "phase"]}``: [N·m],
            [Hz], [rad], a number or one per joint, default 0), ``q0_offset`` (n,) and
            ``encoder_noise`` (``{"std", "seed"}``; std 0: none); a parameter a point leaves
            out keeps its nominal value. The ranges are then unused.
    """

    experiment: Experiment
    n: int | None = None
    payload: tuple[float, float] | str | None = "rated"
    payload_offset: float = 0.0
    mass_scale: tuple[float, float] | None = (0.9, 1.1)
    viscous: tuple[float, float] | None = None
    coulomb: tuple[float, float] | None = None
    delay: tuple[int, int] | None = None
    disturbance_amplitude: tuple[float, float] | None = None
    disturbance_frequency: tuple[float, float] | None = None
    q0_offset: float = 0.0
    encoder_noise: float | None = None
    sampler: str = "lhs"
    seed: int | np.random.Generator | None = 0
    points: tuple[Mapping[str, Any], ...] | None = None

    def __post_init__(self) -> None:
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        if not isinstance(self.experiment, Experiment):
            raise ConfigError("experiment", "a pdpso.Experiment", type(self.experiment).__name__)
        if self.payload is not None and not isinstance(self.payload, str):
            put("payload", _range("payload", self.payload, 0.0, "[kg]"))
        elif self.payload not in (None, "rated"):
            raise ConfigError("payload", "'rated', None or a range (lo, hi) [kg]", self.payload)
        put("payload_offset", _at_least("payload_offset", self.payload_offset, 0.0, "[m]"))
        put("mass_scale", _range("mass_scale", self.mass_scale, 0.0, "", strict=True))
        put("viscous", _range("viscous", self.viscous, 0.0, "[N·m·s/rad]"))
        put("coulomb", _range("coulomb", self.coulomb, 0.0, "[N·m]"))
        put("delay", _range("delay", self.delay, 0, "[control periods]", integral=True))
        if self.delay is not None:
            self._need_sampled("delay", self.delay)
        for name, unit in (("disturbance_amplitude", "[N·m]"), ("disturbance_frequency", "[Hz]")):
            put(name, _range(name, getattr(self, name), 0.0, unit))
        if (self.disturbance_amplitude is None) != (self.disturbance_frequency is None):
            which = ("disturbance_frequency", "disturbance_amplitude")
            missing, given = which if self.disturbance_frequency is None else which[::-1]
            raise ConfigError(missing, f"a range beside {given} (both or neither)", None)
        put("q0_offset", _at_least("q0_offset", self.q0_offset, 0.0, "[rad or m]"))
        if self.q0_offset > 0:
            self._need_single_q0("q0_offset")
        if self.encoder_noise is not None:
            noise = _at_least("encoder_noise", self.encoder_noise, 0.0, "[rad or m]", strict=True)
            put("encoder_noise", noise)
            self._need_sampled("encoder_noise", noise)
        choice("sampler", self.sampler, SAMPLERS)
        if not isinstance(self.seed, np.random.Generator) and self.seed is not None:
            put("seed", integer("seed", self.seed, 0))
        put("_ranges", self._resolve_ranges())
        if self.payload_offset > 0 and "payload" not in self._ranges:
            robot = self.experiment.true_plant.robot
            why = "payload is None" if self.payload is None else f"no rated payload for {robot!r}"
            raise ConfigError("payload_offset", f"0 without a payload ({why})", self.payload_offset)
        if self.notes:
            warnings.warn(self.notes[0], PdpsoWarning, stacklevel=caller_level())
        if self.points is not None:
            if isinstance(self.points, str | Mapping) or not isinstance(self.points, Sequence):
                raise ConfigError("points", "a list of mappings (one per scenario)", self.points)
            put("points", tuple(self._point(f"points[{i}]", p) for i, p in enumerate(self.points)))
            if not self.points:
                raise ConfigError("points", "at least one point", [])
        count = DEFAULT_N if self.points is None else len(self.points)
        if self.n is None:
            put("n", count)
        else:
            put("n", integer("n", self.n, 1))
            if self.points is not None and self.n != count:
                raise ConfigError("n", f"None or len(points) = {count}", self.n)
        arrays = f"{self.n} scenarios' experiments and plants ({memory.size(SCENARIO_BYTES)} each)"
        memory.check("n", self.n, self.n * SCENARIO_BYTES, arrays)
        put("_samples", self.points if self.points is not None else self._draw())
        put("_plants", {})

    # ------------------------------------------------------------------ checks
    def _need_sampled(self, name: str, value: Any) -> None:
        if self.experiment.rate is None:
            expected = "no latency: the experiment has continuous control (its rate is None)"
            raise ConfigError(name, expected, value)

    def _need_single_q0(self, name: str) -> None:
        q0 = self.experiment.initial_q
        if q0.ndim != 1:
            raise ShapeError(
                name, f"an experiment with one initial state q0 ({q0.shape[-1]},)", q0.shape
            )

    def _point(self, label: str, point: Any) -> dict[str, Any]:
        """A scenario's parameters checked and made JSON-ready (errors name ``label.key``)."""
        if not isinstance(point, Mapping):
            raise ConfigError(label, f"a mapping with keys among {list(PARAMETERS)}", point)
        for key in point:
            if key not in PARAMETERS:
                raise ConfigError(f"{label}.{key}", f"a parameter among {list(PARAMETERS)}", key)
        n, out = self.experiment.n, {}
        at = lambda key: f"{label}.{key}"  # noqa: E731
        for key in (k for k in PARAMETERS if k in point):
            value = point[key]
            if key == "payload_offset":
                if "payload" not in point:
                    raise ConfigError(at(key), "a payload beside it (an offset of nothing)", value)
                out[key] = _values(at(key), value, 3, "[m]")
            elif key == "q0_offset":
                self._need_single_q0(at(key))
                out[key] = _values(at(key), value, n, "[rad or m]")
            elif key == "delay":
                self._need_sampled(at(key), value)
                out[key] = integer(at(key), value, 0)
            elif key == "disturbance":
                out[key] = _disturbance(at(key), value, n)
            elif key == "encoder_noise":
                self._need_sampled(at(key), value)
                out[key] = _noise(at(key), value)
            elif key == "mass_scale":
                out[key] = _at_least(at(key), value, 0.0, "", strict=True)
            else:
                unit = {"payload": "[kg]", "viscous": "[N·m·s/rad]", "coulomb": "[N·m]"}[key]
                out[key] = _at_least(at(key), value, 0.0, unit)
        return out

    # ------------------------------------------------------------------ sampling
    def _resolve_ranges(self) -> dict[str, tuple[float, float]]:
        """The sampled dimensions' ranges, in sampling order (``"rated"`` resolved)."""
        payload = self.payload
        if payload == "rated":
            rated = RATED_PAYLOAD.get(self.experiment.true_plant.robot or "")
            payload = None if rated is None else (0.0, rated)
        candidates = {
            "payload": payload,
            "payload_offset": (-self.payload_offset, self.payload_offset)
            if self.payload_offset > 0
            else None,
            "mass_scale": self.mass_scale,
            "viscous": self.viscous,
            "coulomb": self.coulomb,
            "delay": self.delay,
            "disturbance_amplitude": self.disturbance_amplitude,
            "disturbance_frequency": self.disturbance_frequency,
            "disturbance_phase": (0.0, 2 * math.pi)
            if self.disturbance_amplitude is not None
            else None,
            "q0_offset": (-self.q0_offset, self.q0_offset) if self.q0_offset > 0 else None,
        }
        return {name: r for name, r in candidates.items() if r is not None}

    def _width(self, name: str) -> int:
        """The number of unit-cube dimensions of a sampled parameter."""
        if name == "payload_offset":
            return 3
        return self.experiment.n if name in VECTORS else 1

    def _draw(self) -> tuple[dict[str, Any], ...]:
        widths = [self._width(name) for name in self._ranges]
        u = _unit_cube(self.sampler, sum(widths), self.n, self.seed)
        seeds = _noise_seeds(self.seed, self.n) if self.encoder_noise is not None else None
        values, first = {}, 0
        for (name, (lo, hi)), width in zip(self._ranges.items(), widths, strict=True):
            x = u[:, first : first + width]
            first += width
            if name == "delay":
                values[name] = np.minimum(hi, lo + np.floor(x * (hi - lo + 1))).astype(int)
            else:
                values[name] = lo + x * (hi - lo)
        samples = []
        for i in range(self.n):
            row = {name: v[i] if name in VECTORS else v[i, 0] for name, v in values.items()}
            if "disturbance_amplitude" in row:
                row["disturbance"] = {
                    key: row.pop(f"disturbance_{key}") for key in DISTURBANCE_KEYS
                }
            if self.encoder_noise is not None:
                row["encoder_noise"] = {"std": self.encoder_noise, "seed": int(seeds[i])}
            samples.append(self._point(f"samples[{i}]", row))
        return tuple(samples)

    # ------------------------------------------------------------------ the scenarios
    def __len__(self) -> int:
        return self.n

    @property
    def samples(self) -> tuple[dict[str, Any], ...]:
        """Each scenario's parameters, JSON-ready (a copy): only the keys this set varies,
        e.g. ``{"payload": 2.3, "mass_scale": 0.97, "delay": 1, "disturbance":
        {"amplitude": .., "frequency": .., "phase": [..]}, "q0_offset": [..]}``."""
        return copy.deepcopy(self._samples)

    @property
    def ranges(self) -> dict[str, tuple[float, float]]:
        """The ranges the samples were drawn from, by dimension name, in sampling order
        (``"rated"`` resolved to its kilograms; empty with explicit points)."""
        return {} if self.points is not None else dict(self._ranges)

    def nominal(self) -> dict[str, Any]:
        """The nominal experiment's values of the parameters this set varies, in the form of a
        sample (payload 0, offsets 0, mass scale 1, no extra friction or disturbance, the
        experiment's delay): as a point, it reproduces the nominal run (bit for bit, unless
        the experiment's own Coulomb friction is stiff enough on a light link to be widened)."""
        n = self.experiment.n
        nominal = {
            "payload": 0.0,
            "payload_offset": [0.0, 0.0, 0.0],
            "mass_scale": 1.0,
            "viscous": 0.0,
            "coulomb": 0.0,
            "delay": self.experiment.sampling.delay,
            "disturbance": {"amplitude": 0.0, "frequency": 0.0, "phase": [0.0] * n},
            "q0_offset": [0.0] * n,
            "encoder_noise": {"std": 0.0, "seed": 0},
        }
        varied = {key for sample in self._samples for key in sample}
        return {key: value for key, value in nominal.items() if key in varied}

    def experiments(self) -> list[Experiment]:
        """The ``n`` experiments, one per sample: the nominal one with the scenario's plant,
        friction, disturbance, delay and initial positions. The controller's model stays
        ``experiment.arm``. Built once; later calls return the same experiments.

        How a scenario becomes an experiment (``experiment.replace(...)``):

        - plant: the nominal plant (``experiment.true_plant``) ``.perturbed(payload=...,
          payload_offset=..., mass_scale=...)``, built only when the scenario has a payload or a
          mass scale, and once per distinct combination (cached);
        - friction: the scenario's viscous and Coulomb coefficients on every joint, added to the
          experiment's own ``friction``; its Coulomb term is smoothed as the experiment smooths the
          URDF's (c · tanh(q̇ / s), s at least :data:`~pdpso.sim.experiment.FRICTION_SMOOTHING`,
          widened on a light link to c / (:data:`~pdpso.sim.experiment.FRICTION_RATE` · M_jj(home))
          so that it stays integrable);
        - disturbance: a :class:`~pdpso.sim.SineDisturbance` of the scenario's amplitude on every
          joint at its frequency, with one phase per joint, after the experiment's own disturbances;
        - delay: replaces ``sampling.delay`` (sampled control only);
        - q0: the experiment's initial positions plus the offset, clipped into the plant's position
          limits (a start outside them would be refused or meaningless);
        - encoder noise: ``encoder_noise`` (the std) and ``noise_seed`` (the scenario's own, drawn
          from ``seed`` apart from the unit cube, so adding noise does not move the other samples),
          sampled control only. Every particle of a scenario meets the same noise sequence.
        """
        return list(self._experiments)

    @functools.cached_property
    def _experiments(self) -> tuple[Experiment, ...]:
        return tuple(self._experiment(sample) for sample in self._samples)

    def _experiment(self, sample: Mapping[str, Any]) -> Experiment:
        exp = self.experiment
        plant = exp.true_plant
        changes: dict[str, Any] = {}
        if "payload" in sample or "mass_scale" in sample:
            plant = changes["plant"] = self._plant(sample)
        if "viscous" in sample or "coulomb" in sample:
            changes["friction"] = self._friction(plant, sample)
        if "disturbance" in sample:
            d = sample["disturbance"]
            sine = SineDisturbance(d["amplitude"], 2 * math.pi * d["frequency"], d["phase"])
            own = exp.disturbance
            if own is None:
                changes["disturbance"] = sine
            else:
                changes["disturbance"] = [*(own if isinstance(own, tuple) else (own,)), sine]
        sampling = {}
        if "delay" in sample:
            sampling["delay"] = sample["delay"]
        if "q0_offset" in sample:
            lower, upper = plant.position_limits
            changes["q0"] = np.clip(exp.initial_q + sample["q0_offset"], lower, upper)
        if "encoder_noise" in sample:
            noise = sample["encoder_noise"]
            sampling["encoder_noise"] = noise["std"] or None  # 0: none (the nominal point)
            sampling["noise_seed"] = noise["seed"]
        if sampling:
            changes["sampling"] = exp.sampling.replace(**sampling)
        return exp.replace(**changes) if changes else exp

    def _plant(self, sample: Mapping[str, Any]) -> Arm:
        payload = sample.get("payload", 0.0)
        offset = tuple(sample.get("payload_offset", (0.0, 0.0, 0.0)))
        scale = sample.get("mass_scale", 1.0)
        key = (payload, offset, scale)
        if key not in self._plants:
            self._plants[key] = self.experiment.true_plant.perturbed(
                payload=payload, payload_offset=offset, mass_scale=scale
            )
        return self._plants[key]

    def _friction(self, plant: Arm, sample: Mapping[str, Any]) -> Friction:
        own = self.experiment.friction
        n = self.experiment.n
        viscous = np.full(n, sample.get("viscous", 0.0))
        coulomb = np.full(n, sample.get("coulomb", 0.0))
        smoothing: Any = FRICTION_SMOOTHING
        if own is not None:
            viscous, coulomb = viscous + own.viscous, coulomb + own.coulomb
            smoothing = own.smoothing
        # the experiment's widening of the URDF's Coulomb friction: c / (s · M_jj) must stay
        # below FRICTION_RATE, or a light link's tanh is a mode no explicit step survives
        inertia = np.diag(plant.mass_matrix(plant.home))
        smoothing = np.maximum(smoothing, coulomb / (FRICTION_RATE * inertia))
        return Friction(viscous=viscous, coulomb=coulomb, smoothing=smoothing)

    # ------------------------------------------------------------------ persistence
    @property
    def notes(self) -> tuple[str, ...]:
        """What the scenarios leave out that a user may expect (a summary carries them): with
        ``payload="rated"`` on an arm without a rated payload, no payload at all."""
        if self.payload != "rated" or "payload" in self._ranges or self.points is not None:
            return ()
        name = self.experiment.true_plant.robot or self.experiment.true_plant.name
        return (
            f"the scenarios vary no payload: {name!r} has no rated payload (known for "
            f"{', '.join(sorted(RATED_PAYLOAD))}); give one as payload=(lo, hi) [kg] "
            "(--payload LO,HI on the command line)",
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the settings (not the nominal experiment) and the ``samples``.

        ``payload=None`` is recorded as ``"none"`` (it is not the default, and a TOML file has
        no null); a ``numpy.random.Generator`` seed as None (the samples carry its draw).
        """
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "experiment"}
        if d["payload"] is None:
            d["payload"] = "none"
        if isinstance(d["seed"], np.random.Generator):
            d["seed"] = None
        d["points"] = None if self.points is None else list(self.points)
        d["samples"] = list(self._samples)
        d["notes"] = list(self.notes)
        return jsonable(d)

    @classmethod
    @strict_keywords
    def from_dict(
        cls, experiment: Experiment, d: Mapping[str, Any], where: str = "scenarios"
    ) -> Scenarios:
        """Rebuild a :meth:`to_dict` dict around ``experiment`` (the nominal one).

        Every setting is optional (missing: the default). Recorded ``samples`` are authoritative:
        the rebuilt set has exactly those (a seed of None, or another scipy, draws others; that
        is warned about when the seed is an int).

        Args:
            experiment: the nominal experiment.
            d: the settings (fields of :class:`Scenarios` but ``experiment``) and optionally
                ``samples``.
            where: the name errors start with.

        Raises:
            ConfigError: an unknown key or a bad value; the message names ``where.key``.
        """
        known = [f.name for f in fields(cls) if f.name != "experiment"]
        d = {k: v for k, v in d.items() if k != "notes"} if isinstance(d, Mapping) else d
        if not isinstance(d, Mapping):
            raise ConfigError(where, f"a mapping with keys among {[*known, 'samples']}", d)
        for key in d:
            if key not in (*known, "samples"):
                raise ConfigError(f"{where}.{key}", f"a key among {[*known, 'samples']}", key)
        settings = {key: value for key, value in d.items() if key in known}
        if settings.get("payload") == "none":
            settings["payload"] = None
        try:
            out = cls(experiment, **settings)
            recorded = d.get("samples")
            if recorded is None:
                return out
            if isinstance(recorded, str | Mapping) or not isinstance(recorded, Sequence):
                raise ConfigError("samples", "a list of samples", recorded)
            if len(recorded) != out.n:
                raise ConfigError("samples", f"{out.n} samples (n)", len(recorded))
            samples = tuple(out._point(f"samples[{i}]", s) for i, s in enumerate(recorded))
        except ConfigError as e:
            raise type(e)(f"{where}.{e.name}", e.expected, e.got) from e
        if samples != out._samples:
            if out.seed is not None and out.points is None:
                warnings.warn(
                    f"{where}: the recorded samples differ from those seed {out.seed} draws "
                    "(another scipy, or edited settings); using the recorded ones",
                    UserWarning,
                    stacklevel=2,
                )
            object.__setattr__(out, "_samples", samples)
        return out
