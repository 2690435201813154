"""Compiled inner loops of the adaptive integrator (numba).

A batched Runge–Kutta step of a small arm is a few dozen small-array operations around two
Pinocchio calls per stage; from Python each numpy call costs a microsecond or two whatever its
size. These kernels fuse the arithmetic of a stage, of the step-size control and of the
divergence check into one call each. Their loops add per item, block by block, joint by joint,
so an item's numbers do not depend on the other items in its batch.
"""

from __future__ import annotations

import math

import numba
import numpy as np

Array = np.ndarray


@numba.njit(cache=True, nogil=True)
def stage_state(w: Array, k: Array, y: Array, h: Array, out: Array) -> None:
    """out = y + h Σ_j w_j k_j (j < len(w)); k (s, S, b, n), y and out (S, b, n), h (b,)."""
    n_s, n_b, n_n = y.shape
    for s in range(n_s):
        for b in range(n_b):
            hb = h[b]
            for j in range(n_n):
                acc = 0.0
                for i in range(w.size):
                    acc += w[i] * k[i, s, b, j]
                out[s, b, j] = y[s, b, j] + hb * acc


#: :func:`step_control`'s status of an item: the step stands or is retried with a smaller h
OK = 0
#: the error estimate is not finite: a stage (a right-hand side) went NaN or infinite
NON_FINITE = 1
#: a rejected step asks for a step below the floor: the step size collapsed
UNDERFLOW = 2


@numba.njit(cache=True, nogil=True)
def step_control(
    e: Array,
    k: Array,
    y: Array,
    y_new: Array,
    h: Array,
    n_err: int,
    rtol: float,
    atol: float,
    prev_pow: Array,
    k_i: float,
    k_p: float,
    pow_floor: float,
    safety: float,
    min_factor: float,
    max_factor: float,
    max_step: float,
    tiny: float,
) -> tuple[Array, Array, Array, Array, int]:
    """Error norm, next step size and err^k_p of each item (PI control), and its status.

    err = h Σ_i e_i k_i over the first ``n_err`` blocks, scaled by atol + rtol·max(|y|, |y_new|),
    root-mean-square over blocks and joints. The next step is h · factor, at most ``max_step``,
    factor = safety · err^(−k_i) · prev_pow within [min_factor, max_factor], at most 1 for a
    rejected step (err > 1).

    Status (int8 (b,)): :data:`NON_FINITE` where err is not finite or the last stage
    k[-1] = f(t + h, y_new) has a non-finite entry. Together these see a NaN or inf in any
    stage of the first two blocks: every weight multiplies every stage (0 · NaN is NaN), a
    stage's acceleration reaches every later stage's velocity and, through b, y_new's velocity
    = k[-1]'s first block. Such an item cannot be saved by a smaller step (its right-hand side
    itself is non-finite): the caller drops it rather than shrinking h forever, and the step is
    rejected (norm NaN). :data:`UNDERFLOW` where a rejected step asks for a next step below
    ``tiny`` (or a non-finite one). The count of items that are not :data:`OK` spares the
    caller a numpy call per step.
    """
    n_b, n_n = y.shape[1], y.shape[2]
    last = k.shape[0] - 1
    norm = np.empty(n_b)
    h_next = np.empty(n_b)
    new_pow = np.empty(n_b)
    status = np.zeros(n_b, np.int8)
    flagged = 0
    for b in range(n_b):
        ss = 0.0
        for s in range(n_err):
            for j in range(n_n):
                acc = 0.0
                for i in range(e.size):
                    acc += e[i] * k[i, s, b, j]
                scale = atol + rtol * max(abs(y[s, b, j]), abs(y_new[s, b, j]))
                r = h[b] * acc / scale
                ss += r * r
        en = math.sqrt(ss / (n_err * n_n))
        if math.isfinite(en):
            for s in range(k.shape[1]):
                for j in range(n_n):
                    if not math.isfinite(k[last, s, b, j]):
                        en = math.nan
        norm[b] = en
        if not math.isfinite(en):
            h_next[b] = h[b] * min_factor
            new_pow[b] = 1.0
            status[b] = NON_FINITE
            flagged += 1
            continue
        f = max_factor if en == 0.0 else safety * en ** (-k_i) * prev_pow[b]
        f = min(max(f, min_factor), max_factor)
        hn = h[b] * (f if en <= 1.0 else min(f, 1.0))
        h_next[b] = min(hn, max_step)
        new_pow[b] = max(en**k_p, pow_floor)
        if en > 1.0 and not hn >= tiny:  # NaN fails the >=
            status[b] = UNDERFLOW
            flagged += 1
    return norm, h_next, new_pow, status, flagged


@numba.njit(cache=True, nogil=True)
def beyond(y: Array, n_blocks: int, bound: float, among: Array) -> tuple[Array, int]:
    """Items of ``among`` (bool (b,)) with a non-finite entry or one beyond ``bound`` in magnitude
    in the first ``n_blocks`` blocks of y (S, b, n): bool (b,), and how many (NaN fails the
    ``<=``, so it counts as beyond). The count spares the caller a numpy call per step."""
    n_b, n_n = y.shape[1], y.shape[2]
    out = np.zeros(n_b, np.bool_)
    count = 0
    for s in range(n_blocks):
        for b in range(n_b):
            if out[b] or not among[b]:
                continue
            for j in range(n_n):
                if not abs(y[s, b, j]) <= bound:
                    out[b] = True
                    count += 1
                    break
    return out, count
