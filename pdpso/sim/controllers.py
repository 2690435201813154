"""Controllers: computed-torque PD/PID and two model-free-ish baselines, all batched.

A controller is a description (gains, options). :meth:`Controller.bind` checks it against an arm
and a batch size and returns a :class:`BoundController`, whose ``torque`` is what the simulator
calls at every integrator stage with the active batch items' states.

Error convention (the paper's eq. (6)): e = q_d − q, ė = q̇_d − q̇.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from pdpso.checks import floats, strict_keywords
from pdpso.exceptions import ConfigError, ShapeError
from pdpso.model.arm import Arm

Array = np.ndarray


def gain_array(name: str, value, n: int, batch: int | None = None) -> Array:
    """Validate a gain: scalar, (n,) or (B, n); finite and >= 0. Returns a read-only array."""
    arr = floats(name, value, "gains: a number, (n,) or (B, n) numbers")
    if arr.ndim > 2 or (arr.ndim >= 1 and arr.shape[-1] not in (1, n)):
        raise ShapeError(name, f"a scalar, ({n},) or (B, {n})", arr.shape)
    if arr.ndim == 2 and batch is not None and arr.shape[0] not in (1, batch):
        raise ShapeError(name, f"a batch of {batch} rows (or 1)", arr.shape)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, "finite gains (no NaN or inf)", value)
    if np.any(arr < 0):
        raise ConfigError(name, "gains >= 0", value)
    arr = arr.copy()
    arr.flags.writeable = False
    return arr


def _batch_of(*gains: Array) -> int:
    sizes = {g.shape[0] for g in gains if g.ndim == 2 and g.shape[0] > 1}
    if len(sizes) > 1:
        raise ShapeError("gains", "the same batch size for kp, kd and ki", sorted(sizes))
    return sizes.pop() if sizes else 1


class BoundController(ABC):
    """A controller checked against an arm, with gains broadcast to (B, n)."""

    #: number of integral states per item (0 for PD, n for PID)
    n_integral: int

    def __init__(
        self, ctrl: Controller, arm: Arm, batch: int, actuator_limit: Array | None = None
    ) -> None:
        n = arm.nq
        self.n = n
        self.kp = np.ascontiguousarray(np.broadcast_to(ctrl.kp, (batch, n)))
        self.kd = np.ascontiguousarray(np.broadcast_to(ctrl.kd, (batch, n)))
        self.ki = np.ascontiguousarray(np.broadcast_to(ctrl.ki, (batch, n)))
        self.n_integral = n if np.any(self.ki != 0) else 0
        self._idx: Array | None = None  # the last index array seen by feedback(), and its gains
        self._gathered: tuple[Array, Array, Array] = ()  # type: ignore[assignment]
        limit = ctrl.torque_limit
        if isinstance(limit, str):
            if limit != "urdf":
                raise ConfigError("torque_limit", "None, 'urdf', a scalar or (n,) [N·m]", limit)
            limit = arm.effort_limits
        if limit is not None:
            lim = floats("torque_limit", limit, "None, 'urdf', a scalar or (n,) [N·m]")
            if lim.ndim > 1 or lim.size not in (1, n):
                raise ShapeError("torque_limit", f"a number or {n} limits [N·m]", lim.shape)
            lim = np.broadcast_to(lim, (n,)).copy()
            if not np.all(lim > 0):
                raise ConfigError("torque_limit", "limits > 0 [N·m]", limit)
            limit = lim
        if actuator_limit is not None:  # the actuators saturate whatever the controller asks
            limit = actuator_limit if limit is None else np.minimum(limit, actuator_limit)
        # an all-infinite limit clips nothing: skip the clip on the hot path
        self.limit = None if limit is None or np.all(np.isinf(limit)) else limit

    def feedback(self, idx, q, v, qd, vd, z) -> Array:
        """Kp e + Kd ė (+ Ki ∫e) for items ``idx``, as a new (b, n) array."""
        if idx is self._idx:  # the integrator's active set rarely changes: reuse the gathers
            kp, kd, ki = self._gathered
        else:
            kp, kd, ki = self._gathered = self.kp[idx], self.kd[idx], self.ki[idx]
            self._idx = idx
        out = kp * (qd - q)
        out += kd * (vd - v)
        if z is not None:
            out += ki * z
        return out

    @abstractmethod
    def raw_torque(self, idx, q, v, qd, vd, ad, z) -> Array:
        """Unsaturated torque (b, n) for items ``idx`` (an index array or slice)."""

    def torque(self, idx, q, v, qd, vd, ad, z) -> tuple[Array, Array | None]:
        """Saturated torque (b, n) and integral rate ż (b, n) or None.

        Args:
            idx: which batch items these rows are (index array, or ``slice(None)`` for all).
            q, v: measured state (b, n).
            qd, vd, ad: desired position, velocity, acceleration (b, n).
            z: integral of the error ∫e dt (b, n), or None for PD.
        """
        tau = self.raw_torque(idx, q, v, qd, vd, ad, z)
        if self.limit is not None:
            # the switching functions of saturation, |τ| − limit (b, n), for the integrator's
            # kink location (pdpso.sim.integrators.adaptive)
            self.margin = np.abs(tau) - self.limit
            sat = np.clip(tau, -self.limit, self.limit)
            if self.n_integral:
                # Anti-windup by conditional integration: a saturated joint stops integrating.
                return sat, np.where(sat != tau, 0.0, qd - q)
            return sat, None
        return tau, (qd - q) if self.n_integral else None


@strict_keywords
class Controller(ABC):
    """Gains and options of a feedback law; see the subclasses.

    Args:
        kp: proportional gain, shape () or (n,) or (B, n), >= 0 (units: see the subclass).
        kd: derivative gain, shape () or (n,) or (B, n), >= 0.
        ki: integral gain, shape () or (n,) or (B, n), >= 0; 0 gives PD.
        torque_limit: saturation [N·m]: None (none), ``"urdf"`` (the arm's effort limits),
            a scalar or (n,).
    """

    kp: Array
    kd: Array
    ki: Array
    torque_limit: object

    def __init__(self, kp, kd, ki=0.0, torque_limit=None) -> None:
        self._kp, self._kd, self._ki = kp, kd, ki
        self.torque_limit = torque_limit
        # Shapes are checked against n in bind(); here only finiteness and sign.
        self.kp, self.kd, self.ki = (
            gain_array(name, value, np.shape(value)[-1] if np.ndim(value) else 1)
            for name, value in (("kp", kp), ("kd", kd), ("ki", ki))
        )

    @property
    def batch_size(self) -> int:
        """Number of gain sets (1 when every gain is a scalar or (n,))."""
        return _batch_of(self.kp, self.kd, self.ki)

    #: the control law's name in experiment files and summaries
    law: str = ""

    def bind(
        self, arm: Arm, batch: int | None = None, actuator_limit: Array | None = None
    ) -> BoundController:
        """Check the gains against ``arm`` and broadcast them to (batch, n).

        Args:
            arm: the arm the controller's model defaults to.
            batch: number of batch items (default from the gains).
            actuator_limit: the actuators' saturation [N·m], (n,) (inf: none), applied on top
                of the controller's own ``torque_limit``.
        """
        batch = batch or self.batch_size
        for name in ("kp", "kd", "ki"):
            gain_array(name, getattr(self, name), arm.nq, batch)
        return self._bound_class()(self, arm, batch, actuator_limit)

    @abstractmethod
    def _bound_class(self) -> type[BoundController]: ...

    def gains(self) -> dict[str, Array]:
        """The gains as a dict ``{"kp", "kd", "ki"}`` of arrays."""
        return {"kp": self.kp.copy(), "kd": self.kd.copy(), "ki": self.ki.copy()}

    def with_gains(self, kp, kd, ki=None) -> Controller:
        """The same controller with other gains (used by tuning)."""
        out = type(self).__new__(type(self))
        out.__dict__.update(self.__dict__)
        Controller.__init__(out, kp, kd, self.ki if ki is None else ki, self.torque_limit)
        return out

    def to_dict(self) -> dict:
        """JSON-ready description: the law, its gains and the controller's own torque limit."""
        limit = self.torque_limit
        return {
            "law": self.law,
            "kp": self.kp.tolist(),
            "kd": self.kd.tolist(),
            "ki": self.ki.tolist(),
            "torque_limit": limit.tolist() if isinstance(limit, np.ndarray) else limit,
        }

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(kp={self.kp.tolist()}, kd={self.kd.tolist()}, "
            f"ki={self.ki.tolist()}, torque_limit={self.torque_limit!r})"
        )


class _ModelBased(Controller):
    """A controller that evaluates a model of the arm (``model``; None = the plant itself)."""

    def __init__(self, kp, kd, ki=0.0, model: Arm | None = None, torque_limit=None) -> None:
        super().__init__(kp, kd, ki, torque_limit)
        self.model = model

    def bind(
        self, arm: Arm, batch: int | None = None, actuator_limit: Array | None = None
    ) -> BoundController:
        if self.model is not None and self.model.nq != arm.nq:
            name = f"{type(self).__name__}.model"
            raise ShapeError(name, f"an arm with nq = {arm.nq}", self.model.nq)
        bound = super().bind(arm, batch, actuator_limit)
        bound.nominal = self.model or arm  # type: ignore[attr-defined]
        return bound


@strict_keywords
class ComputedTorque(_ModelBased):
    """Computed-torque PD/PID: τ = M̂(q)(q̈_d + Kp e + Kd ė + Ki ∫e) + Ĉ(q, q̇) q̇ + Ĝ(q).

    Evaluated as one RNEA call of the controller's model M̂, Ĉ, Ĝ (default: the plant itself).
    With an exact model and no disturbance each joint's error obeys ë + Kd ė + Kp e = 0.

    Args:
        kp: proportional gain [1/s²], shape () or (n,) or (B, n).
        kd: derivative gain [1/s], shape () or (n,) or (B, n).
        ki: integral gain [1/s³], shape () or (n,) or (B, n); 0 gives PD.
        model: the arm the controller believes in (nominal model); None = the plant.
        torque_limit: saturation [N·m]: None (none), ``"urdf"`` (the arm's effort limits),
            a scalar or (n,).
    """

    law = "computed_torque"

    def _bound_class(self):
        return _BoundComputedTorque


class _BoundComputedTorque(BoundController):
    nominal: Arm

    def raw_torque(self, idx, q, v, qd, vd, ad, z):
        acc = self.feedback(idx, q, v, qd, vd, z)
        acc += ad
        tau = np.empty_like(q)
        self.nominal.rnea_into(q, v, acc, tau)
        return tau


@strict_keywords
class PDGravity(_ModelBased):
    """PD plus gravity compensation: τ = Kp e + Kd ė + Ki ∫e + Ĝ(q).

    Gains here are torques: kp [N·m/rad], kd [N·m·s/rad], ki [N·m/(rad·s)].

    Args:
        kp: proportional gain [N·m/rad], shape () or (n,) or (B, n).
        kd: derivative gain [N·m·s/rad], shape () or (n,) or (B, n).
        ki: integral gain [N·m/(rad·s)], shape () or (n,) or (B, n); 0 gives PD.
        model: the arm whose gravity Ĝ(q) is compensated (nominal model); None = the plant.
        torque_limit: saturation [N·m]: None (none), ``"urdf"`` (the arm's effort limits),
            a scalar or (n,).
    """

    law = "pd_gravity"

    def _bound_class(self):
        return _BoundPDGravity


class _BoundPDGravity(BoundController):
    nominal: Arm

    def raw_torque(self, idx, q, v, qd, vd, ad, z):
        tau = np.empty_like(q)
        zero = np.zeros_like(q)
        self.nominal.rnea_into(q, zero, zero, tau)
        tau += self.feedback(idx, q, v, qd, vd, z)
        return tau


@strict_keywords
class IndependentPID(Controller):
    """Independent-joint PID with no model: τ = Kp e + Kd ė + Ki ∫e.

    Gains are torques: kp [N·m/rad], kd [N·m·s/rad], ki [N·m/(rad·s)]. This is the loop in
    which the Ziegler–Nichols ultimate-gain experiment makes sense.

    Args:
        kp: proportional gain [N·m/rad], shape () or (n,) or (B, n).
        kd: derivative gain [N·m·s/rad], shape () or (n,) or (B, n).
        ki: integral gain [N·m/(rad·s)], shape () or (n,) or (B, n); 0 gives PD.
        torque_limit: saturation [N·m]: None (none), ``"urdf"`` (the arm's effort limits),
            a scalar or (n,).
    """

    law = "independent_pid"

    def _bound_class(self):
        return _BoundIndependentPID


class _BoundIndependentPID(BoundController):
    def raw_torque(self, idx, q, v, qd, vd, ad, z):
        return self.feedback(idx, q, v, qd, vd, z)


@strict_keywords
@dataclass(frozen=True)
class GainSet:
    """A named set of gains (Table 1 of the paper, for example).

    Attributes:
        name: the set's name (``"paper-pso"``, ``"zn"``, ...).
        kp: proportional gain, one value or one per joint (n,); [1/s²] for the
            :class:`ComputedTorque` that :meth:`controller` builds.
        kd: derivative gain, one value or (n,); [1/s] for :class:`ComputedTorque`.
        ki: integral gain, one value or (n,); [1/s³] for :class:`ComputedTorque`; 0 gives PD.
        source: where the gains come from, in words.
    """

    name: str
    kp: float | tuple[float, ...]
    kd: float | tuple[float, ...]
    ki: float | tuple[float, ...] = 0.0
    source: str = ""

    def controller(self, **kwargs) -> ComputedTorque:
        """A :class:`ComputedTorque` with these gains."""
        return ComputedTorque(self.kp, self.kd, self.ki, **kwargs)
