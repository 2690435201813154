"""Whether fixed-step RK4 can integrate a closed loop: its error dynamics against RK4's
stability region.

A gain set whose fast modes put h·λ outside the region grows in the numbers alone, however
plausible its cost; :func:`rk4_instability` names it (joint, gains, the substeps that would do)
before :func:`pdpso.simulate` runs it, which then flags the item diverged at t = 0.
"""

from __future__ import annotations

import numpy as np

from pdpso.sim.controllers import BoundController, Controller
from pdpso.sim.experiment import Experiment

Array = np.ndarray

#: |R(hλ)| above 1 by more than this is RK4 instability (below it: round-off of |R| = 1 on the
#: imaginary axis near 0, and a growth of at most e^0.001 over a million steps)
RK4_GROWTH_TOL = 1e-9
#: the accuracy (relative, over a mode's life) of the substeps an "RK4 unstable" reason suggests
RK4_ACCURACY = 0.01


def rk4_instability(
    exp: Experiment, controller: Controller, ctrl: BoundController
) -> list[str | None] | None:
    """Per batch item, why fixed-step RK4 cannot integrate its closed loop stably, or None.

    The error dynamics are linearised about the initial state; λ are their eigenvalues and
    h = dt / substeps. RK4 multiplies a mode by R(hλ) = 1 + z + z²/2 + z³/6 + z⁴/24 per step
    (z = hλ), so a mode that decays (Re λ <= 0) but has |R(hλ)| > 1 grows in the numbers alone:
    the run is wrong however plausible its cost (e.g. Kp = 8.18e6 /s², Kd = 92.5 /s at 1 ms
    on the paper's arm: |R| = 1.0003, and a 1 s step response's RMS error of 0.84 rad where the
    true one is 0.071 rad). A mode that grows in the true dynamics too (a continuous PID with
    Ki > Kp Kd) is not RK4's doing. The reason suggests the substeps that follow every mode
    to about 1 %, more than stability alone needs.

    - :class:`~pdpso.ComputedTorque` with the plant as its model: per joint
      ë + Kd ė + Kp e = 0 (with Ki: the cubic s³ + Kd s² + Kp s + Ki), exactly.
    - Otherwise (torque gains, or a model that differs from the plant): ë ≈ −A (Kp e + Kd ė
      + Ki ∫e) with A = M⁻¹ M̂ for computed torque, M⁻¹ for :class:`~pdpso.PDGravity` and
      :class:`~pdpso.IndependentPID`, M and M̂ the plant's and the model's joint-space inertia
      at q0; λ are the eigenvalues of [[0, I], [−A Kp, −A Kd]] (with the integral as a third
      block), the joint named is the one that dominates the mode's eigenvector. Gravity and
      Coriolis terms, and torque saturation, are left out: they are slow next to a mode that
      RK4 cannot follow (and saturation only clips the torque of a loop whose linear range is
      unstable: it then chatters at the limits).

    Sampled control (``sampling.rate``) is not checked: the torque is held over each period,
    so within a step RK4 sees the plant alone, and the gains act through the sampled loop's
    own dynamics, which RK4 resolves whatever they are (an unstable sampled loop diverges in
    the true system too).

    Args:
        exp: the experiment (its ``dt``, ``solver.substeps``, initial state, plant).
        controller: the controller (its ``law`` and ``model``).
        ctrl: the controller bound to the batch (gains (B, n)).

    Returns:
        A list of B reasons (None for an item RK4 can integrate), or None when the controller is
        of a law this check does not know or the plant's inertia at q0 is singular (the
        integrator then flags the non-finite accelerations).
    """
    law = getattr(controller, "law", "")
    if law not in ("computed_torque", "pd_gravity", "independent_pid"):
        return None
    h = exp.dt / exp.solver.substeps
    kp, kd, ki = ctrl.kp, ctrl.kd, ctrl.ki
    B, n = kp.shape
    pid = ctrl.n_integral > 0
    plant = exp.true_plant
    if law == "computed_torque" and getattr(ctrl, "nominal", None) is plant:
        if pid:  # roots of s³ + Kd s² + Kp s + Ki per joint: the companion matrix
            comp = np.zeros((B, n, 3, 3))
            comp[..., 0, 0], comp[..., 0, 1], comp[..., 0, 2] = -kd, -kp, -ki
            comp[..., 1, 0] = comp[..., 2, 1] = 1.0
            lam = np.linalg.eigvals(comp)  # (B, n, 3)
        else:
            root = np.sqrt((kd * kd - 4.0 * kp).astype(complex))
            lam = np.stack([(-kd + root) / 2, (-kd - root) / 2], axis=-1)  # (B, n, 2)
        joint = np.broadcast_to(np.arange(n)[:, None], lam.shape[1:])
        joint = np.broadcast_to(joint, lam.shape).reshape(B, -1)
        lam = lam.reshape(B, -1)
    else:
        try:
            lam, joint = _linearised_modes(exp, ctrl, law, pid)
        except np.linalg.LinAlgError:  # a singular or non-finite M: ABA fails first, and says so
            return None
    growth = np.abs(_rk4_factor(h * lam))
    bad = (growth > 1.0 + RK4_GROWTH_TOL) & (lam.real <= 0.0)
    if not bad.any():
        return [None] * B
    reasons: list[str | None] = [None] * B
    names = exp.arm.joint_names
    for i in np.flatnonzero(bad.any(axis=1)):
        worst = int(np.argmax(np.where(bad[i], growth[i], -np.inf)))
        j = int(joint[i, worst])
        gains = f"Kp = {kp[i, j]:.4g}, Kd = {kd[i, j]:.4g}" + (
            f", Ki = {ki[i, j]:.4g}" if pid else ""
        )
        need = _rk4_substeps(exp.dt, lam[i], exp.t_final)
        reasons[i] = (
            f"RK4 unstable: h·|λ| = {h * abs(lam[i, worst]):.3g} for joint {names[j]!r} "
            f"({gains}); use solver.integrator='adaptive' or solver.substeps >= {need}"
        )
    return reasons


