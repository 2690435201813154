"""The tuning cost of one gain set and its exact gradient in the gains: :func:`cost_gradient`.

Forward sensitivity analysis. With θ = (Kp, Kd, Ki) (3n gains) and the closed loop's state x
(q, q̇ and the error integral z = ∫e dt), the sensitivities S = ∂x/∂θ (3n columns per state
row) obey the variational equation Ṡ = ∂f/∂x · S + ∂f/∂θ, whose Jacobians come from Pinocchio's
analytical derivatives: ``computeRNEADerivatives`` of the controller's model at (q, q̇, a) gives
∂τ/∂q, ∂τ/∂q̇ and M̂ for the computed-torque law τ = M̂(q)(q̈_d + Kp e + Kd ė + Ki z) + n̂(q, q̇)
(e = q_d − q, ė = q̇_d − q̇), and ``computeABADerivatives`` of the plant at (q, q̇, τ − τ_load)
gives ∂q̈/∂q, ∂q̈/∂q̇ and M⁻¹ = ∂q̈/∂τ. The loop is the simulator's (:class:`pdpso.simulate`'s
``ClosedLoop``): plant and model may differ, disturbances and friction act on the plant only,
the actuators saturate at the experiment's torque limit, a continuous PID integrates
conditionally (a clipped joint stops integrating), a sampled controller holds its torque over
each period (computed from the measurement at the period's start, possibly noisy, filtered and
delayed) and integrates by forward Euler.

Discretisation: the state and its sensitivities are integrated together by classic fixed-step
RK4, h = dt / m, m the fewest steps per grid interval with h <= ``max_step``, so every step
ends on the output grid and, under sampled control (a period is a multiple of dt), on every
sampling instant. RK4 applied to the variational equation is the derivative of the RK4 map
itself, so the gradient is that of the discrete cost that is returned, to rounding — what a
quasi-Newton line search needs — and not an approximation of the continuous cost's. The discrete
cost is the experiment's cost with ``integrator="rk4"`` and m substeps: the simulator's own RK4
gives it to about 1e-13.

The default step (``max_step=None``) is dt / ``experiment.solver.substeps`` — dt itself, 1 ms, for a
default experiment — and, for ``"ise"`` under sampled control, at most a quarter of the period
(:data:`ISE_STEPS_PER_PERIOD`). Its cost against the one :func:`pdpso.tune` evaluates (the
experiment's own integrator, adaptive by default), relative, as measured:

- the paper's arm and step task at Table 1's gains: 5.7e-8 (``"rms"``), 1.1e-8 (``"ise"``),
  5.5e-8 (``"rms"``, effort weight 1e-3); against an rtol 1e-10 run 3e-9, 2e-9, 1.8e-8 (most
  of the difference is the adaptive integrator's);
- UR5's default task from 0.02 rad off it, Kp = 400 /s², Kd = 40 /s: 7.5e-9 (``"rms"``),
  1.3e-8 (``"ise"``, effort weight 1e-3) continuous; 2e-12 at 500 Hz (with Ki = 50 /s³);
- UR5's default task at 500 Hz: 3.5e-9 (``"rms"``), 1.2e-6 (``"ise"``; 1.9e-5 at 2 steps a
  period, 7.5e-8 at 8).

Where a fixed step resolves the loop less well the discrete cost errs more (its gradient is
still exact; a smaller ``max_step`` narrows the error, about linearly): saturation under
continuous control (kinks inside steps; the paper's arm at torque_limit 150: 4.5e-6 PD, 1.6e-5
PID, against an rtol 1e-11 run) and Coulomb friction (a tanh over 0.01 rad/s; 2.7e-6 on the
paper's arm with 1 N·m).

Cost: the :class:`~pdpso.tuning.cost.Cost`'s definitions, by its own code: ``"rms"`` (the
paper's RMS error on the grid t_k = k · dt, k = 1 … N, summed over joints) or ``"ise"`` (∫e² dt,
carried as an RK4 state), plus ``effort_weight`` · Σ_j RMS(τ_j) with RMS(τ_j) = sqrt(∫τ_j² dt / T).
``"iae"`` and ``"itae"`` are refused: |e| has a kink wherever the error crosses zero, so their
discrete cost has a kink at every gain set where a stage's error does. The limits are no part of
it: the cost is the unpenalised tracking cost (:class:`~pdpso.tuning.cost.Cost` with
``constraints="off"``), and a gain set's feasibility (position and velocity limits, the
saturated time, the gain and phase margins) is for :func:`pdpso.simulate` and the cost to judge.
A diverged run (a non-finite state, or one beyond ``experiment.solver.bound``) costs inf with NaN
gradients; so does, under continuous control, a gain set whose error dynamics RK4 cannot follow
stably at step h (:func:`pdpso.sim.stability.rk4_instability`: its discrete cost would be the
scheme's, not the loop's).

What the gradient means where the cost is only piecewise smooth:

- Saturation: a clipped torque component has zero derivative in the gains, and a clipped joint
  of a PID does not integrate. The gradient is that of the smooth piece the gains lie on (the
  stages, or sampling instants, at which each component is clipped held fixed); at a kink,
  where a component sits exactly on its limit, it is one of the one-sided derivatives. The
  pieces are narrow: a kink wherever one stage's torque crosses its limit (on the paper's arm
  at torque_limit 150, a relative change of 1e-5 in a gain crosses kinks, 1e-7 does not), each
  a small change of slope. :attr:`CostGradient.saturated` says whether any component was
  clipped.
- Sampled control: the sampling instants are fixed (they do not depend on the gains), so
  zero-order hold, latency, the velocity filter and additive encoder noise make a discrete map
  that is smooth in the gains: sampling itself puts no kinks in the cost.
- RMS: sqrt(Σ_k e_j²) is not differentiable where a joint's error is zero at every grid point
  (and RMS(τ_j) where its torque is zero throughout); there its term's gradient is set to 0, a
  subgradient.

Refused (a :class:`~pdpso.ConfigError` naming the feature): encoder quantisation
(``encoder_resolution``: a rounded position is piecewise constant in the gains, so the cost
jumps); a load that is not a :class:`~pdpso.sim.SineDisturbance` or a :class:`~pdpso.sim.Friction`
(of those exact classes: a callable's derivative in q and q̇ is unknown); a batch of initial
states. :func:`check_supported` refuses the same without running anything (a caller can check
before a search). The experiment's ``integrator``, ``rtol``, ``atol``, ``error_control`` and
``max_step`` are not used (the step is :func:`cost_gradient`'s ``max_step``); its ``substeps``
gives the default.

Pinocchio's derivative algorithms are serial (Pinocchio 4.1 has no thread setting for them, and
only its ``*InParallel`` functions, which this module does not call, open OpenMP regions). One
call takes about 40 µs per RK4 stage: the paper's 5 s step at 1 ms about 0.8 s, UR5's 7.76 s
default task about 1.5 s continuous and 0.6 s at 500 Hz (the held torque needs no RNEA per
stage).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from pdpso.checks import choice, positive, strict_keywords
from pdpso.exceptions import ConfigError, ShapeError
from pdpso.sim.controllers import ComputedTorque
from pdpso.sim.experiment import Experiment
from pdpso.sim.loads import Friction, SineDisturbance
from pdpso.sim.stability import rk4_instability
from pdpso.tuning.cost import Cost

__all__ = ["CostGradient", "check_supported", "cost_gradient"]

Array = np.ndarray

#: the gains a :class:`CostGradient` holds a derivative for, in the order of its columns
GAIN_NAMES = ("kp", "kd", "ki")
#: the criteria whose gradient :func:`cost_gradient` computes
CRITERIA = ("rms", "ise")
#: the default's fewest RK4 steps per sampling period for ``"ise"`` under sampled control: the
#: held torque's ripple makes e² about a quartic within each period, which RK4's quadrature
#: (Simpson's rule) does not integrate exactly (see the module for the errors measured)
ISE_STEPS_PER_PERIOD = 4


@dataclass(frozen=True, eq=False)
class CostGradient:
    """The cost of one gain set's discrete run and its gradient in the gains (arrays read-only).

    Attributes:
        cost: the cost of the run (unpenalised; inf if it diverged).
        kp: ∂cost/∂Kp_j [cost · s²], shape (n,) (NaN if the run diverged).
        kd: ∂cost/∂Kd_j [cost · s], shape (n,).
        ki: ∂cost/∂Ki_j [cost · s³], shape (n,); computed at the given Ki, also at Ki = 0 (PD),
            where it is the derivative from above.
        n_steps: RK4 steps taken (fewer than planned if the run diverged).
        saturated: whether any torque component was clipped at some stage (continuous
            control) or sampling instant (sampled control): the gradient is one-sided there.
    """

    cost: float
    kp: Array
    kd: Array
    ki: Array
    n_steps: int
    saturated: bool

    def vector(self, names: Sequence[str] = ("kp", "kd")) -> Array:
        """The gradient's parts one after another, e.g. [∂/∂Kp_1 … ∂/∂Kp_n, ∂/∂Kd_1 …].

        A gain shared by every joint has the sum over joints as its derivative.

        Args:
            names: which parts, in order, among ``"kp"``, ``"kd"``, ``"ki"``.

        Returns:
            Shape (len(names) · n,).

        Raises:
            ConfigError: a name that is not one of the three, or the same name twice.
        """
        if isinstance(names, str):
            raise ConfigError("names", f"a sequence of names among {GAIN_NAMES}", names)
        names = list(names)
        for name in names:
            choice("names", name, GAIN_NAMES)
        if len(set(names)) != len(names):
            raise ConfigError("names", "each gain once", names)
        return np.concatenate([getattr(self, name) for name in names])


@strict_keywords
def cost_gradient(
    experiment: Experiment,
    kp: Any,
    kd: Any,
    ki: Any = 0.0,
    *,
    criterion: str = "rms",
    effort_weight: float = 0.0,
    max_step: float | None = None,
) -> CostGradient:
    """The tuning cost of one computed-torque gain set on an experiment, and its gradient.

    See the module for the method, the cost, what the gradient means under saturation and what
    is refused.

    Args:
        experiment: the run (its controller model ``arm``, its ``plant``, reference, loads,
            torque limit, control rate, delay and encoder noise); one initial state.
        kp: proportional gain [1/s²], scalar or (n,), finite and >= 0.
        kd: derivative gain [1/s], scalar or (n,), finite and >= 0.
        ki: integral gain [1/s³], scalar or (n,), finite and >= 0; 0 gives PD.
        criterion: ``"rms"`` or ``"ise"``.
        effort_weight: weight of the RMS torque [cost/(N·m)], finite and >= 0.
        max_step: the largest RK4 step [s], > 0; the step is dt / m for the fewest m that
            keeps it at most this. None: dt / ``experiment.solver.substeps``.

    Returns:
        A :class:`CostGradient`.

    Raises:
        ConfigError: a bad argument, or a feature of the experiment whose derivative is not
            known (see the module), naming it.
        ShapeError: a gain that is neither a scalar nor (n,), or a batch of initial states.
    """
    check_supported(experiment, criterion)
    exp = experiment
    n = exp.n
    given = (kp, kd, ki)
    gains = {name: _gain(name, value, n) for name, value in zip(GAIN_NAMES, given, strict=True)}
    cost_fn = Cost(criterion, effort_weight, constraints="off")
    if max_step is None:
        substeps = exp.solver.substeps
        if criterion == "ise" and exp.control_period is not None:
            per_period = round(exp.control_period / exp.dt)
            substeps = max(substeps, -(-ISE_STEPS_PER_PERIOD // per_period))
    else:
        h_max = positive("max_step", max_step)
        substeps = max(1, int(np.ceil(exp.dt / h_max * (1 - 1e-12))))
    loop = _Loop(exp, gains, substeps, cost_fn)
    if loop.period is None and _rk4_unstable(exp, gains, substeps):
        return _diverged(n, 0)
    return loop.run()


def _gain(name: str, value: Any, n: int) -> Array:
    """A gain as a read-only (n,) array: a scalar or (n,), finite, >= 0."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ConfigError(name, f"a number or {n} numbers", value) from e
    if arr.shape not in ((), (n,)):
        raise ShapeError(name, f"a scalar or ({n},)", arr.shape)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ConfigError(name, "finite gains >= 0", value)
    return np.broadcast_to(arr, (n,)).copy()


