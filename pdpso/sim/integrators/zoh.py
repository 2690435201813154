"""RK4 made for sampled control: a fixed number of steps per control period, dense output on
the grid.

Under a zero-order hold the torque is constant over each period, so the plant's ODE inside a
period has no control stiffness: a few RK4 steps per period (one by default) reach the
accuracy the cost needs. The grid points inside a step are the dense output of
:mod:`.dense` (quintic Hermite of q from q, q̇, q̈ at the step's ends, cubic Hermite of the
other observed blocks); the running integrals (∫e², effort …) are state blocks, integrated by
the same steps. The derivative at a period's end is taken with the torque held over that
period (the next period's first stage sees the new one): one extra right-hand side per period,
and only where the period's last step has grid points inside it.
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
    m = max(so, 2)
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
    for p in range(n_periods):
        t_start = p * period
        system.on_breakpoint(rows, np.full(rows.size, t_start), y)
        h = (min((p + 1) * period, t_final) - t_start) / steps_per_period
        k1 = system.rhs(np.full(rows.size, t_start), y, rows)
        n_rhs += 1
        drop = np.zeros(rows.size, bool)
        for j in range(steps_per_period):
            t0 = t_start + j * h
            t1 = t_final if (p == n_periods - 1 and j == steps_per_period - 1) else t0 + h
            tb = np.full(rows.size, t0)
            k2 = system.rhs(tb + h / 2, y + (h / 2) * k1, rows)
            k3 = system.rhs(tb + h / 2, y + (h / 2) * k2, rows)
            k4 = system.rhs(tb + h, y + h * k3, rows)
            y_new = y + (h / 6) * (k1 + 2 * (k2 + k3) + k4)
            if quadrature:
                y_new[ns:] += _quadrature(system, rows, t0, h, y, y_new)
            n_rhs += 3
            steps += 1
            last_k = int((t1 + grid_eps) / dt)
            inside = last_k >= next_k and (last_k * dt < t1 - grid_eps or next_k < last_k)
            # the end's derivative under the same held torque: the next step's first stage
            # within a period, an extra evaluation at the period's end (needed only for grid
            # points inside the step: the end point itself is y_new)
            if j < steps_per_period - 1 or inside:
                k_end = system.rhs(np.full(rows.size, t1), y_new, rows)
                n_rhs += 1
            else:
                k_end = k4  # unused by the interpolant at the step's end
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
            live = np.flatnonzero(~drop)
            if last_k >= next_k and live.size:
                ends = np.empty((4, m, rows.size, n))
                ends[0], ends[1], ends[2], ends[3] = y[:m], k1[:m], y_new[:m], k_end[:m]
                b = live.size
                buffer.add(
                    rows[live],
                    np.full(b, next_k),
                    np.full(b, last_k - next_k + 1),
                    np.full(b, t0),
                    np.full(b, t1 - t0),
                    ends[:, :, live],
                )
            next_k = max(next_k, last_k + 1)
            y, k1 = y_new, k_end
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
            if rows.size == 0:
                break
    buffer.flush()
    y_all[:, rows] = y
    t_all[rows] = t_final
    steps_done[rows] = steps
    return Outcome(
        t_all, y_all, diverged, stopped, steps_done, np.zeros(B, np.int64), n_rhs, reason
    )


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
