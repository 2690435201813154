"""Tests of the integrators themselves: the Runge–Kutta pairs' orders, the dense output, the
closed-form grid sums and the divergence bound, each against an independent reference (a scalar
step written out here, scipy's solve_ivp, direct sums over the grid points, a closed-form path)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pdpso
from pdpso import ComputedTorque, simulate
from pdpso.sim import Experiment, Quintic, Solver, Step, integrators
from pdpso.sim.integrators import DensePieces
from pdpso.sim.integrators.dense import hermite
from pdpso.sim.tableaus import DOPRI5, TABLEAUS, VERN7, tableau


def pendulum(_t, y):
    """A damped pendulum: nonlinear, so every order condition matters (not only the linear)."""
    return np.array([y[1], -9.81 * np.sin(y[0]) - 0.7 * y[1] + 0.5 * np.cos(2 * _t)])


def erk_step(tab, f, t, y, h):
    """One step of the pair, written out plainly: (new state, error estimate)."""
    k = []
    for i in range(tab.stages):
        yi = y + h * sum((tab.a[i, j] * k[j] for j in range(i)), np.zeros_like(y))
        k.append(f(t + tab.c[i] * h, yi))
    y_new = y + h * sum(b * ki for b, ki in zip(tab.b, k, strict=True))
    k.append(f(t + h, y_new))
    return y_new, h * sum(e * ki for e, ki in zip(tab.e, k, strict=True))


def exact(t0, y0, t1):
    sol = solve_ivp(pendulum, (t0, t1), y0, method="DOP853", rtol=1e-13, atol=1e-14)
    return sol.y[:, -1]


@pytest.mark.parametrize("tab", [DOPRI5, VERN7], ids=lambda t: t.name)
def test_tableau_is_consistent(tab):
    tab.check()
    assert tab.a[np.triu_indices(tab.stages)].max() == 0  # explicit


@pytest.mark.parametrize("tab", [DOPRI5, VERN7], ids=lambda t: t.name)
def test_pair_has_its_order_on_a_nonlinear_problem(tab):
    """Local error ~ h^(p+1) of the solution, ~ h^(q+1) of the embedded estimate."""
    y0, t0 = np.array([1.2, -0.4]), 0.3
    h = np.array([0.1, 0.05])
    local, estimate = [], []
    for hi in h:
        y1, err = erk_step(tab, pendulum, t0, y0, hi)
        local.append(np.abs(y1 - exact(t0, y0, t0 + hi)).max())
        estimate.append(np.abs(err).max())
    assert local[1] > 1e-13  # truncation, not round-off
    order = np.log2(local[0] / local[1]) - 1
    est_order = np.log2(estimate[0] / estimate[1]) - 1
    assert abs(order - tab.order) < 0.6, order
    assert abs(est_order - tab.error_order) < 0.6, est_order


def test_integrator_names_are_the_pairs():
    assert set(TABLEAUS) == {"vern7", "dopri5"}
    assert integrators.TABLEAUS is TABLEAUS and integrators.tableau is tableau  # re-exported
    from pdpso.sim.solver import INTEGRATORS

    assert set(INTEGRATORS) == {"zoh", "rk4", "adaptive", *TABLEAUS}
    assert tableau("adaptive") is VERN7 and tableau("dopri5") is DOPRI5


def _pieces_of(f, df, ddf, t0, h, dt, first, count, so=2):
    """Dense-output pieces of one step of a known function (q = f, q̇ = df, q̈ = ddf)."""
    ends = []
    for t in (t0, t0 + h):
        y = np.array([[f(t)], [df(t)]])[:, :, None]  # (2, 1, 1): blocks q, q̇; one item, one joint
        dy = np.array([[df(t)], [ddf(t)]])[:, :, None]
        ends += [y, dy]
    coef = hermite(so, np.array([h]), *ends)
    return DensePieces(
        np.array([0]),
        np.array([first]),
        np.array([count]),
        np.array([t0]),
        np.array([h]),
        coef,
        dt,
    )


def test_dense_output_is_quintichermite():
    """Position error ~ h^6 and velocity error ~ h^5 inside a step; exact at both ends."""
    f, df, ddf = np.sin, np.cos, lambda t: -np.sin(t)
    t0, errors = 0.5, []
    for h in (0.4, 0.2):
        dt = h / 8  # the grid t_k = k dt puts 9 points on the step, both ends included
        first = round(t0 / dt)
        _, k, t, y = _pieces_of(f, df, ddf, t0, h, dt, first=first, count=9).points()
        np.testing.assert_array_equal(k, first + np.arange(9))
        assert y[0, 0, 0] == pytest.approx(f(t0), abs=1e-15)
        assert y[0, -1, 0] == pytest.approx(f(t0 + h), abs=1e-15)
        assert y[1, -1, 0] == pytest.approx(df(t0 + h), abs=1e-14)
        errors.append((np.abs(y[0, :, 0] - f(t)).max(), np.abs(y[1, :, 0] - df(t)).max()))
    q_order = np.log2(errors[0][0] / errors[1][0])
    v_order = np.log2(errors[0][1] / errors[1][1])
    assert 5.6 < q_order < 6.4, q_order
    assert 4.6 < v_order < 5.4, v_order


def test_power_sums_equal_direct_sums():
    rng = np.random.default_rng(3)
    dt = 1e-3
    t0 = rng.uniform(0, 1, 40)
    h = rng.uniform(2e-3, 0.2, 40)
    first = np.floor(t0 / dt).astype(int) + 1
    count = np.floor((t0 + h) / dt).astype(int) - first + 1
    pieces = DensePieces(np.arange(40), first, count, t0, h, np.zeros((6, 1, 40, 1)), dt)
    sums = pieces.power_sums(10)
    for j in range(40):
        theta = ((first[j] + np.arange(count[j])) * dt - t0[j]) / h[j]
        assert np.all((theta > 0) & (theta <= 1 + 1e-12))
        np.testing.assert_allclose(sums[j], [np.sum(theta**r) for r in range(11)], rtol=1e-12)


@pytest.mark.parametrize(
    "reference",
    [Step([1.0, 0.5]), Quintic([0.0, 0.0], [1.0, -0.5], duration=0.7, t_start=0.2)],
    ids=["step", "quintic"],
)
@pytest.mark.parametrize("integrator", ["adaptive", "dopri5"])
def test_closed_form_sums_equal_the_pointwise_sums(reference, integrator):
    """Without recording, stretches where q_d is constant are summed in closed form; recording
    evaluates every grid point. Both give the paper's RMS."""
    arm = pdpso.paper_arm()
    kp = np.array([[400.0], [30.0], [900.0]])
    kd = np.array([[40.0], [2.0], [95.0]])
    run = dict(t_final=2.0, dt=1e-3, solver=Solver(integrator=integrator, rtol=1e-7, atol=1e-9))
    run.update(q0=[0.3, -0.2], v0=[0.0, 0.5])  # a real transient for both references
    ctrl = ComputedTorque(kp, kd)
    summed = simulate(Experiment(arm=arm, reference=reference, **run), ctrl, record=False)
    recorded = simulate(Experiment(arm=arm, reference=reference, **run), ctrl, record=True)
    np.testing.assert_allclose(summed.sq_error, recorded.sq_error, rtol=1e-11, atol=1e-300)
    e = recorded.q_des[:, 1:] - recorded.q[:, 1:]
    np.testing.assert_allclose(recorded.sq_error, (e**2).sum(axis=1), rtol=1e-12)


