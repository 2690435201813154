"""Reference builders that keep an arm inside its position and velocity limits by construction.

Each builder reads the arm's limits, draws what is random from ``seed`` (an int, a
``numpy.random.Generator`` or None for fresh entropy; never the global RNG) and returns an
ordinary reference of :mod:`pdpso.sim.references`: the same seed gives the same reference.

The rules, shared by every builder:

- **Home** is ``arm.home`` where the arm has one, else the middle of each joint's position
  limits (0, clipped into the limits, for a joint unbounded on either side).
- **Unbounded joints**: a position limit that is not finite or is at least :data:`UNBOUNDED`
  in size (Pinocchio's placeholders) stands for "no limit"; that side is replaced by home
  ± :data:`STAND_IN_RANGE` (π/2 rad for a revolute joint, 0.1 m for a prismatic one).
- **Margin**: targets and oscillations keep to the *task box*, the limits (or their
  stand-ins) shrunk by ``margin`` × the joint's range on each side; ``margin=0.15`` leaves
  the middle 70 %.
- **Speed**: a velocity limit that is not finite, not positive or at least :data:`UNBOUNDED`
  stands for "no limit" and is replaced by :data:`STAND_IN_VELOCITY` (1 rad/s, or 0.25 m/s
  for a prismatic joint). Every joint's desired speed stays at most ``speed`` × its limit.

What "inside the limits" guarantees, joint by joint and for every t (up to floating-point
rounding): q_d(t) lies inside the arm's position limits, and |q̇_d(t)| ≤ ``speed`` × the
velocity limit. The random poses (the targets of :func:`point_to_point`, the swing of
:func:`sines`) keep to the task box; the poses a caller chooses (``start``, ``end``,
``center``, all home by default) need only lie inside the limits (anywhere, on an unbounded
joint). Nothing bounds the desired acceleration beyond what the durations
imply (:func:`point_to_point` keeps each move at least ``min_duration`` long), and the
*tracked* motion can of course overshoot the desired one.

:func:`point_to_point` gives rest-to-rest quintic moves (:class:`~pdpso.sim.references.Moves`):
a quintic of length T moving a joint by Δq peaks at 15/8 · |Δq| / T, so each move lasts
``max(min_duration, max_j 15/8 · |Δq_j| / (speed · v_j))``, rounded up to a multiple of
``resolution`` (0.01 s) so that the task's length is a round number. :func:`sines` gives one
sine per joint (:class:`~pdpso.sim.references.Sine`) about home whose amplitude · ω respects the
same bound.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pdpso.checks import integer, pose, real, strict_keywords
from pdpso.exceptions import ConfigError, ShapeError
from pdpso.sim.references import Moves, Sine, Step

__all__ = [
    "STAND_IN_RANGE",
    "STAND_IN_VELOCITY",
    "UNBOUNDED",
    "home_pose",
    "point_to_point",
    "sines",
    "task_box",
]

Array = np.ndarray

#: a limit at least this large (or not finite) means "no limit" [rad, m, rad/s or m/s]
UNBOUNDED = 1e9
#: half-width of an unbounded joint's stand-in range about home: (revolute [rad], prismatic [m])
STAND_IN_RANGE = (np.pi / 2, 0.1)
#: stand-in velocity limit of a joint without one: (revolute [rad/s], prismatic [m/s])
STAND_IN_VELOCITY = (1.0, 0.25)

_PRISMATIC = re.compile(r"^JointModelP(X|Y|Z|rismatic)")


def _prismatic(arm: Any) -> Array:
    """Which joints are prismatic, (n,) bool: from ``arm.joint_kinds`` where the arm has it,
    else from the Pinocchio joint models, else none."""
    n = arm.nq
    kinds = getattr(arm, "joint_kinds", None)
    if kinds is not None and len(kinds) == n:
        return np.array(["prismatic" in str(k).lower() for k in kinds], dtype=bool)
    model = getattr(arm, "model", None)
    joints = list(getattr(model, "joints", []))[1:]  # the first is the universe
    if len(joints) == n:
        return np.array([bool(_PRISMATIC.match(j.shortname())) for j in joints], dtype=bool)
    return np.zeros(n, dtype=bool)


def _raw_limits(arm: Any) -> tuple[Array, Array]:
    """The arm's position limits with every "no limit" as ±inf."""
    lower, upper = (np.array(x, dtype=float) for x in arm.position_limits)
    lower[~np.isfinite(lower) | (lower <= -UNBOUNDED)] = -np.inf
    upper[~np.isfinite(upper) | (upper >= UNBOUNDED)] = np.inf
    if np.any(lower > upper):
        raise ConfigError("arm", "position limits with lower <= upper", (lower, upper))
    return lower, upper


