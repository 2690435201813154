"""Stability of the sampled computed-torque loop, and its gain margin.

Under computed torque with an exact model each joint's error is a double integrator driven by the
controller's acceleration command. Sampled with a zero-order hold of period T and applied d
periods late, with gains K = (Kp, Kd) — and, for PID, a forward-Euler integral z_{k+1} = z_k +
T e_k with Ki — the error state x_k = (e_k, ė_k[, z_k]) follows

    x_{k+1} = A x_k − B K x_{k−d},   A = [[1, T], [0, 1]] (, with the integral row),
    B = (T²/2, T[, 0]),

whose stability is the spectral radius of its companion matrix (:func:`spectral_radius`). The
gain margin of a gain set is the factor by which its gains can all grow before that loop loses
stability; a plant lighter than the controller's model multiplies the loop gain by M̂/M, so a
margin of 2 (6 dB, the classic requirement) tolerates a plant of half the modelled inertia.
Encoder quantisation and the velocity filter are left out: this is the loop the gains meet with
exact measurements.
"""

from __future__ import annotations

import numpy as np

Array = np.ndarray

#: the default gain margin tuning requires under sampled control (6 dB)
GAIN_MARGIN = 2.0
#: the default phase margin tuning requires under sampled control [deg]
PHASE_MARGIN = 45.0
#: the violation of a loop exactly on its stability limit (ρ = 1 is not stable)
MARGINAL = 1e-9


def spectral_radius(period: float, delay: int, kp: Array, kd: Array, ki: Array | None = None):
    """The spectral radius of the sampled, delayed error loop per gain set (< 1: stable).

    Args:
        period: the sampling period T [s].
        delay: the latency [periods], >= 0.
        kp: proportional gains [1/s²], any shape.
        kd: derivative gains [1/s], the same shape.
        ki: integral gains [1/s³] or None (PD).

    Returns:
        ρ, the shape of ``kp``.
    """
    kp, kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
    if ki is None or not np.any(np.asarray(ki) != 0):
        return _radius(float(period), delay, kp, kd, None)
    ki = np.broadcast_to(np.asarray(ki, dtype=float), kp.shape)
    # a PD item's integral state would be an eigenvalue 1 that feeds nothing back: leave it out
    return np.where(
        ki == 0,
        _radius(float(period), delay, kp, kd, None),
        _radius(float(period), delay, kp, kd, ki),
    )


def _radius(T: float, delay: int, kp: Array, kd: Array, ki: Array | None) -> Array:
    s = 2 if ki is None else 3
    a = np.eye(s)
    a[0, 1] = T
    b = np.zeros(s)
    b[:2] = T * T / 2, T
    if ki is not None:
        a[2, 0] = T
    gains = [kp, kd] + ([ki] if ki is not None else [])
    k = np.stack(np.broadcast_arrays(*gains), axis=-1)  # (..., s)
    m = s * (delay + 1)
    big = np.zeros((*k.shape[:-1], m, m))
    big[..., :s, :s] = a
    big[..., :s, m - s :] -= b[:, None] * k[..., None, :]
    if delay:
        big[..., s:, :-s] = np.eye(m - s)
    return np.max(np.abs(np.linalg.eigvals(big)), axis=-1)


def stable_bandwidth(
    period: float, delay: int = 0, zeta: float = 1.0, margin: float = 1.0
) -> float:
    """The largest natural frequency ω [rad/s] at which the sampled PD loop with Kp = ω²,
    Kd = 2ζω stays stable with its gains times ``margin`` (by bisection on
    :func:`spectral_radius`). Without latency and margin it is min(1/ζ, 4ζ)/T (Jury's test).

    Args:
        period: the sampling period T [s], > 0.
        delay: the latency [periods], >= 0.
        zeta: the damping ratio of the gains.
        margin: the gain margin to keep, >= 1 (1: the stability limit itself).
    """
    lo, hi = 0.0, 4.0 / period
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        kp, kd = margin * mid * mid, margin * 2 * zeta * mid
        stable = spectral_radius(period, delay, kp, kd) < 1.0
        lo, hi = (mid, hi) if stable else (lo, mid)
    return lo


def margin_violation(
    period: float,
    delay: int,
    kp: Array,
    kd: Array,
    ki: Array,
    margin: float = GAIN_MARGIN,
    phase: float | None = None,
) -> Array:
    """How far each gain set (B,) is from keeping its loop stable at ``margin`` times its gains:
    the sum over the joints of ρ − 1 (plus :data:`MARGINAL`) where the loop with gains × margin
    has ρ >= 1 (0 where every joint keeps the margin: ρ < 1). A sum, so that a swarm far from
    feasible is pulled towards it on every joint at once.

    Args:
        period: the sampling period T [s].
        delay: the latency [periods].
        kp, kd, ki: the gains (B, n).
        margin: the gain margin required, >= 1.
        phase: the phase margin required [deg] (None: none); a joint short of it adds
            (phase − its margin) / phase (plus :data:`MARGINAL`), see :func:`phase_margin`.
    """
    rho = spectral_radius(period, delay, margin * kp, margin * kd, margin * np.asarray(ki))
    short = np.where(rho >= 1.0, rho - 1.0 + MARGINAL, 0.0).sum(axis=-1)
    if phase is not None:
        ki = np.asarray(ki, dtype=float)
        pm, _ = phase_margin(period, delay, kp, kd, ki if np.any(ki != 0) else None)
        lack = np.where(pm < phase, (phase - pm) / phase + MARGINAL, 0.0)
        short = short + lack.sum(axis=-1)
    return short


