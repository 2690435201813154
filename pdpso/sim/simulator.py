"""Batched closed-loop simulation of an :class:`~pdpso.sim.experiment.Experiment`, many gain sets.

``simulate(experiment, controller)`` runs every batch item (gain set and/or initial state) of
one experiment in lockstep: each integrator stage is one batched controller evaluation (an RNEA
of the controller's model for computed torque) and one batched ABA of the plant.

Before a fixed-step RK4 run, :func:`~pdpso.sim.stability.rk4_instability` checks every gain
set's error dynamics against RK4's stability region: an item whose numbers RK4 would get wrong
is flagged diverged with the reason, rather than returned as a plausible, wrong cost.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError, PdpsoWarning, ShapeError
from pdpso.sim import integrators
from pdpso.sim.controllers import BoundController, Controller
from pdpso.sim.costs import EarlyStop, RunningCost
from pdpso.sim.experiment import Experiment, setting_hints
from pdpso.sim.limits import LimitTracker, limits_info
from pdpso.sim.metrics import INTEGRALS
from pdpso.sim.result import SimResult
from pdpso.sim.sizes import check_memory
from pdpso.sim.stability import rk4_instability

Array = np.ndarray


class ClosedLoop:
    """The batched closed loop as an integrator :class:`~pdpso.sim.integrators.System`.

    State blocks: 0 q, 1 q̇, then ∫e dt for continuous PID, then the requested running integrals.
    The squared-error sums and early stopping live in a :class:`~pdpso.sim.costs.RunningCost`.
    """

    def __init__(
        self,
        exp: Experiment,
        ctrl: BoundController,
        batch: int,
        integrals: Sequence[str],
        record: bool,
        early_stop: EarlyStop | None,
    ) -> None:
        n, n_samples, dt = exp.n, exp.n_samples, exp.dt
        self.bar: Any = None  # a progress bar over simulated time, set by simulate(progress=)
        self.plant, self.ctrl, self.ref, self.load = exp.true_plant, ctrl, exp.reference, exp.loads
        self.B, self.n, self.N, self.dt = batch, n, n_samples, dt
        self.period = period = exp.control_period
        self.sampled = sampled = period is not None
        self.pid = ctrl.n_integral > 0
        self.z_block = 2 if (self.pid and not sampled) else None
        first = 2 + (self.z_block is not None)
        self.integral_names = tuple(integrals)
        self.integral_block = {name: first + i for i, name in enumerate(self.integral_names)}
        self.n_blocks = first + len(self.integral_names)
        self.n_state_blocks = first
        self.quadrature = exp.integrator == "zoh" and bool(self.integral_names)
        # "position" leaves out the velocities only: a continuous PID's error integral drives the
        # torque as directly as q does (leaving it out errs badly: docs/design.md, "Simulation")
        position_only = exp.tolerance[1] == "position" and self.z_block is None
        self.n_error_blocks = 1 if position_only else first
        # saturation under continuous control puts kinks in the right-hand side, which the
        # adaptive integrator locates (its ``switching`` protocol); sampled control clips only
        # at the sampling instants, which steps already end on
        self.switching = not sampled and ctrl.limit is not None
        self.record = record
        plant = exp.true_plant
        lower, upper = plant.position_limits
        vmax = plant.velocity_limits
        limit = ctrl.limit
        self.limits = limits_info(lower, upper, vmax, limit)
        # the running limit statistics need velocities on the grid; the run itself does not
        self.tracker = None
        if not record and (
            np.isfinite(np.r_[lower, upper, vmax]).any() or (sampled and limit is not None)
        ):
            self.tracker = LimitTracker(batch, lower, upper, vmax, limit)
        self.n_observed_blocks = first if record else (2 if self.tracker else 1)
        grid_ref = self.ref(exp.times)[0]  # q_d(t_k)
        hold_from = getattr(self.ref, "hold_from", None)  # q_d is constant after this time [s]
        self.cost = RunningCost(grid_ref, hold_from, batch, exp.t_final, early_stop)
        if sampled:
            self.held = np.zeros((batch, n))
            self.z_discrete = np.zeros((batch, n))
            self.samples = np.zeros(batch, np.int64)  # sampling instants each item has passed
            self.delay = exp.sampling.delay
            # q_d, q̇_d, q̈_d at every sampling instant k · period, tabulated once
            instants = np.arange(round(exp.t_final / period) + 2) * period
            self.ref_samples = tuple(np.ascontiguousarray(a) for a in self.ref(instants))
            if self.delay:  # the torques computed, not yet applied (slot k % (delay + 1))
                self.pending = np.zeros((self.delay + 1, batch, n))
            self.resolution = exp.sampling.encoder_resolution
            self.measured = exp.measured
            self.noise = None
            if exp.sampling.encoder_noise is not None:  # one sequence for every item
                instants = round(exp.t_final / period) + 1
                rng = np.random.default_rng(exp.sampling.noise_seed)
                self.noise = rng.normal(0.0, exp.sampling.encoder_noise, (instants + 1, n))
            if self.measured:
                self.alpha = float(np.exp(-2 * np.pi * exp.cutoff * period))
                self.q_measured = np.zeros((batch, n))
                self.v_measured = np.zeros((batch, n))
            self.saturation = sampled and limit is not None
        if record:
            self.series = np.zeros((first, batch, n_samples + 1, n))
            if sampled:  # the held torque of every sampling instant, for the recorded series
                self.tau_samples = np.zeros((batch, round(n_samples * dt / period) + 1, n))

    def rhs(self, t: Array, y: Array, rows: Array, out: Array | None = None) -> Array:
        q, v = y[0], y[1]
        dy = np.empty(y.shape) if out is None else out
        if self.sampled:
            tau = self.held[rows] if rows.size != self.B else self.held
            # held control needs no q_d; under "zoh" the integrals are quadratures of q's
            # dense output (integrands), not stages
            qd = self.ref(t)[0] if self.integral_names and not self.quadrature else None
        else:
            qd, vd, ad = self.ref(t)
            z = y[self.z_block] if self.z_block is not None else None
            tau, dz = self.ctrl.torque(rows, q, v, qd, vd, ad, z)
            if self.z_block is not None:
                dy[self.z_block] = dz
        dy[0] = v
        net = tau - self.load(t, q, v) if self.load is not None else tau
        self.plant.aba_into(q, v, net, dy[1])
        if self.quadrature:
            dy[self.n_state_blocks :] = 0.0
        elif self.integral_names:
            self._integrands(t, q, qd, tau, dy)
        return dy

    def _integrands(self, t: Array, q: Array, qd: Array, tau: Array, out: Array) -> None:
        """The running integrals' integrands into their blocks of ``out``."""
        e = qd - q
        for name, blk in self.integral_block.items():
            if name == "ise":
                out[blk] = e * e
            elif name == "iae":
                out[blk] = np.abs(e)
            elif name == "itae":
                out[blk] = t[:, None] * np.abs(e)
            else:  # effort
                out[blk] = tau * tau

    def integrands(self, t: Array, q: Array, rows: Array) -> Array:
        """The running integrals' integrands (S − n_state_blocks, b, n) at times t (b,) and
        positions q (b, n) of items ``rows`` under their held torques (``"zoh"``'s quadrature)."""
        out = np.empty((self.n_blocks, t.size, self.n))
        self._integrands(t, q, self.ref(t)[0], self.held[rows], out)
        return out[self.n_state_blocks :]

    @property
    def margin(self) -> Array:
        """Saturation's switching functions |τ| − limit of the last rhs call, (b, n)."""
        return self.ctrl.margin

    def on_breakpoint(self, rows: Array, t: Array, y: Array) -> None:
        """Zero-order hold: sample the controller (discrete integral by forward Euler).

        With an encoder, the controller sees noisy (``encoder_noise``: q + n_k), quantised
        positions and a low-pass filtered finite difference of them (the filter starts at the
        true initial velocity); with a delay of d samples, the torque computed now is applied
        d periods later (the torque computed at t = 0 is applied until then, as if the
        controller had been running before).
        """
        q, v = y[0], y[1]
        k = self.samples[rows]
        if self.measured:
            q_m = q if self.noise is None else q + self.noise.take(k, axis=0)
            if self.resolution is not None:
                q_m = np.round(q_m / self.resolution) * self.resolution
            first = k == 0
            previous = np.where(first[:, None], q_m, self.q_measured[rows])
            rate = (q_m - previous) / self.period
            v_m = np.where(first[:, None], v, self.alpha * self.v_measured[rows])
            v_m += np.where(first[:, None], 0.0, (1 - self.alpha) * rate)
            self.q_measured[rows], self.v_measured[rows] = q_m, v_m
            q, v = q_m, v_m
        qd, vd, ad = (a.take(k, axis=0) for a in self.ref_samples)
        z = self.z_discrete[rows] if self.pid else None
        tau, dz = self.ctrl.torque(rows, q, v, qd, vd, ad, z)
        if self.delay:
            slots = self.delay + 1
            if (k == 0).any():  # fill the pipeline with the first torque
                start = rows[k == 0]
                self.pending[:, start] = tau[k == 0]
            self.pending[k % slots, rows] = tau
            tau = self.pending[(k + 1) % slots, rows]
        self.held[rows] = tau
        self.samples[rows] = k + 1
        if self.pid:
            self.z_discrete[rows] += self.period * dz
        if self.tracker is not None:
            self.tracker.add_sample(rows, tau)
        if self.record:
            j = np.minimum(np.rint(t / self.period).astype(np.int64), self.tau_samples.shape[1] - 1)
            self.tau_samples[rows, j] = tau

    def observe_dense(self, pieces: integrators.DensePieces) -> None:
        if self.bar is not None:
            self.advance(float((pieces.t0 + pieces.h).min()))
        hold_from = self.cost.hold_from
        if not self.record and hold_from is not None and self.tracker is None:
            held = pieces.t0 >= hold_from
            if held.all():
                self.cost.add_held(pieces)
                return
            if held.any():
                self.cost.add_held(pieces.subset(held))
                pieces = pieces.subset(~held)
        starts, k, t, y = pieces.points()
        self.observe(pieces.rows, pieces.count, starts, k, t, y)

    def advance(self, t: float) -> None:
        """Move the progress bar to simulated time ``t`` [s] (the slowest item's)."""
        self.bar.update(max(0.0, min(t, self.bar.total) - self.bar.n))

    def observe(self, rows, counts, starts, k, t, y) -> None:
        if self.bar is not None and t.size:
            self.advance(float(t.min()))
        self.cost.add_points(rows, starts, k, y[0])
        if self.tracker is not None:
            self.tracker.add_points(rows, starts, y[0], y[1])
        if self.record:
            self.series[:, np.repeat(rows, counts), k] = y

    def should_stop(self, rows: Array, y: Array) -> Array:
        if self.cost.early_stop is None:
            return np.zeros(rows.size, bool)
        integ = {name: y[blk] for name, blk in self.integral_block.items()}
        return self.cost.should_stop(rows, integ)


