"""The tuning cost of one gain set and its exact gradient in the gains: :func:`cost_gradient`.

Forward sensitivities: with θ = (Kp, Kd, Ki) and the closed loop's state x (q, q̇ and the error
integral), S = ∂x/∂θ obeys Ṡ = ∂f/∂x · S + ∂f/∂θ, whose Jacobians come from Pinocchio's
``computeRNEADerivatives`` (the controller's model, for the computed-torque law) and
``computeABADerivatives`` (the plant). The loop is the simulator's: model and plant may differ,
loads act on the plant only, actuators saturate, a sampled controller holds its torque over a
period. State and sensitivities are integrated together by fixed-step RK4 on the output grid
(every step ends on a grid point and a sampling instant), so the gradient is that of the
discrete cost returned — the experiment's cost with ``integrator="rk4"`` — to rounding.

The cost is the unpenalised :class:`~pdpso.tuning.cost.Cost` (``"rms"`` or ``"ise"``, plus the
effort term); feasibility is for the search to judge. ``"iae"``/``"itae"`` (a kink at every
zero crossing), encoder quantisation (a piecewise-constant cost), loads other than
:class:`~pdpso.sim.SineDisturbance` and :class:`~pdpso.sim.Friction`, and a batch of initial
states are refused (:func:`check_supported` says so before a run). Where the cost is only
piecewise smooth (saturation, RMS of a zero error) the gradient is that of the piece the gains
lie on. docs/design.md ("Tuning") gives the measured agreement with :func:`pdpso.tune`'s cost
and the speed.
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