@strict_keywords
def home_pose(arm: Any) -> Array:
    """The arm's home pose [rad or m], (n,): ``arm.home`` where the arm has one, else the middle
    of each joint's position limits (0, clipped into the limits, where a side is unbounded).

    Args:
        arm: the arm (:class:`~pdpso.Arm`).

    Returns:
        A new array, (n,).

    Raises:
        ConfigError: ``arm.home`` has the wrong size, is not finite or lies outside the limits.
    """
    lower, upper = _raw_limits(arm)
    home = getattr(arm, "home", None)
    if home is None:
        bounded = np.isfinite(lower) & np.isfinite(upper)
        middle = np.add(lower, upper, out=np.zeros(arm.nq), where=bounded) / 2
        return np.clip(middle, lower, upper)
    home = np.array(home, dtype=float)
    if home.shape != (arm.nq,) or not np.all(np.isfinite(home)):
        raise ShapeError("arm.home", f"{arm.nq} finite joint positions", home)
    if np.any(home < lower) or np.any(home > upper):
        raise ConfigError("arm.home", "a pose inside the position limits", home.tolist())
    return home


@strict_keywords
def task_box(
    arm: Any, *, margin: float = 0.15, home: ArrayLike | None = None
) -> tuple[Array, Array]:
    """The box the task builders keep to: the position limits (home ± :data:`STAND_IN_RANGE` on
    an unbounded side) shrunk by ``margin`` × the joint's range on each side.

    Args:
        arm: the arm (:class:`~pdpso.Arm`).
        margin: the fraction of each joint's range left out on each side, in [0, 0.5).
        home: the pose the stand-in ranges of unbounded joints are centred on [rad or m],
            (n,); default :func:`home_pose`.

    Returns:
        (lower, upper) [rad or m], each (n,), lower <= upper.

    Raises:
        ConfigError: ``margin`` out of range, or ``home`` of the wrong size, not finite or
            outside the position limits.
    """
    fraction = _checked("margin", margin, "a fraction in [0, 0.5)", lambda x: 0 <= x < 0.5)
    centre = home_pose(arm) if home is None else pose("home", home, arm.nq)
    lower, upper = _raw_limits(arm)
    _inside("home", centre, lower, upper, "the position limits")
    half = np.where(_prismatic(arm), STAND_IN_RANGE[1], STAND_IN_RANGE[0])
    lower = np.where(np.isfinite(lower), lower, centre - half)
    upper = np.where(np.isfinite(upper), upper, centre + half)
    inset = fraction * (upper - lower)
    return lower + inset, upper - inset


def _velocity_limits(arm: Any) -> Array:
    """The velocity limits [rad/s or m/s], (n,), with :data:`STAND_IN_VELOCITY` where none."""
    v = np.array(arm.velocity_limits, dtype=float)
    none = ~np.isfinite(v) | (v <= 0) | (v >= UNBOUNDED)
    stand_in = np.where(_prismatic(arm), STAND_IN_VELOCITY[1], STAND_IN_VELOCITY[0])
    return np.where(none, stand_in, v)


