"""Embedded Runge–Kutta pairs with a step size per batch item (Gustafsson's PI control), dense
output on the grid, and the location of kinks (saturation under continuous control)."""

from __future__ import annotations

import numpy as np

from pdpso.sim.integrators.base import (
    Outcome,
    System,
    at_time,
    nonfinite_reason,
    outcome_arrays,
    state_reason,
)
from pdpso.sim.integrators.dense import DenseBuffer
from pdpso.sim.tableaus import DEFAULT_TABLEAU, Tableau

Array = np.ndarray

# Gustafsson's PI step-size control: factor = SAFETY · err^(−0.7/k) · err_prev^(0.4/k), k = the
# error estimate's order + 1. Fewer rejected steps than the plain controller where stability,
# not accuracy, limits the step (stiff, heavily damped gain sets).
_PI_I, _PI_P = 0.7, 0.4
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0
#: a step over which a switching function changes sign is redone to end this fraction of its
#: length past the (secant-estimated) crossing, so that the kink sits at a step's very end
EVENT_TOL = 1e-3
#: the adaptive integrator's default step limit per item: this many attempted steps per grid
#: interval, at least MIN_MAX_STEPS (far above what a healthy loop takes: docs/design.md)
STEPS_PER_SAMPLE = 25
MIN_MAX_STEPS = 20_000


def _item_mean(a: Array) -> Array:
    """Mean over blocks and joints of (S, b, n), per item, in an order that does not depend on
    the batch: blocks are added elementwise, then each item's row is reduced. (A reduction over
    axes (0, 2) at once may add in another order for another batch size, and an ulp of
    difference in an error norm is enough to change a step size: batched runs must equal
    single runs.)"""
    return a.sum(axis=0).sum(axis=1) * (1.0 / (a.shape[0] * a.shape[2]))


def _initial_step(system, t, y, f0, rows, rtol, atol, ne, order=5):
    """Hairer's starting step size, vectorised over items (scipy's ``select_initial_step``).

    An item whose derivative is not finite here (at the start, or at the trial Euler step)
    gets 1e-6 s; the first step's control then drops it or grows its step.
    """
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        h = _hairer_step(system, t, y, f0, rows, rtol, atol, ne, order)
    return np.where(np.isfinite(h) & (h > 0), h, 1e-6)


def _hairer_step(system, t, y, f0, rows, rtol, atol, ne, order):
    scale = atol + np.abs(y[:ne]) * rtol
    d0 = np.sqrt(_item_mean((y[:ne] / scale) ** 2))
    d1 = np.sqrt(_item_mean((f0[:ne] / scale) ** 2))
    with np.errstate(over="ignore"):  # the branch not taken (d1 ≈ 0) may overflow
        h0 = np.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / np.maximum(d1, 1e-300))
    f1 = system.rhs(t + h0, y + h0[None, :, None] * f0, rows)
    d2 = np.sqrt(_item_mean(((f1[:ne] - f0[:ne]) / scale) ** 2)) / h0
    dmax = np.maximum(d1, d2)
    h1 = np.where(
        dmax <= 1e-15,
        np.maximum(1e-6, h0 * 1e-3),
        (0.01 / np.maximum(dmax, 1e-300)) ** (1 / order),
    )
    return np.minimum(100 * h0, h1)


