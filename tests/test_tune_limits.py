"""Tuning a real arm: default bounds from the control rate, limits as constraints, gains file."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

import pdpso
import pdpso.paper
from pdpso.exceptions import ConfigError
from pdpso.sim import Sampling
from pdpso.tuning.cost import PENALTY, Cost
from pdpso.tuning.margins import margin_violation


@pytest.fixture(scope="module")
def ur5():
    return pdpso.Arm.from_robot_data("ur5")


def test_default_bounds_follow_the_control_rate(ur5):
    paper = pdpso.Experiment(arm=pdpso.paper_arm())
    assert pdpso.tuning.default_bounds(paper) == {"kp": (1.0, 1000.0), "kd": (1.0, 100.0)}
    exp = pdpso.Experiment(arm=ur5, t_final=0.1)
    # natural coordinates, ω up to 1.25 x the largest ω that keeps a gain margin of 2 for some
    # ζ of the range: min(1/(2ζ), 4ζ)/T, 1.4/T at ζ = 0.35 on the range's grid
    box = pdpso.tuning.default_bounds(exp, "pid")
    assert box == {
        "omega": (1.0, pytest.approx(1.25 * 1.4 * 500)),
        "zeta": (0.3, 2.0),
        "kappa": (0.0, 0.5),
    }
    faster = pdpso.tuning.default_bounds(exp.replace(sampling=exp.sampling.replace(rate=1000.0)))
    assert faster["omega"][1] == pytest.approx(2 * box["omega"][1])
    late = pdpso.tuning.default_bounds(exp.replace(sampling=exp.sampling.replace(delay=1)))
    assert late["omega"][1] == pytest.approx(0.3535 / 1.4 * box["omega"][1], rel=1e-3)
    # without a margin, the stability limit itself: min(1/ζ, 4ζ)/T, 2/T at ζ = 0.5
    bare = pdpso.tuning.default_bounds(exp, gain_margin=None)
    assert bare["omega"][1] == pytest.approx(1.25 * 2 * 500)


def test_natural_coordinates_map_to_gains():
    from pdpso.tuning.space import GainLayout

    layout = GainLayout(("omega", "zeta", "kappa"), 2, per_joint=True)
    gains = layout.split(np.array([[10.0, 20.0, 0.5, 1.0, 0.1, 0.2]]))
    np.testing.assert_allclose(gains["kp"], [[100.0, 400.0]])
    np.testing.assert_allclose(gains["kd"], [[10.0, 40.0]])
    np.testing.assert_allclose(gains["ki"], [[100.0, 1600.0]])
    with pytest.raises(ConfigError, match="kp"):
        pdpso.SearchSpace(
            bounds={"omega": (1, 2), "zeta": (0.5, 1), "kappa": (0, 1), "kp": (1, 2)}, terms="pid"
        )


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_stable_bandwidth_is_where_the_sampled_loop_loses_stability(ur5, delay):
    """The bisection's edge against simulations of UR5 just inside and just outside it."""
    from pdpso.tuning.margins import stable_bandwidth

    w = stable_bandwidth(1 / 500, delay)
    assert w * 2e-3 == pytest.approx({0: 1.0, 1: 0.426, 2: 0.258}[delay], abs=2e-3)
    task = pdpso.sim.tasks.default_task(ur5)
    q0 = task(np.float64(0.0))[0] + 1e-3  # a small initial error that grows when unstable
    exp = pdpso.Experiment(
        arm=ur5,
        reference=task,
        q0=q0,
        t_final=1.0,
        torque_limit=None,
        sampling=Sampling(delay=delay),
    )
    scale = np.array([0.9, 1.1])[:, None] * w
    res = pdpso.simulate(exp, pdpso.ComputedTorque(kp=scale**2, kd=2 * scale), record=True)
    late = np.abs(res.error[:, -100:]).max(axis=(1, 2))
    assert late[0] < 1e-4 and (res.diverged[1] or late[1] > 1e-2)