def _generator(seed: Any) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer)):
        raise ConfigError("seed", "an int, a numpy.random.Generator or None", seed)
    if seed is not None and seed < 0:
        raise ConfigError("seed", "an int >= 0, a numpy.random.Generator or None", seed)
    return np.random.default_rng(seed)


def _inside(name: str, poses: Array, lower: Array, upper: Array, what: str) -> None:
    if np.any(poses < lower) or np.any(poses > upper):
        raise ConfigError(name, f"poses inside {what}", poses.tolist())


def _checked(name: str, value: Any, expected: str, ok: Callable[[float], bool]) -> float:
    """``value`` as a finite float for which ``ok`` holds, or a :class:`ConfigError`."""
    x = real(name, value, expected)
    if not ok(x):
        raise ConfigError(name, expected, value)
    return x


def _speed(speed: float) -> float:
    return _checked("speed", speed, "a fraction in (0, 1] of the velocity limits", _unit)


def _unit(x: float) -> bool:
    return 0 < x <= 1


@strict_keywords
def point_to_point(
    arm: Any,
    *,
    targets: int | ArrayLike = 3,
    seed: int | np.random.Generator | None = 0,
    margin: float = 0.15,
    speed: float = 0.5,
    dwell: float | ArrayLike = 0.5,
    t_start: float = 0.0,
    start: ArrayLike | None = None,
    end: ArrayLike | None = None,
    min_duration: float = 0.5,
    resolution: float = 0.01,
) -> Moves:
    """Rest-to-rest moves from ``start`` through ``targets`` poses and back home.

    The poses are ``start``, the targets, ``end``; each target is drawn uniformly in the task
    box (:func:`task_box`: the limits shrunk by ``margin``). Each move lasts
    ``max(min_duration, max_j 15/8 · |Δq_j| / (speed · v_j))``, rounded up to a multiple of
    ``resolution``, so that its peak velocity (15/8 · |Δq_j| / T for the quintic time law) is
    at most ``speed`` × the velocity limit v_j of every joint (:data:`STAND_IN_VELOCITY` for a
    joint without one). Every pose lies inside the limits and a quintic moves monotonically
    from one pose to the next, so q_d stays inside the limits throughout.

    The reference holds ``start`` until ``t_start`` and ``end`` after ``hold_from``; set the
    simulation's ``t_final`` to the returned ``t_end`` (the end of the last dwell) to include
    the settling after the last move. A simulation started from the reference's default
    initial state begins at rest at ``start``.

    Args:
        arm: the arm (:class:`~pdpso.Arm`); its ``position_limits``, ``velocity_limits`` and
            (where it has one) ``home`` are read.
        targets: how many targets to draw (an int >= 1), or the targets themselves [rad or m],
            (m, n), which must lie inside the position limits (the margin is not applied).
        seed: the random targets' seed: an int >= 0, a ``numpy.random.Generator`` (used and
            advanced) or None (fresh entropy).
        margin: the fraction of each joint's range kept clear on each side, in [0, 0.5).
        speed: the peak desired speed as a fraction of each joint's velocity limit, in (0, 1].
        dwell: time held after each move [s], >= 0, scalar or one per move (m + 1).
        t_start: when the first move starts [s].
        start: the first pose [rad or m], (n,), inside the position limits; default home
            (:func:`home_pose`).
        end: the last pose [rad or m], (n,), inside the position limits; default home.
        min_duration: the shortest move [s], > 0 (also the time of a move of length 0).
        resolution: each duration is rounded up to a multiple of this [s], >= 0 (0: not
            rounded), so that with round dwells ``t_end`` is a multiple of the simulation step
            (an :class:`~pdpso.Experiment` needs ``t_final`` to be one).

    Returns:
        A :class:`~pdpso.sim.references.Moves` of m + 1 moves.

    Raises:
        ConfigError: an argument out of range, of the wrong size, or a pose outside the
            limits; the message names the argument.
    """
    n = arm.nq
    rng = _generator(seed)
    shortest = _checked("min_duration", min_duration, "a time > 0 [s]", lambda x: x > 0)
    step = _checked("resolution", resolution, "a time >= 0 [s]", lambda x: x >= 0)
    fraction = _speed(speed)
    home = home_pose(arm)
    lower, upper = _raw_limits(arm)
    box = task_box(arm, margin=margin, home=home)
    first = home if start is None else pose("start", start, n)
    last = home if end is None else pose("end", end, n)
    _inside("start", first, lower, upper, "the position limits")
    _inside("end", last, lower, upper, "the position limits")
    if isinstance(targets, int | np.integer) and not isinstance(targets, bool):
        count = integer("targets", targets, 1)
        middle = rng.uniform(box[0], box[1], size=(count, n))
    else:
        try:
            middle = np.array(targets, dtype=float, ndmin=2)
        except (TypeError, ValueError) as e:
            raise ConfigError("targets", f"an int >= 1 or (m, {n}) poses", targets) from e
        if middle.ndim != 2 or middle.shape[1] != n or middle.shape[0] < 1:
            raise ShapeError("targets", f"an int >= 1 or (m, {n}) poses", middle.shape)
        if not np.all(np.isfinite(middle)):
            raise ConfigError("targets", "finite poses", targets)
        _inside("targets", middle, lower, upper, "the position limits")
    poses = np.vstack([first, middle, last])
    peak = 15 / 8 * np.abs(np.diff(poses, axis=0))  # |q̇| peak of each move × its duration
    durations = np.maximum(np.max(peak / (fraction * _velocity_limits(arm)), axis=1), shortest)
    if step > 0:
        durations = np.ceil(durations / step) * step  # up: a longer move is a slower one
    return Moves(poses, durations, dwell, t_start)