@strict_keywords
def check_supported(experiment: Experiment, criterion: str = "rms") -> None:
    """Refuse, without running it, what :func:`cost_gradient` cannot differentiate.

    Args:
        experiment: the run (see the module for the features refused).
        criterion: the tuning cost's criterion, ``"rms"`` or ``"ise"``.

    Raises:
        ConfigError: not an Experiment, a criterion other than ``"rms"`` and ``"ise"``,
            encoder quantisation, or a load other than a SineDisturbance or a Friction, naming
            the argument or the experiment's field.
        ShapeError: a batch of initial states, naming ``q0`` or ``v0``.
    """
    if not isinstance(experiment, Experiment):
        raise ConfigError("experiment", "a pdpso.Experiment", type(experiment).__name__)
    if not isinstance(criterion, str) or criterion not in CRITERIA:
        raise ConfigError(
            "criterion",
            "'rms' or 'ise' (|e| in 'iae' and 'itae' has a kink wherever the error crosses zero)",
            criterion,
        )
    exp = experiment
    if exp.sampling.encoder_resolution is not None:
        raise ConfigError(
            "sampling.encoder_resolution",
            "None for a gradient (quantised positions are piecewise constant in the gains, so "
            "the cost jumps)",
            exp.sampling.encoder_resolution,
        )
    for name in ("q0", "v0"):
        value = getattr(exp, name)
        if value is not None and value.ndim == 2:
            raise ShapeError(name, f"one initial state, ({exp.n},)", value.shape)
    for label, load in _loads(exp):
        if type(load) not in (SineDisturbance, Friction):
            raise ConfigError(
                label,
                "pdpso.sim.SineDisturbance or pdpso.sim.Friction loads for a gradient (the "
                "derivative of another load in q and q̇ is unknown)",
                load,
            )


