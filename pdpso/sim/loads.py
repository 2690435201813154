"""Torques that act on the plant only: disturbances and friction.

Each is called as ``d(t, q, v)`` with times ``t`` (B,) and states (B, n) and returns a torque
(B, n) [N·m]. Following the paper's equation (1), ``M q̈ + C q̇ + G + F(q̇) + τ_d = τ``: the plant
sees τ − d(t, q, v). The controller never sees these terms.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pdpso.checks import floats, numbers, strict_keywords
from pdpso.exceptions import ConfigError, ShapeError

Array = np.ndarray


@runtime_checkable
class Load(Protocol):
    """A torque on the plant's left-hand side: d(t (B,), q (B, n), v (B, n)) -> (B, n)."""

    def __call__(self, t: Array, q: Array, v: Array) -> Array: ...


def _vector(name: str, value, allow_zero: bool = True) -> Array:
    arr = floats(name, value, ndmin=1)  # a copy: the caller's array stays theirs
    if arr.ndim != 1:
        raise ShapeError(name, "a scalar or a 1-D sequence", arr.shape)
    if not np.all(np.isfinite(arr)) or (not allow_zero and np.any(arr <= 0)):
        raise ConfigError(name, "finite values" + ("" if allow_zero else " > 0"), value)
    return arr


@strict_keywords
class SineDisturbance:
    """τ_d = amplitude · sin(omega · t + phase) per joint [N·m].

    The paper's case 2 is ``SineDisturbance([0.4, 0.6], omega=5 * np.pi)`` (its eq. (21) prints
    ``sin(5π)``, which is zero; read as sin(5πt)).

    Args:
        amplitude: [N·m], scalar or (n,).
        omega: angular frequency [rad/s], one value for every joint.
        phase: [rad], scalar or (n,).
    """

    def __init__(self, amplitude: Sequence[float] | float, omega: float, phase=0.0):
        self.amplitude = _vector("amplitude", amplitude)
        self.omega = float(_vector("omega", omega)[0])
        self.phase = _vector("phase", phase)

    def __call__(self, t: Array, q: Array, v: Array) -> Array:
        t = np.asarray(t, dtype=float)[..., None]
        return np.broadcast_to(self.amplitude * np.sin(self.omega * t + self.phase), np.shape(q))

    def to_dict(self) -> dict:
        """JSON-ready description (rebuilt by :func:`disturbance_from_dict`)."""
        return {
            "amplitude": self.amplitude.tolist(),
            "omega": self.omega,
            "phase": self.phase.tolist(),
        }

    def __repr__(self) -> str:
        return f"SineDisturbance(amplitude={self.amplitude.tolist()}, omega={self.omega})"


@strict_keywords
class Friction:
    """Viscous plus smoothed Coulomb friction: F = viscous · q̇ + coulomb · tanh(q̇ / smoothing).

    Args:
        viscous: [N·m·s/rad], scalar or (n,).
        coulomb: [N·m], scalar or (n,).
        smoothing: velocity scale of the tanh that replaces sign(q̇) [rad/s], > 0, scalar or
            (n,).
    """

    def __init__(self, viscous=0.0, coulomb=0.0, smoothing: float = 1e-2):
        self.viscous = _vector("viscous", viscous)
        self.coulomb = _vector("coulomb", coulomb)
        if np.any(self.viscous < 0) or np.any(self.coulomb < 0):
            raise ConfigError(
                "friction", "viscous and coulomb coefficients >= 0", (viscous, coulomb)
            )
        scale = _vector("smoothing", smoothing, allow_zero=False)
        self.smoothing = float(scale[0]) if np.ndim(smoothing) == 0 else scale

    def __call__(self, t: Array, q: Array, v: Array) -> Array:
        return self.viscous * v + self.coulomb * np.tanh(v / self.smoothing)

    def to_dict(self) -> dict:
        """JSON-ready description (rebuilt by :func:`friction_from_dict`)."""
        return {
            "viscous": self.viscous.tolist(),
            "coulomb": self.coulomb.tolist(),
            "smoothing": self.smoothing
            if isinstance(self.smoothing, float)
            else self.smoothing.tolist(),
        }

    def __repr__(self) -> str:
        return f"Friction(viscous={self.viscous.tolist()}, coulomb={self.coulomb.tolist()})"