@strict_keywords
def sines(
    arm: Any,
    *,
    amplitude: float = 0.3,
    period: float | tuple[float, float] = (2.0, 6.0),
    seed: int | np.random.Generator | None = 0,
    margin: float = 0.15,
    speed: float = 0.5,
    phase: float | ArrayLike | None = None,
    center: ArrayLike | None = None,
) -> Sine:
    """One sine per joint about ``center``: q_d = center + a · sin(ω t + φ).

    Joint j's amplitude a_j is ``amplitude`` × the distance from ``center`` to the nearer side
    of the task box (:func:`task_box`: the limits shrunk by ``margin``), so q_d stays in the box;
    a joint whose centre lies in the margin band does not move (a_j = 0). Its period is drawn
    uniformly in ``period`` and lengthened where needed so that the peak velocity a_j · ω_j is
    at most ``speed`` × the joint's velocity limit (:data:`STAND_IN_VELOCITY` where none).

    The initial state is q_d(0) = center + a · sin φ, q̇_d(0) = a · ω · cos φ, which is not at
    rest unless φ = ±π/2: an :class:`~pdpso.Experiment` starts there by default (zero initial
    error, a moving arm). ``phase=np.pi / 2`` starts every joint at rest at center + a.

    Args:
        arm: the arm (:class:`~pdpso.Arm`); its ``position_limits``, ``velocity_limits`` and
            (where it has one) ``home`` are read.
        amplitude: the fraction of the distance from ``center`` to the task box, in (0, 1].
        period: each joint's period [s]: one value for all, or (shortest, longest) to draw
            each joint's uniformly in between; > 0. The velocity bound may lengthen it.
        seed: the seed of the random periods and phases: an int >= 0, a
            ``numpy.random.Generator`` (used and advanced) or None (fresh entropy).
        margin: the fraction of each joint's range kept clear on each side, in [0, 0.5).
        speed: the peak desired speed as a fraction of each joint's velocity limit, in (0, 1].
        phase: φ [rad], scalar or (n,); default drawn uniformly in [0, 2π) per joint.
        center: the pose oscillated about [rad or m], (n,), inside the position limits;
            default home (:func:`home_pose`).

    Returns:
        A :class:`~pdpso.sim.references.Sine` with ``offset = center``.

    Raises:
        ConfigError: an argument out of range or of the wrong size, or ``center`` outside the
            limits; the message names the argument.
    """
    n = arm.nq
    rng = _generator(seed)
    fraction = _checked("amplitude", amplitude, "a fraction in (0, 1]", _unit)
    bounds = np.array(period, dtype=float, ndmin=1) if _numbers(period) else None
    if bounds is None or bounds.shape not in ((1,), (2,)) or not np.all(np.isfinite(bounds)):
        raise ConfigError("period", "a time > 0 [s] or (shortest, longest)", period)
    if bounds[0] <= 0 or bounds[-1] < bounds[0]:
        raise ConfigError("period", "times with 0 < shortest <= longest [s]", period)
    peak = _speed(speed)
    middle = home_pose(arm) if center is None else pose("center", center, n)
    lower, upper = _raw_limits(arm)
    _inside("center", middle, lower, upper, "the position limits")
    box_lower, box_upper = task_box(arm, margin=margin, home=middle)
    reach = np.maximum(np.minimum(middle - box_lower, box_upper - middle), 0.0)
    a = fraction * reach
    periods = rng.uniform(bounds[0], bounds[-1], size=n)
    drawn_phase = rng.uniform(0.0, 2 * np.pi, size=n)  # drawn always: a seed means one stream
    phi = drawn_phase if phase is None else _joints("phase", phase, n)
    omega = 2 * np.pi / periods
    allowed = peak * _velocity_limits(arm)
    fast = a * omega > allowed
    omega[fast] = allowed[fast] / a[fast]
    return Sine(amplitude=a, omega=omega, phase=phi, offset=middle)


