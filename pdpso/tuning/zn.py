"""Ziegler–Nichols tuning: the classic ultimate-gain experiment, run in simulation.

:func:`ziegler_nichols` runs the classic closed-loop experiment on each joint of an arm, in
simulation: the other joints locked, P-only control of a small step, Kp raised until the
oscillation neither decays nor grows (the ultimate gain Ku, period Tu), then the classic table.

The experiment only has an answer when the loop has an ultimate gain. A computed-torque P loop
with an exact model is ë + Kp e = 0 and a frictionless joint under continuous P control is
J θ̈ + Kp θ = Kp r: both oscillate at every gain. A damped joint under continuous P control is
stable at every gain, and an undamped joint under sampled control is unstable at every gain.
Damping the controller does not cancel (friction) *and* a delay (sampled control) give a Ku;
otherwise :class:`~pdpso.exceptions.ZieglerNicholsError` says which case was observed. The table
and the result live in :mod:`pdpso.tuning.zn_table`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pdpso.checks import choice, integer, positive, strict_keywords
from pdpso.exceptions import ConfigError, UnknownNameError, ZieglerNicholsError
from pdpso.sim.controllers import ComputedTorque, IndependentPID
from pdpso.sim.experiment import Experiment
from pdpso.sim.loads import Friction
from pdpso.sim.references import Step
from pdpso.sim.sampling import Sampling
from pdpso.sim.simulator import simulate
from pdpso.sim.solver import Solver
from pdpso.tuning.zn_table import LAWS, RULES, GainSweep, ZieglerNicholsResult

Array = np.ndarray

# |ln(A_late / A_early)| below this counts as a sustained oscillation (5 % amplitude change).
_SUSTAINED = 0.05
# A window must hold at least this many sign changes of q − centre (more than one period).
_MIN_CROSSINGS = 3
# Torque limit of the sweeps, in units of the largest initial P torque Kp·step.
_SATURATION = 1e3
# RK4 steps are kept below this fraction of the fastest time constant of the 1-DOF loop.
_STEP_FRACTION = 0.3


@strict_keywords
def ziegler_nichols(
    experiment: Experiment,
    *,
    law: str = "independent_pid",
    rule: str = "pid",
    step: float = 0.05,
    kp_range: tuple[float, float] = (1e-1, 1e5),
    joints: Sequence[str] | str | None = None,
    n_gains: int = 24,
    refinements: int = 2,
) -> ZieglerNicholsResult:
    """Run the Ziegler–Nichols ultimate-gain experiment on each joint of an experiment's arm.

    From ``experiment`` it takes the arm (the controller's model), the plant, the friction, the
    sampling rate, the horizon ``t_final`` of each response, the grid ``dt`` and the operating
    point (its initial positions, at which the other joints are locked); its reference,
    disturbance, torque limit and solver are not used, since the experiment is a P-only step
    response of its own, integrated by RK4 (smaller steps than ``dt`` where the loop is fast).

    For each joint the other joints are locked at the operating point (a 1-DOF loop), and P-only
    control (Kd = Ki = 0) of a step of ``step`` rad is simulated for ``n_gains`` Kp values
    log-spaced over ``kp_range`` in one batched call. Each response is judged by its oscillation
    envelope (half the peak-to-peak of q in [0.2, 0.6]·t_final against [0.6, 1]·t_final):
    decaying, sustained, growing (divergence, or hitting a torque limit set 1000× above the
    step's initial P torque, counts as growing), or unresolved (less than about one period per
    window). The lowest growing gain above a decaying one brackets Ku; the bracket
    is refined ``refinements`` times by further batched sweeps, Ku is where the envelope growth
    rate crosses zero (interpolated in log Kp) and Tu is the period measured from zero
    crossings there. Then the classic table (:meth:`ZieglerNicholsResult.from_ultimate`).

    Args:
        experiment: the experiment (sampled control is the delay that gives a damped joint an
            ultimate gain: ``sampling=Sampling(rate=...)``).
        law: ``"independent_pid"``: :class:`IndependentPID`, τ = Kp e; gains in N·m/rad etc.
            ``"computed_torque"``: :class:`ComputedTorque`, τ = M̂(q)(Kp e) + Ĉ q̇ + Ĝ; gains
            in 1/s², 1/s, 1/s³.
        rule: ``"pid"``, ``"pd"``, ``"pi"`` or ``"p"``.
        step: size of the step [rad], > 0 (small: the experiment is about the linearised loop).
        kp_range: (low, high) bounds of the Kp sweep, 0 < low < high, in the law's units.
        joints: names of the joints to tune (a subset of the arm's joints); default all.
        n_gains: gains per batched sweep, >= 4.
        refinements: sweeps inside the bracket after the first one, >= 0.

    Returns:
        A :class:`ZieglerNicholsResult` over ``joints``.

    Raises:
        ZieglerNicholsError: a joint has no ultimate gain in ``kp_range`` (every gain oscillated,
            every gain decayed, or none decayed); the message says which, why, and what would
            make the experiment meaningful.
        ConfigError: an option is invalid, or ``experiment`` is not an Experiment.
        UnknownNameError: a joint in ``joints`` does not exist.
    """
    if not isinstance(experiment, Experiment):
        raise ConfigError("experiment", "a pdpso.Experiment", type(experiment).__name__)
    exp = experiment
    law = choice("law", law, LAWS)
    rule = choice("rule", rule, tuple(RULES))
    arm, names, n = exp.arm, exp.arm.joint_names, exp.n
    q_op_arr = exp.initial_q
    if q_op_arr.shape != (n,):
        raise ConfigError("q0", f"one operating point of {n} joint positions [rad]", q_op_arr)
    step = positive("step", step)
    kp_lo, kp_hi = _kp_range(kp_range)
    if exp.n_samples < 100:
        raise ConfigError("t_final", f"at least 100 steps of dt = {exp.dt} s", exp.t_final)
    n_gains = integer("n_gains", n_gains, 4)
    refinements = integer("refinements", refinements, 0)
    tuned = _joint_list(joints, names)

    setting = _Setting(law, exp.rate, step, exp.t_final, exp.dt, n_gains, (kp_lo, kp_hi))
    ku, tu, sweeps = [], [], []
    for name in tuned:
        j = names.index(name)
        others = {other: float(q_op_arr[k]) for k, other in enumerate(names) if k != j}
        sub_arm = arm.with_locked(others) if others else arm
        sub_plant = (exp.plant.with_locked(others) if others else exp.plant) if exp.plant else None
        one = Experiment(
            arm=sub_arm,
            plant=sub_plant,
            friction=_friction_of(exp.friction, j, n),
            t_final=exp.t_final,
            dt=exp.dt,
            sampling=Sampling(rate=exp.rate),
            solver=Solver(integrator="rk4", bound=np.inf),
        )
        k_u, t_u, sweep = _ultimate(setting, name, one, float(q_op_arr[j]), refinements)
        ku.append(k_u)
        tu.append(t_u)
        sweeps.append(sweep)
    result = ZieglerNicholsResult.from_ultimate(
        ku, tu, rule=rule, law=law, joints=tuned, control_rate=exp.rate
    )
    return dataclasses.replace(result, sweeps=tuple(sweeps))


@dataclass(frozen=True)
class _Setting:
    law: str
    control_rate: float | None
    step: float
    t_final: float
    dt: float
    n_gains: int
    kp_range: tuple[float, float]


def _kp_range(kp_range) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in kp_range)
    except (TypeError, ValueError) as e:
        raise ConfigError("kp_range", "a pair (low, high) with 0 < low < high", kp_range) from e
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ConfigError("kp_range", "a pair (low, high) with 0 < low < high", kp_range)
    return lo, hi


def _joint_list(joints, names: list[str]) -> tuple[str, ...]:
    if joints is None:
        return tuple(names)
    chosen = (joints,) if isinstance(joints, str) else tuple(joints)
    if not chosen:
        raise ConfigError("joints", "at least one joint name", joints)
    for name in chosen:
        if name not in names:
            raise UnknownNameError("joint", name, names)
    if len(set(chosen)) != len(chosen):
        raise ConfigError("joints", "distinct joint names", joints)
    return chosen


def _friction_of(friction: Friction | None, j: int, n: int) -> Friction | None:
    """The friction of joint ``j`` alone, for the 1-DOF loop."""
    if friction is None:
        return None
    picked = []
    for label, coeffs in (("viscous", friction.viscous), ("coulomb", friction.coulomb)):
        if coeffs.size not in (1, n):
            raise ConfigError(f"friction.{label}", f"a scalar or {n} coefficients", coeffs.size)
        picked.append(float(coeffs[j if coeffs.size == n else 0]))
    return Friction(viscous=picked[0], coulomb=picked[1], smoothing=friction.smoothing)


def _ultimate(
    s: _Setting, joint: str, exp: Experiment, q_j: float, refinements: int
) -> tuple[float, float, GainSweep]:
    """Ku and Tu of one 1-DOF loop (``exp``: its arm, plant and friction), and every gain tried."""
    friction = exp.friction
    j_model = float(exp.arm.mass_matrix(np.array([q_j]))[0, 0])
    j_plant = float(exp.true_plant.mass_matrix(np.array([q_j]))[0, 0])
    viscous = 0.0 if friction is None else float(friction.viscous[0])
    gravity = abs(float(exp.true_plant.gravity(np.array([q_j]))[0]))
    step_exp = exp.replace(reference=Step(final=[q_j + s.step], initial=[q_j]))

    def run(kp: Array) -> GainSweep:
        # The fastest rate of the 1-DOF loop: its natural frequency under continuous control
        # (a ZOH holds the torque, so inside a period only the plant's own damping acts).
        stiffness = kp.max() * (j_model if s.law == "computed_torque" else 1.0)
        rate = viscous / j_plant
        if s.control_rate is None:
            rate = max(rate, math.sqrt(stiffness / j_plant))
        substeps = max(1, math.ceil(rate * s.dt / _STEP_FRACTION))
        # A torque limit far above anything the step needs: an unstable run saturates (and is
        # then certainly growing) instead of overflowing, so every run lasts the full t_final.
        limit = _SATURATION * stiffness * s.step + 10.0 * gravity + 1.0
        gains = kp[:, None]
        ctrl = (
            IndependentPID(kp=gains, kd=0.0, torque_limit=limit)
            if s.law == "independent_pid"
            else ComputedTorque(kp=gains, kd=0.0, torque_limit=limit)
        )
        res = simulate(step_exp.replace(solver=step_exp.solver.replace(substeps=substeps)), ctrl)
        tau = np.abs(res.tau[:, :, 0])
        saturated = np.where(np.isfinite(tau), tau, 0.0).max(axis=1) >= limit * (1 - 1e-9)
        return _judge(joint, kp, res.t, res.q[:, :, 0], res.diverged | saturated, s.step)

    sweep = run(np.geomspace(*s.kp_range, s.n_gains))
    bracket = _bracket(sweep)
    if bracket is None:
        raise _no_ultimate_gain(s, joint, sweep, friction, j_plant)
    lo, hi = _sign_change(sweep, *bracket)
    for _ in range(refinements):
        kp_lo, kp_hi = float(sweep.kp[lo]), float(sweep.kp[hi])
        sweep = _merge(sweep, run(np.geomspace(kp_lo, kp_hi, s.n_gains + 2)[1:-1]))
        lo, hi = _sign_change(sweep, kp_lo, kp_hi)
    ku, tu = _interpolate(sweep, lo, hi)
    return ku, tu, sweep


def _judge(joint: str, kp: Array, t: Array, q: Array, diverged: Array, step: float) -> GainSweep:
    """Growth rate, period and label of each response q (K, T)."""
    T = t.size
    early = slice(int(0.2 * (T - 1)), int(0.6 * (T - 1)))
    late = slice(int(0.6 * (T - 1)), T)
    span = t[late][-1] - t[late][0]  # window centres are this far apart as well
    growth = np.full(kp.size, np.nan)
    period = np.full(kp.size, np.nan)
    labels = []
    for i in range(kp.size):
        if diverged[i] or not np.all(np.isfinite(q[i])):
            growth[i] = np.inf
            labels.append("growing")
            continue
        w1, w2 = q[i, early], q[i, late]
        a1, a2 = np.ptp(w1) / 2, np.ptp(w2) / 2
        if a2 <= 1e-9 * step:  # settled before the late window: decayed for sure
            growth[i] = np.log(max(a2, 1e-300) / max(a1, 1e-300)) / span
            labels.append("decaying")
            continue
        if min(_crossings(w1), _crossings(w2)) < _MIN_CROSSINGS:
            labels.append("unresolved")
            continue
        ratio = np.log(a2 / a1)
        growth[i] = ratio / span
        period[i] = _period(t[early.start :], q[i, early.start :])
        labels.append(
            "growing" if ratio > _SUSTAINED else "decaying" if ratio < -_SUSTAINED else "sustained"
        )
    return _sweep(joint, kp.copy(), growth, period, tuple(labels))


def _sweep(joint: str, kp: Array, growth: Array, period: Array, label: tuple) -> GainSweep:
    for a in (kp, growth, period):
        a.flags.writeable = False
    return GainSweep(joint, kp, growth, period, label)


def _crossings(w: Array) -> int:
    """Sign changes of w about its mid-range."""
    s = np.signbit(w - (w.max() + w.min()) / 2)
    return int(np.count_nonzero(s[1:] != s[:-1]))


def _period(t: Array, w: Array) -> float:
    """Mean spacing of the upward crossings of w about its mean [s] (nan if fewer than two)."""
    x = w - w.mean()
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    if up.size < 2:
        return float("nan")
    frac = -x[up] / (x[up + 1] - x[up])
    times = t[up] + frac * (t[up + 1] - t[up])
    return float((times[-1] - times[0]) / (times.size - 1))


def _bracket(sweep: GainSweep) -> tuple[float, float] | None:
    """(Kp of the last decaying run, Kp of the first growing run above it), or None."""
    labels = sweep.label
    growing = [i for i, lab in enumerate(labels) if lab == "growing"]
    if not growing:
        return None
    g = growing[0]
    decaying = [i for i in range(g) if labels[i] == "decaying"]
    if not decaying:
        return None
    return float(sweep.kp[decaying[-1]]), float(sweep.kp[g])


def _sign_change(sweep: GainSweep, kp_lo: float, kp_hi: float) -> tuple[int, int]:
    """Indices (lo, hi) of neighbouring judged runs in [kp_lo, kp_hi] where growth turns > 0."""
    judged = [
        i
        for i in range(sweep.kp.size)
        if kp_lo <= sweep.kp[i] <= kp_hi and not np.isnan(sweep.growth[i])
    ]
    for a, b in itertools.pairwise(judged):
        if sweep.growth[a] <= 0 < sweep.growth[b]:
            return a, b
    return judged[0], judged[-1]  # bracket ends are decaying and growing: keep it


def _merge(a: GainSweep, b: GainSweep) -> GainSweep:
    kp = np.concatenate([a.kp, b.kp])
    order = np.argsort(kp, kind="stable")
    labels = a.label + b.label
    return _sweep(
        a.joint,
        kp[order],
        np.concatenate([a.growth, b.growth])[order],
        np.concatenate([a.period, b.period])[order],
        tuple(labels[i] for i in order),
    )


def _interpolate(sweep: GainSweep, lo: int, hi: int) -> tuple[float, float]:
    """Ku where the growth rate crosses zero (linear in log Kp) and Tu there."""
    x0, x1 = np.log(sweep.kp[lo]), np.log(sweep.kp[hi])
    g0, g1 = sweep.growth[lo], sweep.growth[hi]
    w = 0.5 if not np.isfinite(g1) or g1 == g0 else float(np.clip(-g0 / (g1 - g0), 0.0, 1.0))
    ku = float(np.exp(x0 + w * (x1 - x0)))
    p0, p1 = sweep.period[lo], sweep.period[hi]
    if np.isnan(p0) and np.isnan(p1):
        raise ZieglerNicholsError(
            f"joint {sweep.joint!r}: bracketed Ku ≈ {ku:.4g} but could not measure the period "
            "of the oscillation there; raise t_final"
        )
    tu = float(p1 if np.isnan(p0) else p0 if np.isnan(p1) else p0 + w * (p1 - p0))
    return ku, tu


def _no_ultimate_gain(
    s: _Setting, joint: str, sweep: GainSweep, friction: Friction | None, inertia: float
) -> ZieglerNicholsError:
    """The error for a joint without an ultimate gain: what was seen, why, and what helps."""
    labels = set(sweep.label)
    damped = friction is not None and float(friction.viscous[0]) > 0
    where = f"joint {joint!r} ({s.law}, " + (
        "continuous control)"
        if s.control_rate is None
        else f"sampled at {s.control_rate:g} Hz, zero-order hold)"
    )
    seen = f"Observed over Kp in [{s.kp_range[0]:.4g}, {s.kp_range[1]:.4g}]: {sweep.summary()}"
    remedy = (
        "The experiment needs damping the controller does not cancel together with a delay, e.g. "
        "friction=pdpso.sim.Friction(viscous=1.0) and sampling=pdpso.sim.Sampling(rate=200.0)."
    )
    if labels <= {"unresolved"}:
        why = (
            f"no response oscillated fast enough to judge within t_final = {s.t_final:g} s; "
            "raise t_final or the upper end of kp_range."
        )
    elif "growing" in labels:
        first = sweep.label.index("growing")
        if s.control_rate is not None and not damped:
            why = (
                "no gain gave a decaying response. A zero-order-hold P loop on an undamped joint "
                "(a double integrator, J θ̈ = τ) is unstable for every Kp > 0: the hold's delay "
                "adds phase lag to the double integrator's 180°, so the loop has no ultimate "
                "gain. " + remedy
            )
        elif s.control_rate is not None:
            why = (
                f"no gain below Kp = {sweep.kp[first]:.4g} gave a clearly decaying response; the "
                f"damping present is too weak to show within t_final = {s.t_final:g} s. Raise the "
                "viscous friction or t_final, or lower the start of kp_range."
            )
        else:
            why = (
                "responses grew without any decaying one below them; the operating point may be "
                "unstable (e.g. an arm balanced upright). Choose another operating point (q0)."
            )
    elif "decaying" not in labels:
        if s.law == "computed_torque" and not damped:
            why = (
                "every gain gave a sustained oscillation. With an exact model and continuous "
                "control the P-only computed-torque loop is ë + Kp e = 0 (a mass mismatch only "
                "scales Kp), marginally stable for every Kp: there is no transition to find. "
                + remedy
            )
        else:
            why = (
                "every gain gave a sustained oscillation. Without friction, continuous P control "
                f"of a joint is a conservative system (J θ̈ + Kp θ = Kp r, J ≈ {inertia:.4g} "
                "kg·m²): undamped at every gain, so there is no transition to find. " + remedy
            )
    elif s.control_rate is None:
        why = (
            "every judged response decayed. Under continuous P control a damped joint is a "
            "second-order loop (J θ̈ + b θ̇ + Kp θ = Kp r) whose phase lag never reaches 180°: "
            "stable for every Kp, so it has no ultimate gain. Sample the controller "
            "(sampling=pdpso.sim.Sampling(rate=...)) to add the delay that gives one."
        )
    else:
        why = (
            f"the responses were still decaying at the top of kp_range ({s.kp_range[1]:.4g}); "
            "raise its upper end (or lower the sampling rate, or the friction)."
        )
    return ZieglerNicholsError(f"no ultimate gain for {where}. {seen}. Why: {why}")
