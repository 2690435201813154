"""Batched closed-loop simulation: controller, plant, reference and loads, many gain sets."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from pdpso import integrators
from pdpso.checks import positive
from pdpso.control import BoundController, Controller
from pdpso.disturbance import as_load
from pdpso.exceptions import ConfigError, ShapeError
from pdpso.metrics import INTEGRALS, Objective
from pdpso.model import Arm
from pdpso.references import Reference, as_reference, initial_state
from pdpso.result import SimResult

Array = np.ndarray
#: integrator names: fixed-step RK4, and the adaptive pairs ("adaptive" is Verner 7(6))
INTEGRATORS = ("rk4", "adaptive", *integrators.TABLEAUS)
_HANKEL = np.add.outer(np.arange(6), np.arange(6))  # m + l


class ClosedLoop:
    """The batched closed loop as an integrator :class:`~pdpso.integrators.System`.

    State blocks: 0 q, 1 q̇, then ∫e dt for continuous PID, then the requested running integrals.
    """

    def __init__(
        self,
        plant: Arm,
        ctrl: BoundController,
        ref: Reference,
        load,
        batch: int,
        n_samples: int,
        dt: float,
        integrals: Sequence[str],
        period: float | None,
        record: bool,
        objective: Objective | None,
        thresholds: Array | None,
        error_control: str = "state",
    ) -> None:
        n = plant.nq
        self.plant, self.ctrl, self.ref, self.load = plant, ctrl, ref, load
        self.B, self.n, self.N, self.dt = batch, n, n_samples, dt
        self.sampled = sampled = period is not None
        self.period = period
        self.pid = ctrl.n_integral > 0
        self.z_block = 2 if (self.pid and not sampled) else None
        first = 2 + (self.z_block is not None)
        self.integral_names = tuple(integrals)
        self.integral_block = {name: first + i for i, name in enumerate(self.integral_names)}
        self.n_blocks = first + len(self.integral_names)
        self.n_state_blocks = first
        self.n_error_blocks = 1 if error_control == "position" else first
        self.record = record
        self.n_observed_blocks = first if record else 1
        self.sq_sum = np.zeros((batch, n))
        self.grid_ref = np.ascontiguousarray(ref(np.arange(n_samples + 1) * dt)[0])  # q_d(t_k)
        self.hold_from = getattr(ref, "hold_from", None)  # q_d is constant after this time [s]
        self.objective, self.thresholds = objective, thresholds
        if sampled:
            self.held = np.zeros((batch, n))
            self.z_discrete = np.zeros((batch, n))
        if record:
            self.series = np.zeros((first, batch, n_samples + 1, n))
            if sampled:  # the held torque of every sampling instant, for the recorded series
                self.tau_samples = np.zeros((batch, round(n_samples * dt / period) + 1, n))

    def rhs(self, t: Array, y: Array, rows: Array, out: Array | None = None) -> Array:
        q, v = y[0], y[1]
        qd, vd, ad = self.ref(t)
        dy = np.empty(y.shape) if out is None else out
        if self.sampled:
            tau = self.held[rows] if rows.size != self.B else self.held
        else:
            z = y[self.z_block] if self.z_block is not None else None
            tau, dz = self.ctrl.torque(rows, q, v, qd, vd, ad, z)
            if self.z_block is not None:
                dy[self.z_block] = dz
        dy[0] = v
        net = tau - self.load(t, q, v) if self.load is not None else tau
        self.plant.aba_into(q, v, net, dy[1])
        if self.integral_names:
            e = qd - q
            for name, blk in self.integral_block.items():
                if name == "ise":
                    dy[blk] = e * e
                elif name == "iae":
                    dy[blk] = np.abs(e)
                elif name == "itae":
                    dy[blk] = t[:, None] * np.abs(e)
                else:  # effort
                    dy[blk] = tau * tau
        return dy

    def on_breakpoint(self, rows: Array, t: Array, y: Array) -> None:
        """Zero-order hold: sample the controller (discrete integral by forward Euler)."""
        q, v = y[0], y[1]
        qd, vd, ad = self.ref(t)
        z = self.z_discrete[rows] if self.pid else None
        tau, dz = self.ctrl.torque(rows, q, v, qd, vd, ad, z)
        self.held[rows] = tau
        if self.pid:
            self.z_discrete[rows] += self.period * dz
        if self.record:
            j = np.minimum(np.rint(t / self.period).astype(np.int64), self.tau_samples.shape[1] - 1)
            self.tau_samples[rows, j] = tau

    def observe_dense(self, pieces: integrators.DensePieces) -> None:
        if not self.record and self.hold_from is not None:
            held = pieces.t0 >= self.hold_from
            if held.all():
                self._held_squares(pieces)
                return
            if held.any():
                self._held_squares(pieces.subset(held))
                pieces = pieces.subset(~held)
        starts, k, t, y = pieces.points()
        self.observe(pieces.rows, pieces.count, starts, k, t, y)

    def _held_squares(self, pieces: integrators.DensePieces) -> None:
        """Σ_k e(t_k)² of pieces where q_d is constant, in closed form from the power sums of θ.

        e(θ) = q_d − q(θ) = Σ_m d_m θ^m (degree 5), so Σ_k e² = Σ_ml d_m d_l Σ_k θ_k^(m+l):
        a per-step cost instead of a per-grid-point one (the step response's whole run).
        """
        d = -pieces.coef[:, 0]  # (6, p, n)
        d[0] += self.grid_ref[-1]
        hankel = pieces.power_sums(10)[:, _HANKEL]  # (p, 6, 6)
        np.add.at(self.sq_sum, pieces.rows, np.einsum("mpn,pml,lpn->pn", d, hankel, d))

    def observe(self, rows, counts, starts, k, t, y) -> None:
        if k[0] != 0:  # the initial state (k = 0) is recorded, but the paper's sums start at k = 1
            e = self.grid_ref.take(k, axis=0)
            e -= y[0]
            e *= e
            np.add.at(self.sq_sum, rows, np.add.reduceat(e, starts, axis=0))
        if self.record:
            self.series[:, np.repeat(rows, counts), k] = y

    def partial_cost(self, rows: Array, y: Array) -> Array:
        """The objective of items ``rows`` over the part simulated so far; y (S, b, n)."""
        integ = {name: y[blk] for name, blk in self.integral_block.items()}
        return self.objective.partial(self.sq_sum[rows], integ, self.N, self.N * self.dt)

    def should_stop(self, rows: Array, y: Array) -> Array:
        if self.thresholds is None or self.objective is None:
            return np.zeros(rows.size, bool)
        return self.partial_cost(rows, y) >= self.thresholds[rows]


def _state(name: str, value, n: int) -> Array:
    arr = np.asarray(value, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] != n:
        raise ShapeError(name, f"shape ({n},) or (B, {n})", arr.shape)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, "finite values", value)
    return arr


def simulate(
    arm: Arm,
    controller: Controller,
    reference: Reference,
    t_final: float,
    q0=None,
    v0=None,
    dt: float = 1e-3,
    integrator: str = "rk4",
    disturbance=None,
    plant: Arm | None = None,
    control_rate: float | None = None,
    *,
    friction=None,
    rtol: float = 1e-6,
    atol: float = 1e-8,
    max_step: float | None = None,
    substeps: int = 1,
    error_control: str = "state",
    record: bool = True,
    integrals: Sequence[str] = (),
    objective: Objective | None = None,
    thresholds=None,
    bound: float = 1e4,
    batch: int | None = None,
) -> SimResult:
    """Simulate the closed loop for one or many gain sets (batch items) at once.

    The controller sees ``arm`` (or its own ``model``); the plant is ``plant`` (default ``arm``)
    and alone feels ``disturbance`` and ``friction``: M q̈ + C q̇ + G = τ − τ_d − F(q̇).

    Args:
        arm: the arm (nominal model, and the plant unless ``plant`` is given).
        controller: e.g. :class:`pdpso.ComputedTorque`; gains of shape (B, n) make a batch.
        reference: desired trajectory (a pdpso reference or a callable t -> (q, q̇, q̈)).
        t_final: simulated time [s], > 0, a multiple of ``dt``.
        q0, v0: initial state [rad], [rad/s], (n,) or (B, n); default the reference's initial
            state (q_d(0), q̇_d(0); for a :class:`Step` its ``initial`` at rest).
        dt: output grid spacing [s] (and the RK4 step), > 0.
        integrator: ``"rk4"`` (fixed step dt / substeps), or an embedded Runge–Kutta pair with a
            step size per item and dense output onto the grid: ``"adaptive"`` = ``"vern7"``
            (Verner's 7(6) pair: the fewest stages for tight tolerances and oscillatory
            responses) or ``"dopri5"`` (Dormand–Prince 5(4), MATLAB's ode45; a larger stability
            region per stage for loose tolerances on heavily damped loops).
        disturbance: torque on the plant d(t, q, v) -> (B, n) [N·m], e.g.
            :class:`pdpso.SineDisturbance`; a list of them is summed.
        plant: the true arm, if different from ``arm`` (model mismatch).
        control_rate: sampling rate of a zero-order-hold controller [Hz]; its period must be a
            multiple of ``dt``. None: continuous control.
        friction: friction on the plant, e.g. :class:`pdpso.Friction` (added to the loads).
        rtol, atol: tolerances of the adaptive integrator.
        max_step: largest adaptive step [s] (default unlimited).
        substeps: RK4 steps per grid interval.
        error_control: what the adaptive step-size control measures: ``"state"`` (positions,
            velocities and the error integral) or ``"position"`` (positions only: about half the
            steps for the same position accuracy; what tracking costs depend on).
        record: keep the time series; False keeps only running sums (for tuning).
        integrals: running integrals to carry as exact extra states ("ise", "iae", "itae",
            "effort" = ∫τ² dt).
        objective: cost used with ``thresholds`` for early stopping (its running integrals are
            added to ``integrals``).
        thresholds: (B,) costs; an item stops once its partial ``objective`` cost reaches its
            threshold (flagged in ``stopped``). Exact: every objective only grows with time.
        bound: |q| [rad] or |q̇| [rad/s] beyond this marks an item diverged (no arm turns
            1e4 rad/s; a lower bound ends an unstable run sooner).
        batch: force a batch size (otherwise from gains or initial states).

    Returns:
        A :class:`SimResult`.
    """
    started = time.perf_counter()
    if not isinstance(arm, Arm):
        raise ConfigError("arm", "a pdpso.Arm", type(arm).__name__)
    if not isinstance(controller, Controller):
        raise ConfigError("controller", "a pdpso controller (e.g. ComputedTorque)", controller)
    if integrator not in INTEGRATORS:
        raise ConfigError("integrator", " or ".join(map(repr, INTEGRATORS)), integrator)
    dt = positive("dt", dt)
    t_final = positive("t_final", t_final)
    n_samples = round(t_final / dt)
    if n_samples < 1 or abs(n_samples * dt - t_final) > 1e-9 * t_final:
        raise ConfigError("t_final", f"a multiple of dt = {dt}", t_final)
    integrals = tuple(integrals) + tuple(
        name for name in (objective.integrals if objective else ()) if name not in integrals
    )
    for name in integrals:
        if name not in INTEGRALS:
            raise ConfigError("integrals", f"names among {', '.join(INTEGRALS)}", name)
    positive("rtol", rtol)
    positive("atol", atol)
    if error_control not in ("state", "position"):
        raise ConfigError("error_control", "'state' or 'position'", error_control)
    if int(substeps) != substeps or substeps < 1:
        raise ConfigError("substeps", "an integer >= 1", substeps)
    plant = arm if plant is None else plant
    if not isinstance(plant, Arm):
        raise ConfigError("plant", "a pdpso.Arm", type(plant).__name__)
    if plant.nq != arm.nq:
        raise ShapeError("plant", f"an arm with nq = {arm.nq}", plant.nq)
    n = arm.nq
    ref = as_reference(reference, n)
    load = as_load([d for d in (disturbance, friction) if d is not None] or None, "disturbance")

    d_q, d_v = initial_state(ref)
    q0 = _state("q0", d_q if q0 is None else q0, n)
    v0 = _state("v0", d_v if v0 is None else v0, n)
    sizes = {controller.batch_size, q0.shape[0] if q0.ndim == 2 else 1}
    sizes |= {v0.shape[0] if v0.ndim == 2 else 1}
    if batch is not None:
        sizes.add(int(batch))
    sizes.discard(1)
    if len(sizes) > 1:
        raise ShapeError("batch", "one batch size across gains, q0, v0 and batch", sorted(sizes))
    B = sizes.pop() if sizes else 1
    if thresholds is not None:
        thresholds = np.broadcast_to(np.asarray(thresholds, dtype=float), (B,)).copy()
    bound_ctrl = controller.bind(arm, B)

    ratio = None
    if control_rate is not None:
        period = 1.0 / positive("control_rate", control_rate)
        ratio = round(period / dt)
        if ratio < 1 or abs(ratio * dt - period) > 1e-9 * period:
            raise ConfigError(
                "control_rate", f"a rate whose period is a multiple of dt = {dt}", control_rate
            )

    system = ClosedLoop(
        plant,
        bound_ctrl,
        ref,
        load,
        B,
        n_samples,
        dt,
        integrals,
        None if ratio is None else ratio * dt,
        record,
        objective,
        thresholds,
        error_control,
    )
    y0 = np.zeros((system.n_blocks, B, n))
    y0[0], y0[1] = q0, v0
    if integrator == "rk4":
        out = integrators.rk4(
            system,
            y0,
            dt,
            n_samples,
            steps_per_sample=int(substeps),
            control_every=ratio and ratio * int(substeps),
            bound=bound,
        )
        if record:
            system.series[:, :, 0] = y0[: system.n_state_blocks]
    else:
        out = integrators.adaptive(
            system,
            y0,
            dt,
            n_samples,
            tableau=integrators.tableau(integrator),
            rtol=rtol,
            atol=atol,
            max_step=max_step or np.inf,
            control_period=ratio and ratio * dt,
            bound=bound,
        )

    t = np.arange(n_samples + 1) * dt
    res = SimResult(
        t=t,
        dt=dt,
        diverged=out.diverged,
        stopped=out.stopped,
        sq_error=system.sq_sum,
        joint_names=arm.joint_names,
        integrals={name: out.y[blk] for name, blk in system.integral_block.items()},
        info={
            "arm": arm.describe(),
            "plant": None if plant is arm else plant.describe(),
            "integrator": integrator,
            "dt": dt,
            "t_final": t_final,
            "rtol": rtol if integrator != "rk4" else None,
            "atol": atol if integrator != "rk4" else None,
            "control_rate": control_rate,
            "batch_size": B,
            "n_rhs": int(out.n_rhs),
            "steps": out.n_steps.tolist() if B <= 64 else int(out.n_steps.sum()),
            "rejected": int(out.n_rejected.sum()),
            "final_time": out.t.tolist() if B <= 64 else None,
        },
    )
    if record:
        _fill_series(res, system, ref, load, t, ratio, out.t)
    res.info["wall_time"] = time.perf_counter() - started
    return res


def _fill_series(
    res: SimResult, system: ClosedLoop, ref, load, t: Array, ratio, ends: Array
) -> None:
    """Recorded states -> q, v, and the torques recomputed on the grid (one batched call)."""
    B, n, T = system.B, system.n, t.size
    series = system.series
    q, v = series[0], series[1]
    qd, vd, ad = ref(t)
    res.q, res.v = q, v
    res.q_des = np.broadcast_to(qd, (B, T, n)).copy()
    res.v_des = np.broadcast_to(vd, (B, T, n)).copy()
    flat = lambda a: np.ascontiguousarray(np.broadcast_to(a, (B, T, n)).reshape(B * T, n))  # noqa: E731
    if ratio is not None:
        idx = np.minimum(np.arange(T) // ratio, system.tau_samples.shape[1] - 1)
        tau = system.tau_samples[:, idx]
    else:
        rows = np.repeat(np.arange(B), T)
        z = flat(series[system.z_block]) if system.z_block is not None else None
        tau, _ = system.ctrl.torque(rows, flat(q), flat(v), flat(qd), flat(vd), flat(ad), z)
        tau = tau.reshape(B, T, n)
    res.tau = tau
    if load is not None:
        tt = np.broadcast_to(t, (B, T)).reshape(-1)
        res.tau_load = np.asarray(load(tt, flat(q), flat(v))).reshape(B, T, n)
    # items that stopped or diverged keep zeros after their end; mark them as NaN
    ended = res.diverged | res.stopped
    if np.any(ended):
        after = (t[None, :] > ends[:, None] + 1e-12) & ended[:, None]  # (B, T)
        for arr in (res.q, res.v, res.tau):
            arr[after] = np.nan
