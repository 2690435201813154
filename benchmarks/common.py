"""Shared pieces of the benchmarks: the paper's step-response setting and the baselines that
pdpso is compared with (a per-item Python RK4 loop over ``pin.rnea``/``pin.aba``, and a
per-item ``scipy.integrate.solve_ivp``), written the way a user would write them by hand."""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

import pdpso

STEP = pdpso.sim.Step([1.0, 1.0])
T_FINAL = 5.0
DT = 1e-3
BOUNDS = {"kp": (1.0, 1000.0), "kd": (1.0, 100.0)}


def random_gains(n_items: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Gain sets drawn uniformly in the paper's bounds, (n_items, 1) each."""
    rng = np.random.default_rng(seed)
    kp = rng.uniform(*BOUNDS["kp"], size=(n_items, 1))
    kd = rng.uniform(*BOUNDS["kd"], size=(n_items, 1))
    return kp, kd


def loop_rk4_rms(model: pin.Model, kp: float, kd: float, t_final=T_FINAL, dt=DT) -> float:
    """One item, computed-torque PD, RK4 at dt, per-call pin.rnea / pin.aba: sum of joint RMS."""
    data = model.createData()
    qd = np.array([1.0, 1.0])
    zero = np.zeros(2)

    def f(q, v):
        tau = pin.rnea(model, data, q, v, kp * (qd - q) - kd * v)
        return v, pin.aba(model, data, q, v, tau)

    q, v = zero.copy(), zero.copy()
    sq = np.zeros(2)
    n = round(t_final / dt)
    for _ in range(n):
        k1q, k1v = f(q, v)
        k2q, k2v = f(q + dt / 2 * k1q, v + dt / 2 * k1v)
        k3q, k3v = f(q + dt / 2 * k2q, v + dt / 2 * k2v)
        k4q, k4v = f(q + dt * k3q, v + dt * k3v)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        v = v + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        sq += (qd - q) ** 2
    return float(np.sqrt(sq / n).sum())


def solve_ivp_rms(model: pin.Model, kp: float, kd: float, t_final=T_FINAL, dt=DT) -> float:
    """One item with scipy's solve_ivp (RK45, rtol 1e-6) and dense output on the grid."""
    data = model.createData()
    qd = np.array([1.0, 1.0])

    def f(_t, y):
        q, v = y[:2], y[2:]
        tau = pin.rnea(model, data, q, v, kp * (qd - q) - kd * v)
        return np.concatenate([v, pin.aba(model, data, q, v, tau)])

    n = round(t_final / dt)
    grid = np.arange(1, n + 1) * dt
    sol = solve_ivp(f, (0.0, t_final), np.zeros(4), t_eval=grid, rtol=1e-6, atol=1e-8)
    e = qd[:, None] - sol.y[:2]
    return float(np.sqrt(np.mean(e**2, axis=1)).sum())


def timed(fn, *args, repeat: int = 1, **kwargs):
    """(best wall time [s], last result) over ``repeat`` runs."""
    best, out = np.inf, None
    for _ in range(repeat):
        start = time.perf_counter()
        out = fn(*args, **kwargs)
        best = min(best, time.perf_counter() - start)
    return best, out
