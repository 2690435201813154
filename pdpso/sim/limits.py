"""How close a run came to the arm's limits: effort, saturation time, velocity, position.

The simulator keeps running per-item, per-joint statistics (:class:`LimitTracker`), so tuning
can treat the limits as constraints without storing trajectories; :meth:`SimResult.limits`
turns them (or, for a recorded run, the time series) into a :class:`LimitReport`.

What is measured, per item and joint:

- ``effort``: peak |τ| / effort limit (the torque the actuators applied; 1 when saturated).
- ``saturated``: the fraction of the run's time the actuator saturated. Under sampled control
  this is exact (the torque is held over each period; a period counts when the controller
  asked for more than the limit). Under continuous control it is counted on the sample grid of a
  recorded run, and unknown (NaN) for an unrecorded one.
- ``velocity``: peak |q̇| / velocity limit, on the sample grid.
- ``excursion``: the worst distance beyond the position limits [rad or m] on the grid (0 when
  the run stayed inside).

A joint without a limit gives 0 for its ratio (nothing to approach).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError

if TYPE_CHECKING:
    from pdpso.model.arm import Arm

Array = np.ndarray

#: |τ| at or above this fraction of the limit counts as saturated (float round-off of a clip)
SATURATED = 1.0 - 1e-9
MEASURES = ("effort", "saturated", "velocity", "excursion")
#: the largest fraction of the time an actuator may saturate in a feasible run (the default of
#: :meth:`LimitReport.within` and of the tuning cost's ``max_saturation``)
MAX_SATURATION = 0.01


def limits_info(lower: Array, upper: Array, velocity: Array, effort: Array | None) -> dict:
    """The limits a run was held to, JSON-ready (``"inf"`` for none), for ``SimResult.info``."""

    def clean(a: Array | None) -> list | None:
        if a is None:
            return None
        return [("inf" if x > 0 else "-inf") if np.isinf(x) else float(x) for x in np.asarray(a)]

    return {
        "lower": clean(lower),
        "upper": clean(upper),
        "velocity": clean(velocity),
        "effort": clean(effort),
    }


def _array(values: list | None, n: int) -> Array:
    if values is None:
        return np.full(n, np.inf)
    return np.array([float(x) for x in values])


class LimitTracker:
    """Running limit statistics of a batched simulation, (B, n) each.

    Args:
        batch: B.
        lower, upper: position limits (n,) (±inf: none).
        velocity: velocity limits (n,) (inf: none).
        effort: actuator limits (n,) (inf: none), or None.
    """

    def __init__(self, batch: int, lower: Array, upper: Array, velocity: Array, effort) -> None:
        n = lower.size
        self.lower, self.upper, self.velocity = lower, upper, velocity
        self.effort = np.full(n, np.inf) if effort is None else np.asarray(effort, dtype=float)
        self.peak_v = np.zeros((batch, n))
        self.excursion = np.zeros((batch, n))
        self.peak_tau = np.zeros((batch, n))
        self.saturated_periods = np.zeros((batch, n))
        self.periods = np.zeros(batch)

    def add_points(self, rows: Array, starts: Array, q: Array, v: Array) -> None:
        """Grid points (K, n) of items ``rows``, grouped in runs beginning at ``starts``."""
        beyond = np.maximum(self.lower - q, q - self.upper)
        np.maximum(beyond, 0.0, out=beyond)
        np.maximum.at(self.excursion, rows, np.maximum.reduceat(beyond, starts, axis=0))
        speed = np.abs(v)
        np.maximum.at(self.peak_v, rows, np.maximum.reduceat(speed, starts, axis=0))

    def add_sample(self, rows: Array, applied: Array) -> None:
        """One sampling period begins for items ``rows``: the (clipped) torque applied over it,
        (b, n). The period counts as saturated where that torque is at the limit: with a delay
        it is the torque computed ``sampling.delay`` periods earlier, not the one computed now."""
        np.maximum.at(self.peak_tau, rows, np.abs(applied))
        self.saturated_periods[rows] += np.abs(applied) >= self.effort * SATURATED
        self.periods[rows] += 1


@strict_keywords
@dataclass(frozen=True)
class LimitReport:
    """Per-item, per-joint use of the limits (see the module for what each measures).

    Attributes:
        joint_names: the joints, in order.
        effort: peak |τ| / effort limit, (B, n).
        saturated: fraction of time saturated, (B, n) (NaN: not measured).
        velocity: peak |q̇| / velocity limit, (B, n).
        excursion: worst distance beyond the position limits [rad or m], (B, n).
        units: the position unit of each joint (``"rad"`` or ``"m"``).
        ranges: each joint's position range [rad or m] (1 where unbounded), (n,), the scale of
            its excursion in :meth:`violation`.
    """

    joint_names: list[str]
    effort: Array
    saturated: Array
    velocity: Array
    excursion: Array
    units: list[str]
    ranges: Array | None = None

    def within(self, max_saturation: float = MAX_SATURATION) -> Array:
        """Items (B,) that stayed inside every position and velocity limit and saturated at
        most ``max_saturation`` of the time on every joint (NaN saturation counts as within)."""
        sat = np.nan_to_num(self.saturated, nan=0.0)
        return (
            (self.excursion <= 0).all(-1)
            & (self.velocity <= 1.0 + 1e-9).all(-1)
            & (sat <= max_saturation).all(-1)
        )

    def violation(self, max_saturation: float = MAX_SATURATION) -> Array:
        """How far each item (B,) is from :meth:`within`: Σ_j excursion_j / range_j +
        max(0, velocity_j − 1) + max(0, saturated_j − max_saturation) (0 when within)."""
        r = np.ones(self.excursion.shape[-1]) if self.ranges is None else self.ranges
        sat = np.nan_to_num(self.saturated, nan=0.0)
        return (
            self.excursion / r
            + np.maximum(self.velocity - 1.0, 0.0)
            + np.maximum(sat - max_saturation, 0.0)
        ).sum(-1)

    def item(self, i: int = 0) -> dict[str, Any]:
        """Item ``i`` as a JSON-ready dict: joint name → the four measures."""
        out = {}
        for j, name in enumerate(self.joint_names):
            out[name] = {
                m: (None if np.isnan(x) else float(x))
                for m in MEASURES
                for x in [getattr(self, m)[i, j]]
            }
        return out


def ratio(peak: Array, limit: Array) -> Array:
    """peak / limit, 0 where the limit is infinite."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(np.isfinite(limit), peak / limit, 0.0)