def _rk4_unstable(exp: Experiment, gains: dict[str, Array], substeps: int) -> bool:
    """Whether RK4 at step dt / substeps cannot follow the loop's linearised error dynamics."""
    solver = exp.solver.replace(substeps=substeps)
    at_step = exp if solver == exp.solver else exp.replace(solver=solver)
    controller = ComputedTorque(gains["kp"], gains["kd"], gains["ki"])
    bound = controller.bind(exp.arm, 1, exp.actuator_limit())
    reasons = rk4_instability(at_step, controller, bound)
    return reasons is not None and reasons[0] is not None


def _diverged(n: int, steps: int, saturated: bool = False) -> CostGradient:
    nan = (_frozen(np.full(n, np.nan)) for _ in GAIN_NAMES)
    return CostGradient(np.inf, *nan, steps, saturated)


def _frozen(a: Array) -> Array:
    a.flags.writeable = False
    return a


def _loads(exp: Experiment) -> list[tuple[str, Any]]:
    """The plant's loads, each with the experiment field it comes from."""
    found: list[tuple[str, Any]] = []

    def add(label: str, load: Any) -> None:
        if isinstance(load, list | tuple):
            for part in load:
                add(label, part)
        elif load is not None:
            found.append((label, load))

    add("disturbance", exp.disturbance)
    add("friction", exp.friction)
    add("urdf_friction", exp.plant_friction)
    return found