def _offset_run(ur5, kp, kd, record):
    """UR5 from 0.3 rad off its task: large gains ask for more than the wrist's 28 N·m."""
    task = pdpso.sim.tasks.default_task(ur5)
    q0 = task(np.float64(0.0))[0] + 0.3
    exp = pdpso.Experiment(arm=ur5, reference=task, q0=q0, t_final=0.4)
    ctrl = pdpso.ComputedTorque(kp=np.array(kp)[:, None], kd=np.array(kd)[:, None])
    return pdpso.simulate(exp, ctrl, record=record)


def test_limits_are_constraints_that_rank_after_every_feasible_cost(ur5):
    res = _offset_run(ur5, [20.0, 4000.0], [9.0, 126.0], record=False)
    report = res.limits()
    assert report.saturated[0].max() == 0 and report.saturated[1].max() > 0.05
    assert report.within().tolist() == [True, False]
    plain = Cost(constraints="off").of(res)
    penalised = Cost().of(res)
    assert penalised[0] == plain[0]  # feasible: unchanged
    assert penalised[1] > PENALTY > plain.max()  # infeasible: after every feasible cost
    # ... ranked by how far they are from feasible
    tolerant = Cost(max_saturation=0.05).of(res)
    assert plain[1] < tolerant[1] < penalised[1]
    # the recorded run gives the same verdicts
    recorded = _offset_run(ur5, [20.0, 4000.0], [9.0, 126.0], record=True)
    np.testing.assert_allclose(recorded.limits().saturated, report.saturated)
    np.testing.assert_allclose(Cost().of(recorded), penalised, rtol=1e-9)


def test_cost_options_are_checked():
    with pytest.raises(ConfigError, match="constraints"):
        Cost(constraints="soft")
    with pytest.raises(ConfigError, match="max_saturation"):
        Cost(max_saturation=1.5)


def test_tune_a_real_arm_per_joint_and_write_its_gains(ur5, tmp_path):
    exp = pdpso.Experiment(arm=ur5, t_final=0.2)
    result = pdpso.tune(exp, optimizer=pdpso.PSOConfig(n_particles=6, iterations=2, seed=1))
    space = result.config["space"]
    assert space["sharing"] == "per_joint" and len(result.search.position) == 12
    assert space["bounds"]["omega"][1] == pytest.approx(875.0)
    assert result.config["search_space"][:2] == ["omega[0]", "omega[1]"]
    joints = result.joints()
    assert list(joints) == ur5.joint_names
    first = joints[ur5.joint_names[0]]
    assert first["kp"] == result.gains["kp"][0] and first["torque_ratio"] <= 1.0
    assert result.to_dict()["joints"] == joints
    path = result.save_gains(tmp_path / "gains.json")
    data = json.loads(path.read_text())
    assert data["joints"][ur5.joint_names[3]]["kd"] == pytest.approx(result.gains["kd"][3])
    assert data["feasible"] == result.feasible and data["delay"] == exp.sampling.delay
    assert data["units"] == {"kp": "1/s²", "kd": "1/s", "ki": "1/s³"}
    assert data["experiment_fingerprint"] == exp.fingerprint()
    with pytest.raises(ConfigError, match="existing"):
        result.save_gains(path)
    text = result.save_gains(tmp_path / "gains.yaml").read_text()
    assert (
        text.startswith("# gains tuned by pdpso") and f"  {ur5.joint_names[5]}:\n    kp: " in text
    )
    assert yaml.safe_load(text) == data  # the YAML says what the JSON says


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_the_real_thing_defaults_only(robot):
    """`tune` on a robot with nothing but a small budget: its default task, sampled at its rate,
    under its URDF limits, a 6 dB gain margin and a 45° phase margin: per-joint gains that
    differ, off every bound of the box, keeping the margins and every limit, and far better
    than the paper's shared gains on the same task. (With an exact model the error falls with
    the gains up to the stability limit; the margins, not the box, stop the search.)"""
    arm = pdpso.Arm.from_robot_data(robot)
    exp = pdpso.Experiment(arm=arm)
    # 12 x 15 is the smallest budget tried that passes on both (20 x 25 did too, in 2.5x the time)
    result = pdpso.tune(exp, optimizer=pdpso.PSOConfig(n_particles=12, iterations=15, seed=0))
    box = pdpso.tuning.default_bounds(exp)
    omega = np.sqrt(result.gains["kp"])
    zeta = result.gains["kd"] / (2 * omega)
    for name, values in (("omega", omega), ("zeta", zeta)):
        assert len(set(values.round(6))) == arm.nq  # per joint, and they differ
        lo, hi = box[name]
        span = hi - lo
        assert np.all((values > lo + 1e-3 * span) & (values < hi - 1e-3 * span)), name
    short = margin_violation(
        exp.control_period,
        0,
        result.gains["kp"][None],
        result.gains["kd"][None],
        result.gains["ki"][None],
        phase=45.0,
    )
    assert short[0] == 0
    assert result.limits.within(0.01)[0]  # every effort, velocity, position limit; <= 1 % sat.
    paper = pdpso.simulate(exp, pdpso.ComputedTorque(645.477, 43.905), record=False)
    assert paper.limits().within(0.01)[0]  # feasible there too: compare the costs
    assert result.simulation.rms().sum() * 2 <= paper.rms().sum()


