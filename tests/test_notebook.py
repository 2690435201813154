"""The notebook path: objects' HTML tables, the inline viewer, and examples/notebook.ipynb run
headlessly by a Jupyter kernel (its plot, viewer and progress bar), the viewer in Chromium."""

from __future__ import annotations

import base64
import dataclasses
import html
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from browser import find_chromium, orange, screenshots

import pdpso
from pdpso import viz
from pdpso.exceptions import ConfigError

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "notebook.ipynb"


@pytest.fixture(scope="module")
def run(arm):
    exp = pdpso.Experiment(arm=arm, reference=pdpso.sim.Sine([1, 1], [1, 1]), t_final=0.5)
    return exp, pdpso.simulate(exp, pdpso.ComputedTorque(100, 20))


def test_objects_show_as_short_tables(arm, run):
    exp, res = run
    table = arm._repr_html_()
    assert "two_link_arm" in table and "joint1 (revolute)" in table and "continuous" in table
    table = exp._repr_html_()
    assert "Sine(" in table and "0.5 s" in table and "0.001 s" in table and "Sampling" in table
    rms = res.rms()[0]
    table = res._repr_html_()
    assert f"{rms[0]:.4g}" in table and f"{rms[1]:.4g}" in table and "0 of 1" in table
    batch = pdpso.simulate(exp.replace(q0=[[0, 0]] * 10), pdpso.ComputedTorque(100, 20))
    table = dataclasses.replace(batch, diverged=np.ones(10, dtype=bool))._repr_html_()
    assert "10 of 10" in table and "… 2 more" in table and table.count("<td>inf</td>") == 16


def test_a_tuning_shows_its_gains_cost_and_feasibility(arm):
    step = pdpso.Experiment(arm=arm, reference=pdpso.sim.Step(final=[1, 1]), t_final=0.2)
    space = pdpso.SearchSpace(bounds={"kp": (1, 1000), "kd": (1, 100)})
    tuned = pdpso.tune(step, space, optimizer=pdpso.PSOConfig(n_particles=4, iterations=2, seed=0))
    table = tuned._repr_html_()
    assert "pso" in table and "2 (8 evaluations)" in table and f"{tuned.cost:.4g}" in table
    assert f"{tuned.gains['kp'][0]:.4g}" in table and "<td>yes</td>" in table


def test_show_in_a_notebook_draws_the_page_inline(arm, run, capsys, tmp_path):
    _, res = run
    assert viz.show(arm, res, inline=True) is None  # no server: the page goes to the cell
    assert capsys.readouterr().out.startswith("InlinePage(")  # display() outside IPython
    page = viz.embed(viz.export_html(arm, res, tmp_path / "a.html"), height=300)
    srcdoc, style = page._repr_html_().removeprefix('<iframe srcdoc="').split('" style=', 1)
    assert html.unescape(srcdoc) == (tmp_path / "a.html").read_text() and '"' not in srcdoc
    assert "height: 300px" in style
    with pytest.raises(ConfigError, match="height"):
        viz.embed(tmp_path / "a.html", height=0)
    with pytest.raises(ConfigError, match="path"):
        viz.embed(tmp_path / "none.html")


@pytest.mark.slow
def test_example_notebook_runs_headlessly(tmp_path, monkeypatch):
    """examples/notebook.ipynb in a Jupyter kernel: its plot is a PNG, its viewer an iframe that
    Chromium draws, its tuning a progress-bar widget, its objects tables."""
    nbclient = pytest.importorskip("nbclient")
    nbformat = pytest.importorskip("nbformat")
    pytest.importorskip("ipykernel")
    chromium = find_chromium()
    # the kernel runs this interpreter, whatever "python3" kernel the machine has installed
    spec = tmp_path / "jupyter" / "kernels" / "python3" / "kernel.json"
    spec.parent.mkdir(parents=True)
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    spec.write_text(json.dumps({"argv": argv, "display_name": "pdpso", "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(
        notebook, timeout=120, kernel_name="python3", resources={"metadata": {"path": tmp_path}}
    )
    root = str(Path(pdpso.__file__).resolve().parents[1])  # this tree's pdpso in the kernel
    client.execute(env={**os.environ, "PYTHONPATH": root})
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    data = [o.get("data", {}) for o in outputs]
    tables = [d["text/html"] for d in data if "text/html" in d]
    assert any("Arm two_link_arm" in h for h in tables)
    assert any("RMS joint1" in h and "SimResult" in h for h in tables)
    assert any("TuningResult" in h and "feasible" in h for h in tables)
    (png,) = [d["image/png"] for d in data if "image/png" in d]  # plot_result's figure
    assert base64.b64decode(png).startswith(b"\x89PNG")
    assert any("application/vnd.jupyter.widget-view+json" in d for d in data)  # tqdm's bar
    (viewer,) = [h for h in tables if h.startswith("<iframe srcdoc=")]
    page = tmp_path / "viewer.html"
    page.write_text(f"<!DOCTYPE html><html><body style='margin: 0'>{viewer}</body></html>")
    shot = screenshots(chromium, {"viewer": (page, 4000)}, tmp_path)["viewer"]
    assert orange(shot[:480]) > 50  # the paper arm's point masses, inside the 480 px iframe
    assert np.ptp(shot[:480].reshape(-1, 3), axis=0).max() > 100  # a scene, not a blank frame
