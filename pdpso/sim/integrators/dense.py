"""The adaptive integrator's dense output: quintic Hermite interpolation of q over each accepted
step, evaluated at the grid points the step covers."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from pdpso.sim.integrators.base import System

Array = np.ndarray

# Dense output: on each accepted step the position q (block 0) is the quintic Hermite
# interpolant of q, q̇ = y[1] and q̈ = ẏ[1] at both ends (local error O(h⁶), beyond both pairs'
# own order near the grid), the velocity is its derivative, and any further observed block the
# cubic Hermite interpolant of y and ẏ. With θ = (t − t0)/h, Δ = q1 − q0, d = h q̇, s = h² q̈:
# q(θ) = q0 + d0 θ + s0/2 θ² + c3 θ³ + c4 θ⁴ + c5 θ⁵, (c3, c4, c5) = _QUINTIC · (Δ, d0, d1, s0, s1).
_QUINTIC = np.array(
    [
        [10.0, -6.0, -4.0, -1.5, 0.5],
        [-15.0, 8.0, 7.0, 1.5, -1.0],
        [6.0, -3.0, -3.0, -0.5, 0.5],
    ]
)


def hermite(so: int, h: Array, y0: Array, f0: Array, y1: Array, f1: Array) -> Array:
    """θ-polynomial coefficients (6, so, b, n) of the dense output of b steps of size h (b,).

    y0, f0 / y1, f1: state and its derivative (S, b, n) at the step's start / end; block 1 is
    the derivative of block 0 (y = q, q̇, …), so f[1] is the acceleration.
    """
    b, n = h.size, y0.shape[2]
    hh = h[:, None]
    h2 = hh * hh
    coef = np.zeros((6, so, b, n))
    q = coef[:, 0]
    data = np.empty((5, b, n))  # Δ, d0, d1, s0, s1
    np.subtract(y1[0], y0[0], out=data[0])
    np.multiply(hh, y0[1], out=data[1])
    np.multiply(hh, y1[1], out=data[2])
    np.multiply(h2, f0[1], out=data[3])
    np.multiply(h2, f1[1], out=data[4])
    q[0] = y0[0]
    q[1] = data[1]
    np.multiply(data[3], 0.5, out=q[2])
    q[3:] = np.dot(_QUINTIC, data.reshape(5, -1)).reshape(3, b, n)
    if so > 1:  # q̇ = dq/dt = (1/h) dq/dθ
        inv_h = 1.0 / hh
        for m in range(1, 6):
            np.multiply(q[m], m * inv_h, out=coef[m - 1, 1])
    if so > 2:  # cubic Hermite: z0 + d0 θ + (3Δ − 2d0 − d1) θ² + (d0 + d1 − 2Δ) θ³
        z0, z1, d0, d1 = y0[2:so], y1[2:so], hh * f0[2:so], hh * f1[2:so]
        delta = z1 - z0
        coef[0, 2:] = z0
        coef[1, 2:] = d0
        coef[2, 2:] = 3 * delta - 2 * d0 - d1
        coef[3, 2:] = d0 + d1 - 2 * delta
    return coef


@dataclass
class DensePieces:
    """The dense output of accepted steps over the grid points they cover.

    Piece j covers the grid indices first[j] … first[j] + count[j] − 1 of item rows[j]; there
    the state is y(t0 + θh) = Σ_m coef[m] θ^m with θ = (t_k − t0)/h.
    """

    rows: Array  # (p,) batch item
    first: Array  # (p,) first grid index
    count: Array  # (p,) grid points
    t0: Array  # (p,) step start [s]
    h: Array  # (p,) step size [s]
    coef: Array  # (6, so, p, n) θ-polynomial coefficients
    dt: float  # grid spacing [s]

    def subset(self, mask: Array) -> DensePieces:
        return DensePieces(
            self.rows[mask],
            self.first[mask],
            self.count[mask],
            self.t0[mask],
            self.h[mask],
            self.coef[:, :, mask],
            self.dt,
        )

    def points(self) -> tuple[Array, Array, Array, Array]:
        """Every covered grid point, grouped by piece: starts (p,), k (P,), t (P,), y (so, P, n)."""
        cnt = self.count
        starts = np.cumsum(cnt) - cnt
        k = np.arange(int(cnt.sum())) - np.repeat(starts - self.first, cnt)
        tk = k * self.dt
        n = self.coef.shape[3]
        theta = (tk - np.repeat(self.t0, cnt)) / np.repeat(self.h, cnt)
        theta = np.repeat(theta, n).reshape(-1, n)  # (P, n)
        c = np.repeat(self.coef, cnt, axis=2)  # (6, so, P, n), each coefficient contiguous
        y = c[5] * theta  # Horner's rule in θ
        for m in (4, 3, 2, 1):
            y += c[m]
            y *= theta
        y += c[0]
        return starts, k, tk, y

    def power_sums(self, degree: int) -> Array:
        """Σ_k θ_k^r over each piece's grid points, r = 0 … degree: (p, degree + 1).

        θ_j = α + β j (j = 0 … count − 1, α = (t_first − t0)/h, β = dt/h), so by the binomial
        theorem Σ_j θ_j^r = Σ_i C(r, i) α^(r−i) β^i Σ_j j^i: a sum of non-negative terms.
        """
        alpha = (self.first * self.dt - self.t0) / self.h
        beta = self.dt / self.h
        binom = _binomials(degree)
        g = (
            np.vander(beta, degree + 1, increasing=True)
            * _faulhaber(self.count.max(), degree)[self.count]
        )
        a = np.vander(alpha, degree + 1, increasing=True)
        sums = np.empty_like(a)
        for r in range(degree + 1):  # Σ_i C(r, i) α^(r−i) · β^i F_i
            sums[:, r] = (a[:, r::-1] * g[:, : r + 1]) @ binom[r, : r + 1]
        return sums


@functools.cache
def _binomials(degree: int) -> Array:
    """C(r, i) for r, i = 0 … degree (zero for i > r)."""
    r = range(degree + 1)
    return np.array([[math.comb(ri, i) for i in r] for ri in r], dtype=float)


_FAULHABER: dict[int, Array] = {}


def _faulhaber(count: int, degree: int) -> Array:
    """Table (≥ count + 1, degree + 1) of Σ_{j < c} j^i, grown on demand and kept."""
    table = _FAULHABER.get(degree)
    if table is None or table.shape[0] <= count:
        size = max(2 * int(count), 64)
        j = np.arange(size, dtype=float)
        powers = np.vander(j, degree + 1, increasing=True)
        table = np.vstack([np.zeros(degree + 1), np.cumsum(powers, axis=0)])
        _FAULHABER[degree] = table
    return table


class DenseBuffer:
    """Dense-output pieces of accepted steps, handed to the system in bulk.

    Observing the continuous extension step by step costs a couple of dozen small numpy calls
    per step; collecting the pieces and handing over many steps at once makes that cost per
    grid point (or per piece) instead of per step.
    """

    def __init__(self, system: System, dt: float, so: int) -> None:
        self.system, self.dt, self.so = system, dt, so
        self.pieces: list[tuple[Array, ...]] = []

    def add(self, rows, first, count, t0, h, ends) -> None:
        """ends: (4, m, b, n) = y, ẏ at the step's start, y, ẏ at its end (m ≥ 2 blocks)."""
        self.pieces.append((rows, first, count, t0, h, ends))

    def flush(self) -> None:
        if not self.pieces:
            return
        if len(self.pieces) == 1:
            cols = list(self.pieces[0])
        else:
            cols = [np.concatenate([p[i] for p in self.pieces]) for i in range(5)]
            cols.append(np.concatenate([p[5] for p in self.pieces], axis=2))
        self.pieces = []
        cols[5] = hermite(self.so, cols[4], *cols[5])
        self.system.observe_dense(DensePieces(*cols, self.dt))
