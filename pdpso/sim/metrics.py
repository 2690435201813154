"""Tracking metrics (the tuning cost is :class:`pdpso.tuning.cost.Cost`).

The paper's RMS error (eqs. (17)–(18)) is taken on the sample grid t_k = k · dt, k = 1 … N
(t = 0 excluded): RMS_j = sqrt(Σ_k e_j(t_k)² / N). Integral criteria (IAE, ISE, ITAE, effort)
are exact integrals when the simulator carries them as extra states, else trapezoidal sums over
the recorded grid.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from pdpso.checks import strict_keywords

Array = np.ndarray

#: running integrals the simulator can carry as extra states, per joint
INTEGRALS = ("ise", "iae", "itae", "effort")


@strict_keywords
@dataclass(frozen=True)
class Metrics:
    """Tracking metrics per batch item and joint, each (B, n) (units in brackets).

    Attributes:
        rms: the paper's RMS error on the grid [rad].
        mse: mean square error on the grid [rad²].
        iae: ∫|e| dt [rad·s].
        ise: ∫e² dt [rad²·s].
        itae: ∫t|e| dt [rad·s²].
        max_abs_error: max_k |e(t_k)| over k >= 1 [rad].
        overshoot: how far q passes the target beyond the initial error, in percent of the
            initial error |e(0)| (0 when it never passes; NaN when e(0) = 0).
        settling_time: first time after which |e| stays within ``settle_fraction`` · |e(0)| [s]
            (NaN when e(0) = 0; inf when it never settles).
        peak_torque: max |τ| [N·m].
        rms_torque: RMS of τ on the grid [N·m].
    """

    rms: Array
    mse: Array
    iae: Array
    ise: Array
    itae: Array
    max_abs_error: Array
    overshoot: Array
    settling_time: Array
    peak_torque: Array
    rms_torque: Array

    def to_dict(self) -> dict[str, list]:
        """JSON-ready nested lists."""
        return {f.name: np.asarray(getattr(self, f.name)).tolist() for f in fields(self)}


def trapezoid(y: Array, t: Array) -> Array:
    """∫ y dt over the grid axis (axis −2) of a (B, T, n) array."""
    return np.trapezoid(y, t, axis=-2)


def compute_metrics(
    t: Array, error: Array, tau: Array, diverged: Array, settle_fraction: float = 0.02
) -> Metrics:
    """Metrics from recorded series: t (T,), error (B, T, n), tau (B, T, n), diverged (B,)."""
    e1 = error[:, 1:]
    mse = np.mean(e1**2, axis=1)
    absd = np.abs(error)
    e0 = error[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        direction = np.sign(e0)[:, None]
        passed = np.max(-error * direction, axis=1)
        overshoot = np.where(e0 != 0, 100 * np.maximum(passed, 0.0) / np.abs(e0), np.nan)
        band = settle_fraction * np.abs(e0)
        outside = absd > band[:, None]
        last = outside.shape[1] - 1 - np.argmax(outside[:, ::-1], axis=1)
        settled_at = np.where(outside[:, -1], np.inf, t[np.minimum(last + 1, t.size - 1)])
        settled_at = np.where(~outside.any(axis=1), 0.0, settled_at)
        settling = np.where(e0 != 0, settled_at, np.nan)
    m = Metrics(
        rms=np.sqrt(mse),
        mse=mse,
        iae=trapezoid(absd, t),
        ise=trapezoid(error**2, t),
        itae=trapezoid(t[:, None] * absd, t),
        max_abs_error=np.max(np.abs(e1), axis=1),
        overshoot=overshoot,
        settling_time=settling,
        peak_torque=np.max(np.abs(tau), axis=1),
        rms_torque=np.sqrt(np.mean(tau[:, 1:] ** 2, axis=1)),
    )
    if np.any(diverged):
        for f in fields(m):
            getattr(m, f.name)[diverged] = np.inf
    return m
