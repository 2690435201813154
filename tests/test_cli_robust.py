"""`pdpso tune --robust`: scenarios from the command line, the comparison it prints and writes,
and where the simulations run."""

from __future__ import annotations

import json

import pytest
from clirun import one_error, run_cli

SMALL = ["--particles", "4", "--iterations", "2", "--t-final", "1", "--no-figures", "--seed", "0"]


def test_robust_tuning_writes_the_scenario_comparison(tmp_path, capsys):
    out = tmp_path / "robust"
    status, err, text = run_cli(
        capsys,
        "tune",
        "--robust",
        "--scenarios",
        "3",
        "--aggregate",
        "worst",
        "--out",
        out,
        *SMALL,
        "--no-progress",
    )
    assert status == 0, err
    assert (
        "over 3 scenarios (costs as the search priced them, penalties included): robust-tuned mean"
        in text
    )
    summary = json.loads((out / "summary.json").read_text())
    robust = summary["tuning"]["robust"]
    assert robust["aggregate"] == {"kind": "worst"} and len(robust["scenarios"]) == 3
    worst = max(s["cost"] for s in robust["scenarios"])
    assert robust["cost"] == worst == summary["tuning"]["cost"]
    # the paper's arm's default scenarios: its 0.5 kg payload and masses within 10 %
    assert all(
        0 <= s["payload"] <= 0.5 and 0.9 <= s["mass_scale"] <= 1.1 for s in robust["scenarios"]
    )
    assert summary["tuning"]["config"]["scenarios"]["n"] == 3


@pytest.mark.slow
def test_processes_give_the_local_answer(tmp_path, capsys):
    answers = []
    for extra in ([], ["--executor", "processes", "--workers", "2"]):
        out = tmp_path / f"run{len(answers)}"
        status, err, _ = run_cli(
            capsys,
            "tune",
            "--robust",
            "--scenarios",
            "2",
            "--out",
            out,
            *SMALL,
            "--no-progress",
            *extra,
        )
        assert status == 0, err
        answers.append(json.loads((out / "summary.json").read_text())["tuning"])
    assert answers[0]["gains"] == answers[1]["gains"] and answers[0]["cost"] == answers[1]["cost"]
    assert answers[1]["config"]["executor"] == "ProcessExecutor"  # --workers 2 builds one


def test_robust_options_need_robust(tmp_path, capsys):
    one_error(
        capsys, ["tune", "--aggregate", "worst", "--out", tmp_path / "a"], "--aggregate", "--robust"
    )
    one_error(
        capsys, ["tune", "--workers", "2", "--out", tmp_path / "b"], "--workers", "--executor"
    )
    one_error(
        capsys,
        ["tune", "--robust", "--scenarios", "0", "--out", tmp_path / "c"],
        "--scenarios",
    )
    one_error(
        capsys,
        [
            "tune",
            "--executor",
            "processes",
            "--scheduler",
            "tcp://127.0.0.1:1",
            "--out",
            tmp_path / "d",
        ],
        "--scheduler",
    )


@pytest.mark.slow
def test_an_unreachable_scheduler_is_a_clear_error(tmp_path, capsys):
    status, err, _ = run_cli(
        capsys,
        "tune",
        "--scheduler",
        "tcp://127.0.0.1:9",
        "--out",
        tmp_path / "e",
        *SMALL,
        "--no-progress",
    )
    assert status != 0 and any("tcp://127.0.0.1:9" in line for line in err), err


def test_a_search_that_finds_nothing_feasible_says_so(tmp_path, capsys):
    """UR5 at 500 Hz with 4 particles x 2 iterations: no gain set keeps both margins on six
    joints; the run still writes its results, and warns (a feasible search does not)."""
    argv = ["tune", "--robot", "ur5", "--t-final", "0.2", "--particles", "4", "--iterations", "2"]
    status, _, text = run_cli(
        capsys, *argv, "--seed", "0", "--no-progress", "--no-figures", "--out", tmp_path / "none"
    )
    assert status == 3 and "infeasible: no gain set the search tried was feasible" in text
    assert json.loads((tmp_path / "none" / "gains.json").read_text())["feasible"] is False
    assert (
        json.loads((tmp_path / "none" / "summary.json").read_text())["tuning"]["feasible"] is False
    )
    # the paper's arm (continuous control, no limits): every gain set is feasible, no such line
    status, _, text = run_cli(capsys, "tune", *SMALL, "--no-progress", "--out", tmp_path / "some")
    assert status == 0 and "infeasible" not in text


def test_an_arm_without_a_rated_payload_says_so_and_takes_one(tmp_path, capsys):
    """A user's URDF has no rated payload: robust tuning says it varies none (a warning line and
    the summary's notes, naming payload= and --payload), --payload gives one; and the scenario
    costs are priced as the search's (a gain set short of a margin carries its penalty there
    too: the robust report's aggregate is the search's best cost)."""
    from pdpso.model import write_planar_arm

    urdf = write_planar_arm(
        tmp_path / "arm2.urdf",
        [1.0, 0.5],
        [0.8, 0.4],
        name="arm2",
        effort_limit=[60.0, 25.0],
        velocity_limit=2.0,
        position_limit=2.5,
    )
    argv = ["tune", "--urdf", urdf, "--robust", "--scenarios", "2", "--t-final", "0.2"]
    argv += ["--particles", "4", "--iterations", "2", "--seed", "0", "--no-progress"]
    status, err, text = run_cli(capsys, *argv, "--no-figures", "--out", tmp_path / "none")
    assert status in (0, 3), err  # 3: no feasible gain set at this budget (the notes stand)
    notes = [line for line in err if "vary no payload" in line]
    assert len(notes) == 1 and notes[0].startswith("pdpso: warning: "), err
    assert "'arm2' has no rated payload" in notes[0] and "payload=(lo, hi)" in notes[0]
    assert "--payload LO,HI" in notes[0]
    summary = json.loads((tmp_path / "none" / "summary.json").read_text())
    assert summary["tuning"]["config"]["scenarios"]["notes"] == [
        notes[0][len("pdpso: warning: ") :]
    ]
    robust = summary["tuning"]["robust"]
    assert robust["cost"] == pytest.approx(summary["tuning"]["cost"], rel=1e-12)
    assert "penalties included" in text
    status, err, _ = run_cli(
        capsys, *argv, "--payload", "0,1.5", "--no-figures", "--out", tmp_path / "some"
    )
    assert status in (0, 3) and not any("payload" in line for line in err), err
    summary = json.loads((tmp_path / "some" / "summary.json").read_text())
    assert summary["tuning"]["config"]["scenarios"]["notes"] == []
    assert all(0 <= s["payload"] <= 1.5 for s in summary["tuning"]["robust"]["scenarios"])
