"""Fixed-step RK4 on the output grid, every item in lockstep."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pdpso.sim.integrators.base import Outcome, System, nonfinite_reason, state_reason

Array = np.ndarray


def rk4(
    system: System,
    y0: Array,
    dt: float,
    n_steps: int,
    *,
    steps_per_sample: int = 1,
    control_every: int | None = None,
    bound: float = 1e8,
    skip: Sequence[str | None] | None = None,
) -> Outcome:
    """Classic fixed-step RK4: step h = dt / steps_per_sample, grid every ``steps_per_sample``.

    ``control_every`` (in steps) calls ``on_breakpoint`` at sampling instants (ZOH control).
    An item whose state (the first ``n_state_blocks`` blocks) is non-finite or beyond ``bound``
    after a step is flagged diverged there and leaves, with the reason (the first non-finite
    stage, or the state); that step's sample is not observed. ``skip`` gives, per item, a
    reason not to integrate it at all (e.g. RK4 would be unstable for it) or None: such an item
    is flagged diverged at t = 0 with that reason.
    """
    from pdpso.sim import (
        kernels as _kernels,  # numba: compiled (or loaded from its cache) on first use
    )

    _S, B, _n = y0.shape
    h = dt / steps_per_sample
    y_all = y0.copy()
    reason: list[str | None] = [None] * B if skip is None else list(skip)
    diverged = np.array([r is not None for r in reason], bool)
    rows = np.flatnonzero(~diverged)
    y = y0.copy() if skip is None else np.ascontiguousarray(y0[:, rows])
    stopped = np.zeros(B, bool)
    t_end = np.zeros(B)
    steps_done = np.zeros(B, np.int64)
    n_rhs = 0
    so = system.n_observed_blocks
    if control_every and rows.size:
        system.on_breakpoint(rows, np.zeros(rows.size), y)
    for step in range(n_steps * steps_per_sample if rows.size else 0):
        t = step * h
        tb = np.full(rows.size, t)
        k1 = system.rhs(tb, y, rows)
        k2 = system.rhs(tb + h / 2, y + (h / 2) * k1, rows)
        k3 = system.rhs(tb + h / 2, y + (h / 2) * k2, rows)
        k4 = system.rhs(tb + h, y + h * k3, rows)
        n_rhs += 4
        y = y + (h / 6) * (k1 + 2 * (k2 + k3) + k4)
        t_new = (step + 1) * h
        drop, n_bad = _kernels.beyond(y, system.n_state_blocks, bound, np.ones(rows.size, bool))
        if n_bad:  # rare: say why, from the stages (a non-finite rhs) or the state
            times = (t, t + h / 2, t + h / 2, t + h)
            for i in np.flatnonzero(drop):
                stages = (k1[:, i], k2[:, i], k3[:, i], k4[:, i])
                reason[rows[i]] = nonfinite_reason(stages, times) or state_reason(
                    y[: system.n_state_blocks, i], bound, t_new
                )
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
    rejected = np.zeros(B, np.int64)
    return Outcome(t_end, y_all, diverged, stopped, steps_done, rejected, n_rhs, reason)
