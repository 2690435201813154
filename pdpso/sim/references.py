"""Reference trajectories: desired position, velocity and acceleration, analytic and vectorised.

A reference is called with times ``t`` of any shape S and returns ``(q_d, dq_d, ddq_d)``, each of
shape S + (n,). In the simulator ``t`` is (B,) — every batch item has its own clock under
adaptive steps — or (T,) on the output grid.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from pdpso.checks import floats, real, strict_keywords
from pdpso.exceptions import ConfigError, ShapeError

Array = np.ndarray
Triple = tuple[Array, Array, Array]


@runtime_checkable
class Reference(Protocol):
    """Anything that maps times to desired (position, velocity, acceleration).

    Any class with ``n`` and ``__call__`` is a reference; three optional members add to it:

    - ``hold_from`` [s]: q_d is constant for t > hold_from. The simulator then sums the squared
      error of those stretches in closed form instead of point by point (:class:`Step`,
      :class:`Quintic` and :class:`Waypoints` have it).
    - ``initial_state()`` -> (q, q̇): where a simulation starts by default (else q_d(0), q̇_d(0)).
    - ``to_dict()`` -> a JSON-ready ``{"kind": ..., ...}`` that :func:`reference_from_dict`
      rebuilds (so an experiment using it can be saved and re-run).
    """

    n: int

    def __call__(self, t: Array) -> Triple: ...


def _vector(name: str, value: Sequence[float] | float, n: int | None = None) -> Array:
    arr = floats(name, value, ndmin=1)  # a copy: the caller's array stays theirs
    if arr.ndim != 1:
        raise ShapeError(name, "a scalar or a 1-D sequence", arr.shape)
    if n is not None:
        if arr.size == 1:
            arr = np.full(n, arr[0])
        elif arr.size != n:
            raise ShapeError(name, f"a scalar or {n} values", arr.shape)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, "finite values", value)
    arr.flags.writeable = False
    return arr


def _size(**values: Sequence[float] | float | None) -> int:
    sizes = {np.size(v) for v in values.values() if v is not None and np.size(v) > 1}
    if len(sizes) > 1:
        raise ShapeError(", ".join(values), "equal lengths (or scalars)", sorted(sizes))
    return sizes.pop() if sizes else 1


@strict_keywords
class Sine:
    """q_d = offset + amplitude · sin(omega · t + phase), per joint.

    Args:
        amplitude: [rad], scalar or (n,).
        omega: angular frequency [rad/s], scalar or (n,).
        phase: [rad], scalar or (n,); the paper's case 1 (q_d = [sin t, cos t]) is
            ``phase=[0, π/2]``.
        offset: [rad], scalar or (n,).
        n: number of joints when every argument is a scalar.
    """

    def __init__(self, amplitude=1.0, omega=1.0, phase=0.0, offset=0.0, *, n: int | None = None):
        size = n or _size(amplitude=amplitude, omega=omega, phase=phase, offset=offset)
        self.n = size
        self.amplitude = _vector("amplitude", amplitude, size)
        self.omega = _vector("omega", omega, size)
        self.phase = _vector("phase", phase, size)
        self.offset = _vector("offset", offset, size)

    def __call__(self, t: Array) -> Triple:
        arg = np.asarray(t, dtype=float)[..., None] * self.omega
        arg += self.phase
        s = np.sin(arg)
        c = np.cos(arg, out=arg)
        a, w = self.amplitude, self.omega
        c *= a * w
        return self.offset + a * s, c, s * (-a * w * w)

    def to_dict(self) -> dict:
        """JSON-ready description (rebuilt by :func:`reference_from_dict`)."""
        return {
            "kind": "sine",
            "amplitude": self.amplitude.tolist(),
            "omega": self.omega.tolist(),
            "phase": self.phase.tolist(),
            "offset": self.offset.tolist(),
        }

    def __repr__(self) -> str:
        return (
            f"Sine(amplitude={self.amplitude.tolist()}, omega={self.omega.tolist()}, "
            f"phase={self.phase.tolist()}, offset={self.offset.tolist()})"
        )


@strict_keywords
class Step:
    """A step from ``initial`` (the state at t = 0, default zeros) to ``final`` for t > 0.

    The desired velocity and acceleration are zero. Simulations started from this reference
    default to ``q0 = initial``, ``v0 = 0``: the classic step response.

    Args:
        final: target position [rad], (n,).
        initial: starting position [rad], (n,); default zeros.
    """

    def __init__(self, final: Sequence[float], initial: Sequence[float] | None = None):
        self.final = _vector("final", final)
        self.n = self.final.size
        self.initial = _vector("initial", np.zeros(self.n) if initial is None else initial, self.n)
        self._cache: Triple | None = None

    #: q_d is constant for t > hold_from (the simulator sums constant stretches in closed form)
    hold_from = 0.0

    def __call__(self, t: Array) -> Triple:
        cache = self._cache
        if cache is not None and getattr(t, "shape", None) == cache[0].shape[:-1]:
            return cache  # the integrators call with the same batch size again and again
        shape = (*np.shape(t), self.n)
        if cache is None or cache[0].shape != shape:
            # constant in time: the same read-only arrays serve every call of this shape
            arrays = np.broadcast_to(self.final, shape).copy(), np.zeros(shape), np.zeros(shape)
            for a in arrays:
                a.flags.writeable = False
            self._cache = arrays
        return self._cache

    def initial_state(self) -> tuple[Array, Array]:
        """The state the step starts from: (initial, zeros)."""
        return self.initial.copy(), np.zeros(self.n)

    def to_dict(self) -> dict:
        """JSON-ready description (rebuilt by :func:`reference_from_dict`)."""
        return {"kind": "step", "final": self.final.tolist(), "initial": self.initial.tolist()}

    def __repr__(self) -> str:
        return f"Step(final={self.final.tolist()}, initial={self.initial.tolist()})"


@strict_keywords
class Quintic:
    """Point-to-point motion with a quintic time law: rest to rest in ``duration`` seconds.

    q_d = start + (end − start) · s(τ), τ = (t − t_start)/duration clipped to [0, 1],
    s = 10τ³ − 15τ⁴ + 6τ⁵ (zero velocity and acceleration at both ends).

    Args:
        start: initial position [rad], (n,).
        end: final position [rad], (n,).
        duration: motion time [s], > 0.
        t_start: when the motion starts [s].
    """

    def __init__(self, start, end, duration: float, t_start: float = 0.0):
        self.start = _vector("start", start)
        self.n = self.start.size
        self.end = _vector("end", end, self.n)
        if not np.isfinite(duration) or duration <= 0:
            raise ConfigError("duration", "a finite time > 0 [s]", duration)
        self.duration = float(duration)
        self.t_start = float(t_start)
        self.hold_from = self.t_start + self.duration  # at rest at ``end`` from then on

    def __call__(self, t: Array) -> Triple:
        tau = np.clip((np.asarray(t, dtype=float) - self.t_start) / self.duration, 0.0, 1.0)
        moving = ((tau > 0) & (tau < 1))[..., None]
        tau = tau[..., None]
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / self.duration
        dds = 60 * tau * (1 - tau) * (1 - 2 * tau) / self.duration**2
        delta = self.end - self.start
        return self.start + delta * s, delta * ds * moving, delta * dds * moving

    def to_dict(self) -> dict:
        """JSON-ready description (rebuilt by :func:`reference_from_dict`)."""
        return {
            "kind": "quintic",
            "start": self.start.tolist(),
            "end": self.end.tolist(),
            "duration": self.duration,
            "t_start": self.t_start,
        }

    def __repr__(self) -> str:
        return (
            f"Quintic(start={self.start.tolist()}, end={self.end.tolist()}, "
            f"duration={self.duration})"
        )


@strict_keywords
class Waypoints:
    """A cubic spline through timed waypoints (scipy ``CubicSpline``), held after the last one.

    Args:
        times: strictly increasing times [s], (K,), K >= 2.
        positions: joint positions at those times [rad], (K, n).
        bc_type: spline end conditions (``"clamped"``: zero end velocities; ``"natural"``,
            ``"not-a-knot"``).
    """

    def __init__(self, times, positions, bc_type: str = "clamped"):
        t = floats("times", times)
        p = floats("positions", positions)
        if t.ndim != 1 or t.size < 2:
            raise ShapeError("times", "at least 2 times, shape (K,)", t.shape)
        if p.ndim == 1:
            p = p[:, None]
        if p.shape[0] != t.size:
            raise ShapeError("positions", f"shape ({t.size}, n)", p.shape)
        if not np.all(np.diff(t) > 0):
            raise ConfigError("times", "strictly increasing times", times)
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))):
            raise ConfigError("positions", "finite values", positions)
        if bc_type not in ("clamped", "natural", "not-a-knot"):
            raise ConfigError("bc_type", "'clamped', 'natural' or 'not-a-knot'", bc_type)
        self.times, self.positions, self.n = t, p, p.shape[1]
        self.bc_type = bc_type
        from scipy.interpolate import CubicSpline  # scipy loads only for waypoints

        self._spline = CubicSpline(t, p, bc_type=bc_type, axis=0)
        self.hold_from = float(t[-1])  # held at the last waypoint from then on

    def __call__(self, t: Array) -> Triple:
        t = np.clip(np.asarray(t, dtype=float), self.times[0], self.times[-1])
        inside = ((t > self.times[0]) & (t < self.times[-1]))[..., None]
        s = self._spline
        return s(t), s(t, 1) * inside, s(t, 2) * inside

    def to_dict(self) -> dict:
        """JSON-ready description (rebuilt by :func:`reference_from_dict`)."""
        return {
            "kind": "waypoints",
            "times": self.times.tolist(),
            "positions": self.positions.tolist(),
            "bc_type": self.bc_type,
        }

    def __repr__(self) -> str:
        return f"Waypoints({self.times.size} points, n={self.n})"


@strict_keywords
class FunctionReference:
    """Wrap a callable ``f(t) -> (q_d, dq_d, ddq_d)`` as a reference, checking its output shapes.

    Args:
        f: maps times ``t`` of shape S [s] to desired position [rad], velocity [rad/s] and
            acceleration [rad/s²], each broadcastable to S + (n,).
        n: number of joints.
    """

    def __init__(self, f: Callable[[Array], Triple], n: int):
        self.f, self.n = f, int(n)

    def __call__(self, t: Array) -> Triple:
        out = self.f(np.asarray(t, dtype=float))
        if not isinstance(out, tuple) or len(out) != 3:
            raise ConfigError("reference", "a callable returning (q_d, dq_d, ddq_d)", type(out))
        shape = (*np.shape(t), self.n)
        try:
            arrays = tuple(np.broadcast_to(np.asarray(o, dtype=float), shape) for o in out)
        except ValueError as e:  # the wrong width, or not numbers
            shapes = [np.shape(o) for o in out]
            raise ShapeError("reference", f"(q_d, dq_d, ddq_d) of shape {shape}", shapes) from e
        return arrays  # type: ignore[return-value]

    def __repr__(self) -> str:
        return f"FunctionReference({self.f!r}, n={self.n})"


def as_reference(ref: Reference | Callable[[Array], Triple], n: int) -> Reference:
    """Accept any reference (an object with ``n`` and ``__call__``: the :class:`Reference`
    protocol) or a bare callable of t (wrapped in a :class:`FunctionReference`); check that its
    joint count is ``n``."""
    if not callable(ref):
        raise ConfigError("reference", "a reference object or a callable of t", type(ref).__name__)
    if not isinstance(getattr(ref, "n", None), int | np.integer):
        ref = FunctionReference(ref, n)
    if ref.n != n:
        raise ShapeError("reference", f"{n} joints (the arm's nq)", ref.n)
    return ref


def initial_state(ref: Reference, t0: float = 0.0) -> tuple[Array, Array]:
    """The state a simulation of ``ref`` starts from by default: ``ref.initial_state()`` where
    the reference defines it, else q_d(t0), q̇_d(t0)."""
    own = getattr(ref, "initial_state", None)
    q, v = own() if callable(own) else ref(np.float64(t0))[:2]
    q, v = np.array(q, dtype=float), np.array(v, dtype=float)
    if q.shape != (ref.n,) or v.shape != (ref.n,) or not np.all(np.isfinite(np.r_[q, v])):
        raise ConfigError(
            "reference", f"a finite initial state of {ref.n} joints at t = {t0:g}", (q, v)
        )
    return q, v


#: reference kinds that :func:`reference_from_dict` builds, and the fields each takes
KINDS: dict[str, tuple[str, ...]] = {
    "sine": ("amplitude", "omega", "phase", "offset"),
    "step": ("final", "initial"),
    "quintic": ("start", "end", "duration", "t_start"),
    "waypoints": ("times", "positions", "bc_type"),
    "moves": ("poses", "durations", "dwell", "t_start"),
}


def reference_from_dict(d: dict, n: int, where: str = "reference") -> Reference:
    """Build a reference from ``{"kind": ..., fields}`` for an arm of ``n`` joints.

    Kinds and fields: ``sine`` (amplitude, omega, phase, offset: scalars or n values),
    ``step`` (final, initial), ``quintic`` (start, end, duration, t_start), ``waypoints``
    (times (K,), positions (K, n), bc_type), ``moves`` (poses (K+1, n), durations and dwell:
    scalars or K values, t_start). Missing fields take the classes' defaults; a missing
    ``kind`` is ``"step"`` with ``final`` 1 rad on every joint. Numbers may be π strings
    (``"pi/2"``).

    Raises:
        ConfigError: an unknown kind or field, a non-number, or a value of the wrong width;
            the message names ``where.field``.
    """
    from pdpso.checks import numbers

    if not isinstance(d, dict):
        raise ConfigError(where, "a table with a 'kind' field", d)
    kind = d.get("kind", "step")
    if not isinstance(kind, str) or kind not in KINDS:
        raise ConfigError(f"{where}.kind", " or ".join(map(repr, KINDS)), kind)
    for key in d:
        if key != "kind" and key not in KINDS[kind]:
            raise ConfigError(
                f"{where}.{key}", f"a field of a {kind} reference: {KINDS[kind]}", key
            )

    def joints(key: str, default: Any) -> Array | None:
        value = d.get(key, default)
        if value is None:
            return None
        arr = np.asarray(numbers(value, f"{where}.{key}"), dtype=float)
        if arr.ndim > 1 or arr.size not in (1, n):
            raise ShapeError(f"{where}.{key}", f"a number or {n} values (one per joint)", arr.shape)
        return np.broadcast_to(arr, (n,)).copy()

    def scalar(key: str, default: float) -> float:
        value = numbers(d.get(key, default), f"{where}.{key}")
        if isinstance(value, list):
            raise ConfigError(f"{where}.{key}", "one number", value)
        return value

    def rows(key: str) -> Array:
        try:
            arr = np.asarray(numbers(d.get(key), f"{where}.{key}"), dtype=float)
        except ValueError as e:  # ragged rows
            if isinstance(e, ConfigError):
                raise
            raise ShapeError(f"{where}.{key}", f"(K, {n}) joint positions", "ragged rows") from e
        if arr.ndim == 1 and n == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape[1] != n:
            raise ShapeError(f"{where}.{key}", f"(K, {n}) joint positions", arr.shape)
        return arr

    try:
        if kind == "sine":
            defaults = dict(zip(KINDS["sine"], (1.0, 1.0, 0.0, 0.0), strict=True))
            return Sine(*(joints(key, value) for key, value in defaults.items()), n=n)
        if kind == "step":
            return Step(joints("final", 1.0), joints("initial", None))
        if kind == "quintic":
            return Quintic(
                joints("start", 0.0),
                joints("end", 1.0),
                scalar("duration", 1.0),
                scalar("t_start", 0.0),
            )
        if kind == "moves":
            return Moves(
                rows("poses"),
                numbers(d.get("durations", 1.0), f"{where}.durations"),
                numbers(d.get("dwell", 0.0), f"{where}.dwell"),
                scalar("t_start", 0.0),
            )
        bc = d.get("bc_type", "clamped")
        return Waypoints(numbers(d.get("times"), f"{where}.times"), rows("positions"), bc)
    except ConfigError as e:
        if e.name.startswith(where):
            raise
        raise ConfigError(f"{where}.{e.name}", e.expected, e.got) from e


def reference_to_dict(ref: Reference) -> dict:
    """A reference's ``to_dict()``, or ``{"kind": "callable", "repr": ...}`` for one that cannot
    be written down (it is recorded, but :func:`reference_from_dict` refuses to rebuild it)."""
    own = getattr(ref, "to_dict", None)
    return own() if callable(own) else {"kind": "callable", "repr": repr(ref)}


@strict_keywords
class Moves:
    """Rest-to-rest quintic moves through a list of poses, each with its duration and a dwell.

    Move k (k = 0 … K−1) goes from ``poses[k]`` to ``poses[k + 1]`` in ``durations[k]`` seconds
    with the time law of :class:`Quintic` (s = 10τ³ − 15τ⁴ + 6τ⁵: zero velocity and
    acceleration at every pose), then holds ``poses[k + 1]`` for ``dwell[k]`` seconds before the
    next move starts. Before ``t_start`` the reference holds ``poses[0]``; after the last move it
    holds ``poses[K]``.

    Args:
        poses: the poses [rad or m], (K+1, n), the start pose first, K >= 1; a 1-D sequence is
            one joint's poses.
        durations: each move's time [s], > 0, scalar or (K,).
        dwell: time held at each move's end pose before the next move [s], >= 0, scalar or
            (K,). The last dwell does not change q_d (the pose is held from then on anyway) but
            counts in :attr:`t_end`.
        t_start: when the first move starts [s].

    Attributes:
        n: number of joints.
        hold_from: end of the last move [s]; q_d is constant after it.
        t_end: ``hold_from`` plus the last dwell [s]: a natural ``t_final`` for a simulation.
    """

    def __init__(self, poses, durations=1.0, dwell=0.0, t_start: float = 0.0):
        p = floats("poses", poses, "(K+1, n) numbers")  # a copy: the caller's stays theirs
        if p.ndim == 1:
            p = p[:, None]
        if p.ndim != 2 or p.shape[0] < 2:
            raise ShapeError("poses", "(K+1, n) poses, K >= 1 moves", p.shape)
        if not np.all(np.isfinite(p)):
            raise ConfigError("poses", "finite values", poses)
        k = p.shape[0] - 1
        times = _vector("durations", durations, k)
        if not np.all(times > 0):
            raise ConfigError("durations", "times > 0 [s]", durations)
        rests = _vector("dwell", dwell, k)
        if not np.all(rests >= 0):
            raise ConfigError("dwell", "times >= 0 [s]", dwell)
        p.flags.writeable = False
        self.poses, self.durations, self.dwell = p, times, rests
        self.n, self.t_start = p.shape[1], real("t_start", t_start, "a finite time [s]")
        # move k starts at t_start + the durations and dwells of the moves before it
        starts = self.t_start + np.concatenate(([0.0], np.cumsum(times + rests)[:-1]))
        starts.flags.writeable = False
        self.starts = starts
        self._delta = np.diff(p, axis=0)
        self.hold_from = float(starts[-1] + times[-1])
        self.t_end = self.hold_from + float(rests[-1])

    def __call__(self, t: Array) -> Triple:
        t = np.asarray(t, dtype=float)
        k = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, self.starts.size - 1)
        T = self.durations[k]
        tau = np.clip((t - self.starts[k]) / T, 0.0, 1.0)
        moving = ((tau > 0) & (tau < 1))[..., None]
        tau, T = tau[..., None], T[..., None]
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / T
        dds = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        delta = self._delta[k]
        return self.poses[k] + delta * s, delta * ds * moving, delta * dds * moving

    def to_dict(self) -> dict:
        """JSON-ready description (rebuilt by :func:`reference_from_dict`)."""
        return {
            "kind": "moves",
            "poses": self.poses.tolist(),
            "durations": self.durations.tolist(),
            "dwell": self.dwell.tolist(),
            "t_start": self.t_start,
        }

    def __repr__(self) -> str:
        return f"Moves({self.durations.size} moves, n={self.n}, t_end={self.t_end:g})"
