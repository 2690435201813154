"""Stability of the sampled computed-torque loop, its gain and phase margins.

Under computed torque with an exact model each joint's error is a double integrator driven by the
controller's acceleration command. Sampled with a zero-order hold of period T and applied d
periods late, with gains K = (Kp, Kd) — and, for PID, a forward-Euler integral z_{k+1} = z_k +
T e_k with Ki — the error state x_k = (e_k, ė_k[, z_k]) follows

    x_{k+1} = A x_k − B K x_{k−d},   A = [[1, T], [0, 1]] (, with the integral row),
    B = (T²/2, T[, 0]).

Its return ratio, broken at the plant's input, is L(z) = z^−d G(z) with G(z) = N(z) / (z − 1)^s
(s = 2 for PD, 3 for PID; N of degree s − 1, :func:`loop_gain`), and its nonzero closed-loop
poles are the roots of z^d (z − 1)^s + N(z). Nothing here builds that degree-(d + s) polynomial
or the s(d + 1)-state companion matrix: the Nyquist criterion on the upper unit semicircle decides
stability from the crossovers of |G| — the roots of (2y)^s = m² |N|², a polynomial of degree s
in y = 1 − cos θ whose roots do not depend on d — and from the exact phase arg G − dθ there, so
the work does not grow with the delay. :func:`stable`, :func:`gain_margin` and
:func:`phase_margin` are exact (the test compares them with the companion matrix's eigenvalues).

The gain margin of a gain set is the factor by which its gains can all grow before that loop
loses stability; a plant lighter than the controller's model multiplies the loop gain by M̂/M,
so a margin of 2 (6 dB, the classic requirement) tolerates a plant of half the modelled inertia.
Encoder quantisation and the velocity filter are left out: this is the loop the gains meet with
exact measurements.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

Array = np.ndarray

#: the default gain margin tuning requires under sampled control (6 dB)
GAIN_MARGIN = 2.0
#: the default phase margin tuning requires under sampled control [deg]
PHASE_MARGIN = 45.0
#: the violation of a loop exactly on its stability limit (a pole on |z| = 1 is not stable)
MARGINAL = 1e-9
#: halvings of the bracket in :func:`gain_margin` (its relative precision is about 2^−40)
BISECTIONS = 40
#: Newton steps that polish each crossover found from the polynomial in y
NEWTON_STEPS = 2


class _Loop:
    """M sampled loops of one kind (PD: s = 2, PID: s = 3) as the coefficients of N (M, s)."""

    def __init__(self, delay: int, coefficients: Array) -> None:
        self.delay = delay
        self.c = coefficients
        self.s = coefficients.shape[-1]
        self.zeros = _roots(coefficients)  # N's roots, for its continuous phase
        self.y = _magnitude(coefficients)  # |N(e^{jθ})|² as a polynomial in y = 1 − cos θ
        self.end = np.round(self.phase(np.full((len(coefficients), 1), np.pi))[:, 0] / np.pi)

    def take(self, rows: Array) -> _Loop:
        return _Loop(self.delay, self.c[rows])

    def phase(self, theta: Array) -> Array:
        """The continuous phase of L(e^{jθ}) [rad] (M, k) for θ (M, k) in (0, π], on the branch
        that tends to −sπ/2 as θ → 0 (a double or triple integrator)."""
        z = np.exp(1j * theta)[..., None]
        r = self.zeros[:, None, :]
        # each factor's angle measured from a direction the upper semicircle never takes (the
        # point −j seen from a zero inside the circle, away from the circle from one outside)
        u = np.where(np.abs(r) < 1, r + 1j, -r)
        turn = np.angle((z - r) / u) - np.angle((1 - r) / u)
        return turn.sum(axis=-1) - self.s * (theta / 2 + np.pi / 2) - self.delay * theta

    def crossovers(self, m: Array) -> Array:
        """The θ (M, s) in (0, π) where |m G(e^{jθ})| = 1, ascending, NaN where fewer."""
        scale = (m * m / 2.0**self.s)[:, None]
        monic = np.concatenate([-scale * self.y, np.ones((len(self.c), 1))], axis=-1)
        y = _roots(monic)
        real = np.abs(y.imag) <= 1e-9 * np.maximum(1.0, np.abs(y.real))
        y = np.where(real & (y.real > 0) & (y.real < 2), y.real, np.nan)
        theta = 2 * np.arcsin(np.sqrt(y / 2))
        c = self.c[:, None, :]
        log_m = np.log(m)[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):  # NaN: no such crossover
            for _ in range(NEWTON_STEPS):
                z = np.exp(1j * theta)
                n = _polyval(c, z)
                slope = _polyval(c[..., 1:] * np.arange(1, self.s), z)
                half = np.sin(theta / 2)
                g = 2 * log_m + np.log(np.abs(n) ** 2) - self.s * np.log(4 * half * half)
                dg = 2 * np.real(1j * z * slope / n) - self.s * np.cos(theta / 2) / half
                step = g / dg
                ok = np.abs(step) < 0.01 * np.minimum(theta, np.pi - theta)
                theta = np.where(ok, theta - step, theta)
        return np.sort(theta, axis=-1)

    def unstable(self, m: Array) -> Array:
        """Whether the loops with their gains × m (M,) have a pole on or outside |z| = 1.

        The phase ψ of 1 + mL, continued from −sπ/2 at θ → 0+, must end at 0 at θ = π (the
        argument principle on z^d (z − 1)^s + mN, whose d + s roots are then all inside): it
        moves by whole turns only through the crossovers, each adding ±2π round(arg L / 2π)
        (down- and up-crossings alternate from |mL| = ∞ at θ = 0), and by arg L(−1) when |mL|
        ends above 1. A pole at z = 1 (N(1) <= 0) is caught first.
        """
        theta = self.crossovers(m)
        present = ~np.isnan(theta)
        sign = (-1.0) ** np.arange(self.s)
        turns = np.round(self.phase(np.where(present, theta, np.pi)) / (2 * np.pi))
        total = 2 * np.sum(np.where(present, sign * turns, 0.0), axis=-1)
        above = present.sum(axis=-1) % 2 == 0  # |mL(−1)| > 1
        total = total + np.where(above, self.end, 0.0)  # arg L(−1) / π
        return (total != 0) | ~(self.c.sum(axis=-1) > 0)


def _roots(c: Array) -> Array:
    """The roots (M, k) of the polynomials with coefficients c (M, k + 1), ascending powers
    (a vanishing leading coefficient is taken as a tiny one: a root far outside the circle)."""
    k = c.shape[-1] - 1
    size = np.max(np.abs(c), axis=-1, keepdims=True)
    tiny = np.where(size > 0, np.finfo(float).eps * size, 1.0)
    top = c[:, -1:]
    top = np.where(np.abs(top) > tiny, top, tiny)
    companion = np.zeros((len(c), k, k))
    companion[:, 1:, :-1] = np.eye(k - 1)
    companion[:, :, -1] = -c[:, :-1] / top
    return np.linalg.eigvals(companion)


def _polyval(c: Array, z: Array) -> Array:
    """Σ c_k z^k with c (..., k + 1) ascending, z (...,) broadcasting against c[..., 0]."""
    out = c[..., -1] + 0j
    for k in range(c.shape[-1] - 2, -1, -1):
        out = out * z + c[..., k]
    return out


def _magnitude(c: Array) -> Array:
    """|N(e^{jθ})|² as a polynomial in y = 1 − cos θ (M, s) for N's coefficients c (M, s)."""
    if c.shape[-1] == 2:
        a0, a1 = c.T
        return np.stack([(a0 + a1) ** 2, -2 * a0 * a1], axis=-1)
    a0, a1, a2 = c.T
    # a0² + a1² + a2² + 2 a1 (a0 + a2) cos θ + 2 a0 a2 cos 2θ, cos 2θ = 1 − 4y + 2y²
    return np.stack([(a0 + a1 + a2) ** 2, -2 * a1 * (a0 + a2) - 8 * a0 * a2, 4 * a0 * a2], -1)