def test_kernels_match_numpy():
    """The compiled stage and step-control arithmetic against the same formulas in numpy."""
    from pdpso.sim import kernels as _kernels

    rng = np.random.default_rng(7)
    k = rng.standard_normal((11, 3, 5, 2))
    y, y_new = rng.standard_normal((2, 3, 5, 2))
    h = rng.uniform(1e-3, 1e-1, 5)
    w = rng.standard_normal(6)
    out = np.empty_like(y)
    _kernels.stage_state(w, k, y, h, out)
    np.testing.assert_allclose(out, y + h[:, None] * np.tensordot(w, k[:6], 1), rtol=1e-13)

    e = rng.standard_normal(11) * 1e-3
    prev = rng.uniform(0.5, 1.0, 5)
    rtol, atol, ki, kp = 1e-3, 1e-6, 0.1, 0.057
    max_step = 0.02
    norm, h_next, new_pow, status, n_failed = _kernels.step_control(
        e, k, y, y_new, h, 2, rtol, atol, prev, ki, kp, 0.59, 0.9, 0.2, 10.0, max_step, 1e-14
    )
    scale = atol + rtol * np.maximum(np.abs(y[:2]), np.abs(y_new[:2]))
    err = h[:, None] * np.tensordot(e, k[:, :2], 1) / scale
    expect = np.sqrt((err**2).mean(axis=(0, 2)))
    np.testing.assert_allclose(norm, expect, rtol=1e-13)
    f = np.clip(0.9 * expect**-ki * prev, 0.2, 10.0)
    f = np.where(expect <= 1, f, np.minimum(f, 1.0))
    np.testing.assert_allclose(h_next, np.minimum(h * f, max_step), rtol=1e-13)
    assert (h * f > max_step).any()  # the cap was exercised
    np.testing.assert_allclose(new_pow, np.maximum(expect**kp, 0.59), rtol=1e-13)
    assert n_failed == 0 and not status.any()


