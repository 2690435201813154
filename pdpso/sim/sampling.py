"""How the controller sees the arm: its sampling rate and delay, the encoder and velocity filter.

A :class:`Sampling` is one field of an :class:`~pdpso.sim.experiment.Experiment`. It is
validated on its own (each error names ``sampling.<field>``); what depends on the arm and the
grid (``rate="arm"``, a period that is a multiple of ``dt``, encoder settings that need sampled
control) is checked by the experiment, which also resolves ``rate`` (:attr:`Experiment.rate`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from pdpso.checks import integer, numbers, positive, strict_keywords
from pdpso.exceptions import ConfigError
from pdpso.values import DEFAULT, Settings

#: the encoder's velocity filter cutoff [Hz] when ``velocity_cutoff`` is None (libfranka's
#: default low-pass cutoff), at most a fifth of the control rate
VELOCITY_CUTOFF = 100.0
#: the longest latency accepted [periods], whatever the rate: the simulator holds d + 1 pending
#: torques per batch item and joint
MAX_DELAY = 1000
#: the longest latency accepted [s] at the resolved rate. With τ = (d + 1/2) T of latency the
#: loops that keep a gain margin of 2 have natural frequencies below about 0.5 / τ: at 0.25 s,
#: 2 rad/s — no joint position loop, and near the default search box's lower end (1 rad/s)
MAX_LATENCY = 0.25


@strict_keywords
@dataclass(frozen=True, repr=False)
class Sampling(Settings):
    """The controller's sampling and sensing (the defaults: the arm's rate, no delay, true state).

    Attributes:
        rate: zero-order-hold sampling rate of the controller [Hz] (its period a multiple of
            the experiment's ``dt``); ``"arm"``: the arm's :attr:`~pdpso.Arm.control_rate`
            (UR 500 Hz, other robots 1 kHz, the paper's arm continuous); None: continuous
            control (``"continuous"`` in a file or a dict).
        delay: latency of the sampled controller [periods], an integer >= 0: the torque
            computed at sampling instant k is applied from instant k + delay (the torque
            computed at t = 0 is applied until then, as if the controller had been running).
            Needs sampled control; at most :data:`MAX_DELAY` periods and :data:`MAX_LATENCY`
            seconds.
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
    """

    label: ClassVar[str] = "sampling"

    rate: float | str | None = "arm"
    delay: int = 0
    encoder_resolution: float | None = None
    encoder_noise: float | None = None
    noise_seed: int = 0
    velocity_cutoff: float | None = None

    def __post_init__(self) -> None:
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        if isinstance(self.rate, str):
            if self.rate != "arm":
                raise ConfigError("sampling.rate", "'arm', None or a rate > 0 [Hz]", self.rate)
        elif self.rate is not None:
            put("rate", positive("sampling.rate", self.rate))
        put("delay", integer("sampling.delay", self.delay, 0))
        if self.delay > MAX_DELAY:
            raise ConfigError("sampling.delay", f"at most {MAX_DELAY} periods", self.delay)
        put("noise_seed", integer("sampling.noise_seed", self.noise_seed, 0))
        for name in ("encoder_resolution", "encoder_noise", "velocity_cutoff"):
            if getattr(self, name) is not None:
                put(name, positive(f"sampling.{name}", getattr(self, name)))
        if self.rate != "arm":  # the arm's rate is checked by the experiment that knows it
            self.check_rate(self.rate)  # type: ignore[arg-type]

    def check_rate(self, rate: float | None) -> None:
        """Check the settings against the resolved rate [Hz] (None: continuous control).

        Raises:
            ConfigError: a delay or an encoder under continuous control, a delay over
                :data:`MAX_LATENCY`, or a velocity cutoff at or above half the rate; the
                message names ``sampling.<field>``.
        """
        for name in ("delay", "encoder_resolution", "encoder_noise"):
            if getattr(self, name) not in (None, 0) and rate is None:
                raise ConfigError(
                    f"sampling.{name}", "sampled control (a sampling rate)", getattr(self, name)
                )
        if rate is not None and self.delay > MAX_LATENCY * rate:
            expected = f"a latency of at most {MAX_LATENCY:g} s ({int(MAX_LATENCY * rate)} periods)"
            raise ConfigError("sampling.delay", f"{expected} at {rate:g} Hz", self.delay)
        cutoff = self.velocity_cutoff
        if cutoff is not None and rate is not None and cutoff >= rate / 2:
            raise ConfigError(
                "sampling.velocity_cutoff",
                f"a cutoff below half the control rate ({rate / 2:g} Hz)",
                cutoff,
            )

    @property
    def sensed(self) -> bool:
        """Whether an encoder model is asked for (quantised or noisy positions)."""
        return self.encoder_resolution is not None or self.encoder_noise is not None

    def cutoff(self, rate: float) -> float:
        """The velocity filter's cutoff [Hz] at the resolved ``rate`` [Hz]."""
        if self.velocity_cutoff is not None:
            return self.velocity_cutoff
        return min(VELOCITY_CUTOFF, rate / 5)

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON types (``rate=None`` as ``"continuous"``: a file has no null)."""
        d = super().to_dict()
        if d["rate"] is None:
            d["rate"] = "continuous"
        return d

    @classmethod
    def _read(cls, key: str, value: Any) -> Any:
        """A field of :meth:`to_dict`'s dict (None: the default; numbers may be π strings),
        named ``sampling.<field>`` on error."""
        if value is None:
            return DEFAULT
        if key == "rate" and value in ("arm", "continuous"):
            return None if value == "continuous" else value
        if key == "rate" and isinstance(value, str):
            try:
                return numbers(value, "sampling.rate")
            except ConfigError as e:
                expected = "'arm', 'continuous' or a rate > 0 [Hz]"
                raise ConfigError("sampling.rate", expected, value) from e
        return numbers(value, f"sampling.{key}")