@strict_keywords
class Loads:
    """The sum of several loads.

    Args:
        *loads: the loads, each d(t (B,), q (B, n), v (B, n)) -> torque (B, n) [N·m].
    """

    def __init__(self, *loads: Load):
        self.loads = loads

    def __call__(self, t: Array, q: Array, v: Array) -> Array:
        total = np.zeros(np.shape(q))
        for load in self.loads:
            total = total + load(t, q, v)
        return total

    def __repr__(self) -> str:
        return f"Loads{self.loads!r}"


def as_load(load: Load | Callable | Sequence | None, name: str) -> Load | None:
    """Accept None, one load/callable, or a sequence of them (summed)."""
    if load is None:
        return None
    if isinstance(load, list | tuple):
        return Loads(*(as_load(item, name) for item in load))
    if not callable(load):
        raise ConfigError(name, "a callable d(t, q, v) -> torque, or a list of them", load)
    return load


def _fields(d: Any, where: str, known: tuple[str, ...]) -> dict:
    if not isinstance(d, dict):
        raise ConfigError(where, f"a table with fields among {known}", d)
    for key in d:
        if key not in known:
            raise ConfigError(f"{where}.{key}", f"a field among {known}", key)
    return {key: numbers(value, f"{where}.{key}") for key, value in d.items()}


def _field(where: str, name: str) -> str:
    """``where.name`` for a constructor's error (its "friction" means the whole table)."""
    return where if name in ("friction", "disturbance") else f"{where}.{name}"


def check_width(where: str, load: Any, n: int | None) -> None:
    """A load's per-joint coefficients (amplitude, phase, viscous, coulomb) are 1 or ``n`` each.

    Raises:
        ShapeError: naming ``where.coefficient``.
    """
    if n is None:
        return
    for attr in ("amplitude", "phase", "viscous", "coulomb"):
        values = getattr(load, attr, None)
        if isinstance(values, np.ndarray) and values.size not in (1, n):
            expected = f"a number or {n} values (one per joint)"
            raise ShapeError(f"{where}.{attr}", expected, values.shape)


def disturbance_from_dict(d: dict, n: int | None = None, where: str = "disturbance"):
    """A :class:`SineDisturbance` from ``{"amplitude", "omega", "phase"}`` (π strings allowed)."""
    f = _fields(d, where, ("amplitude", "omega", "phase"))
    if isinstance(f.get("omega"), list):
        raise ConfigError(f"{where}.omega", "one angular frequency [rad/s]", f["omega"])
    try:
        out = SineDisturbance(f.get("amplitude", 0.0), f.get("omega", 1.0), f.get("phase", 0.0))
    except ConfigError as e:
        raise type(e)(_field(where, e.name), e.expected, e.got) from e
    check_width(where, out, n)
    return out


def friction_from_dict(d: dict, n: int | None = None, where: str = "friction") -> Friction:
    """A :class:`Friction` from ``{"viscous", "coulomb", "smoothing"}``."""
    f = _fields(d, where, ("viscous", "coulomb", "smoothing"))
    try:
        out = Friction(f.get("viscous", 0.0), f.get("coulomb", 0.0), f.get("smoothing", 1e-2))
    except ConfigError as e:
        raise type(e)(_field(where, e.name), e.expected, e.got) from e
    check_width(where, out, n)
    return out


def load_to_dict(load: Any) -> dict | None:
    """A load's ``to_dict()`` (None for no load), or ``{"kind": "callable", "repr": ...}``."""
    if load is None:
        return None
    own = getattr(load, "to_dict", None)
    return own() if callable(own) else {"kind": "callable", "repr": repr(load)}


def disturbance_to_dict(d: Any) -> dict | None:
    """A disturbance (or a tuple of one) as :func:`load_to_dict` records it."""
    if d is None:
        return None
    if isinstance(d, tuple) and len(d) == 1:
        d = d[0]
    if isinstance(d, SineDisturbance):
        return d.to_dict()
    return {"kind": "callable", "repr": repr(d)}


def check_callable(name: str, load: Any, n: int) -> None:
    """A load is callable, with 1 or n of each per-joint coefficient."""
    if load is None:
        return
    if not callable(load):
        raise ConfigError(name, "a callable d(t, q, v) -> torque, or a list of them", load)
    check_width(name, load, n)


def check_at_start(name: str, load: Any, q0: Array, v0: Array) -> None:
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