#: seconds a simulation runs before its progress bar shows (``simulate(progress=True)``)
PROGRESS_DELAY = 2.0


def _progress_bar(t_final: float, what: str) -> Any:
    """A tqdm bar over simulated time [s] that shows only once :data:`PROGRESS_DELAY` has
    passed (tqdm's notebook bar under Jupyter)."""
    from tqdm.auto import tqdm

    return tqdm(
        total=t_final,
        desc=what,
        unit="s",
        delay=PROGRESS_DELAY,
        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3g}/{total:.3g} s simulated "
        "[{elapsed}<{remaining}]",
    )


@strict_keywords(hints=setting_hints())
def simulate(
    experiment: Experiment,
    controller: Controller,
    *,
    record: bool = True,
    integrals: Sequence[str] = (),
    early_stop: EarlyStop | None = None,
    batch: int | None = None,
    progress: bool = False,
) -> SimResult:
    """Simulate the closed loop of an experiment for one or many gain sets (batch items) at once.

    The controller sees ``experiment.arm`` (or its own ``model``); the plant is
    ``experiment.plant`` (default the arm) and alone feels the disturbance and the friction:
    M q̈ + C q̇ + G = τ − τ_d − F(q̇). The actuators saturate at ``experiment.torque_limit`` on
    top of any limit of the controller's own. A variant of the experiment is
    ``experiment.replace(...)``.

    Args:
        experiment: the run's settings.
        controller: e.g. :class:`pdpso.ComputedTorque`; gains of shape (B, n) make a batch.
        record: keep the time series; False keeps only running sums (for tuning).
        integrals: running integrals to carry as exact extra states (``"ise"``, ``"iae"``,
            ``"itae"``, ``"effort"`` = ∫τ² dt).
        early_stop: stop items whose partial cost reaches their threshold (flagged in
            ``stopped``); its cost's running integrals are added to ``integrals``. Exact: the
            cost only grows with time.
        batch: force a batch size (otherwise from the gains and the initial states).
        progress: show a progress bar over simulated time on stderr once the run has taken
            :data:`PROGRESS_DELAY` seconds (a shorter run shows none).

    With ``solver.integrator="rk4"`` and continuous control, a gain set whose error dynamics
    put h·λ outside RK4's stability region (h = dt / substeps) is not integrated: it is flagged
    diverged at t = 0 with the reason (see :func:`~pdpso.sim.stability.rk4_instability`). Every
    diverged item's ``SimResult.divergence_reason`` says what happened and when (a non-finite
    acceleration, a state beyond ``solver.bound``, a collapsed step size, RK4 instability).

    Under sampled control the default integrator is ``"zoh"`` (``steps_per_period`` RK4 steps
    per control period); unless ``solver.steps_per_period`` is given, the first run of an
    experiment in a process checks its accuracy by step doubling on one item
    (``info["zoh_error"]``, see :func:`_zoh_error`) and warns (a :class:`PdpsoWarning`) when the
    cost's relative error could exceed :data:`CHECK_RTOL`.

    Returns:
        A :class:`SimResult`; its ``info`` records the experiment (``info["experiment"]``) and the
        solver settings used (``info["solver"]``).

    Raises:
        ConfigError: ``experiment`` is not an Experiment, or a bad option.
        MemoryCapError: the run's arrays (the grid, the batch's states and delay buffers, the
            recorded series) would exceed the memory cap (:mod:`pdpso.memory`); it names the
            setting (``batch``, ``record``, ``dt``, ``t_final``, ``sampling.delay``) and the
            memory needed, before anything is allocated.
        UnknownOptionError: an unknown keyword.
    """
    started = time.perf_counter()
    if not isinstance(experiment, Experiment):
        raise ConfigError("experiment", "a pdpso.Experiment", type(experiment).__name__)
    exp = experiment
    if not isinstance(controller, Controller):
        raise ConfigError("controller", "a pdpso controller (e.g. ComputedTorque)", controller)
    extra = () if early_stop is None else early_stop.cost.integrals
    integrals = tuple(integrals) + tuple(name for name in extra if name not in integrals)
    for name in integrals:
        if name not in INTEGRALS:
            raise ConfigError("integrals", f"names among {', '.join(INTEGRALS)}", name)
    n = exp.n
    q0, v0 = exp.initial_q, exp.initial_v
    sizes = {controller.batch_size, exp.state_batch}
    if batch is not None:
        sizes.add(int(batch))
    sizes.discard(1)
    if len(sizes) > 1:
        raise ShapeError("batch", "one batch size across gains, q0, v0 and batch", sorted(sizes))
    B = sizes.pop() if sizes else 1
    if early_stop is not None:
        thresholds = np.broadcast_to(np.asarray(early_stop.thresholds, dtype=float), (B,))
        early_stop = EarlyStop(early_stop.cost, thresholds.copy())
    check_memory(exp, B, record=record, n_integrals=len(integrals))
    bound_ctrl = controller.bind(exp.arm, B, exp.actuator_limit())
    system = ClosedLoop(exp, bound_ctrl, B, integrals, record, early_stop)
    if progress:
        system.bar = _progress_bar(exp.times[-1], "simulate")
    y0 = np.zeros((system.n_blocks, B, n))
    y0[0], y0[1] = q0, v0
    ratio = None if exp.control_period is None else round(exp.control_period / exp.dt)
    try:
        if exp.integrator == "zoh":
            out = integrators.zoh(
                system,
                y0,
                exp.dt,
                exp.n_samples,
                period=exp.control_period,
                steps_per_period=exp.steps_per_period,
                bound=exp.solver.bound,
            )
        elif exp.integrator == "rk4":
            unstable = None if ratio is not None else rk4_instability(exp, controller, bound_ctrl)
            out = integrators.rk4(
                system,
                y0,
                exp.dt,
                exp.n_samples,
                steps_per_sample=exp.solver.substeps,
                control_every=ratio and ratio * exp.solver.substeps,
                bound=exp.solver.bound,
                skip=unstable if unstable is not None and any(unstable) else None,
            )
            if record:
                system.series[:, :, 0] = y0[: system.n_state_blocks]
        else:
            out = integrators.adaptive(
                system,
                y0,
                exp.dt,
                exp.n_samples,
                tableau=integrators.tableau(exp.integrator),
                rtol=exp.tolerance[0],
                atol=exp.solver.atol,
                max_step=np.inf if exp.solver.max_step is None else exp.solver.max_step,
                control_period=exp.control_period,
                bound=exp.solver.bound,
            )
        if system.bar is not None:
            system.advance(system.bar.total)
    finally:
        if system.bar is not None:
            system.bar.close()

    t = exp.times
    res = SimResult(
        t=t,
        dt=exp.dt,
        diverged=out.diverged,
        stopped=out.stopped,
        divergence_reason=out.reason,
        sq_error=system.cost.sq_sum,
        limit_stats=_limit_stats(system),
        joint_names=exp.arm.joint_names,
        integrals={name: out.y[blk] for name, blk in system.integral_block.items()},
        info={
            "arm": exp.arm.describe(),
            "plant": None if exp.plant is None else exp.plant.describe(),
            "experiment": exp.to_dict(),
            "solver": exp.solver_used(),
            "limits": system.limits,
            "units": [u.position for u in exp.true_plant.joint_units],
            "controller": controller.to_dict() if bound_ctrl.kp.shape[0] <= 64 else None,
            "batch_size": B,
            "n_rhs": int(out.n_rhs),
            "steps": out.n_steps.tolist() if B <= 64 else int(out.n_steps.sum()),
            "rejected": int(out.n_rejected.sum()),
            "final_time": out.t.tolist() if B <= 64 else None,
        },
    )
    if record:
        _fill_series(res, system, t, ratio, out.t)
    if exp.integrator == "zoh" and exp.solver.steps_per_period is None:
        res.info["zoh_error"] = _zoh_error(exp, controller, res, integrals)
    res.info["wall_time"] = time.perf_counter() - started
    return res