def _each(
    period: float, delay: int, kp: Array, kd: Array, ki: Array | None, fn: Callable
) -> tuple[Array, ...]:
    """``fn(loop)`` over the PD items (ki None or 0: an idle integral is no mode) and the PID
    items separately, each output put back in the broadcast shape of the gains."""
    T = float(period)
    gains = [np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)]
    if ki is not None:
        gains.append(np.asarray(ki, dtype=float))
    gains = np.broadcast_arrays(*gains)
    shape = gains[0].shape
    kp, kd = (g.reshape(-1) for g in gains[:2])
    ki = gains[2].reshape(-1) if ki is not None else np.zeros_like(kp)
    p, v, i = kp * T * T / 2, kd * T, ki * T**3 / 2
    pd = ki == 0
    kinds = (
        (pd, np.stack([p - v, p + v], axis=-1)),
        (~pd, np.stack([v - p + i, i - 2 * v, p + v], axis=-1)),
    )
    outs: list[Array] = []
    for rows, coefficients in kinds:
        if rows.any() or (not outs and rows is kinds[-1][0]):  # an empty batch runs as PID
            got = fn(_Loop(int(delay), coefficients[rows]))
            if not outs:
                outs = [np.empty(kp.shape, dtype=np.asarray(o).dtype) for o in got]
            for out, o in zip(outs, got, strict=True):
                out[rows] = o
    return tuple(o.reshape(shape) for o in outs)


