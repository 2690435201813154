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
) -> tuple[Array, Array, Array]:
    """Error norm, step-size factor and err^k_p of each item (PI control).

    err = h Σ_i e_i k_i over the first ``n_err`` blocks, scaled by atol + rtol·max(|y|, |y_new|),
    root-mean-square over blocks and joints. factor = safety · err^(−k_i) · prev_pow within
    [min_factor, max_factor], at most 1 for a rejected step (err > 1) and min_factor for a
    non-finite one.
    """
    n_b, n_n = y.shape[1], y.shape[2]
    norm = np.empty(n_b)
    factor = np.empty(n_b)
    new_pow = np.empty(n_b)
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
        norm[b] = en
        if not math.isfinite(en):
            factor[b] = min_factor
            new_pow[b] = 1.0
            continue
        f = max_factor if en == 0.0 else safety * en ** (-k_i) * prev_pow[b]
        f = min(max(f, min_factor), max_factor)
        factor[b] = f if en <= 1.0 else min(f, 1.0)
        new_pow[b] = max(en**k_p, pow_floor)
    return norm, factor, new_pow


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