def adaptive(
    system: System,
    y0: Array,
    dt: float,
    n_samples: int,
    *,
    tableau: Tableau = DEFAULT_TABLEAU,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_step: float = np.inf,
    control_period: float | None = None,
    bound: float = 1e8,
    max_steps: int | None = None,
    flush_every: int = 16,
) -> Outcome:
    """An embedded Runge–Kutta pair (default :data:`~pdpso.sim.tableaus.VERN7`), a step size per
    item.

    All active items take their stages together (one batched right-hand side per stage); an
    item's step is accepted or rejected on its own error estimate. Items leave the batch when they
    reach t_final = n_samples · dt, diverge, or are stopped by ``system.should_stop``.

    Args:
        system: the batched right-hand side and grid observer.
        y0: initial states (S, B, n).
        dt: output grid spacing [s].
        n_samples: number of grid intervals; t_final = n_samples · dt.
        tableau: the pair, :data:`~pdpso.sim.tableaus.VERN7` (default) or
            :data:`~pdpso.sim.tableaus.DOPRI5`.
        rtol, atol: relative and absolute tolerances on the error-controlled blocks.
        max_step: largest step [s].
        control_period: sampling period of a zero-order-hold controller [s]; steps end on its
            instants and ``on_breakpoint`` is called there.
        bound: an item whose state (the first ``n_state_blocks`` blocks) is non-finite or beyond
            this magnitude at the end of an accepted step is flagged diverged there and leaves
            (as in :func:`rk4`, every step is checked); that step's dense output is observed.
        max_steps: per-item cap on attempted steps; an item that needs more is flagged diverged.
            None: :data:`STEPS_PER_SAMPLE` per grid interval, at least :data:`MIN_MAX_STEPS`
            (an item that needs more is a loop too stiff or chattering for the pair, which would
            otherwise hold the whole batch).
        flush_every: grid observations are made in bulk every this many steps; ``should_stop``
            and ``max_steps`` are consulted at those moments.

    Kinks: when ``system.switching`` is set, a step over which one of the system's switching
    functions (``system.margin``) changes sign is redone, shortened to end just past the
    crossing (a secant estimate; :data:`EVENT_TOL`), and the step size from before the kink is
    resumed after it. The kink then sits at the end of a step instead of inside one, where the
    pair's error estimate (which assumes a smooth right-hand side) underestimates the error
    (docs/design.md, "Simulation", gives the measured effect).

    Every item's outcome is decided within a few steps of its failure: a stage that is not
    finite (a NaN or infinite right-hand side: a singular mass matrix, say) drops the item at
    that step, and so does a rejected step that would shrink the step size below
    1e-14 · max(t_final, 1 s). ``Outcome.reason`` says which, and when.
    """
    from pdpso.sim import (
        kernels as _kernels,  # numba: compiled (or loaded from its cache) on first use
    )

    tab = tableau
    n_st = tab.stages
    a_rows = [np.ascontiguousarray(tab.a[i, :i]) for i in range(n_st)]
    k_err = tab.error_order + 1
    S, B, n = y0.shape
    ne, so, ns = system.n_error_blocks, system.n_observed_blocks, system.n_state_blocks
    t_final = n_samples * dt
    if max_steps is None:
        max_steps = max(MIN_MAX_STEPS, STEPS_PER_SAMPLE * n_samples)
    grid_eps = 1e-9 * dt
    inv_dt = 1.0 / dt
    # Per-item arrays hold the active items only (rows are their batch indices); t, h and
    # next_k are replaced, never written in place, as the dense-output buffer keeps them.
    rows = np.arange(B)
    t = np.zeros(B)
    y = y0.copy()
    y_all, t_all, diverged, reason, stopped = outcome_arrays(y0)
    n_acc = np.zeros(B, np.int64)  # per batch item, filled in when an item leaves
    n_rej = np.zeros(B, np.int64)
    acc = np.zeros(B, np.int64)  # per active item
    rej = np.zeros(B, np.int64)
    next_k = np.ones(B, np.int64)  # first grid index not yet observed (k = 0 is the initial state)
    if control_period:
        system.on_breakpoint(rows, t, y)
        next_break = np.full(B, control_period)
        stop_at = np.minimum(next_break, t_final)
    else:
        next_break = stop_at = np.full(B, t_final)
    # K[0] = f(t, y) (carried from step to step), K[1 … s−1] the stages, K[s] = f(t + h, y_new)
    K = np.empty((n_st + 1, S, B, n))
    K[0] = system.rhs(t, y, rows)
    switching = bool(getattr(system, "switching", False))
    if switching:
        # the switching functions at the step's start, its stages (in time order) and its end
        stage_order = np.argsort(np.r_[tab.c, 1.0], kind="stable")
        stage_c = np.r_[tab.c, 1.0][stage_order]
        G = np.empty((n_st + 1, B, system.margin.shape[1]))
        G[0] = system.margin
        h_resume = np.zeros(B)  # the step size to go on with after a located kink (0: none)
    h = np.minimum(_initial_step(system, t, y, K[0], rows, rtol, atol, ne, k_err), max_step)
    n_rhs = 2
    system.observe(
        rows, np.ones(B, np.int64), np.arange(B), np.zeros(B, np.int64), np.zeros(B), y[:so]
    )
    buffer = DenseBuffer(system, dt, so)
    m = max(so, 2)  # blocks the dense output is built from
    tiny = 1e-14 * max(t_final, 1.0)
    hit_tol = 1e-12 * t_final
    step = 0
    prev_pow = np.ones(B)  # err_prev^(0.4/k) of each item's last accepted step (PI control)
    pow_floor = 1e-4 ** (_PI_P / k_err)  # err_prev is taken as at least 1e-4
    ys = np.empty((S, B, n))
    while rows.size:
        step += 1
        b = rows.size
        room = stop_at - t
        hits = h >= room - hit_tol  # land exactly on t_final or the next sampling instant
        h = np.where(hits, room, h)
        stage_t = t + np.multiply.outer(tab.c, h)  # (s, b): the stage times of this step
        for i in range(1, n_st):
            _kernels.stage_state(a_rows[i], K, y, h, ys)
            system.rhs(stage_t[i], ys, rows, K[i])
            if switching:
                G[i] = system.margin
        y_new = np.empty((S, b, n))
        _kernels.stage_state(tab.b, K, y, h, y_new)
        t_new = np.where(hits, stop_at, t + h)
        system.rhs(t_new, y_new, rows, K[n_st])
        n_rhs += n_st
        err_norm, h_next, new_pow, status, n_failed = _kernels.step_control(
            tab.e, K, y, y_new, h, ne, rtol, atol, prev_pow, _PI_I / k_err, _PI_P / k_err,
            pow_floor, _SAFETY, _MIN_FACTOR, _MAX_FACTOR, max_step, tiny,
        )  # fmt: skip
        accept = err_norm <= 1.0  # False for NaN (and for every failed item)
        if switching:
            G[n_st] = system.margin  # at (t_new, y_new): the last rhs call
            accept, h_next, h_resume = _locate_kinks(
                accept, G[stage_order], stage_c, h, h_next, h_resume, tiny
            )
        # every accepted state is held to the bound, not only those at a flush: an item may
        # cross it and come back, or reach t_final, between flushes
        bad, n_bad = _kernels.beyond(y_new, ns, bound, accept)
        everyone = accept.all()
        # grid points inside the accepted steps
        last_k = ((t_new + grid_eps) * inv_dt).astype(np.int64)
        has = accept & (last_k >= next_k)
        if has.any():
            ends = np.empty((4, m, b, n))  # y, ẏ at the step's start and end
            ends[0], ends[1], ends[2], ends[3] = y[:m], K[0, :m], y_new[:m], K[n_st, :m]
            if everyone and has.all():
                buffer.add(rows, next_k, last_k - next_k + 1, t, h, ends)
                next_k = last_k + 1
            else:
                sel = np.flatnonzero(has)
                buffer.add(
                    rows[sel],
                    next_k[sel],
                    last_k[sel] - next_k[sel] + 1,
                    t[sel],
                    h[sel],
                    ends[:, :, sel],
                )
                next_k = np.where(has, last_k + 1, next_k)
        if everyone:
            t, y, prev_pow = t_new, y_new, new_pow
            K[0] = K[n_st]
            acc += 1
            if switching:
                G[0] = G[n_st]
        else:
            rejected = ~accept
            t = np.where(accept, t_new, t)
            y[:, accept] = y_new[:, accept]
            K[0][:, accept] = K[n_st][:, accept]
            if switching:
                G[0][accept] = G[n_st][accept]
            prev_pow = np.where(accept, new_pow, prev_pow)
            acc += accept
            rej += rejected
        if control_period:
            at_break = np.flatnonzero(
                accept & (np.abs(t - next_break) <= hit_tol) & (t < t_final - grid_eps)
            )
            if at_break.size:
                y_break = np.ascontiguousarray(y[:, at_break])
                system.on_breakpoint(rows[at_break], t[at_break], y_break)
                next_break = next_break.copy()
                next_break[at_break] += control_period
                stop_at = np.minimum(next_break, t_final)
                K[0][:, at_break] = system.rhs(t[at_break], y_break, rows[at_break])
                n_rhs += 1
        done = t >= t_final - grid_eps
        if n_bad:
            for i in np.flatnonzero(bad):
                reason[rows[i]] = state_reason(y_new[:ns, i], bound, t_new[i])
            diverged[rows[bad]] = True
            done |= bad
        if n_failed:  # rare: a non-finite stage, or the step size collapsed; no retry helps
            failed = status != _kernels.OK
            for i in np.flatnonzero(failed):
                if status[i] == _kernels.NON_FINITE:
                    times = np.concatenate([[t[i]], stage_t[1:, i], [t_new[i]]])
                    reason[rows[i]] = nonfinite_reason(K[:, :, i], times) or (
                        f"non-finite error estimate at {at_time(t[i])}"
                    )
                else:
                    reason[rows[i]] = f"step size underflow (h = {h[i]:.3g} s) at {at_time(t[i])}"
            diverged[rows[failed]] = True
            done |= failed
        h = h_next
        if step % flush_every == 0:
            out_of_steps = (acc + rej >= max_steps) & ~done
            if out_of_steps.any():
                for i in np.flatnonzero(out_of_steps):
                    reason[rows[i]] = (
                        f"step limit: {max_steps} steps by {at_time(t[i])} (step size about "
                        f"{h[i]:.3g} s: a loop too stiff or chattering for the adaptive pair)"
                    )
                diverged[rows[out_of_steps]] = True
                done |= out_of_steps
            buffer.flush()
            halt = system.should_stop(rows, y) & ~done
            if halt.any():
                stopped[rows[halt]] = True
                done |= halt
        if done.any():  # items leave; their buffered pieces stay until the next flush
            gone = rows[done]
            y_all[:, gone] = y[:, done]
            t_all[gone] = t[done]
            n_acc[gone], n_rej[gone] = acc[done], rej[done]
            keep = ~done
            rows, t, h, prev_pow = rows[keep], t[keep], h[keep], prev_pow[keep]
            acc, rej = acc[keep], rej[keep]
            y, K = np.ascontiguousarray(y[:, keep]), np.ascontiguousarray(K[:, :, keep])
            ys = np.empty((S, rows.size, n))
            next_k, next_break, stop_at = next_k[keep], next_break[keep], stop_at[keep]
            if switching:
                G, h_resume = np.ascontiguousarray(G[:, keep]), h_resume[keep]
    buffer.flush()
    return Outcome(t_all, y_all, diverged, stopped, n_acc, n_rej, n_rhs, reason)