def stable(period: float, delay: int, kp: Array, kd: Array, ki: Array | None = None) -> Array:
    """Whether the sampled, delayed error loop of each gain set has all its poles inside |z| = 1.

    Args:
        period: the sampling period T [s].
        delay: the latency [periods], >= 0.
        kp: proportional gains [1/s²], any shape.
        kd: derivative gains [1/s], the same shape.
        ki: integral gains [1/s³] or None (PD).

    Returns:
        booleans, the shape of ``kp``.
    """
    (out,) = _each(period, delay, kp, kd, ki, lambda loop: (~loop.unstable(np.ones(len(loop.c))),))
    return out.astype(bool)


def _bisect(loop: _Loop, lo: Array, hi: Array) -> Array:
    """The factor in [lo, hi] (M,) where the loops, stable at lo × their gains and unstable at
    hi ×, lose stability."""
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        bad = loop.unstable(mid)
        lo, hi = np.where(bad, lo, mid), np.where(bad, mid, hi)
    return lo


def _gain_margins(loop: _Loop) -> tuple[Array]:
    out = np.zeros(len(loop.c))
    ok = ~loop.unstable(np.ones(len(loop.c)))
    if ok.any():
        inner = loop.take(ok)
        hi = np.full(len(inner.c), 2.0)
        for _ in range(60):  # the gains grow until some root leaves: d + s − deg N must
            grow = ~inner.unstable(hi)
            if not grow.any():
                break
            hi = np.where(grow, 2 * hi, hi)
        out[ok] = _bisect(inner, hi / 2, hi)
    return (out,)


def gain_margin(period: float, delay: int, kp: Array, kd: Array, ki: Array | None = None) -> Array:
    """The factor by which each gain set can grow (all its gains at once) before its sampled,
    delayed loop loses stability: a bracket doubled from 2 until the loop is unstable, then
    :data:`BISECTIONS` halvings with :func:`stable`'s test. 0 for a loop unstable as it is.

    Args:
        period: the sampling period T [s].
        delay: the latency [periods], >= 0.
        kp, kd: the gains, any (equal) shape; ki: the integral gains or None.

    Returns:
        the margin (a factor >= 1, or 0), the shape of ``kp``.
    """
    (out,) = _each(period, delay, kp, kd, ki, _gain_margins)
    return out