def _numbers(value: Any) -> bool:
    items = value if isinstance(value, list | tuple | np.ndarray) else [value]
    return all(
        isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)
        for x in np.ravel(np.array(items, dtype=object))
    )


def _joints(name: str, value: Any, n: int) -> Array:
    if not _numbers(value):
        raise ConfigError(name, f"a number or {n} numbers", value)
    arr = np.array(value, dtype=float, ndmin=1)
    if arr.ndim != 1 or arr.size not in (1, n):
        raise ShapeError(name, f"a number or {n} numbers", arr.shape)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, "finite numbers", value)
    return np.broadcast_to(arr, (n,)).copy()


#: the settings of :func:`default_task`'s moves, for an arm with position limits
DEFAULT_TASK: dict[str, Any] = {"targets": 2, "margin": 0.3, "speed": 0.8, "dwell": 0.25}


@strict_keywords
def default_task(arm: Any, *, seed: int | np.random.Generator | None = 0) -> Moves | Step:
    """The task an experiment, ``pdpso simulate`` and ``pdpso tune`` use when none is given.

    An arm without position limits on any joint (the paper's) gets the paper's convention, a
    step to 1 rad on every joint from rest at 0. Any other arm gets :func:`point_to_point` with
    :data:`DEFAULT_TASK`: from home to two targets drawn (from ``seed``) in the middle 40 % of
    each joint's range and back home, every joint at most at 80 % of its velocity limit, a
    0.25 s dwell at each pose. Its ``t_end`` (a few seconds, from the velocity limits) is the
    experiment's default length.

    Args:
        arm: the arm (:class:`~pdpso.Arm`).
        seed: where the targets come from (an int, a ``numpy.random.Generator`` or None).
    """
    lower, upper = _raw_limits(arm)
    bounded = (np.abs(lower) < UNBOUNDED) | (np.abs(upper) < UNBOUNDED)
    if not bounded.any():
        return Step(final=np.ones(len(lower)))
    return point_to_point(arm, seed=seed, **DEFAULT_TASK)
