"""Faults the integrators and result files must survive: non-finite dynamics flagged at once
(not after a million rejected steps), RK4 runs beyond its stability region flagged instead of
returned as plausible numbers, and result files that a kill cannot damage and a damaged one
cannot turn into a traceback."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import pdpso
from pdpso import ComputedTorque, ConfigError, Experiment, SimResult, simulate
from pdpso.sim import Sampling, Solver, integrators
from pdpso.sim.simulator import rk4_instability

# ---------------------------------------------------------------------- non-finite dynamics


def zero_mass_arm() -> pdpso.Arm:
    """A planar 2-link arm whose second link has no mass and no inertia: M(q) is singular
    everywhere and ABA returns NaN. Built by hand, as a URDF loader that checks the physics
    (rightly) refuses it; a URDF written by hand loads the same model into older versions."""
    model = pin.Model()
    model.name = "zero_mass"
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "joint1")
    tip = np.array([1.0, 0.0, 0.0])
    model.appendBodyToJoint(j1, pin.Inertia(1.0, tip, np.zeros((3, 3))), pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRZ(), pin.SE3(np.eye(3), tip), "joint2")
    model.appendBodyToJoint(j2, pin.Inertia(0.0, tip, np.zeros((3, 3))), pin.SE3.Identity())
    return pdpso.Arm(model, tool_frame="universe")


def test_zero_mass_arm_has_non_finite_dynamics():
    acc = zero_mass_arm().forward_dynamics(np.zeros(2), np.zeros(2), np.ones(2))
    assert not np.isfinite(acc).any()


#: each integrator with the control it runs under ("zoh" needs sampled control)
INTEGRATORS = ["adaptive", "dopri5", "rk4", "zoh"]


def sampling(integrator: str) -> dict:
    return {"sampling": pdpso.sim.Sampling(rate=500)} if integrator == "zoh" else {}


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_non_finite_dynamics_are_flagged_at_once(integrator):
    """A non-finite acceleration ends the run at its first step (not after 10⁶ rejected steps)."""
    arm = zero_mass_arm()
    exp = Experiment(
        arm=arm, t_final=0.2, solver=Solver(integrator=integrator), **sampling(integrator)
    )
    ctrl = ComputedTorque([[100.0], [400.0]], [[20.0], [40.0]])
    res = simulate(exp, ctrl)
    assert res.diverged.all()
    assert res.divergence_reason == ["non-finite acceleration at t=0 s"] * 2
    assert res.info["rejected"] <= 2 and max(res.info["steps"]) <= 1
    assert np.isinf(res.rms()).all()
    assert res.item(1).divergence_reason == res.divergence_reason[1]


class NaNBeyond:
    """Wraps a plant's ABA: NaN accelerations for rows whose joint-1 angle passes ``q_nan``
    (a mass matrix that turns singular in one region of the workspace)."""

    def __init__(self, arm: pdpso.Arm, q_nan: float) -> None:
        self.aba, self.q_nan = arm.aba_into, q_nan

    def __call__(self, q, v, tau, out):
        self.aba(q, v, tau, out)
        out[q[:, 0] > self.q_nan] = np.nan


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_non_finite_item_leaves_and_the_others_are_bit_identical(integrator, monkeypatch):
    """Item 1 is fast and reaches the singular region at about 0.03 s; items 0 and 2 are slow
    and never do. Item 1 is flagged there, with the time; the others equal their single runs
    bit for bit (the flagged item changes nothing for them)."""
    arm = pdpso.paper_arm()
    monkeypatch.setattr(arm, "aba_into", NaNBeyond(arm, q_nan=0.5))
    exp = Experiment(
        arm=arm,
        reference=pdpso.sim.Step([1.0, 1.0]),
        t_final=0.3,
        solver=Solver(integrator=integrator),
        **sampling(integrator),
    )
    kp, kd = np.array([[4.0], [2500.0], [9.0]]), np.array([[4.0], [100.0], [6.0]])
    res = simulate(exp, ComputedTorque(kp, kd))
    np.testing.assert_array_equal(res.diverged, [False, True, False])
    reason = res.divergence_reason[1]
    assert reason.startswith("non-finite acceleration at t=")
    t_nan = float(reason.split("t=")[1].split()[0])
    assert 0.01 < t_nan < 0.06
    assert res.divergence_reason[0] is None and res.divergence_reason[2] is None
    end = res.info["final_time"][1]
    assert end <= t_nan
    assert np.all(np.isnan(res.q[1, res.t > end + 1e-9]))  # no sample after the end
    assert np.all(np.isfinite(res.q[1, res.t <= end]))
    for i in (0, 2):
        one = simulate(exp, ComputedTorque(kp[i], kd[i]))
        np.testing.assert_array_equal(one.q[0], res.q[i])
        np.testing.assert_array_equal(one.sq_error[0], res.sq_error[i])


class Chatter:
    """A toy :class:`~pdpso.sim.integrators.System` whose right-hand side flips between ±1e20 at
    every evaluation: finite, but no step is ever small enough for its error estimate."""

    n_blocks = n_error_blocks = n_observed_blocks = n_state_blocks = 2

    def __init__(self) -> None:
        self.calls = 0

    def rhs(self, t, y, rows, out=None):
        out = np.empty_like(y) if out is None else out
        self.calls += 1
        out[0] = y[1]
        out[1] = 1e20 * (-1.0) ** self.calls
        return out

    def observe(self, rows, counts, starts, k, t, y):
        pass

    def observe_dense(self, pieces):
        pass

    def should_stop(self, rows, y):
        return np.zeros(rows.size, bool)

    def on_breakpoint(self, rows, t, y):
        pass


def test_step_size_underflow_is_flagged_within_a_few_steps():
    out = integrators.adaptive(Chatter(), np.zeros((2, 1, 1)), 0.01, 100, bound=np.inf)
    assert out.diverged[0]
    assert out.reason[0].startswith("step size underflow (h = ")
    assert out.n_rejected[0] + out.n_steps[0] < 40  # from 1e-6 s by ×0.2 per rejection


class Stiff:
    """ÿ = −ω² y with ω = 1e5 rad/s: healthy, but the pair needs ~1e5 steps per second."""

    n_blocks = n_error_blocks = n_observed_blocks = n_state_blocks = 2

    def rhs(self, t, y, rows, out=None):
        out = np.empty_like(y) if out is None else out
        out[0] = y[1]
        out[1] = -1e10 * y[0]
        return out

    observe = Chatter.observe
    observe_dense = Chatter.observe_dense
    should_stop = Chatter.should_stop
    on_breakpoint = Chatter.on_breakpoint


def test_step_limit_is_per_item_and_says_so():
    y0 = np.zeros((2, 1, 1))
    y0[0] = 1.0
    out = integrators.adaptive(Stiff(), y0, 0.01, 100, max_steps=500, flush_every=16)
    assert out.diverged[0] and 0 < out.t[0] < 1.0
    assert out.reason[0].startswith("step limit: 500 steps by t=")
    assert 500 <= out.n_steps[0] + out.n_rejected[0] < 500 + 16


def test_default_step_limit_scales_with_the_grid():
    """25 attempted steps per grid interval, at least 20 000: the paper's 5 s at 1 ms allows
    125 000 (Kd = 1e5 /s needs about 107 000); a stuck item costs seconds, not minutes."""
    assert integrators.STEPS_PER_SAMPLE == 25 and integrators.MIN_MAX_STEPS == 20_000
    y0 = np.zeros((2, 1, 1))
    y0[0] = 1.0
    out = integrators.adaptive(Stiff(), y0, 0.01, 100)  # 100 samples: the floor of 20 000
    assert out.reason[0].startswith("step limit: 20000 steps")


def test_state_beyond_bound_reason(arm):
    exp = Experiment(
        arm=arm, t_final=3.0, dt=1e-2, sampling=Sampling(rate=10.0), solver=Solver(bound=1e3)
    )
    res = simulate(exp, ComputedTorque([[20.0], [1000.0]], [[8.0], [60.0]]))
    np.testing.assert_array_equal(res.diverged, [False, True])
    assert res.divergence_reason[0] is None
    assert res.divergence_reason[1].startswith("state beyond bound 1e+03 at t=")


# ---------------------------------------------------------------------- RK4 stability

STIFF_KP, STIFF_KD = 8.18e6, 92.5  # h·λ just outside RK4's region at 1 ms: |R(hλ)| = 1.0003


def test_rk4_instability_is_flagged_and_healthy_items_are_untouched(arm):
    exp = Experiment(arm=arm, t_final=1.0, solver=Solver(integrator="rk4"))
    kp = np.array([[STIFF_KP], [645.477]])
    kd = np.array([[STIFF_KD], [43.905]])
    res = simulate(exp, ComputedTorque(kp, kd))
    np.testing.assert_array_equal(res.diverged, [True, False])
    assert res.divergence_reason[0] == (
        "RK4 unstable: h·|λ| = 2.86 for joint 'joint1' (Kp = 8.18e+06, Kd = 92.5); "
        "use solver.integrator='adaptive' or solver.substeps >= 8"
    )
    assert res.divergence_reason[1] is None
    assert np.isinf(res.rms()[0]).all() and res.info["final_time"][0] == 0.0
    one = simulate(exp, ComputedTorque(kp[1], kd[1]))
    np.testing.assert_array_equal(one.q[0], res.q[1])
    np.testing.assert_array_equal(one.sq_error[0], res.sq_error[1])


def test_flagged_gains_are_right_with_the_adaptive_pair_or_the_substeps_suggested(arm):
    """What the reason suggests works: both give the same finite, sane RMS (0.0709 rad; RK4
    at 1 ms gave 0.84 unflagged). Merely stable substeps (2) would not: RK4's own damping of the
    lightly damped mode gives 0.040."""
    exp = Experiment(arm=arm, t_final=1.0)
    ctrl = ComputedTorque(STIFF_KP, STIFF_KD)
    adaptive = simulate(exp, ctrl)
    accurate = simulate(exp.replace(solver=exp.solver.replace(rtol=1e-9, atol=1e-12)), ctrl)
    sub = simulate(exp.replace(solver=exp.solver.replace(integrator="rk4", substeps=8)), ctrl)
    stable = simulate(exp.replace(solver=exp.solver.replace(integrator="rk4", substeps=2)), ctrl)
    assert not (adaptive.diverged[0] or sub.diverged[0] or stable.diverged[0])
    rms = accurate.rms()[0]
    assert np.all(np.isfinite(rms)) and np.all((0.05 < rms) & (rms < 0.1))
    np.testing.assert_allclose(adaptive.rms()[0], rms, rtol=1e-4)
    np.testing.assert_allclose(sub.rms()[0], rms, rtol=1e-2)
    assert np.all(stable.rms()[0] < 0.7 * rms)


def test_rk4_stability_boundary_matches_the_closed_form(arm):
    """Kd = 0: λ = ±i√Kp, and RK4 is stable on the imaginary axis up to |hλ| = 2√2."""
    h = 1e-3
    edge = (2 * np.sqrt(2) / h) ** 2
    kp = np.array([[0.99 * edge], [1.01 * edge], [1.0]])
    exp = Experiment(arm=arm, t_final=0.01, solver=Solver(integrator="rk4"))
    bound = ComputedTorque(kp, 0.0).bind(arm, 3)
    reasons = rk4_instability(exp, ComputedTorque(kp, 0.0), bound)
    assert reasons[0] is None and reasons[2] is None
    assert reasons[1].startswith("RK4 unstable: h·|λ| = 2.84 for joint 'joint1'")


def test_rk4_instability_names_the_joint_and_counts_substeps(arm):
    """The joint whose gains fail, and substeps that are stable (h·|λ| = 2.96 at most
    inside RK4's region) and accurate: more than stability alone needs."""
    exp = Experiment(arm=arm, t_final=0.1, solver=Solver(integrator="rk4", substeps=3))
    ctrl = ComputedTorque([645.0, 2e8], [44.0, 100.0])
    (reason,) = rk4_instability(exp, ctrl, ctrl.bind(arm, 1))
    assert " for joint 'joint2' (Kp = 2e+08, Kd = 100)" in reason
    assert reason.startswith(f"RK4 unstable: h·|λ| = {1e-3 / 3 * np.sqrt(2e8):.3g} ")
    need = int(reason.rsplit(">= ", 1)[1])
    assert need > 1e-3 * np.sqrt(2e8) / 2.96
    (ok,) = rk4_instability(
        exp.replace(solver=exp.solver.replace(substeps=need)), ctrl, ctrl.bind(arm, 1)
    )
    assert ok is None


def test_rk4_check_with_an_integral_gain(arm):
    """PID: the cubic s³ + Kd s² + Kp s + Ki. A loop that is unstable in truth (Ki > Kp Kd) is
    left to diverge on its own: RK4 follows it faithfully."""
    exp = Experiment(arm=arm, t_final=0.01, solver=Solver(integrator="rk4"))
    kp, kd = [[100.0], [100.0], [STIFF_KP]], [[20.0], [1.0], [STIFF_KD]]
    ctrl = ComputedTorque(kp, kd, [[50.0], [500.0], [1e3]])
    reasons = rk4_instability(exp, ctrl, ctrl.bind(arm, 3))
    assert reasons[0] is None and reasons[1] is None
    assert reasons[2].startswith("RK4 unstable: ") and ", Ki = 1000)" in reasons[2]


@pytest.mark.parametrize("kind", ["independent_pid", "pd_gravity", "mismatched model"])
def test_rk4_check_of_torque_gains_uses_the_inertia(arm, kind):
    """A torque-gain loop (or computed torque on a different plant) is as stiff as M⁻¹ Kp:
    on the 1-DOF arm (joint 2 locked), λ = ±i √(Kp / M) for Kd = 0, so the imaginary-axis
    boundary sits at Kp = M (2√2/h)²; a gain 1 % either side of it is or is not flagged."""
    one = arm.with_locked({"joint2": 0.0})
    inertia = float(one.mass_matrix(np.zeros(1))[0, 0])
    h = 1e-3
    edge = inertia * (2 * np.sqrt(2) / h) ** 2
    kp = np.array([[0.99 * edge], [1.01 * edge]])
    exp = Experiment(arm=one, t_final=0.01, q0=[0.0], v0=[0.0], solver=Solver(integrator="rk4"))
    if kind == "independent_pid":
        ctrl = pdpso.IndependentPID(kp, 0.0)
    elif kind == "pd_gravity":
        ctrl = pdpso.PDGravity(kp, 0.0)
    else:  # acceleration gains through M̂ on a plant 0.01 % heavier: M⁻¹ M̂ Kp ≈ Kp
        ctrl = ComputedTorque(kp / inertia, 0.0, model=one)
        exp = exp.replace(plant=one.perturbed(mass_scale=1.0001))
    reasons = rk4_instability(exp, ctrl, ctrl.bind(one, 2))
    assert reasons[0] is None
    assert reasons[1].startswith("RK4 unstable: h·|λ| = 2.84 for joint 'joint1'")


def test_sampled_control_is_not_checked(arm):
    """Under a zero-order hold the gains act through the sampled loop, which RK4 resolves:
    an unstable gain set diverges as the true sampled system does, not as RK4's artefact."""
    exp = Experiment(
        arm=arm, t_final=0.5, sampling=Sampling(rate=1000.0), solver=Solver(integrator="rk4")
    )
    res = simulate(exp, ComputedTorque(STIFF_KP, STIFF_KD))
    reason = res.divergence_reason[0]
    assert reason is None or not reason.startswith("RK4 unstable")


# ---------------------------------------------------------------------- result files


@pytest.fixture(scope="module")
def small_result() -> SimResult:
    arm = pdpso.paper_arm()
    exp = Experiment(arm=arm, t_final=0.2, dt=1e-2, solver=Solver(integrator="rk4"))
    return simulate(exp, ComputedTorque([[STIFF_KP * 1e2], [645.0]], [[STIFF_KD], [44.0]]))


def test_divergence_reason_survives_save_and_load(small_result, tmp_path):
    assert small_result.divergence_reason[0].startswith("RK4 unstable")
    back = SimResult.load(small_result.save(tmp_path / "r.npz"))
    assert back.divergence_reason == small_result.divergence_reason
    assert back.divergence_reason[1] is None
    assert back.item(0).divergence_reason == small_result.divergence_reason[0]


def test_files_without_reasons_still_load(small_result, tmp_path):
    """Files written before reasons were recorded: every reason None."""
    path = small_result.save(tmp_path / "old.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k != "divergence_reason"}
    np.savez_compressed(path, **arrays)
    back = SimResult.load(path)
    assert back.divergence_reason == [None, None]
    np.testing.assert_array_equal(back.diverged, small_result.diverged)


def _expect_config_error(path: Path, fragment: str) -> str:
    with pytest.raises(ConfigError) as info:
        SimResult.load(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message, message
    assert fragment in message, message
    return message


def test_load_names_the_file_and_the_problem(small_result, tmp_path):
    good = small_result.save(tmp_path / "good.npz")
    raw = good.read_bytes()
    cases = {
        "missing.npz": ("no such file", None),
        "empty.npz": ("an empty file", b""),
        "truncated.npz": ("truncated or corrupt", raw[: len(raw) // 2]),
        "tail.npz": ("truncated or corrupt", raw[:-30]),
        "text.npz": ("truncated or corrupt", b"not a zip file at all"),
    }
    for name, (fragment, content) in cases.items():
        path = tmp_path / name
        if content is not None:
            path.write_bytes(content)
        _expect_config_error(path, fragment)
    folder = tmp_path / "folder.npz"
    folder.mkdir()
    _expect_config_error(folder, "a folder")
    npy = tmp_path / "array.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.zeros(3))
    _expect_config_error(npy, "not an NPZ archive")


def test_load_reports_damage_inside_members(small_result, tmp_path):
    """A flipped byte in a compressed member: the zip directory is fine, the data is not."""
    path = small_result.save(tmp_path / "flipped.npz")
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("q.npy")
    raw = bytearray(path.read_bytes())
    middle = info.header_offset + 30 + len(info.filename) + info.compress_size // 2
    raw[middle] ^= 0xFF
    path.write_bytes(bytes(raw))
    _expect_config_error(path, "truncated or corrupt")


def test_load_reports_missing_and_inconsistent_arrays(small_result, tmp_path):
    path = small_result.save(tmp_path / "r.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    partial = tmp_path / "partial.npz"
    np.savez(partial, **{k: v for k, v in arrays.items() if k not in ("diverged", "stopped")})
    _expect_config_error(partial, "no array diverged, stopped")
    bad_meta = tmp_path / "meta.npz"
    np.savez(bad_meta, **{**arrays, "meta": np.array("{not json")})
    _expect_config_error(bad_meta, "JSONDecodeError")
    no_dt = tmp_path / "no_dt.npz"
    np.savez(no_dt, **{**arrays, "meta": np.array(json.dumps({"joint_names": ["a", "b"]}))})
    _expect_config_error(no_dt, "KeyError")
    short = tmp_path / "short.npz"
    np.savez(short, **{**arrays, "q": arrays["q"][:, :-1]})
    _expect_config_error(short, "q of shape (2, 21, 2)")


CHILD = textwrap.dedent(
    """
    import sys
    import numpy as np
    import pdpso
    from pdpso.sim.result import SimResult

    path, mode = sys.argv[1], sys.argv[2]
    rng = np.random.default_rng(0)
    B, T, n = 4, 20_001, 2  # 0.6 MB of random numbers per series: a save takes a while
    series = {name: rng.standard_normal((B, T, n)) for name in ("q", "v", "tau", "q_des", "v_des")}
    base = dict(t=np.arange(T) * 1e-3, dt=1e-3, diverged=np.zeros(B, bool),
                stopped=np.zeros(B, bool), sq_error=np.zeros((B, n)), joint_names=["a", "b"])
    if mode == "half":
        # stop half-way through the file, so the kill is certain to land mid-write
        real = np.savez_compressed
        def half(fh, **arrays):
            import io
            buf = io.BytesIO()
            real(buf, **arrays)
            fh.write(buf.getvalue()[: buf.tell() // 2])
            fh.flush()
            print("half", flush=True)
            sys.stdin.read()
    generation = 0
    while True:
        generation += 1
        if mode == "half" and generation == 2:
            np.savez_compressed = half
        SimResult(**base, **series, info={"generation": generation}).save(path)
        print("saved", generation, flush=True)
    """
)


def _child(tmp_path: Path, mode: str) -> subprocess.Popen:
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    return subprocess.Popen(
        [sys.executable, str(script), str(tmp_path / "run.npz"), mode],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )


def _leftovers(tmp_path: Path) -> list[str]:
    return sorted(p.name for p in tmp_path.iterdir() if p.name not in ("run.npz", "child.py"))


@pytest.mark.slow
def test_sigkill_mid_save_leaves_the_previous_file(tmp_path):
    """A save killed half-way: the previous file is whole and holds the previous content; the
    only trace is one hidden ``.run.npz.<random>.tmp`` (a SIGKILL leaves no chance to tidy)."""
    child = _child(tmp_path, "half")
    try:
        assert child.stdout.readline().split() == ["saved", "1"]
        assert child.stdout.readline().strip() == "half"
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        child.kill()
    back = SimResult.load(tmp_path / "run.npz")
    assert back.info["generation"] == 1 and back.q.shape == (4, 20_001, 2)
    left = _leftovers(tmp_path)
    assert len(left) == 1 and left[0].startswith(".run.npz.") and left[0].endswith(".tmp"), left
    assert (tmp_path / left[0]).stat().st_size > 0  # it was mid-write
    # the next save is unaffected (and leaves nothing more behind)
    back.save(tmp_path / "run.npz")
    assert SimResult.load(tmp_path / "run.npz").info["generation"] == 1
    assert _leftovers(tmp_path) == left


@pytest.mark.slow
def test_sigkill_during_a_save_loop_never_damages_the_file(tmp_path):
    """Real saves, killed whenever the kill lands: the file always loads, whole."""
    child = _child(tmp_path, "loop")
    try:
        assert child.stdout.readline().split() == ["saved", "1"]
        time.sleep(0.15)
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        child.kill()
    back = SimResult.load(tmp_path / "run.npz")
    assert back.info["generation"] >= 1 and back.q.shape == (4, 20_001, 2)
    left = _leftovers(tmp_path)
    assert len(left) <= 1 and all(n.startswith(".run.npz.") and n.endswith(".tmp") for n in left)


def test_save_into_a_missing_folder_or_onto_a_folder(small_result, tmp_path):
    with pytest.raises(ConfigError):
        small_result.save(tmp_path / "no" / "such" / "r.npz")
    (tmp_path / "dir.npz").mkdir()
    with pytest.raises(ConfigError):
        small_result.save(tmp_path / "dir.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.npz"]
