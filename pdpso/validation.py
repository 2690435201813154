"""Replay a saved run's controller in MuJoCo, with MuJoCo's own dynamics, and compare.

:func:`validate` rebuilds a recorded run's experiment and controller (``SimResult.info``) and
runs the same sampled loop in MuJoCo from the same URDF: the same law (computed torque, PD plus
gravity or independent PID), control rate, delay, saturation, encoder (quantisation, noise of
the same seed, the velocity filter) and friction, but with MuJoCo's mass matrix and bias forces
in the controller and MuJoCo's RK4 integrating the plant. Two independent dynamics engines
that agree on the per-joint RMS error to 1e-12 rad or better say that neither the model
loading nor the integration of pdpso is wrong (measured in docs/design.md, "Validation
against MuJoCo").

The URDF is loaded without its visual and collision geometry and with its inertias as given;
joint limits and contacts are switched off (pdpso enforces neither) and the URDF's damping and
friction are applied as pdpso's :class:`~pdpso.sim.Friction` (viscous plus tanh-smoothed
Coulomb) through MuJoCo's passive-force callback, not as MuJoCo's own ``frictionloss``.

MuJoCo is an optional dependency: ``pip install 'pdpso[mujoco]'``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError
from pdpso.model.arm import Arm
from pdpso.sim.controllers import (
    BoundController,
    ComputedTorque,
    Controller,
    IndependentPID,
    PDGravity,
)
from pdpso.sim.experiment import Experiment
from pdpso.sim.result import SimResult
from pdpso.tuning.executors.base import MissingDependencyError

Array = np.ndarray

#: the control laws a replay knows, by their name in result files
LAWS: dict[str, type[Controller]] = {
    "computed_torque": ComputedTorque,
    "pd_gravity": PDGravity,
    "independent_pid": IndependentPID,
}

#: the default agreement asked of each joint's RMS error: this fraction of the run's cost (the
#: joints' RMS errors summed) plus an absolute floor [rad or m]. pdpso's default integrators keep
#: the cost to 1e-5 relative, but one joint's RMS error moved by up to 3e-5 of the cost (UR5,
#: stiff Coulomb friction and a disturbance, the "zoh" default against MuJoCo); a replay of
#: another loop (one sample more delay) differs by about 1e-2 of it
RTOL, ATOL = 1e-4, 1e-10

#: the longest MuJoCo step [s]; the step divides the result's time step
MAX_STEP = 1e-4

#: the smallest principal inertia MuJoCo is given [kg·m²]: it refuses a moving body without
#: one (the paper's arm has point masses), and 1e-12 on a 1 kg·m² link changes q by ~1e-12
MIN_INERTIA = 1e-12


@strict_keywords
@dataclass(frozen=True)
class Validation:
    """The comparison of a pdpso run with its MuJoCo replay, per joint.

    Attributes:
        joint_names: the joints, (n,).
        rms_pdpso: pdpso's RMS tracking error [rad or m], (n,).
        rms_mujoco: the replay's RMS tracking error [rad or m], (n,).
        peak_tau_pdpso: pdpso's largest applied |τ| [N·m or N], (n,).
        peak_tau_mujoco: the replay's largest applied |τ| [N·m or N], (n,).
        max_dq: the largest |q_pdpso − q_mujoco| over the grid [rad or m], (n,).
        tolerance: the agreement asked of each joint's RMS error [rad or m], (n,).
        timestep: MuJoCo's step [s].
    """

    joint_names: tuple[str, ...]
    rms_pdpso: Array
    rms_mujoco: Array
    peak_tau_pdpso: Array
    peak_tau_mujoco: Array
    max_dq: Array
    tolerance: Array
    timestep: float

    @property
    def rms_gap(self) -> Array:
        """|rms_pdpso − rms_mujoco| per joint [rad or m], (n,)."""
        return np.abs(self.rms_pdpso - self.rms_mujoco)

    @property
    def passed(self) -> bool:
        """Whether every joint's RMS errors agree within :attr:`tolerance`."""
        return bool(np.all(self.rms_gap <= self.tolerance))

    def __str__(self) -> str:
        head = ("joint", "rms pdpso", "rms mujoco", "|Δrms|", "peak τ pdpso", "peak τ mujoco")
        rows = [(*head, "max |Δq|")]
        for i, name in enumerate(self.joint_names):
            values = (self.rms_pdpso[i], self.rms_mujoco[i], self.rms_gap[i])
            values += (self.peak_tau_pdpso[i], self.peak_tau_mujoco[i], self.max_dq[i])
            rows.append((name, *(f"{x:.6g}" for x in values)))
        widths = [max(len(r[c]) for r in rows) for c in range(len(head) + 1)]
        lines = ["  ".join(f"{c:>{w}}" for c, w in zip(r, widths, strict=True)) for r in rows]
        verdict = "passed" if self.passed else "FAILED"
        lines.append(
            f"{verdict}: largest |Δrms| {self.rms_gap.max():.3g} (tolerance "
            f"{self.tolerance.min():.3g}–{self.tolerance.max():.3g}), "
            f"MuJoCo RK4 step {self.timestep:g} s"
        )
        return "\n".join(lines)


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as e:
        raise MissingDependencyError("mujoco", "mujoco", "pdpso.validate") from e
    return mujoco