#: the relative cost error beyond which the ``"zoh"`` integrator's accuracy check warns
CHECK_RTOL = 1e-5
#: the check's estimates so far, by experiment (its to_dict's JSON) and steps per period
_CHECKED: dict[str, float] = {}


def _zoh_error(exp: Experiment, controller: Controller, res: SimResult, integrals) -> float | None:
    """Step-doubling estimate of the ``"zoh"`` integrator's relative cost error, once per
    experiment in a process; warns beyond :data:`CHECK_RTOL`.

    The first item that ran to t_final (neither diverged nor stopped) is run again with twice
    the steps per period, 2k; RK4's error in a cost J (Σ e² over the grid, and every running
    integral, summed over joints) is then about |J_k − J_2k| · 16/15, taken relative to J_2k
    (the largest over the costs). None when no item ran to t_final (the next run checks).
    """
    steps = exp.steps_per_period
    key = json.dumps([res.info["experiment"], steps], sort_keys=True)
    if key in _CHECKED:
        return _CHECKED[key]
    whole = np.flatnonzero(~(res.diverged | res.stopped))
    if whole.size == 0:
        return None
    i, B, n = whole[0], res.batch_size, exp.n
    item = lambda a: np.broadcast_to(a, (B, n))[i]  # noqa: E731
    ctrl = controller.with_gains(item(controller.kp), item(controller.kd), item(controller.ki))
    fine = exp.replace(
        q0=item(exp.initial_q),
        v0=item(exp.initial_v),
        check_limits="off",
        solver=exp.solver.replace(integrator="zoh", steps_per_period=2 * steps),
    )
    run = simulate(fine, ctrl, record=False, integrals=integrals)
    costs = lambda r, j: [r.sq_error[j].sum()] + [v[j].sum() for v in r.integrals.values()]  # noqa: E731
    coarse, accurate = np.array(costs(res, i)), np.array(costs(run, 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(coarse - accurate) * (16 / 15) / np.abs(accurate)
    error = _CHECKED[key] = float(np.nan_to_num(rel, nan=0.0, posinf=0.0).max())
    if error > CHECK_RTOL:
        warnings.warn(
            PdpsoWarning(
                f"solver: the 'zoh' integrator's cost error is about {error:.2g} relative "
                f"(> {CHECK_RTOL:g}), estimated from {steps} and {2 * steps} steps per period; "
                f"set solver.steps_per_period (e.g. {2 * steps}) or solver.integrator = "
                "'adaptive'"
            ),
            stacklevel=4,
        )
    return error


def _limit_stats(system: ClosedLoop) -> dict[str, Array]:
    """The tracker's statistics as :attr:`SimResult.limit_stats` (empty without a tracker)."""
    tr = system.tracker
    if tr is None:
        return {}
    sampled = system.sampled and system.saturation
    with np.errstate(invalid="ignore", divide="ignore"):
        saturated = tr.saturated_periods / tr.periods[:, None] if sampled else None
    nan = np.full_like(tr.peak_v, np.nan)
    return {
        "peak_v": tr.peak_v,
        "excursion": tr.excursion,
        "peak_tau": tr.peak_tau if system.sampled else nan,
        "saturated": np.nan_to_num(saturated, nan=0.0) if sampled else nan,
    }


def _fill_series(res: SimResult, system: ClosedLoop, t: Array, ratio, ends: Array) -> None:
    """Recorded states -> q, v, and the torques recomputed on the grid (one batched call)."""
    B, n, T = system.B, system.n, t.size
    ref, load = system.ref, system.load
    series = system.series
    q, v = series[0], series[1]
    qd, vd, ad = ref(t)
    res.q, res.v = q, v
    res.q_des = np.broadcast_to(qd, (B, T, n)).copy()
    res.v_des = np.broadcast_to(vd, (B, T, n)).copy()
    flat = lambda a: np.ascontiguousarray(np.broadcast_to(a, (B, T, n)).reshape(B * T, n))  # noqa: E731
    if ratio is not None:
        # each grid time shows the torque held from the last sampling instant at or before it;
        # at t_final that is the torque held over the last period (a sample taken at t_final
        # would act only after the run)
        before_end = math.ceil((T - 1) / ratio - 1e-9)  # the sampling instants before t_final
        last = np.clip(system.samples - 1, 0, before_end - 1)[:, None]
        idx = np.minimum(np.arange(T)[None, :] // ratio, last)
        tau = np.take_along_axis(system.tau_samples, idx[:, :, None], axis=1)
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