def _rk4_factor(z: Array) -> Array:
    """RK4's stability function R(z) = 1 + z + z²/2 + z³/6 + z⁴/24 (Horner's rule)."""
    return 1.0 + z * (1.0 + z / 2.0 * (1.0 + z / 3.0 * (1.0 + z / 4.0)))


def _rk4_substeps(dt: float, lam: Array, t_final: float) -> int:
    """The fewest RK4 steps per grid interval that follow every decaying mode λ stably and to
    about :data:`RK4_ACCURACY`: one step's error |R(z) − e^z| (z = hλ) times the steps the mode
    lives (1/|Re λ|, at most ``t_final``). Stability alone is not enough: at Kp = 8.18e6 /s²,
    Kd = 92.5 /s, 2 substeps of 1 ms are stable, but RK4's own damping of the mode (|R| = 0.95
    per step against the true 0.98) gives a 1 s step response an RMS error of 0.040 rad for
    0.071; the 8 suggested give 0.0708."""
    lam = lam[lam.real <= 0.0]
    life = np.minimum(t_final, 1.0 / np.maximum(-lam.real, 1e-300))

    def good(m: int) -> bool:
        z = (dt / m) * lam
        r = _rk4_factor(z)
        error = life * (m / dt) * np.abs(r - np.exp(z))
        return bool(np.all(np.abs(r) <= 1.0 + RK4_GROWTH_TOL) and np.all(error <= RK4_ACCURACY))

    # in the left half-plane RK4's region reaches |z| = 2.96 at most (2.78 on the real axis,
    # 2.83 on the imaginary one): no fewer steps can do
    low = max(1, int(np.ceil(dt * np.abs(lam).max() / 2.96)))
    high = low
    while not good(high):  # the error falls as m⁻⁴: grow geometrically, then bisect
        low, high = high + 1, 2 * high
    while low < high:
        mid = (low + high) // 2
        low, high = (low, mid) if good(mid) else (mid + 1, high)
    return high


def _linearised_modes(
    exp: Experiment, ctrl: BoundController, law: str, pid: bool
) -> tuple[Array, Array]:
    """Eigenvalues λ (B, 2n or 3n) of the linearised error dynamics at q0, and the joint that
    dominates each mode's position part (B, 2n or 3n)."""
    kp, kd, ki = ctrl.kp, ctrl.kd, ctrl.ki
    B, n = kp.shape
    q0 = exp.initial_q
    inertia = exp.true_plant.mass_matrix(q0)  # (n, n) or (B, n, n)
    if law == "computed_torque":
        gain_map = np.linalg.solve(inertia, ctrl.nominal.mass_matrix(q0))  # type: ignore[attr-defined]
    else:
        gain_map = np.linalg.inv(inertia)
    gain_map = np.broadcast_to(gain_map, (B, n, n))
    blocks = 3 if pid else 2
    m = blocks * n
    a = np.zeros((B, m, m))
    for b in range(blocks - 1):  # each block is the derivative of the one before: ∫e, e, ė
        a[:, b * n : (b + 1) * n, (b + 1) * n : (b + 2) * n] = np.eye(n)
    last = slice((blocks - 1) * n, m)
    gains = (ki, kp, kd) if pid else (kp, kd)
    for b, g in enumerate(gains):
        a[:, last, b * n : (b + 1) * n] = -gain_map * g[:, None, :]
    lam, vec = np.linalg.eig(a)
    position = slice((blocks - 2) * n, (blocks - 1) * n)  # the rows of e in the state
    joint = np.argmax(np.abs(vec[:, position, :]), axis=1)  # (B, m)
    return lam, joint