class _PlantLoad:
    """The plant's loads: a torque table on the stage times (sine disturbances) plus friction
    F = b q̇ + Σ c tanh(q̇ / s), with its slope ∂F/∂q̇ (diagonal); none depends on q."""

    def __init__(self, exp: Experiment, times: Array) -> None:
        n = exp.n
        self.table = np.zeros((times.size, n))
        self.viscous = np.zeros(n)
        coulomb, smoothing = [], []
        for _, load in _loads(exp):
            if type(load) is SineDisturbance:
                zero = np.zeros((times.size, n))
                self.table += load(times, zero, zero)
            else:  # a Friction (check_supported refused anything else)
                self.viscous = self.viscous + load.viscous
                coulomb.append(np.broadcast_to(load.coulomb, (n,)))
                smoothing.append(np.broadcast_to(load.smoothing, (n,)))
        self.coulomb = np.array(coulomb).reshape(-1, n)
        self.smoothing = np.array(smoothing).reshape(-1, n)

    def __call__(self, j: int, v: Array) -> tuple[Array, Array]:
        """The load torque (n,) [N·m] at stage time j and velocities v, and ∂/∂q̇ (n,)."""
        torque = self.table[j] + self.viscous * v
        slope = self.viscous
        if self.coulomb.size:
            th = np.tanh(v / self.smoothing)
            torque = torque + (self.coulomb * th).sum(axis=0)
            slope = slope + (self.coulomb / self.smoothing * (1.0 - th * th)).sum(axis=0)
        return torque, slope


