"""RK4 made for sampled control: a fixed number of steps per control period, dense output on
the grid.

Under a zero-order hold the torque is constant over each period, so the plant's ODE inside a
period has no control stiffness: a few RK4 steps per period (one by default) reach the
accuracy the cost needs. On the grid points inside a step, q is the cubic Hermite interpolant
of q, q̇ at the step's ends and q̇ its derivative (handed over as :mod:`.dense`'s pieces: the
quintic through the cubic's end accelerations is the cubic). The interpolant needs no
acceleration at the ends: at a period's end that would have to be taken under the torque held
over the period (the next period's first stage sees the new one), one more right-hand side per
period (5 instead of 4 ABA calls per period on UR5 at 500 Hz); the cubic's error, about
h⁴/384 · q⁗, is far below RK4's own. The running integrals (∫e², effort …) are Gauss
quadratures of their integrands along the same cubic, not RK4 stages (see :func:`_quadrature`).
"""

from __future__ import annotations

import numpy as np

from pdpso.sim.integrators.base import (
    Outcome,
    System,
    nonfinite_reason,
    outcome_arrays,
    state_reason,
)
from pdpso.sim.integrators.dense import DenseBuffer

Array = np.ndarray


def zoh(
    system: System,
    y0: Array,
    dt: float,
    n_samples: int,
    *,
    period: float,
    steps_per_period: int = 1,
    bound: float = 1e8,
    flush_every: int = 16,
) -> Outcome:
    """RK4, ``steps_per_period`` equal steps per control period, every item in lockstep.

    Args:
        system: the batched right-hand side and grid observer; ``on_breakpoint`` is called at
            every sampling instant k · period before t_final.
        y0: initial states (S, B, n).
        dt: output grid spacing [s].
        n_samples: grid intervals; t_final = n_samples · dt (the last period may be shorter).
        period: the control period [s], a multiple of ``dt``.
        steps_per_period: RK4 steps per period, >= 1.
        bound: an item whose state (the first ``n_state_blocks`` blocks) is non-finite or beyond
            this magnitude after a step is flagged diverged there and leaves, with the reason;
            that step's grid points are not observed.
        flush_every: grid observations are made in bulk every this many periods;
            ``should_stop`` is consulted at those moments.
    """
    from pdpso.sim import kernels as _kernels  # numba: compiled (or loaded from its cache)

    S, B, n = y0.shape
    so, ns = system.n_observed_blocks, system.n_state_blocks
    quadrature = bool(getattr(system, "quadrature", False)) and S > ns
    m = 2  # the blocks the interpolant is built from: q, q̇ (all a sampled loop observes)
    t_final = n_samples * dt
    grid_eps = 1e-9 * dt
    n_periods = int(np.ceil(t_final / period - 1e-9))
    rows = np.arange(B)
    y = y0.copy()
    y_all, t_all, diverged, reason, stopped = outcome_arrays(y0)
    steps_done = np.zeros(B, np.int64)
    n_rhs = 0
    system.observe(
        rows, np.ones(B, np.int64), np.arange(B), np.zeros(B, np.int64), np.zeros(B), y[:so]
    )
    buffer = DenseBuffer(system, dt, so)
    next_k = 1  # the first grid index not yet observed
    steps = 0
    ones, ones_k = np.ones(B), np.ones(B, np.int64)  # (b,) per-item times and grid indices
    for p in range(n_periods):
        t_start = p * period
        system.on_breakpoint(rows, t_start * ones, y)
        h = (min((p + 1) * period, t_final) - t_start) / steps_per_period
        k1 = system.rhs(t_start * ones, y, rows)
        n_rhs += 1
        drop = np.zeros(rows.size, bool)
        for j in range(steps_per_period):
            t0 = t_start + j * h
            t1 = t_final if (p == n_periods - 1 and j == steps_per_period - 1) else t0 + h
            t_mid = (t0 + h / 2) * ones
            k2 = system.rhs(t_mid, y + (h / 2) * k1, rows)
            k3 = system.rhs(t_mid, y + (h / 2) * k2, rows)
            k4 = system.rhs((t0 + h) * ones, y + h * k3, rows)
            y_new = y + (h / 6) * (k1 + 2 * (k2 + k3) + k4)
            if quadrature:
                y_new[ns:] += _quadrature(system, rows, t0, h, y, y_new)
            n_rhs += 3
            steps += 1
            last_k = int((t1 + grid_eps) / dt)
            if j < steps_per_period - 1:  # the next step's first stage (the same torque)
                k_end = system.rhs(t1 * ones, y_new, rows)
                n_rhs += 1
            bad, n_bad = _kernels.beyond(y_new, ns, bound, ~drop)
            if n_bad:  # rare: say why, from the stages (a non-finite rhs) or the state
                # a non-finite stage: the item ends at the step's start, in the last finite
                # state (as in the adaptive integrator); a state beyond the bound: at its end
                times = (t0, t0 + h / 2, t0 + h / 2, t1)
                for i in np.flatnonzero(bad):
                    stages = (k1[:, i], k2[:, i], k3[:, i], k4[:, i])
                    why = nonfinite_reason(stages, times)
                    reason[rows[i]] = why or state_reason(y_new[:ns, i], bound, t1)
                    t_all[rows[i]] = t1 if why is None else t0
                    y_all[:, rows[i]] = y_new[:, i] if why is None else y[:, i]
                diverged[rows[bad]] = True
                steps_done[rows[bad]] = steps
                drop |= bad
            if last_k >= next_k and not drop.all():
                ends = np.empty((4, m, rows.size, n))
                ends[0], ends[2] = y[:m], y_new[:m]
                ends[1, 0], ends[3, 0] = y[1], y_new[1]
                # the quintic through the cubic's end accelerations is the cubic
                ends[1, 1], ends[3, 1] = _cubic_accelerations(h, y, y_new)
                here, at, one = rows, ones, ones_k
                if drop.any():  # items that left within the period observe nothing more
                    live = np.flatnonzero(~drop)
                    here, at, one, ends = rows[live], ones[live], ones_k[live], ends[:, :, live]
                count = last_k - next_k + 1
                buffer.add(here, next_k * one, count * one, t0 * at, (t1 - t0) * at, ends)
            next_k = max(next_k, last_k + 1)
            y = y_new
            if j < steps_per_period - 1:
                k1 = k_end
        if (p + 1) % flush_every == 0 or p == n_periods - 1:
            buffer.flush()
            halt = system.should_stop(rows, y) & ~drop
            if halt.any():
                stopped[rows[halt]] = True
                y_all[:, rows[halt]] = y[:, halt]
                t_all[rows[halt]] = min((p + 1) * period, t_final)
                steps_done[rows[halt]] = steps
                drop |= halt
        if drop.any():
            keep = ~drop
            rows, y = rows[keep], np.ascontiguousarray(y[:, keep])
            ones, ones_k = ones[keep], ones_k[keep]
            if rows.size == 0:
                break
    buffer.flush()
    y_all[:, rows] = y
    t_all[rows] = t_final
    steps_done[rows] = steps
    return Outcome(
        t_all, y_all, diverged, stopped, steps_done, np.zeros(B, np.int64), n_rhs, reason
    )