def mujoco_xml(arm: Arm) -> str:
    """The arm's URDF as MuJoCo reads it: no geometry, inertias as given (principal inertias
    of at least :data:`MIN_INERTIA`), locked joints fixed.

    Raises:
        ConfigError: the arm has been perturbed or had its inertias balanced (MuJoCo would load
            another arm than the one simulated), or a joint is locked away from 0.
    """
    where = f"arm {arm.name!r}"
    if arm.describe()["variants"]:
        raise ConfigError(where, "an arm as loaded (no perturbed() or with_locked())", "variants")
    if arm.inertia == "balance":
        raise ConfigError(f"{where}: inertia", "the URDF's inertias as given", "balance")
    moved = {name: q for name, q in arm.locked_joints.items() if q != 0}
    if moved:
        raise ConfigError(f"{where}: locked_joints", "joints locked at 0", moved)
    root = ET.fromstring(arm._urdf_xml)
    for link in root.iter("link"):
        for kind in ("visual", "collision"):
            for element in link.findall(kind):
                link.remove(element)
    for joint in root.iter("joint"):
        if joint.get("name") in arm.locked_joints:
            joint.set("type", "fixed")
    for element in root.findall("mujoco"):
        root.remove(element)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(
        extension,
        "compiler",
        discardvisual="true",
        balanceinertia="false",
        inertiafromgeom="false",
        fusestatic="true",
        angle="radian",
        boundinertia=f"{MIN_INERTIA:g}",
    )
    return ET.tostring(root, encoding="unicode")


class _Replay:
    """MuJoCo's model of the arm, a plant state and a controller scratch state."""

    def __init__(self, exp: Experiment, timestep: float) -> None:
        mj = self.mj = _mujoco()
        try:
            model = mj.MjModel.from_xml_string(mujoco_xml(exp.arm))
        except ValueError as e:
            raise ConfigError(f"arm {exp.arm.name!r}", "a URDF that MuJoCo loads", str(e)) from e
        model.opt.timestep = timestep
        model.opt.integrator = mj.mjtIntegrator.mjINT_RK4
        model.opt.gravity[:] = exp.arm.model.gravity.linear
        model.opt.disableflags |= mj.mjtDisableBit.mjDSBL_CONTACT
        model.jnt_limited[:] = 0
        model.dof_damping[:] = 0.0  # pdpso's friction model is applied instead
        model.dof_frictionloss[:] = 0.0
        model.dof_armature[:] = 0.0
        names = exp.arm.joint_names
        if model.nv != len(names):
            found = [model.joint(j).name for j in range(model.njnt)]
            raise ConfigError(f"arm {exp.arm.name!r}", f"MuJoCo joints {names}", found)
        self.qpos = np.array([model.joint(name).qposadr[0] for name in names])
        self.dof = np.array([model.joint(name).dofadr[0] for name in names])
        self.model, self.plant, self.scratch = model, mj.MjData(model), mj.MjData(model)
        self.full = np.zeros((model.nv, model.nv))
        self.load = exp.loads

    def passive(self, model: Any, data: Any) -> None:
        """MuJoCo's passive-force callback: the experiment's loads on the plant."""
        if self.load is None:
            return
        q, v = data.qpos[self.qpos][None], data.qvel[self.dof][None]
        data.qfrc_passive[self.dof] -= self.load(np.array([data.time]), q, v)[0]

    def dynamics(self, q: Array, v: Array) -> tuple[Array, Array]:
        """MuJoCo's mass matrix M(q) (n, n) and bias forces C(q, v) v + G(q) (n,)."""
        mj, data = self.mj, self.scratch
        data.qpos[self.qpos], data.qvel[self.dof] = q, v
        mj.mj_forward(self.model, data)
        mj.mj_fullM(self.model, data, self.full)
        return self.full[np.ix_(self.dof, self.dof)], data.qfrc_bias[self.dof].copy()


