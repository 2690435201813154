"""Batched time integrators: fixed-step RK4 and Dormand–Prince 5(4) with per-item steps.

Both advance a batch of independent systems together. The state is an array ``y`` of shape
(S, b, n): S blocks (position, velocity, integral of the error, running integrals ...), b active
batch items, n joints. Keeping every block a C-contiguous (b, n) array lets Pinocchio's batched
calls read and write them without copies.

Each item lives on the uniform output grid t_k = k · dt (k = 0 … N). The integrators hand the
states at the grid instants to :meth:`System.observe` — exact step ends for RK4, the
Dormand–Prince dense output (continuous extension, as in scipy's ``RK45``) for the adaptive
integrator — so metrics and recordings do not depend on where the steps fell.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

Array = np.ndarray

# Dormand–Prince 5(4) tableau, error weights and dense-output polynomial (Shampine's, as scipy).
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
_A = [
    np.array([]),
    np.array([1 / 5]),
    np.array([3 / 40, 9 / 40]),
    np.array([44 / 45, -56 / 15, 32 / 9]),
    np.array([19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]),
    np.array([9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]),
]
_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
_E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
_P = np.array(
    [
        [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
        [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
        [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
        [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
        [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
    ]
)
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0


class System(Protocol):
    """What the integrators advance. ``rows`` are the batch indices of the active items."""

    n_blocks: int  # S
    n_state_blocks: int  # the first blocks that are the physical state (divergence check)
    n_error_blocks: int  # the first blocks that enter the step-size control
    n_observed_blocks: int  # the first blocks that observe() needs on the grid

    def rhs(self, t: Array, y: Array, rows: Array) -> Array:
        """dy/dt (S, b, n) at times t (b,) and states y (S, b, n)."""

    def observe(self, rows: Array, counts: Array, starts: Array, k: Array, t: Array, y: Array):
        """States on the grid, P points grouped by item.

        ``rows`` (b,) items, ``counts`` (b,) points of each, ``starts`` (b,) offset of each
        item's first point; ``k`` (P,) grid indices, ``t`` (P,) times, ``y`` (So, P, n) states.
        """

    def should_stop(self, rows: Array, y: Array) -> Array:
        """Bool (b,): items whose outcome is decided and that may stop now; y (S, b, n)."""

    def on_breakpoint(self, rows: Array, t: Array, y: Array) -> None:
        """Called when items reach a control sampling instant (zero-order hold update)."""


@dataclass
class Outcome:
    """Per-item end state of an integration (arrays over the full batch)."""

    t: Array  # (B,) time reached [s]
    y: Array  # (S, B, n) state reached
    diverged: Array  # (B,) bool: non-finite or beyond the bound
    stopped: Array  # (B,) bool: stopped early by System.should_stop
    n_steps: Array  # (B,) accepted steps
    n_rejected: Array  # (B,) rejected steps
    n_rhs: int  # batched right-hand-side evaluations (stages)


def _bad(y: Array, bound: float) -> Array:
    """Items whose observed state is non-finite or beyond ``bound`` (NaN fails the <=)."""
    return ~(np.abs(y).max(axis=(0, 2)) <= bound)


def rk4(
    system: System,
    y0: Array,
    dt: float,
    n_steps: int,
    *,
    steps_per_sample: int = 1,
    control_every: int | None = None,
    bound: float = 1e8,
) -> Outcome:
    """Classic fixed-step RK4: step h = dt / steps_per_sample, grid every ``steps_per_sample``.

    ``control_every`` (in steps) calls ``on_breakpoint`` at sampling instants (ZOH control).
    """
    _S, B, _n = y0.shape
    h = dt / steps_per_sample
    y_all = y0.copy()
    rows = np.arange(B)
    y = y0.copy()
    diverged = np.zeros(B, bool)
    stopped = np.zeros(B, bool)
    t_end = np.zeros(B)
    steps_done = np.zeros(B, np.int64)
    n_rhs = 0
    so = system.n_observed_blocks
    if control_every:
        system.on_breakpoint(rows, np.zeros(B), y)
    for step in range(n_steps * steps_per_sample):
        t = step * h
        tb = np.full(rows.size, t)
        k1 = system.rhs(tb, y, rows)
        k2 = system.rhs(tb + h / 2, y + (h / 2) * k1, rows)
        k3 = system.rhs(tb + h / 2, y + (h / 2) * k2, rows)
        k4 = system.rhs(tb + h, y + h * k3, rows)
        n_rhs += 4
        y = y + (h / 6) * (k1 + 2 * (k2 + k3) + k4)
        t_new = (step + 1) * h
        drop = _bad(y[: system.n_state_blocks], bound)
        diverged[rows[drop]] = True
        live = np.flatnonzero(~drop)
        if (step + 1) % steps_per_sample == 0 and live.size:
            system.observe(
                rows[live],
                np.ones(live.size, np.int64),
                np.arange(live.size),
                np.full(live.size, (step + 1) // steps_per_sample),
                np.full(live.size, t_new),
                y[:so, live],
            )
            halt = system.should_stop(rows, y) & ~drop
            stopped[rows[halt]] = True
            drop = drop | halt
        if control_every and (step + 1) % control_every == 0:
            system.on_breakpoint(rows, np.full(rows.size, t_new), y)
        if drop.any():
            y_all[:, rows[drop]] = y[:, drop]
            t_end[rows[drop]] = t_new
            steps_done[rows[drop]] = step + 1
            keep = ~drop
            rows, y = rows[keep], np.ascontiguousarray(y[:, keep])
            if rows.size == 0:
                break
    y_all[:, rows] = y
    t_end[rows] = n_steps * dt
    steps_done[rows] = n_steps * steps_per_sample
    return Outcome(t_end, y_all, diverged, stopped, steps_done, np.zeros(B, np.int64), n_rhs)


def _initial_step(system, t, y, f0, rows, rtol, atol, ne, order=5):
    """Hairer's starting step size, vectorised over items (scipy's ``select_initial_step``)."""
    scale = atol + np.abs(y[:ne]) * rtol
    d0 = np.sqrt(np.mean((y[:ne] / scale) ** 2, axis=(0, 2)))
    d1 = np.sqrt(np.mean((f0[:ne] / scale) ** 2, axis=(0, 2)))
    h0 = np.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / np.maximum(d1, 1e-300))
    f1 = system.rhs(t + h0, y + h0[None, :, None] * f0, rows)
    d2 = np.sqrt(np.mean(((f1[:ne] - f0[:ne]) / scale) ** 2, axis=(0, 2))) / h0
    dmax = np.maximum(d1, d2)
    h1 = np.where(
        dmax <= 1e-15,
        np.maximum(1e-6, h0 * 1e-3),
        (0.01 / np.maximum(dmax, 1e-300)) ** (1 / order),
    )
    return np.minimum(100 * h0, h1)


class _DenseBuffer:
    """Dense-output pieces of accepted steps, evaluated on the grid in bulk.

    Evaluating the continuous extension step by step costs a couple of dozen small numpy calls
    per step; collecting the pieces (item, first grid index, count, step start, step size,
    state, polynomial coefficients) and evaluating every grid point of many steps at once makes
    that cost per point instead of per step.
    """

    def __init__(self, system: System, dt: float, so: int) -> None:
        self.system, self.dt, self.so = system, dt, so
        self.pieces: list[tuple[Array, ...]] = []

    def add(self, rows, first, count, t0, h, y0, coef) -> None:
        self.pieces.append((rows, first, count, t0, h, y0, coef))

    def flush(self) -> None:
        if not self.pieces:
            return
        if len(self.pieces) == 1:
            rows, first, cnt, t0, h, y0, coef = self.pieces[0]
        else:
            rows, first, cnt, t0, h = (
                np.concatenate([p[i] for p in self.pieces]) for i in range(5)
            )
            y0 = np.concatenate([p[5] for p in self.pieces], axis=1)
            coef = np.concatenate([p[6] for p in self.pieces], axis=2)
        self.pieces = []
        owner = np.repeat(np.arange(rows.size), cnt)  # which piece each grid point belongs to
        starts = np.cumsum(cnt) - cnt
        k = np.arange(owner.size) - (starts - first)[owner]
        tk = k * self.dt
        theta = ((tk - t0[owner]) / h[owner])[None, :, None]  # (1, P, 1)
        c = coef[:, :, owner]  # (4, so, P, n)
        # y(t0 + θh) = y0 + h Σ_j θ^(j+1) Q_j, evaluated by Horner's rule
        poly = c[3] * theta
        for j in (2, 1, 0):
            poly += c[j]
            poly *= theta
        poly *= h[owner][None, :, None]
        poly += y0[:, owner]
        self.system.observe(rows, cnt, starts, k, tk, poly)


def dopri5(
    system: System,
    y0: Array,
    dt: float,
    n_samples: int,
    *,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_step: float = np.inf,
    control_period: float | None = None,
    bound: float = 1e8,
    max_steps: int = 1_000_000,
    flush_every: int = 16,
) -> Outcome:
    """Dormand–Prince 5(4) with a step size of its own for every item.

    All active items take their stages together (one batched right-hand side per stage); an
    item's step is accepted or rejected on its own error estimate. Items leave the batch when they
    reach t_final = n_samples · dt, diverge, or are stopped by ``system.should_stop``.

    Args:
        system: the batched right-hand side and grid observer.
        y0: initial states (S, B, n).
        dt: output grid spacing [s].
        n_samples: number of grid intervals; t_final = n_samples · dt.
        rtol, atol: relative and absolute tolerances on the error-controlled blocks.
        max_step: largest step [s].
        control_period: sampling period of a zero-order-hold controller [s]; steps end on its
            instants and ``on_breakpoint`` is called there.
        bound: an item whose controlled state exceeds this magnitude is flagged diverged.
        max_steps: per-item cap on attempted steps (an item that needs more is flagged diverged).
        flush_every: grid observations are made in bulk every this many steps (and before any
            item leaves); ``should_stop`` is consulted at those moments.
    """
    S, B, n = y0.shape
    ne, so, ns = system.n_error_blocks, system.n_observed_blocks, system.n_state_blocks
    t_final = n_samples * dt
    grid_eps = 1e-9 * dt
    rows = np.arange(B)
    t = np.zeros(B)
    y = y0.copy()
    y_all = y0.copy()
    t_all = np.zeros(B)
    diverged = np.zeros(B, bool)
    stopped = np.zeros(B, bool)
    n_acc = np.zeros(B, np.int64)
    n_rej = np.zeros(B, np.int64)
    next_k = np.ones(B, np.int64)  # first grid index not yet observed (k = 0 is the initial state)
    if control_period:
        system.on_breakpoint(rows, t, y)
        next_break = np.full(B, control_period)
    else:
        next_break = np.full(B, np.inf)
    f0 = system.rhs(t, y, rows)
    h = np.minimum(_initial_step(system, t, y, f0, rows, rtol, atol, ne), max_step)
    n_rhs = 2
    system.observe(
        rows, np.ones(B, np.int64), np.arange(B), np.zeros(B, np.int64), np.zeros(B), y[:so]
    )
    buffer = _DenseBuffer(system, dt, so)
    tiny = 1e-14 * max(t_final, 1.0)
    hit_tol = 1e-12 * t_final
    step = 0
    K = np.empty((7, S, B, n))
    while rows.size:
        step += 1
        b = rows.size
        if K.shape[2] != b:
            K = np.empty((7, S, b, n))
        flat = K.reshape(7, -1)
        stop_at = np.minimum(next_break, t_final)
        room = stop_at - t
        hits = h >= room - hit_tol
        h[hits] = room[hits]
        K[0] = f0
        hb = h[None, :, None]
        stage_t = t + _C[:, None] * h  # (6, b): the stage times of this step
        for s in range(1, 6):
            ys = np.dot(_A[s], flat[:s]).reshape(S, b, n)
            ys *= hb
            ys += y
            K[s] = system.rhs(stage_t[s], ys, rows)
        y_new = np.dot(_B, flat[:6]).reshape(S, b, n)
        y_new *= hb
        y_new += y
        t_new = t + h
        t_new[hits] = stop_at[hits]
        K[6] = system.rhs(t_new, y_new, rows)
        n_rhs += 6
        err = np.dot(_E, K[:, :ne].reshape(7, -1)).reshape(ne, b, n)
        scale = np.maximum(np.abs(y[:ne]), np.abs(y_new[:ne]))
        scale *= rtol
        scale += atol
        err /= scale
        err *= err
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            err_norm = h * np.sqrt(err.sum(axis=(0, 2)) * (1.0 / (ne * n)))
            accept = err_norm <= 1.0  # False for NaN
            factor = _SAFETY * err_norm**-0.2
        factor[~np.isfinite(factor)] = _MAX_FACTOR
        np.clip(factor, _MIN_FACTOR, _MAX_FACTOR, out=factor)
        everyone = accept.all()
        if not everyone:
            rejected = ~accept
            factor[rejected] = np.minimum(factor[rejected], 1.0)
            factor[rejected & ~np.isfinite(err_norm)] = _MIN_FACTOR
            n_rej[rows[rejected]] += 1
        n_acc[rows[accept]] += 1
        # grid points inside the accepted steps
        last_k = np.minimum(((t_new + grid_eps) * (1.0 / dt)).astype(np.int64), n_samples)
        has = accept & (last_k >= next_k)
        if has.any():
            sel = np.flatnonzero(has)
            coef = np.dot(_P.T, K[:, :so].reshape(7, -1)).reshape(4, so, b, n)
            buffer.add(
                rows[sel],
                next_k[sel],
                last_k[sel] - next_k[sel] + 1,
                t[sel],
                h[sel],
                y[:so, sel],
                coef[:, :, sel],
            )
            next_k[sel] = last_k[sel] + 1
        if everyone:
            t, y, f0 = t_new, y_new, K[6].copy()
        else:
            t[accept] = t_new[accept]
            y[:, accept] = y_new[:, accept]
            f0[:, accept] = K[6][:, accept]
        drop = (h < tiny) | (n_acc[rows] + n_rej[rows] >= max_steps)
        drop |= _bad(y[:ns], bound)
        diverged[rows[drop]] = True  # non-finite, beyond the bound, or the step size collapsed
        if control_period:
            at_break = np.flatnonzero(
                accept & (np.abs(t - next_break) <= hit_tol) & (t < t_final - grid_eps)
            )
            if at_break.size:
                y_break = np.ascontiguousarray(y[:, at_break])
                system.on_breakpoint(rows[at_break], t[at_break], y_break)
                next_break[at_break] += control_period
                f0[:, at_break] = system.rhs(t[at_break], y_break, rows[at_break])
                n_rhs += 1
        h *= factor
        np.minimum(h, max_step, out=h)
        done = drop | (t >= t_final - grid_eps)
        if step % flush_every == 0 or done.any():
            buffer.flush()
            halt = system.should_stop(rows, y) & ~done
            if halt.any():
                stopped[rows[halt]] = True
                done |= halt
        if done.any():
            gone = rows[done]
            y_all[:, gone] = y[:, done]
            t_all[gone] = t[done]
            keep = ~done
            rows, t, h = rows[keep], t[keep], h[keep]
            y, f0 = np.ascontiguousarray(y[:, keep]), np.ascontiguousarray(f0[:, keep])
            next_k, next_break = next_k[keep], next_break[keep]
    return Outcome(t_all, y_all, diverged, stopped, n_acc, n_rej, n_rhs)
