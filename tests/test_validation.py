"""pdpso.validate: a recorded sampled run replayed in MuJoCo (its own dynamics and RK4).

Two dynamics engines agree on the per-joint RMS error to far below 1e-8 rad (measured: 1e-12
or better, docs/design.md, "Validation against MuJoCo"); a replay of another delay, friction
or noise sequence than the run's disagrees by orders of magnitude more.
"""

from __future__ import annotations

import copy
import sys

import numpy as np
import pytest
from clirun import one_error, run_cli

import pdpso
from pdpso.exceptions import ConfigError, PdpsoWarning
from pdpso.sim import Friction, Sampling, SineDisturbance, Solver
from pdpso.tuning.executors.base import MissingDependencyError

pytest.importorskip("mujoco")

SENSED = Sampling(delay=1, encoder_resolution=1e-4)
#: pdpso's run integrated tightly, so that the comparison is of the two models (the default
#: "zoh" integrator and the adaptive pair at rtol 3e-5 are held to 1e-5 relative in cost: a
#: disturbed UR5 run is then ~1e-6 rad off, which the default tolerance allows)
TIGHT = Solver(integrator="adaptive", rtol=1e-9, atol=1e-12)


def _run(arm, law, t_final=0.3, **changes):
    exp = pdpso.Experiment(arm=arm, t_final=t_final, sampling=SENSED, **changes)
    return pdpso.simulate(exp, law)


@pytest.fixture(scope="module")
def ur5_run():
    """A PID (limited at "urdf"), two gain sets, smoothed Coulomb friction and a disturbance
    (at pdpso's default rtol 3e-5 a disturbed run is off by 2e-6 rad: docs/design.md)."""
    arm = pdpso.Arm.from_robot_data("ur5")
    loads = {
        "friction": Friction(viscous=0.2, coulomb=0.5, smoothing=0.05),
        "disturbance": SineDisturbance(2.0, omega=20.0),
        "solver": TIGHT,
    }
    gains = np.array([[400.0], [100.0]])
    return _run(arm, pdpso.ComputedTorque(gains, gains / 10, 200.0), **loads)


@pytest.fixture(scope="module")
def panda_run():
    """The Panda's URDF has joint damping (urdf_friction), and the encoder is noisy."""
    arm = pdpso.Arm.from_robot_data("panda")
    sampling = SENSED.replace(encoder_noise=1e-4, noise_seed=3)
    exp = pdpso.Experiment(arm=arm, t_final=0.3, sampling=sampling, torque_limit=5.0, solver=TIGHT)
    assert exp.plant_friction is not None
    return pdpso.simulate(exp, pdpso.ComputedTorque(400.0, 40.0))


def _tampered(result, table: str, field: str, value):
    out = copy.deepcopy(result)
    out.info["experiment"][table][field] = value
    return out


@pytest.mark.parametrize("item", [0, 1])
def test_ur5_replay_agrees(ur5_run, item):
    report = pdpso.validate(ur5_run, item=item, tolerance=1e-8)
    assert report.passed, report
    np.testing.assert_array_equal(report.rms_pdpso, ur5_run.rms()[item])
    assert np.all(report.rms_gap <= 1e-8)
    assert np.all(report.max_dq < 1e-8)
    np.testing.assert_allclose(report.peak_tau_mujoco, report.peak_tau_pdpso, rtol=1e-6)
    assert np.all(report.rms_mujoco > 1e-6)  # a run with an error to agree on
    assert "passed" in str(report) and "shoulder_pan_joint" in str(report)


def test_panda_with_friction_noise_and_saturation_agrees(panda_run):
    report = pdpso.validate(panda_run, tolerance=1e-8)
    assert report.passed, report
    assert np.any(report.peak_tau_mujoco >= 5.0 - 1e-12)  # it saturated


def test_a_default_run_passes_the_default_tolerance(ur5_run):
    """A run of the default integrator ("zoh"), held to 1e-5 relative in cost, passes the
    default tolerance (1e-4 of the summed RMS error), not necessarily 1e-8 rad."""
    exp = pdpso.Experiment.from_dict(ur5_run.info["experiment"])
    with pytest.warns(PdpsoWarning, match="'zoh' integrator's cost error"):  # its own check
        default = pdpso.simulate(exp.replace(solver=Solver()), pdpso.ComputedTorque(400.0, 40.0))
    assert default.info["solver"]["integrator"] == "zoh"
    report = pdpso.validate(default)
    assert report.passed, report
    np.testing.assert_allclose(report.tolerance, 1e-4 * report.rms_mujoco.sum() + 1e-10)
    assert not pdpso.validate(_tampered(default, "sampling", "delay", 2)).passed


@pytest.mark.parametrize(
    "table, field, value",
    [
        ("sampling", "delay", 0),
        ("simulation", "urdf_friction", False),
        ("sampling", "noise_seed", 4),
    ],
)
def test_a_replay_of_another_loop_fails(panda_run, table, field, value):
    report = pdpso.validate(_tampered(panda_run, table, field, value))
    assert not report.passed
    assert report.rms_gap.max() > 1e-6
    assert "FAILED" in str(report)


def test_paper_arm_sampled_pd_gravity_agrees_and_continuous_is_refused():
    arm = pdpso.paper_arm()
    sampled = SENSED.replace(rate=1000.0)
    exp = pdpso.Experiment(arm=arm, t_final=0.3, sampling=sampled)
    assert pdpso.validate(pdpso.simulate(exp, pdpso.PDGravity(200.0, 20.0))).passed
    continuous = pdpso.simulate(exp.replace(sampling=Sampling(rate=None)), pdpso.PDGravity(1, 1))
    with pytest.raises(ConfigError, match="sampled control"):
        pdpso.validate(continuous)


def test_bad_arguments_name_themselves(ur5_run):
    with pytest.raises(ConfigError, match="engine"):
        pdpso.validate(ur5_run, engine="bullet")
    with pytest.raises(ConfigError, match="tolerance"):
        pdpso.validate(ur5_run, tolerance=0.0)
    with pytest.raises(ConfigError, match="timestep"):
        pdpso.validate(ur5_run, timestep=3e-4)
    with pytest.raises(ConfigError, match="item"):
        pdpso.validate(ur5_run, item=2)


def test_missing_mujoco_names_the_extra(ur5_run, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'pdpso\[mujoco\]'"):
        pdpso.validate(ur5_run)


def test_cli_exit_status(ur5_run, tmp_path, capsys):
    (tmp_path / "good").mkdir()
    ur5_run.save(tmp_path / "good" / "result.npz")
    status, _, out = run_cli(capsys, "validate", tmp_path / "good")
    assert status == 0 and "passed" in out
    _tampered(ur5_run, "sampling", "delay", 2).save(tmp_path / "bad.npz")
    status, _, out = run_cli(capsys, "validate", tmp_path / "bad.npz", "--tolerance", "1e-6")
    assert status == 4 and "FAILED" in out
    one_error(capsys, ["validate", tmp_path / "good", "--timestep", "3e-4"], "--timestep")


def test_help_documents_the_options_and_exit_status(capsys):
    status, _, out = run_cli(capsys, "validate", "--help")
    assert status == 0
    text = " ".join(out.split())
    for needle in ("--tolerance", "--timestep", "--item", "--engine", "pdpso[mujoco]", "4 when"):
        assert needle in text, needle
