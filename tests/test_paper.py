"""`pdpso reproduce --quick`: a complete, valid results folder."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import pdpso
from pdpso.cli import main
from pdpso.paper import CASES
from pdpso.paper.report import FIGURE_TITLES

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore::DeprecationWarning")]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("paper")
    assert main(["reproduce", "--quick", "--out", str(out), "--no-progress"]) == 0
    return out


def test_summary_is_complete(quick_run):
    s = json.loads((quick_run / "summary.json").read_text())
    assert s["settings"]["quick"] is True
    names = {(c["trajectory"], c["gain_set"]) for c in s["cases"]}
    assert names == {
        (case, g) for case in ("case1", "case2") for g in ("paper-pso", "pso-here", "paper-zn")
    }
    for c in s["cases"]:
        assert set(c) >= {
            "name",
            "trajectory",
            "gains",
            "t_final",
            "dt",
            "q0",
            "v0",
            "disturbance",
            "rms",
        }
        assert set(c["gains"]) == {"kp", "kd", "ki"}
        assert c["disturbance"] == (c["trajectory"] == "case2")
        assert len(c["rms"]) == 2 and all(np.isfinite(c["rms"]))
    tuning = s["tuning"]
    assert tuning["search"]["n_iterations"] == 30
    # every run of the reproduction is an experiment that can be rebuilt and re-run
    for name in ("tuning", "case1", "case2"):
        exp = pdpso.Experiment.from_dict(s["experiments"][name])
        assert exp.to_dict() == s["experiments"][name]
    rerun = pdpso.simulate(
        pdpso.Experiment.from_dict(s["experiments"]["tuning"]),
        pdpso.ComputedTorque(tuning["gains"]["kp"], tuning["gains"]["kd"]),
        record=False,
    )
    assert rerun.rms().sum() == pytest.approx(tuning["cost"], rel=1e-12)
    assert 1 <= tuning["gains"]["kp"][0] <= 1000
    assert s["paper"]["table1"]["pso"] == {"kp": 645.477, "kd": 43.905}


def test_rms_in_summary_matches_saved_results(quick_run):
    s = json.loads((quick_run / "summary.json").read_text())
    for case in CASES:
        res = pdpso.SimResult.load(quick_run / f"{case.name}.npz")
        rows = [c for c in s["cases"] if c["trajectory"] == case.name]
        np.testing.assert_allclose([c["rms"] for c in rows], res.rms(), rtol=1e-12)
        # eq. (17) by hand from the stored series
        e = res.q_des - res.q
        np.testing.assert_allclose(np.sqrt(np.mean(e[:, 1:] ** 2, axis=1)), res.rms(), rtol=1e-12)


def test_all_figures_written(quick_run):
    s = json.loads((quick_run / "summary.json").read_text())
    figures = s["files"]["figures"]
    assert set(figures) == set(FIGURE_TITLES)
    for rel in figures.values():
        with Image.open(quick_run / rel) as img:
            assert img.format == "PNG" and img.width >= 600


def test_report_and_animations(quick_run):
    """The report states this run's numbers, read from its summary."""
    text = (quick_run / "report.md").read_text()
    s = json.loads((quick_run / "summary.json").read_text())
    kp, kd = s["tuning"]["gains"]["kp"][0], s["tuning"]["gains"]["kd"][0]
    assert f"| **here, PSO** | **{kp:.3f}** | **{kd:.3f}** | – |" in text
    for c in s["cases"]:
        row = f"| {c['trajectory']} | {c['gain_set']} | " + " / ".join(f"{x:.4g}" for x in c["rms"])
        assert row in text, row
    solver = s["tuning"]["config"]["solver"]
    assert f"{solver['error_control']} error control" in text
    assert "## Discussion" in text
    for name in s["files"]["animations"].values():
        assert (quick_run / name).stat().st_size > 10_000