def test_step_control_edge_cases():
    """Zero error grows the step by the maximum; a non-finite stage (in the error estimate, or
    only in the last stage's acceleration, which the estimate does not see) fails the item and
    shrinks its step by the minimum; a rejected step below the floor is an underflow."""
    from pdpso.sim import kernels as _kernels

    k = np.zeros((3, 2, 4, 1))
    k[0, 0, 1, 0] = np.nan  # item 1's attempt went non-finite
    k[2, 1, 2, 0] = np.inf  # item 2's acceleration at the step's end is infinite
    k[:2, 0, 3, 0] = [1e20, -1e20]  # item 3's error is large: rejected ...
    h = np.array([1.0, 1.0, 1.0, 1e-14])  # ... and already at the floor
    y = np.ones((2, 4, 1))
    norm, h_next, _, status, n_failed = _kernels.step_control(
        np.array([1.0, -1.0, 0.0]), k, y, y, h, 1, 1e-6, 1e-9,
        np.ones(4), 0.1, 0.05, 0.5, 0.9, 0.2, 10.0, np.inf, 1e-14,
    )  # fmt: skip
    assert norm[0] == 0.0 and h_next[0] == 10.0
    assert np.isnan(norm[1]) and h_next[1] == 0.2 and status[1] == _kernels.NON_FINITE
    assert np.isnan(norm[2]) and status[2] == _kernels.NON_FINITE
    assert norm[3] > 1 and h_next[3] < 1e-14 and status[3] == _kernels.UNDERFLOW
    assert status[0] == _kernels.OK and n_failed == 3


def test_bound_check_kernel():
    """Beyond means non-finite or |y| > bound in the checked blocks; the bound itself is inside."""
    from pdpso.sim import kernels as _kernels

    y = np.zeros((3, 6, 2))
    y[0, 1, 1] = 2.0  # beyond
    y[1, 2, 0] = -np.inf  # non-finite
    y[0, 3, 0] = np.nan  # non-finite
    y[1, 4, 1] = 1.0  # exactly at the bound: inside
    y[2, 5, 0] = 5.0  # beyond, but in a block that is not checked
    every = np.ones(6, bool)
    bad, count = _kernels.beyond(y, 2, 1.0, every)
    np.testing.assert_array_equal(bad, [0, 1, 1, 1, 0, 0])
    assert count == 3
    bad, count = _kernels.beyond(y, 3, 1.0, every)
    np.testing.assert_array_equal(bad, ~(np.abs(y).max(axis=(0, 2)) <= 1.0))
    assert count == 4
    among = np.array([1, 1, 0, 1, 1, 1], bool)  # item 2 is not asked about (a rejected step)
    bad, count = _kernels.beyond(y, 3, 1.0, among)
    np.testing.assert_array_equal(bad, [0, 1, 0, 1, 0, 1])
    assert count == 3