def _locate_kinks(
    accept: Array, G: Array, c: Array, h: Array, h_next: Array, h_resume: Array, tiny: float
) -> tuple[Array, Array, Array]:
    """Redo accepted steps over which a switching function changes sign (see :func:`adaptive`).

    ``G`` (s, b, m): the switching functions at each step's start, stages and end, in time
    order (``c`` (s,): their fractions of the step; ``c[0] = 0``). A function that changes sign
    and back within the step shows at a stage. Returns the new acceptance, the next step sizes
    and the step sizes to resume after a kink.
    """
    flips = (G > 0) != (G[0] > 0)  # (s, b, m)
    flipped = flips.any(axis=2)  # (s, b)
    crossing = accept & flipped.any(axis=0)
    resumed = accept & ~crossing & (h_resume > 0)
    if resumed.any():  # past the kink: go on at the step size from before it
        h_next = np.where(resumed, np.maximum(h_next, h_resume), h_next)
        h_resume = np.where(resumed, 0.0, h_resume)
    if not crossing.any():
        return accept, h_next, h_resume
    first = flipped.argmax(axis=0)  # the first stage past a crossing (>= 1 where crossing)
    items = np.arange(G.shape[1])
    before, after = G[np.maximum(first - 1, 0), items], G[first, items]  # (b, m)
    c0, c1 = c[np.maximum(first - 1, 0)], c[first]
    with np.errstate(divide="ignore", invalid="ignore"):
        where = before / (before - after)  # secant between the two stages
        frac = np.where(flips[first, items], where, np.inf).min(axis=1)
    frac = c0 + (c1 - c0) * np.clip(np.nan_to_num(frac, nan=0.5, posinf=1.0), 0.0, 1.0)
    # a crossing this close to the step's start is where the step begins (the secant reached it
    # from below, as it does when the dynamics past the kink turn the function faster)
    near = 1e5 * tiny
    redo = crossing & (frac < 1.0 - EVENT_TOL) & (frac * h > near)
    if redo.any():
        accept = accept & ~redo
        h_resume = np.where(redo & (h_resume == 0), h_next, h_resume)
        h_next = np.where(redo, frac * h * (1.0 + 0.5 * EVENT_TOL), h_next)
    kept = crossing & ~redo  # the kink is at this accepted step's end: resume after it
    if kept.any():
        h_next = np.where(kept & (h_resume > 0), np.maximum(h_next, h_resume), h_next)
        h_resume = np.where(kept, 0.0, h_resume)
    return accept, h_next, h_resume