def stable_bandwidth(
    period: float, delay: int = 0, zeta: float | Array = 1.0, margin: float = 1.0
) -> float | Array:
    """The largest natural frequency ω [rad/s] at which the sampled PD loop with Kp = ω²,
    Kd = 2ζω stays stable with its gains times ``margin`` (by bisection on :func:`stable`).
    Without latency and margin it is min(1/ζ, 4ζ)/T (Jury's test).

    Args:
        period: the sampling period T [s], > 0.
        delay: the latency [periods], >= 0.
        zeta: the damping ratio of the gains, a float or an array of them.
        margin: the gain margin to keep, >= 1 (1: the stability limit itself).

    Returns:
        ω, a float for a float ``zeta``, else an array of its shape.
    """
    z = np.asarray(zeta, dtype=float)
    lo, hi = np.zeros(z.shape), np.full(z.shape, 4.0 / period)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        ok = stable(period, delay, margin * mid * mid, margin * 2 * z * mid)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return float(lo) if z.ndim == 0 else lo


def margin_violation(
    period: float,
    delay: int,
    kp: Array,
    kd: Array,
    ki: Array,
    margin: float = GAIN_MARGIN,
    phase: float | None = None,
) -> Array:
    """How far each gain set (B,) is from keeping the gain margin ``margin`` on every joint: a
    joint keeps it when its loop is stable with its gains and with them × margin; one that does
    not adds (margin − g) / margin (plus :data:`MARGINAL`), g its :func:`gain_margin` (0 for a
    loop unstable as it is). A sum, so that a swarm far from feasible is pulled towards it on
    every joint at once.

    Args:
        period: the sampling period T [s].
        delay: the latency [periods].
        kp, kd, ki: the gains (B, n).
        margin: the gain margin required, >= 1.
        phase: the phase margin required [deg] (None: none); a joint short of it adds
            (phase − its margin) / phase (plus :data:`MARGINAL`), see :func:`phase_margin`.
    """

    def short(loop: _Loop) -> tuple[Array]:
        ones = np.ones(len(loop.c))
        ok = ~loop.unstable(ones)
        near = ok & loop.unstable(margin * ones)
        g = np.where(ok, margin, 0.0)
        if near.any():
            g[near] = _bisect(loop.take(near), ones[near], margin * ones[near])
        return (np.where(g < margin, (margin - g) / margin + MARGINAL, 0.0),)

    ki = np.asarray(ki, dtype=float)
    (lack,) = _each(period, delay, kp, kd, ki, short)
    total = lack.sum(axis=-1)
    if phase is not None:
        pm, _ = phase_margin(period, delay, kp, kd, ki if np.any(ki != 0) else None)
        lack = np.where(pm < phase, (phase - pm) / phase + MARGINAL, 0.0)
        total = total + lack.sum(axis=-1)
    return total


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


def _phase_margins(loop: _Loop) -> tuple[Array, Array]:
    theta = loop.crossovers(np.ones(len(loop.c)))
    down = ~np.isnan(theta) & (np.arange(loop.s) % 2 == 0)  # |L| falls through 1
    phase = loop.phase(np.where(down, theta, np.pi))
    margins = np.where(down, 180.0 + np.degrees(phase), np.inf)
    best = np.argmin(margins, axis=-1)[:, None]
    margin = np.take_along_axis(margins, best, axis=-1)[:, 0]
    crossover = np.take_along_axis(theta, best, axis=-1)[:, 0]
    none = ~down.any(axis=-1)
    return np.where(none, -180.0, margin), np.where(none, np.pi, crossover)


def phase_margin(
    period: float, delay: int, kp: Array, kd: Array, ki: Array | None = None
) -> tuple[Array, Array]:
    """The sampled loop's phase margin [deg] and its crossover frequency [rad/s] per gain set.

    The margin is 180° plus the phase of L (continued from low frequency, where a double
    integrator's is −180°) where |L| falls through 1 on (0, π/T), the smallest over such
    crossings; −180° where |L| stays above 1 up to the Nyquist frequency (no crossover: the gain
    margin fails first). Another τ seconds of delay cost ω_c τ of it: the loop stands about
    margin / ω_c more latency.

    Args:
        period: the sampling period T [s].
        delay: the latency [periods].
        kp, kd: the gains, any (equal) shape; ki: the integral gains or None.

    Returns:
        (margin [deg], crossover [rad/s]), each the shape of ``kp``.
    """
    margin, theta = _each(period, delay, kp, kd, ki, _phase_margins)
    return margin, theta / float(period)