class Bumps:
    """A toy :class:`~pdpso.sim.integrators.System` whose path is known in closed form.

    Item i follows q(t) = A_i exp(−((t − c_i)/w)²) (one joint): ẏ = (q̇, q̈(t)) does not depend
    on the state, so each item's exact position at any time is at hand. Only q is held to the
    bound (the steep bumps' velocities are far beyond it).
    """

    n_blocks = n_error_blocks = n_observed_blocks = 2
    n_state_blocks = 1

    def __init__(self, height, centre, width):
        self.a, self.c, self.w = np.asarray(height), np.asarray(centre), width
        self.observed_t = [[] for _ in self.a]  # grid times handed to observe, per item

    def q(self, t, rows=slice(None)):
        """Position, velocity and acceleration of items ``rows`` at times t."""
        u = (t - self.c[rows]) / self.w
        g = self.a[rows] * np.exp(-(u**2))
        return g, -2 * u / self.w * g, (4 * u**2 - 2) / self.w**2 * g

    def y0(self):
        q, v, _ = self.q(0.0)
        return np.stack([q, v])[:, :, None]

    def crossing(self, bound, rows):
        """First time |q| of items ``rows`` exceeds ``bound`` (the rising side of the bump)."""
        return self.c[rows] - self.w * np.sqrt(np.log(self.a[rows] / bound))

    def rhs(self, t, y, rows, out=None):
        out = np.empty_like(y) if out is None else out
        out[0] = y[1]
        out[1, :, 0] = self.q(t, rows)[2]
        return out

    def observe(self, rows, counts, starts, k, t, y):
        for row, start, count in zip(rows, starts, counts, strict=True):
            self.observed_t[row].extend(t[start : start + count])

    def observe_dense(self, pieces):
        starts, k, t, y = pieces.points()
        self.observe(pieces.rows, pieces.count, starts, k, t, y)

    def should_stop(self, rows, y):
        return np.zeros(rows.size, bool)

    def on_breakpoint(self, rows, t, y):
        pass


@pytest.mark.parametrize("integrator", ["rk4", "zoh", "vern7", "dopri5"])
def test_every_step_is_checked_against_the_bound(integrator):
    """Item 0 exceeds the bound only briefly mid-run, item 1 only over the last 3 % of the run,
    item 2 peaks below it: the first two are diverged at the step that crossed, the third is not.
    (Item 0's excursion falls between two of the adaptive integrator's 16-step flushes, and item 1
    reaches t_final before the next one: a check at the flushes alone misses both.)"""
    bound, dt, max_step = 1.0, 0.01, 0.02
    system = Bumps(height=[2.0, 1.5, 0.9], centre=[0.3, 1.0, 0.5], width=0.05)
    if integrator == "rk4":
        out = integrators.rk4(system, system.y0(), dt, 100, bound=bound)
        reach = dt
    elif integrator == "zoh":  # one step per period of 2 dt: a grid point inside each step
        out = integrators.zoh(system, system.y0(), dt, 100, period=2 * dt, bound=bound)
        reach = 2 * dt
    else:
        pair = tableau(integrator)
        out = integrators.adaptive(
            system, system.y0(), dt, 100, tableau=pair, max_step=max_step, bound=bound
        )
        reach = max_step
    np.testing.assert_array_equal(out.diverged, [True, True, False])
    crossed = system.crossing(bound, [0, 1])
    assert np.all((out.t[:2] >= crossed) & (out.t[:2] <= crossed + reach)), (out.t, crossed)
    assert np.all(np.abs(out.y[0, :2, 0]) > bound)  # the state reached is the one beyond it
    assert out.t[2] == pytest.approx(1.0)
    for i in (0, 1):  # nothing is observed after the item's end
        assert max(system.observed_t[i]) <= out.t[i] + 1e-12
