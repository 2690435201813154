"""The command line: exit codes and one-line messages for bad input, TOML examples, outputs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pdpso
from pdpso.checks import number
from pdpso.cli import main
from pdpso.sim import Solver

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pdpso.cli", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["simulate", "--kp", "nan"], "kp"),
        (["simulate", "--robot", "nope"], "--robot (arm.robot)"),
        (["simulate", "--bogus"], "unrecognized arguments"),
        (["simulate", "--config", "missing.toml"], "--config"),
        (["simulate", "--dt", "-1"], "dt"),
        (["simulate", "--t-final", "0"], "t_final"),
        (["simulate", "--q0", "1,2,3"], "q0"),
        (["simulate", "--integrator", "euler"], "invalid choice"),
        (["simulate", "--urdf", "no/such.urdf"], "no such file"),
        (["tune", "--bounds-kp", "5,1"], "--bounds-kp (tuning.bounds.kp)"),
        (["tune", "--bounds-kp", "1"], "LO,HI"),
        (["tune", "--particles", "1"], "n_particles"),
        (["animate", "no/such/dir"], "no/such/dir"),
    ],
)
def test_user_errors_exit_2_with_one_line(args, needle, tmp_path):
    proc = run_cli(*args, *([] if args[0] == "animate" else ["--out", str(tmp_path / "o")]))
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("pdpso: error:")
    assert needle in lines[0]
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        ("[simulation]\nt_finl = 3\n", "simulation.t_finl"),
        ("[simulatoin]\nt_final = 3\n", "[simulatoin]"),
        ("[simulation\n", "not valid TOML"),
        ('[reference]\nkind = "square"\n', "reference.kind"),
        ('[controller]\nkp = "fast"\n', "controller.kp"),
        ('[arm]\nrobot = "paper"\nurdf = "x.urdf"\n', "arm.robot"),
    ],
)
def test_bad_toml_fields(tmp_path, body, needle, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(body)
    assert main(["simulate", "--config", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


@pytest.mark.slow
def test_help_documents_every_option():
    for command in ("reproduce", "simulate", "tune", "animate", "robots", "validate"):
        proc = run_cli(command, "--help")
        assert proc.returncode == 0
        assert command in proc.stdout
    text = run_cli("simulate", "--help").stdout
    for option in ("--config", "--robot", "--urdf", "--kp", "--q0", "--disturbance", "--out"):
        assert option in text
    for option in ("--overwrite", "--strict"):
        assert option in text


def test_robots_lists_the_paper_arm_and_ur5(capsys):
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    assert "paper" in out and "ur5" in out and "panda" in out


def test_pi_strings():
    assert number("5*pi", "x") == pytest.approx(5 * np.pi)
    assert number("pi/2", "x") == pytest.approx(np.pi / 2)
    assert number("-pi", "x") == pytest.approx(-np.pi)
    with pytest.raises(pdpso.ConfigError, match="x"):
        number("tau", "x")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["case1", "case2"])
def test_case_examples_load_and_run(tmp_path, name, capsys):
    out = tmp_path / name
    assert (
        main(
            [
                "simulate",
                "--config",
                str(EXAMPLES / f"{name}.toml"),
                "--out",
                str(out),
                "--t-final",
                "2",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    res = pdpso.SimResult.load(out / "result.npz")
    assert (out / "overview.png").stat().st_size > 10_000
    assert summary["arm"]["robot"] == "paper"
    assert np.allclose(summary["rms"], res.rms())
    # the file's settings reached the simulation: same numbers as the API call
    ref = (
        pdpso.sim.Sine(amplitude=[1, 1], omega=[1, 1], phase=[0, np.pi / 2])
        if name == "case1"
        else pdpso.sim.Sine(amplitude=[1, 1], omega=[1, 1])
    )
    direct = pdpso.simulate(
        pdpso.Experiment(
            arm=pdpso.paper_arm(),
            reference=ref,
            t_final=2.0,
            q0=[0.5, 0],
            v0=[0.1, 0.1] if name == "case1" else [0, 0],
            disturbance=pdpso.sim.SineDisturbance([0.4, 0.6], 5 * np.pi)
            if name == "case2"
            else None,
            solver=Solver(integrator="adaptive", rtol=1e-8, atol=1e-10),
        ),
        pdpso.ComputedTorque(645.477, 43.905),
    )
    np.testing.assert_allclose(res.rms(), direct.rms(), rtol=1e-12)
    assert (res.tau_load is not None) == (name == "case2")


def test_options_override_the_file(tmp_path):
    out = tmp_path / "o"
    assert (
        main(
            [
                "simulate",
                "--config",
                str(EXAMPLES / "case1.toml"),
                "--kp",
                "100",
                "--kd",
                "20",
                "--t-final",
                "1",
                "--out",
                str(out),
                "--no-figures",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"]["kp"] == [100.0] and summary["controller"]["kd"] == [20.0]
    assert summary["experiment"]["simulation"]["t_final"] == 1.0
    # the file's other settings survive the override
    assert summary["experiment"]["solver"]["rtol"] == 1e-8
    assert not (out / "overview.png").exists()


def test_tune_example_runs(tmp_path):
    out = tmp_path / "tune"
    assert (
        main(
            [
                "tune",
                "--config",
                str(EXAMPLES / "tune_paper.toml"),
                "--iterations",
                "4",
                "--particles",
                "8",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    t = summary["tuning"]
    assert t["search"]["n_iterations"] == 4
    assert 1 <= t["gains"]["kp"][0] <= 1000 and 1 <= t["gains"]["kd"][0] <= 100
    assert t["config"]["optimizer"]["settings"]["c1"] == 1.5
    assert (out / "cost.png").exists() and (out / "result.npz").exists()


def test_tune_checkpoint_and_resume(tmp_path):
    ck = tmp_path / "swarm.npz"
    common = [
        "tune",
        "--particles",
        "6",
        "--t-final",
        "1",
        "--no-progress",
        "--no-figures",
        "--seed",
        "3",
        "--inertia",
        "0.7",
    ]
    assert (
        main([*common, "--iterations", "3", "--checkpoint", str(ck), "--out", str(tmp_path / "a")])
        == 0
    )
    assert ck.exists()
    assert (
        main([*common, "--iterations", "5", "--resume", str(ck), "--out", str(tmp_path / "b")]) == 0
    )
    assert main([*common, "--iterations", "5", "--out", str(tmp_path / "c")]) == 0
    b = json.loads((tmp_path / "b" / "summary.json").read_text())["tuning"]
    c = json.loads((tmp_path / "c" / "summary.json").read_text())["tuning"]
    assert b["search"]["n_iterations"] == 5
    assert b["gains"] == c["gains"]