#: points of the frequency grid (0, π/T] on which :func:`phase_margin` looks for crossovers
FREQUENCY_POINTS = 4096


def loop_gain(theta: Array, delay: int, period: float, kp: Array, kd: Array, ki=None) -> Array:
    """The sampled loop's return ratio L(e^{jθ}) = z^−d K (zI − A)^−1 B at θ = ωT, broken at the
    plant's input: Kp T² (z + 1) / (2 (z − 1)²) + Kd T / (z − 1) (+ Ki T³ (z + 1) / (2 (z − 1)³)
    for the forward-Euler integral), times z^−d; θ and the gains broadcast against each other."""
    T = float(period)
    z = np.exp(1j * np.asarray(theta, dtype=float))
    position = T * T * (z + 1) / (2 * (z - 1) ** 2)
    out = np.asarray(kp, dtype=float) * position + np.asarray(kd, dtype=float) * T / (z - 1)
    if ki is not None:
        out = out + np.asarray(ki, dtype=float) * T * position / (z - 1)
    return out * z ** (-delay)


def phase_margin(
    period: float, delay: int, kp: Array, kd: Array, ki: Array | None = None
) -> tuple[Array, Array]:
    """The sampled loop's phase margin [deg] and its crossover frequency [rad/s] per gain set.

    The margin is 180° plus the phase of L (unwrapped from low frequency, where a double
    integrator's is −180°) where |L| crosses 1 on (0, π/T] — bracketed on a logarithmic grid of
    :data:`FREQUENCY_POINTS` points and refined by bisection — the smallest over the crossings;
    −180° where |L| stays above 1 up to the Nyquist frequency (no crossover: the gain margin
    fails first). Another τ seconds of delay cost ω_c τ of it: the loop stands about
    margin / ω_c more latency.

    Args:
        period: the sampling period T [s].
        delay: the latency [periods].
        kp, kd: the gains, any (equal) shape; ki: the integral gains or None.

    Returns:
        (margin [deg], crossover [rad/s]), each the shape of ``kp``.
    """
    kp, kd = np.broadcast_arrays(np.asarray(kp, dtype=float), np.asarray(kd, dtype=float))
    ki = None if ki is None else np.broadcast_to(np.asarray(ki, dtype=float), kp.shape)
    theta = np.pi * np.logspace(-7, 0, FREQUENCY_POINTS)
    L = loop_gain(
        theta, delay, period, kp[..., None], kd[..., None], None if ki is None else ki[..., None]
    )
    phase = np.unwrap(np.angle(L), axis=-1)
    # the low-frequency phase of a double integrator (with PD lead) lies in (−2π, 0]
    shift = 2 * np.pi * np.ceil(phase[..., :1] / (2 * np.pi))
    above = np.abs(L) >= 1.0
    crossing = above[..., :-1] & ~above[..., 1:]  # (..., F - 1)
    idx = np.nonzero(crossing)
    lo, hi = theta[idx[-1]], theta[idx[-1] + 1]
    gains = tuple(g[idx[:-1]] for g in (kp, kd)) + ((None,) if ki is None else (ki[idx[:-1]],))
    for _ in range(50):  # |L| falls through 1 between lo and hi
        mid = 0.5 * (lo + hi)
        big = np.abs(loop_gain(mid, delay, period, *gains)) >= 1.0
        lo, hi = np.where(big, mid, lo), np.where(big, hi, mid)
    at = 0.5 * (lo + hi)
    # the unwrapped phase there: the wrapped one, moved to the branch of the grid point before
    near = phase[idx] - shift[(*idx[:-1], 0)]
    wrapped = np.angle(loop_gain(at, delay, period, *gains))
    value = wrapped + 2 * np.pi * np.round((near - wrapped) / (2 * np.pi))
    margins = np.full(crossing.shape, np.inf)
    margins[idx] = 180.0 + np.degrees(value)
    frequency = np.zeros(crossing.shape)
    frequency[idx] = at / float(period)
    best = np.argmin(margins, axis=-1)[..., None]
    margin = np.take_along_axis(margins, best, axis=-1)[..., 0]
    crossover = np.take_along_axis(frequency, best, axis=-1)[..., 0]
    none = ~crossing.any(axis=-1)
    return np.where(none, -180.0, margin), np.where(none, np.pi / float(period), crossover)