def test_a_ur5_tuning_hands_off_to_ros2_control_and_joint_impedance(ur5, tmp_path):
    """The ros2_control parameters file parses back with the layout of ros2_controllers'
    joint_trajectory_controller (the controller manager's update rate and the controller's
    type; joints, an effort command interface, position and velocity states, gains {p, d, i}
    per joint), and its gains are the torque equivalents Kp·M_jj, Kd·M_jj at the home pose,
    which the impedance file gives with their range over the run."""
    exp = pdpso.Experiment(arm=ur5, t_final=0.2)
    result = pdpso.tune(exp, optimizer=pdpso.PSOConfig(n_particles=4, iterations=2, seed=1))
    params = yaml.safe_load(result.save_gains(tmp_path / "r.yaml", kind="ros2_control").read_text())
    manager = params["controller_manager"]["ros__parameters"]
    assert manager["update_rate"] == 500
    assert manager["joint_trajectory_controller"] == {
        "type": "joint_trajectory_controller/JointTrajectoryController"
    }
    jtc = params["joint_trajectory_controller"]["ros__parameters"]
    assert jtc["joints"] == ur5.joint_names
    assert jtc["command_interfaces"] == ["effort"]
    assert jtc["state_interfaces"] == ["position", "velocity"]
    inertia = np.diag(ur5.mass_matrix(ur5.home))
    for j, name in enumerate(ur5.joint_names):
        assert set(jtc["gains"][name]) == {"p", "d", "i"}
        assert jtc["gains"][name]["p"] == pytest.approx(result.gains["kp"][j] * inertia[j])
        assert jtc["gains"][name]["d"] == pytest.approx(result.gains["kd"][j] * inertia[j])
    impedance = json.loads(result.save_gains(tmp_path / "i.json", kind="impedance").read_text())
    assert impedance["format"] == "pdpso.impedance/1" and impedance["control_rate"] == 500.0
    assert impedance["feasible"] == result.feasible
    for name, row in impedance["joints"].items():
        assert row["stiffness"] == pytest.approx(jtc["gains"][name]["p"])
        lo, hi = row["stiffness_range"]
        assert 0 < lo <= hi
    with pytest.raises(ConfigError, match="kind"):
        result.save_gains(tmp_path / "x.json", kind="moveit")
    continuous = pdpso.tune(
        pdpso.paper.tuning_experiment().replace(t_final=0.2),
        optimizer=pdpso.PSOConfig(n_particles=2, iterations=1, seed=0),
    )
    with pytest.raises(ConfigError, match="sampled control"):
        continuous.save_gains(tmp_path / "c.yaml", kind="ros2_control")