def _cubic_accelerations(h: float, y: Array, y_new: Array) -> tuple[Array, Array]:
    """q̈ at both ends of the cubic Hermite interpolant of q, q̇ over a step of size h."""
    delta = (y_new[0] - y[0]) / h
    return (6 * delta - 4 * y[1] - 2 * y_new[1]) / h, (-6 * delta + 2 * y[1] + 4 * y_new[1]) / h


#: Gauss–Legendre nodes on [0, 1] and weights, three points (exact to degree 5)
_GAUSS_NODES = 0.5 + np.array([-1.0, 0.0, 1.0]) * np.sqrt(15) / 10
_GAUSS_WEIGHTS = np.array([5.0, 8.0, 5.0]) / 18


def _quadrature(system: System, rows: Array, t0: float, h: float, y: Array, y_new: Array) -> Array:
    """∫ over the step of the running integrals' integrands, (S − ns, b, n): three-point
    Gauss–Legendre on q's cubic Hermite interpolant (from q, q̇ at both ends). Integrating them
    as RK4 stages instead takes e = q_d − q at the stages' low-order states, whose errors are of
    the size of q's motion, not of e's (measured: 6e-5 relative in ∫e² on UR5 at 500 Hz)."""
    th = _GAUSS_NODES[:, None, None]
    h00, h10 = (1 + 2 * th) * (1 - th) ** 2, th * (1 - th) ** 2
    h01, h11 = th * th * (3 - 2 * th), th * th * (th - 1)
    q = h00 * y[0] + h01 * y_new[0] + h * (h10 * y[1] + h11 * y_new[1])  # (3, b, n)
    b, n = q.shape[1], q.shape[2]
    t = np.repeat(t0 + h * _GAUSS_NODES, b)
    g = system.integrands(t, q.reshape(3 * b, n), np.tile(rows, 3))  # (S − ns, 3 b, n)
    return h * np.tensordot(_GAUSS_WEIGHTS, g.reshape(-1, 3, b, n), axes=([0], [1]))