def report(
    joint_names: list[str],
    units: list[str],
    info: dict,
    *,
    q: Array | None = None,
    v: Array | None = None,
    tau: Array | None = None,
    tracked: dict | None = None,
) -> LimitReport:
    """A :class:`LimitReport` from recorded series (B, T, n) or from tracked statistics."""
    n = len(joint_names)
    lower, upper = _array(info.get("lower"), n), _array(info.get("upper"), n)
    lower = np.where(np.isinf(lower), -np.inf, lower)
    vmax, effort = _array(info.get("velocity"), n), _array(info.get("effort"), n)
    if q is not None:
        beyond = np.maximum(np.maximum(lower - q, q - upper), 0.0).max(axis=1)
        peak_v = np.nanmax(np.abs(v), axis=1)
        peak_tau = np.nanmax(np.abs(tau), axis=1)
        if tracked is not None and tracked.get("saturated") is not None:
            saturated = np.asarray(tracked["saturated"], dtype=float)
        else:
            # the grid's intervals [t_k, t_k+1), k < N: exact for a torque held over periods
            # (NaN after an item's end: the fraction of the time it ran, as the tracker counts)
            at_limit = np.where(np.isnan(tau), np.nan, np.abs(tau) >= effort * SATURATED)
            saturated = np.nanmean(at_limit[:, :-1], axis=1)
    else:
        tracked = tracked or {}
        beyond = np.asarray(tracked["excursion"], dtype=float)
        peak_v = np.asarray(tracked["peak_v"], dtype=float)
        peak_tau = np.asarray(tracked.get("peak_tau"), dtype=float)
        saturated = np.asarray(tracked.get("saturated"), dtype=float)
    return LimitReport(
        joint_names=list(joint_names),
        effort=ratio(peak_tau, effort),
        saturated=saturated,
        velocity=ratio(peak_v, vmax),
        excursion=beyond,
        units=list(units),
        ranges=np.where(np.isfinite(upper - lower) & (upper > lower), upper - lower, 1.0),
    )


def check_reference(plant: Arm, reference: Any, t: Array, mode: str) -> None:
    """The reference's q_d inside the plant's position limits and |q̇_d| within its velocity
    limits on the sample grid ``t`` [s] (a relative slack of 1e-9); the first violation is an
    error (``mode="error"``) or a warning (``"warn"``).

    Raises:
        ConfigError: a violation, with ``mode="error"``: joint, time, value and limit.
    """
    lower, upper = plant.position_limits
    vmax = plant.velocity_limits
    bounds = np.r_[lower, upper]
    if not (np.isfinite(bounds).any() or np.isfinite(vmax).any()):
        return
    q, v, _ = reference(t)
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
