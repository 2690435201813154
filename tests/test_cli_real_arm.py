"""The command line on a real arm: the real-arm options, the limits row, the gains file."""

from __future__ import annotations

import json

import pytest
from clirun import one_error, run_cli

pytestmark = pytest.mark.slow


def test_simulate_options_of_the_real_arm_reach_the_experiment(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["simulate", "--robot", "ur5", "--t-final", "0.2", "--delay-samples", "1"]
    argv += ["--encoder-resolution", "1e-4", "--no-urdf-friction", "--check-limits", "warn"]
    status, _, text = run_cli(capsys, *argv, "--out", out, "--no-figures")
    assert status == 0
    assert text.splitlines()[1].startswith("limits: peak |tau|/limit [")
    summary = json.loads((out / "summary.json").read_text())
    sim, sampling = summary["experiment"]["simulation"], summary["experiment"]["sampling"]
    assert (sampling["delay"], sampling["encoder_resolution"], sampling["rate"]) == (1, 1e-4, "arm")
    assert (sim["urdf_friction"], sim["check_limits"]) == (False, "warn")
    solver = summary["info"]["solver"]  # sampled control's default integrator
    assert (solver["integrator"], solver["steps_per_period"], solver["rtol"]) == ("zoh", 1, None)
    shoulder = summary["limits"]["shoulder_pan_joint"]
    assert 0 < shoulder["effort"] < 1 and shoulder["saturated"] == 0


def test_continuous_control_and_no_limit_from_the_command_line(tmp_path, capsys):
    argv = ["simulate", "--robot", "ur5", "--t-final", "0.1", "--control-rate", "continuous"]
    status, _, _ = run_cli(capsys, *argv, "--torque-limit", "none", "--out", tmp_path / "a")
    assert status == 0
    exp = json.loads((tmp_path / "a" / "summary.json").read_text())["experiment"]
    assert (exp["sampling"]["rate"], exp["simulation"]["torque_limit"]) == ("continuous", "none")
    one_error(
        capsys,
        [*argv, "--delay-samples", "2", "--out", tmp_path / "b"],
        "--delay-samples",
        "sampled control",
    )
    one_error(capsys, ["simulate", "--control-rate", "fast"], "--control-rate", "'arm'")


def test_tune_a_real_arm_writes_its_gains_by_joint(tmp_path, capsys):
    out = tmp_path / "tune"
    argv = ["tune", "--robot", "ur5", "--t-final", "0.2", "--particles", "4"]
    argv += ["--iterations", "1", "--no-progress", "--max-saturation", "0.05"]
    status, _, text = run_cli(capsys, *argv, "--out", out, "--no-figures")
    # 4 gain sets on six joints: none keeps both margins; the run is written, and says so
    assert status == 3 and "limits:" in text and "infeasible:" in text
    saved = json.loads((out / "gains.json").read_text())
    assert saved["feasible"] is False and saved["format"] == "pdpso.gains/1"
    assert saved["control_rate"] == 500.0 and saved["law"] == "computed_torque"
    gains = saved["joints"]
    assert next(iter(gains)) == "shoulder_pan_joint"
    assert set(gains["wrist_3_joint"]) == {"kp", "kd", "ki"}
    tuning = json.loads((out / "summary.json").read_text())["tuning"]
    assert tuning["feasible"] is False
    assert tuning["config"]["space"]["sharing"] == "per_joint"
    assert tuning["config"]["cost"]["max_saturation"] == 0.05
    assert set(tuning["joints"]) == set(gains)
    one_error(capsys, [*argv[:-2], "--max-saturation", "2", "--out", tmp_path / "x"], "max_sat")


def test_relative_paths_are_recorded_absolute(tmp_path, capsys, monkeypatch):
    """A results folder names the arm's files absolutely, whatever the working folder was."""
    import pdpso

    work = tmp_path / "work"
    (work / "robot").mkdir(parents=True)
    pdpso.model.write_planar_arm(work / "robot" / "arm.urdf", [1.0, 1.0], [1.0, 1.0], name="two")
    (work / "run.toml").write_text(
        '[arm]\nurdf = "robot/arm.urdf"\npackage_dirs = ["robot"]\n[simulation]\nt_final = 0.05\n'
    )
    monkeypatch.chdir(work)
    assert run_cli(capsys, "simulate", "--config", "run.toml", "--out", "a")[0] == 0
    arm = json.loads((work / "a" / "summary.json").read_text())["arm"]
    assert arm["urdf"] == str((work / "robot" / "arm.urdf").resolve())
    assert arm["package_dirs"] == [str((work / "robot").resolve())]
    argv = ["simulate", "--urdf", "robot/arm.urdf", "--package-dir", "robot", "--t-final", "0.05"]
    assert run_cli(capsys, *argv, "--out", "b")[0] == 0
    arm = json.loads((work / "b" / "summary.json").read_text())["arm"]
    assert arm["package_dirs"] == [str((work / "robot").resolve())]


def test_natural_coordinate_bounds_from_the_command_line(tmp_path, capsys):
    argv = ["tune", "--robot", "ur5", "--t-final", "0.1", "--particles", "4", "--iterations", "1"]
    argv += ["--no-progress", "--no-figures", "--bounds-omega", "10,200"]
    assert run_cli(capsys, *argv, "--out", tmp_path / "a")[0] in (0, 3)  # 3: infeasible
    config = json.loads((tmp_path / "a" / "summary.json").read_text())["tuning"]["config"]
    assert config["space"]["bounds"] == {"omega": [10.0, 200.0], "zeta": [0.3, 2.0]}
    gains = json.loads((tmp_path / "a" / "gains.json").read_text())["joints"]
    assert all(10.0**2 <= g["kp"] <= 200.0**2 for g in gains.values())
    one_error(capsys, [*argv[:-2], "--bounds-zeta", "0.5,1", "--out", tmp_path / "b"], "omega")
    one_error(capsys, [*argv, "--bounds-kp", "1,10", "--out", tmp_path / "c"], "bounds", "kp")