def _law_torque(replay: _Replay, law: str, gains, q, v, qd, vd, ad, z) -> Array:
    """The unsaturated torque of ``law`` with MuJoCo's dynamics at the measured state."""
    kp, kd, ki = gains
    feedback = kp * (qd - q) + kd * (vd - v) + ki * z
    if law == "computed_torque":
        mass, bias = replay.dynamics(q, v)
        return mass @ (ad + feedback) + bias
    if law == "pd_gravity":
        return feedback + replay.dynamics(q, np.zeros_like(v))[1]
    return feedback


def _controller(result: SimResult) -> Controller:
    d = result.info.get("controller")
    if not isinstance(d, dict) or d.get("law") not in LAWS:
        expected = f"a controller of a law among {list(LAWS)}"
        raise ConfigError("result.info['controller']", expected, d)
    gains = {k: np.asarray(d[k], dtype=float) for k in ("kp", "kd", "ki")}
    return LAWS[d["law"]](**gains, torque_limit=d.get("torque_limit"))


def _row(a: Array, item: int) -> Array:
    """Row ``item`` of a (B, n) array, or the (n,) array itself."""
    a = np.asarray(a, dtype=float)
    return a[item if a.shape[0] > 1 else 0] if a.ndim == 2 else a


@strict_keywords
def validate(
    result: SimResult | str | Path,
    *,
    engine: str = "mujoco",
    item: int = 0,
    tolerance: float | None = None,
    timestep: float | None = None,
) -> Validation:
    """Replay a recorded sampled run in MuJoCo and compare it with pdpso's.

    Args:
        result: a recorded :class:`~pdpso.SimResult` of sampled control, or its ``.npz`` file.
        engine: the other simulator; only ``"mujoco"``.
        item: which batch item to replay.
        tolerance: the largest |Δrms| per joint that passes [rad or m], > 0; None:
            :data:`RTOL` of the run's cost (Σ_j RMS_j) plus :data:`ATOL`, what pdpso's default
            integrators keep; a run of ``Solver(integrator="adaptive", rtol=1e-9)`` agrees to
            about 1e-10 rad and passes ``tolerance=1e-8``.
        timestep: MuJoCo's RK4 step [s], dividing the result's time step; None: the largest
            such step of at most :data:`MAX_STEP`.

    Returns:
        A :class:`Validation`; ``passed`` says whether the RMS errors agree.

    Raises:
        ConfigError: another engine, an unrecorded, continuous-time or diverged run, a law
            other than those of :data:`LAWS`, an experiment with a separate plant, or an arm
            MuJoCo cannot load as pdpso did.
        MissingDependencyError: MuJoCo is not installed (``pip install 'pdpso[mujoco]'``).
    """
    if engine != "mujoco":
        raise ConfigError("engine", "'mujoco'", engine)
    if tolerance is not None and not tolerance > 0:
        raise ConfigError("tolerance", "a tolerance > 0 [rad], or None", tolerance)
    if not isinstance(result, SimResult):
        result = SimResult.load(result)
    if not result.recorded:
        raise ConfigError("result", "a recorded run (record=True)", "running sums only")
    if not 0 <= item < result.batch_size:
        raise ConfigError("item", f"an item in [0, {result.batch_size})", item)
    if result.diverged[item] or result.stopped[item]:
        raise ConfigError("result", "a run that reached t_final", result.divergence_reason[item])
    exp = Experiment.from_dict(result.info["experiment"])
    if exp.control_period is None:
        raise ConfigError(
            "result", "a run of sampled control (the replay holds torques)", "continuous"
        )
    if exp.plant is not None:
        raise ConfigError("result", "an experiment without a separate plant", exp.plant.name)
    controller = _controller(result)
    ratio = round(exp.control_period / exp.dt)
    if timestep is None:
        timestep = exp.dt / np.ceil(exp.dt / MAX_STEP - 1e-9)
    substeps = round(exp.dt / timestep)
    if not timestep > 0 or abs(substeps * timestep - exp.dt) > 1e-12 * exp.dt:
        raise ConfigError("timestep", f"a step [s] that divides dt = {exp.dt:g} s", timestep)
    replay = _Replay(exp, timestep)
    bound = controller.bind(exp.arm, result.batch_size, exp.actuator_limit())
    q, tau = _run(replay, exp, bound, controller.law, item, ratio, substeps)
    # the paper's RMS, as SimResult.rms(): the sums start at t_1
    rms = np.sqrt(np.mean((result.q_des[item, 1:] - q[1:]) ** 2, axis=0))
    return Validation(
        joint_names=tuple(exp.arm.joint_names),
        rms_pdpso=result.rms()[item],
        rms_mujoco=rms,
        peak_tau_pdpso=np.abs(result.tau[item]).max(axis=0),
        peak_tau_mujoco=np.abs(tau).max(axis=0),
        max_dq=np.abs(result.q[item] - q).max(axis=0),
        tolerance=np.full(rms.shape, RTOL * rms.sum() + ATOL if tolerance is None else tolerance),
        timestep=float(timestep),
    )