class _Loop:
    """The closed loop of one gain set with its sensitivities, integrated by RK4.

    The integrator's array Y is (S, n, 1 + 3n): block s, joint j; column 0 the state, columns
    1 … 3n its derivatives in (Kp, Kd, Ki). Blocks: 0 q, 1 q̇, then (continuous control) z =
    ∫e dt, then the running integrals of the cost (ISE, effort). Stage times are indexed on the
    half-step grid t = j · h / 2.
    """

    def __init__(
        self, exp: Experiment, gains: dict[str, Array], substeps: int, cost_fn: Cost
    ) -> None:
        n = self.n = exp.n
        self.p = 3 * n
        self.kp, self.kd, self.ki = gains["kp"], gains["kd"], gains["ki"]
        self.cost_fn = cost_fn
        self.m = substeps
        self.h = exp.dt / substeps
        self.n_steps = exp.n_samples * substeps
        self.n_samples, self.t_final = exp.n_samples, float(exp.times[-1])
        self.bound = exp.solver.bound
        self.ctrl_model, self.plant_model = exp.arm.model, exp.true_plant.model
        self.ctrl_data = self.ctrl_model.createData()
        self.plant_data = self.plant_model.createData()
        times = np.arange(2 * self.n_steps + 1) * (self.h / 2)
        self.qd, self.vd, self.ad = (np.ascontiguousarray(r) for r in exp.reference(times))
        self.grid_qd = exp.reference(exp.times)[0]
        load = _PlantLoad(exp, times)
        self.load = load if (load.table.any() or load.viscous.any() or load.coulomb.size) else None
        limit = exp.actuator_limit()
        self.limit = None if limit is None or np.all(np.isinf(limit)) else limit
        self.period = exp.control_period
        self.sampled = self.period is not None
        self.z = None if self.sampled else 2
        # a PD run (every Ki = 0) has no integral state in the simulator, which therefore
        # checks only q and q̇ for divergence; the integral is carried here for ∂/∂Ki
        self.n_checked = 2 if (self.sampled or not np.any(self.ki)) else 3
        first = 2 if self.sampled else 3
        self.ise = first if cost_fn.criterion == "ise" else None
        self.effort = first + (self.ise is not None) if cost_fn.effort_weight > 0 else None
        self.n_blocks = first + (self.ise is not None) + (self.effort is not None)
        self.q0, self.v0 = exp.initial_q, exp.initial_v
        self.saturated = False
        if self.sampled:
            self.ratio = round(self.period / exp.dt) * substeps  # steps per period
            self.delay = exp.sampling.delay
            self.measured = exp.measured
            self.noise = None
            noise = exp.sampling.encoder_noise
            if noise is not None:  # the simulator's sequence, row k at instant k
                instants = round(exp.t_final / self.period) + 1
                rng = np.random.default_rng(exp.sampling.noise_seed)
                self.noise = rng.normal(0.0, noise, (instants + 1, n))
            if self.measured:
                self.alpha = float(np.exp(-2 * np.pi * exp.cutoff * self.period))

    # ------------------------------------------------------------------ the torque law
    def _torque(self, j: int, q, v, z, sq, sv, sz) -> tuple[Array, Array, Array | None, Array]:
        """The torque law at stage time j on the (measured) state q, v, z with sensitivities
        sq, sv, sz (n, 3n): the saturated torque (n,), its derivative (n, 3n) in the gains, the
        mask (n,) of unclipped components (None: none clipped) and the error e (n,)."""
        kp, kd, ki = self.kp, self.kd, self.ki
        e = self.qd[j] - q
        de = self.vd[j] - v
        acc = self.ad[j] + kp * e + kd * de + ki * z
        tau_q, tau_v, mass = pin.computeRNEADerivatives(self.ctrl_model, self.ctrl_data, q, v, acc)
        tau = self.ctrl_data.tau.copy()
        # ∂a/∂q = −diag(Kp) etc., so M̂ ∂a/∂q = −M̂ diag(Kp): M̂'s columns scaled
        dtau = (tau_q - mass * kp) @ sq + (tau_v - mass * kd) @ sv + (mass * ki) @ sz
        n = self.n
        dtau[:, :n] += mass * e  # ∂a/∂Kp = diag(e)
        dtau[:, n : 2 * n] += mass * de
        dtau[:, 2 * n :] += mass * z
        free = None
        if self.limit is not None:
            clipped = np.abs(tau) > self.limit
            if clipped.any():
                self.saturated = True
                tau = np.clip(tau, -self.limit, self.limit)
                dtau[clipped] = 0.0
                free = (~clipped).astype(float)
        return tau, dtau, free, e

    # ------------------------------------------------------------------ right-hand sides
    def _rate(self, j: int, y: Array, tau=None, dtau=None) -> Array:
        """dY/dt at stage time j: continuous control, or the held torque ``tau``, ``dtau``."""
        q, v = y[0, :, 0], y[1, :, 0]
        sq, sv = y[0, :, 1:], y[1, :, 1:]
        out = np.empty_like(y)
        if tau is None:
            z = self.z
            tau, dtau, free, e = self._torque(j, q, v, y[z, :, 0], sq, sv, y[z, :, 1:])
            # conditional integration: a clipped joint's integral stands still
            if free is None:
                out[z, :, 0] = e
                out[z, :, 1:] = -sq
            else:
                out[z, :, 0] = free * e
                out[z, :, 1:] = -free[:, None] * sq
        net, dnet = tau, dtau
        if self.load is not None:
            torque, slope = self.load(j, v)
            net = tau - torque
            dnet = dtau - slope[:, None] * sv
        acc_q, acc_v, inverse = pin.computeABADerivatives(
            self.plant_model, self.plant_data, q, v, net
        )
        out[0] = y[1]
        out[1, :, 0] = self.plant_data.ddq
        out[1, :, 1:] = acc_q @ sq + acc_v @ sv + inverse @ dnet
        if self.ise is not None:
            e = self.qd[j] - q
            out[self.ise, :, 0] = e * e
            out[self.ise, :, 1:] = (-2.0 * e)[:, None] * sq
        if self.effort is not None:
            out[self.effort, :, 0] = tau * tau
            out[self.effort, :, 1:] = (2.0 * tau)[:, None] * dtau
        return out

    # ------------------------------------------------------------------ sampled control
    def _start_sampling(self) -> None:
        n, p = self.n, self.p
        self.k = 0
        self.z_held = np.zeros(n)
        self.sz_held = np.zeros((n, p))
        if self.delay:
            self.pending = np.zeros((self.delay + 1, n))
            self.pending_s = np.zeros((self.delay + 1, n, p))
        if self.measured:
            self.q_m, self.sq_m = np.zeros(n), np.zeros((n, p))
            self.v_m, self.sv_m = np.zeros(n), np.zeros((n, p))

    def _sample(self, j: int, y: Array) -> tuple[Array, Array]:
        """The zero-order hold at a sampling instant (stage time j): the torque to hold and its
        derivative, as the simulator's ``on_breakpoint`` computes it."""
        q, v = y[0, :, 0], y[1, :, 0]
        sq, sv = y[0, :, 1:], y[1, :, 1:]
        k = self.k
        if self.measured:  # noise is additive: it moves no sensitivity
            q_m = q if self.noise is None else q + self.noise[k]
            if k == 0:
                v_m, sv_m = v, sv
            else:
                rate = (q_m - self.q_m) / self.period
                v_m = self.alpha * self.v_m + (1 - self.alpha) * rate
                sv_m = self.alpha * self.sv_m + (1 - self.alpha) * (sq - self.sq_m) / self.period
            self.q_m, self.sq_m, self.v_m, self.sv_m = q_m, sq, v_m, sv_m
            q, sq, v, sv = q_m, sq, v_m, sv_m
        tau, dtau, free, e = self._torque(j, q, v, self.z_held, sq, sv, self.sz_held)
        # forward Euler, conditional: a clipped joint's integral stands still
        if free is not None:
            e, sq = free * e, free[:, None] * sq
        self.z_held = self.z_held + self.period * e
        self.sz_held = self.sz_held - self.period * sq
        if self.delay:
            slots = self.delay + 1
            if k == 0:  # the pipeline starts full of the first torque
                self.pending[:] = tau
                self.pending_s[:] = dtau
            self.pending[k % slots], self.pending_s[k % slots] = tau, dtau
            tau, dtau = self.pending[(k + 1) % slots].copy(), self.pending_s[(k + 1) % slots].copy()
        self.k = k + 1
        return tau, dtau

    # ------------------------------------------------------------------ the run
    def run(self) -> CostGradient:
        n, p, h, m = self.n, self.p, self.h, self.m
        y = np.zeros((self.n_blocks, n, 1 + p))
        y[0, :, 0], y[1, :, 0] = self.q0, self.v0
        sq_sum, sq_grad = np.zeros(n), np.zeros((n, p))
        rms = self.cost_fn.criterion == "rms"
        held: tuple[Array, Array] | tuple[None, None] = (None, None)
        if self.sampled:
            self._start_sampling()
            held = self._sample(0, y)
        with np.errstate(over="ignore", invalid="ignore"):
            for step in range(self.n_steps):
                j = 2 * step
                k1 = self._rate(j, y, *held)
                k2 = self._rate(j + 1, y + (h / 2) * k1, *held)
                k3 = self._rate(j + 1, y + (h / 2) * k2, *held)
                k4 = self._rate(j + 2, y + h * k3, *held)
                y = y + (h / 6) * (k1 + 2 * (k2 + k3) + k4)
                if not np.abs(y[: self.n_checked, :, 0]).max() <= self.bound:
                    return _diverged(n, step + 1, self.saturated)
                done = step + 1
                if rms and done % m == 0:
                    e = self.grid_qd[done // m] - y[0, :, 0]
                    sq_sum += e * e
                    sq_grad -= 2.0 * e[:, None] * y[0, :, 1:]
                if self.sampled and done % self.ratio == 0:
                    held = self._sample(j + 2, y)
        return self._result(y, sq_sum, sq_grad)

    def _result(self, y: Array, sq_sum: Array, sq_grad: Array) -> CostGradient:
        """The cost of the run (by :class:`~pdpso.tuning.cost.Cost`'s own code) and its gradient."""
        fn = self.cost_fn
        integrals = {}
        if self.ise is not None:
            integrals["ise"] = y[self.ise, :, 0][None]
        if self.effort is not None:
            integrals["effort"] = y[self.effort, :, 0][None]
        cost = float(fn.partial(sq_sum[None], integrals, self.n_samples, self.t_final)[0])
        if fn.criterion == "rms":
            grad = _sqrt_grad(sq_sum, sq_grad, self.n_samples)
        else:
            grad = y[self.ise, :, 1:].sum(axis=0)
        if self.effort is not None:
            effort = np.maximum(y[self.effort, :, 0], 0.0)
            grad = grad + fn.effort_weight * _sqrt_grad(effort, y[self.effort, :, 1:], self.t_final)
        if not np.isfinite(cost):
            return _diverged(self.n, self.n_steps, self.saturated)
        n = self.n
        parts = (_frozen(grad[i * n : (i + 1) * n].copy()) for i in range(len(GAIN_NAMES)))
        return CostGradient(cost, *parts, self.n_steps, self.saturated)


def _sqrt_grad(total: Array, grad: Array, scale: float) -> Array:
    """∂/∂θ of Σ_j sqrt(total_j / scale), from ∂total_j/∂θ (n, p); 0 where total_j = 0."""
    root = np.sqrt(total * scale)
    weight = np.divide(0.5, root, out=np.zeros_like(root), where=root > 0)
    return weight @ grad