def _run(replay: _Replay, exp: Experiment, bound: BoundController, law, item, ratio, substeps):
    """The sampled loop of :class:`~pdpso.sim.simulator.ClosedLoop` with MuJoCo's dynamics:
    q (T, n) on the grid and the torque applied from each grid time (T, n)."""
    mj, model, data = replay.mj, replay.model, replay.plant
    n, N, period = exp.n, exp.n_samples, exp.control_period
    gains = tuple(_row(g, item) for g in (bound.kp, bound.kd, bound.ki))
    limit, pid = bound.limit, bound.n_integral > 0
    sampling = exp.sampling
    noise = None
    if sampling.encoder_noise is not None:  # the same sequence as pdpso's
        instants = round(exp.t_final / period) + 1
        rng = np.random.default_rng(sampling.noise_seed)
        noise = rng.normal(0.0, sampling.encoder_noise, (instants + 1, n))
    alpha = float(np.exp(-2 * np.pi * exp.cutoff * period)) if exp.measured else 0.0
    slots = sampling.delay + 1
    pending = np.zeros((slots, n))
    z, q_prev, v_prev = np.zeros(n), np.zeros(n), np.zeros(n)
    data.qpos[replay.qpos] = _row(exp.initial_q, item)
    data.qvel[replay.dof] = _row(exp.initial_v, item)
    qs, applied = np.zeros((N + 1, n)), np.zeros((N + 1, n))
    held = np.zeros(n)
    mj.set_mjcb_passive(replay.passive)
    try:
        for g in range(N + 1):
            q, v = data.qpos[replay.qpos].copy(), data.qvel[replay.dof].copy()
            qs[g] = q
            if g == N:
                break
            if g % ratio == 0:
                k = g // ratio
                if exp.measured:
                    q_m = q if noise is None else q + noise[k]
                    if sampling.encoder_resolution is not None:
                        res = sampling.encoder_resolution
                        q_m = np.round(q_m / res) * res
                    v_m = v if k == 0 else alpha * v_prev + (1 - alpha) * (q_m - q_prev) / period
                    q_prev, v_prev = q_m, v_m
                else:
                    q_m, v_m = q, v
                qd, vd, ad = (a[0] for a in exp.reference(np.array([k * period])))
                tau = _law_torque(replay, law, gains, q_m, v_m, qd, vd, ad, z)
                sat = tau if limit is None else np.clip(tau, -limit, limit)
                dz = np.where(sat != tau, 0.0, qd - q_m)
                if k == 0:
                    pending[:] = sat
                pending[k % slots] = sat
                held = pending[(k + 1) % slots].copy()
                if pid:
                    z = z + period * dz
            applied[g] = held
            data.qfrc_applied[replay.dof] = held
            data.time = g * exp.dt
            mj.mj_step(model, data, substeps)
    finally:
        mj.set_mjcb_passive(None)
    applied[N] = applied[N - 1]  # pdpso's record too: the torque held over the last period
    return qs, applied
