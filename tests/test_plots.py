"""Tests of pdpso.plots: the figures carry the result arrays, labels with units, and files."""

from __future__ import annotations

import struct
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest

import pdpso
from pdpso import plots
from pdpso.paper import figures

KP, KD = 645.477, 43.905  # the paper's Table 1 PSO gains
LABELS = ["paper PSO gains", "softer PD"]
CASE1_REF = pdpso.sim.Sine(amplitude=[1, 1], omega=[1, 1], phase=[0, np.pi / 2])
CASE2_REF = pdpso.sim.Sine(amplitude=[1, 1], omega=[1, 1], phase=[0, 0])
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
DPI = 50  # small files keep the test fast; layout does not depend on it

EXPECTED_FILES = [
    "fig04_step_response",
    "fig05_cost",
    "fig06_case1_position_link1",
    "fig07_case1_position_link2",
    "fig08_case1_velocity_link1",
    "fig09_case1_velocity_link2",
    "fig10_case1_error_link1",
    "fig11_case1_error_link2",
    "fig12_case2_position_link1",
    "fig13_case2_position_link2",
    "fig14_case2_velocity_link1",
    "fig15_case2_velocity_link2",
    "fig16_case2_error_link1",
    "fig17_case2_error_link2",
    "fig18_case2_disturbance",
    "fig19_case2_torque_link1",
    "fig20_case2_torque_link2",
]


def _controller() -> pdpso.ComputedTorque:
    # two gain sets in one batch: item 0 the paper's, item 1 a softer PD
    return pdpso.ComputedTorque(
        np.array([[KP, KP], [200.0, 200.0]]), np.array([[KD, KD], [20.0, 20.0]])
    )


@pytest.fixture(scope="module")
def case1(arm) -> pdpso.SimResult:
    return pdpso.simulate(
        pdpso.Experiment(arm=arm, reference=CASE1_REF, t_final=2.0, q0=[0.5, 0], v0=[0.1, 0.1]),
        _controller(),
    )


@pytest.fixture(scope="module")
def case2(arm) -> pdpso.SimResult:
    load = pdpso.sim.SineDisturbance([0.4, 0.6], omega=5 * np.pi)
    return pdpso.simulate(
        pdpso.Experiment(
            arm=arm, reference=CASE2_REF, t_final=2.0, q0=[0.5, 0], v0=[0, 0], disturbance=load
        ),
        _controller(),
    )


@pytest.fixture(scope="module")
def step(arm) -> pdpso.SimResult:
    return pdpso.simulate(
        pdpso.Experiment(arm=arm, reference=pdpso.sim.Step(final=[1, 1]), t_final=1.0),
        _controller(),
    )


@pytest.fixture(scope="module")
def pso() -> pdpso.optimizers.SearchResult:
    config = pdpso.PSOConfig(n_particles=8, iterations=15, seed=3)
    return pdpso.minimize(lambda x: (x**2).sum(axis=1) + 1e-3, [(-2, 2), (-2, 2)], config)


def _runs(result: pdpso.SimResult) -> list[tuple[str, pdpso.SimResult, int]]:
    return [(LABELS[i], result, i) for i in range(result.batch_size)]


def _legend(ax) -> list[str]:
    return [text.get_text() for text in ax.get_legend().get_texts()]


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


# --- the paper's set ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper_set(tmp_path_factory, case1, case2, step, pso) -> tuple[Path, dict[str, Path]]:
    folder = tmp_path_factory.mktemp("paper") / "figs"
    results = {"case1": _runs(case1), "case2": {LABELS[0]: (case2, 0), LABELS[1]: (case2, 1)}}
    return folder, figures.paper_figures(results, pso, folder, step_results=step, dpi=DPI)


@pytest.mark.slow
def test_paper_figures_writes_every_file_as_a_png(paper_set):
    folder, out = paper_set
    assert list(out) == EXPECTED_FILES
    assert sorted(p.name for p in folder.iterdir()) == [f"{stem}.png" for stem in EXPECTED_FILES]
    for stem, path in out.items():
        assert path == folder / f"{stem}.png"
        width, height = _png_size(path)
        assert width == pytest.approx(8.0 * DPI, abs=2)  # 8 in wide at DPI
        assert 150 < height < 1200
        assert 5_000 < path.stat().st_size < 1_000_000


@pytest.mark.slow
def test_paper_figures_are_not_blank(paper_set):
    image = pytest.importorskip("PIL.Image")
    for stem in ("fig06_case1_position_link1", "fig18_case2_disturbance"):
        with image.open(paper_set[1][stem]) as png:
            colours = png.convert("RGB").getcolors(maxcolors=100_000)
        assert colours is not None and len(colours) > 20  # lines and text, not a flat fill


def test_paper_figures_skips_what_is_not_given(tmp_path, case1):
    out = figures.paper_figures({"case1": _runs(case1)}, None, tmp_path, dpi=DPI)
    assert list(out) == [name for name in EXPECTED_FILES if "case1" in name]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{n}.png" for n in out)


def test_paper_figures_rejects_bad_results_before_writing(tmp_path, case1):
    with pytest.raises(pdpso.ConfigError, match="results"):
        figures.paper_figures({"case3": _runs(case1)}, None, tmp_path)
    with pytest.raises(ValueError, match="disturbance"):
        figures.paper_figures({"case1": _runs(case1), "case2": _runs(case1)}, None, tmp_path)
    view = case1.item(0)
    first = [a[:, :1] for a in (view.q, view.v, view.tau, view.q_des, view.v_des)]
    one_joint = pdpso.sim.RunView(view.t, *first, None, False)
    with pytest.raises(pdpso.ConfigError, match="2-joint"):
        figures.paper_figures({"case1": [("one joint", one_joint)]}, None, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_paper_figure_titles_carry_the_paper_numbers(tmp_path, case2):
    fig = plots.tracking(_runs(case2), 1, "torque", title="Fig. 20 — Case 2: control torque")
    assert fig.texts[0].get_text() == "Fig. 20 — Case 2: control torque"


# --- tracking ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("quantity", "actual", "desired", "unit"),
    [("position", "q", "q_des", "[rad]"), ("velocity", "v", "v_des", "[rad/s]")],
)
@pytest.mark.parametrize("joint", [0, 1])
def test_tracking_draws_the_reference_once_then_each_run(
    case1, quantity, actual, desired, unit, joint
):
    fig = plots.tracking(_runs(case1), joint, quantity, title="Fig. 6")
    (ax,) = fig.axes
    assert len(ax.lines) == 1 + case1.batch_size
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), case1.t)
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), getattr(case1, desired)[0, :, joint])
    assert ax.lines[0].get_linestyle() == "--" and ax.lines[0].get_color() == "black"
    for i in range(case1.batch_size):
        np.testing.assert_array_equal(
            ax.lines[1 + i].get_ydata(), getattr(case1, actual)[i, :, joint]
        )
    assert _legend(ax) == ["desired", *LABELS]
    assert unit in ax.get_ylabel() and ax.get_xlabel() == "time t [s]"


def test_tracking_error_is_qd_minus_q_with_a_zoom_after_the_transient(case1):
    fig = plots.tracking(_runs(case1), 0, "error", zoom_after=1.0)
    full, zoom = fig.axes
    for ax in (full, zoom):
        for i in range(case1.batch_size):
            expected = case1.q_des[i, :, 0] - case1.q[i, :, 0]
            np.testing.assert_array_equal(ax.lines[i].get_ydata(), expected)
        assert "[rad]" in ax.get_ylabel()
    assert _legend(full) == LABELS
    assert zoom.get_xlim() == (1.0, 2.0)
    late = np.abs(case1.error[:, case1.t > 1.0, 0]).max()
    lo, hi = zoom.get_ylim()
    assert -late * 1.2 < lo and hi < late * 1.2 and hi - lo < 0.1 * np.ptp(full.get_ylim())
    assert (
        lo <= case1.error[:, case1.t >= 1.0, 0].min()
        and case1.error[:, case1.t >= 1.0, 0].max() <= hi
    )


@pytest.mark.parametrize("zoom_after", [None, 5.0])
def test_tracking_error_has_one_panel_without_a_usable_zoom(case1, zoom_after):
    assert len(plots.tracking(_runs(case1), 1, "error", zoom_after=zoom_after).axes) == 1


def test_tracking_torque_plots_tau_in_newton_metres(case2):
    fig = plots.tracking(_runs(case2), "joint2", "torque", zoom_after=0.5)
    full, zoom = fig.axes
    for ax in (full, zoom):
        for i in range(case2.batch_size):
            np.testing.assert_array_equal(ax.lines[i].get_ydata(), case2.tau[i, :, 1])
        assert "[N·m]" in ax.get_ylabel()
    assert _legend(full) == LABELS and zoom.get_xlim() == (0.5, 2.0)
    assert len(plots.tracking(_runs(case2), 1, "torque", zoom_after=None).axes) == 1


def test_tracking_adds_a_reference_only_when_runs_differ(case1, case2):
    fig = plots.tracking([("case 1", case1, 0), ("case 2", case2, 0)], 1, "position")
    (ax,) = fig.axes
    assert len(ax.lines) == 4  # case 1's reference, the two runs, case 2's (cos t vs sin t)
    np.testing.assert_array_equal(ax.lines[3].get_ydata(), case2.q_des[0, :, 1])
    assert _legend(ax)[-1] == "desired (case 2)"


def test_tracking_joint_by_name_equals_by_index(case1):
    by_name = plots.tracking(_runs(case1), "joint2").axes[0].lines[1].get_ydata()
    by_index = plots.tracking(_runs(case1), -1).axes[0].lines[1].get_ydata()
    np.testing.assert_array_equal(by_name, by_index)


def test_tracking_rejects_bad_arguments(case1):
    with pytest.raises(pdpso.ConfigError, match="quantity"):
        plots.tracking(_runs(case1), 0, "acceleration")
    with pytest.raises(pdpso.ConfigError, match="joint"):
        plots.tracking(_runs(case1), 2)
    with pytest.raises(
        pdpso.exceptions.UnknownNameError, match="joint1"
    ):  # the message lists the names
        plots.tracking(_runs(case1), "elbow")
    with pytest.raises(pdpso.ConfigError, match="zoom_after"):
        plots.tracking(_runs(case1), 0, "error", zoom_after="soon")


# --- the forms of `runs` -----------------------------------------------------------------------


def test_runs_forms_agree(case1):
    forms = [
        _runs(case1),
        {LABELS[0]: (case1, 0), LABELS[1]: (case1, 1)},
        [(LABELS[0], case1.item(0)), (LABELS[1], case1.item(1))],
    ]
    for form in forms:
        ax = plots.tracking(form, 0).axes[0]
        assert _legend(ax) == ["desired", *LABELS]
        np.testing.assert_array_equal(ax.lines[2].get_ydata(), case1.q[1, :, 0])


def test_a_batched_result_expands_into_its_items(case1):
    assert _legend(plots.tracking({"gains": case1}, 0).axes[0]) == [
        "desired",
        "gains [0]",
        "gains [1]",
    ]
    assert _legend(plots.tracking(case1, 0).axes[0]) == ["desired", "item 0", "item 1"]
    assert _legend(plots.tracking(case1, 0, labels=LABELS).axes[0]) == ["desired", *LABELS]


def test_bad_runs_are_rejected(case1):
    with pytest.raises(pdpso.ConfigError, match="labels"):
        plots.tracking(case1, 0, labels=["only one"])
    with pytest.raises(pdpso.ConfigError, match="labels"):
        plots.step_response({"a": case1}, labels=["x", "y"])
    with pytest.raises(pdpso.ConfigError, match="at least one run"):
        plots.tracking({}, 0)
    with pytest.raises(pdpso.ConfigError, match="runs"):
        plots.tracking([case1], 0)
    with pytest.raises(pdpso.ConfigError, match="i"):
        plots.tracking([("x", case1, 7)], 0)


def test_a_diverged_run_is_labelled_and_its_nans_are_gaps(case1):
    view = case1.item(0)
    q = view.q.copy()
    q[1500:] = np.nan
    broken = pdpso.sim.RunView(view.t, q, view.v, view.tau, view.q_des, view.v_des, None, True)
    fig = plots.tracking([("blown up", broken)], 0)
    ax = fig.axes[0]
    assert _legend(ax) == ["desired", "blown up (diverged)"]
    assert np.all(np.isfinite(ax.get_ylim()))


# --- the other figures -------------------------------------------------------------------------


def test_step_response_has_a_panel_per_joint(step):
    fig = plots.step_response(step, labels=LABELS, title="Fig. 4 — step")
    assert len(fig.axes) == step.q.shape[2]
    for j, ax in enumerate(fig.axes):
        np.testing.assert_array_equal(ax.lines[0].get_ydata(), np.ones(step.t.size))
        for i in range(step.batch_size):
            np.testing.assert_array_equal(ax.lines[1 + i].get_ydata(), step.q[i, :, j])
        assert "[rad]" in ax.get_ylabel()
    assert _legend(fig.axes[0]) == ["desired", *LABELS]
    assert fig.axes[-1].get_xlabel() == "time t [s]"
    assert fig.texts[0].get_text() == "Fig. 4 — step"


def test_cost_curve_plots_best_and_mean_of_personal_bests(pso):
    for source in (pso, pso.history):
        ax = plots.cost_curve(source, ylabel="cost [rad]").axes[0]
        np.testing.assert_array_equal(ax.lines[0].get_xdata(), np.arange(pso.n_iterations))
        np.testing.assert_array_equal(ax.lines[0].get_ydata(), pso.history.best)
        np.testing.assert_array_equal(ax.lines[1].get_ydata(), pso.history.mean)
        assert ax.get_yscale() == "log" and ax.get_ylabel() == "cost [rad]"
        assert ax.get_xlabel().startswith("iteration")
        assert _legend(ax) == ["global best", "mean of personal bests"]
    assert plots.cost_curve(pso, log=False).axes[0].get_yscale() == "linear"


def test_cost_curve_draws_infinite_costs_as_gaps_and_falls_back_to_linear():
    history = pdpso.optimizers.SearchHistory(
        best=np.array([1.0, 0.0, -1.0]),
        mean=np.array([np.inf, 2.0, 1.0]),
        median=np.zeros(3),
        diversity=np.zeros(3),
    )
    ax = plots.cost_curve(history).axes[0]
    assert ax.get_yscale() == "linear"  # a cost <= 0 has no logarithm
    np.testing.assert_array_equal(ax.lines[1].get_ydata(), [np.nan, 2.0, 1.0])
    with pytest.raises(pdpso.ConfigError, match="pso_result"):
        plots.cost_curve([1.0, 0.5])


def test_disturbance_is_the_papers_equation_21(case2):
    fig = plots.disturbance(case2, item=1, title="Fig. 18")
    (ax,) = fig.axes
    for j, amplitude in enumerate([0.4, 0.6]):
        np.testing.assert_array_equal(ax.lines[j].get_ydata(), case2.tau_load[1, :, j])
        np.testing.assert_allclose(ax.lines[j].get_ydata(), amplitude * np.sin(5 * np.pi * case2.t))
    assert "[N·m]" in ax.get_ylabel() and ax.get_xlabel() == "time t [s]"
    assert _legend(ax) == ["link 1 (joint1)", "link 2 (joint2)"]


def test_disturbance_needs_a_load(case1):
    with pytest.raises(pdpso.ConfigError, match="disturbance"):
        plots.disturbance(case1)


def test_plot_result_overview(case2):
    fig = plots.plot_result(case2, item=1)
    position, error, torque = fig.axes
    for j in range(2):
        np.testing.assert_array_equal(position.lines[2 * j].get_ydata(), case2.q[1, :, j])
        np.testing.assert_array_equal(position.lines[2 * j + 1].get_ydata(), case2.q_des[1, :, j])
        np.testing.assert_array_equal(error.lines[j].get_ydata(), case2.error[1, :, j])
        np.testing.assert_array_equal(torque.lines[j].get_ydata(), case2.tau[1, :, j])
    assert ["[rad]" in position.get_ylabel(), "[rad]" in error.get_ylabel()] == [True, True]
    assert "[N·m]" in torque.get_ylabel() and torque.get_xlabel() == "time t [s]"
    assert plots.plot_result(case2.item(0)).axes[0].lines[0].get_ydata()[0] == 0.5


def test_save_figure_creates_folders_and_reports_unwritable_paths(tmp_path, case1):
    fig = plots.plot_result(case1)
    path = plots.save_figure(fig, tmp_path / "a" / "b" / "run.png", dpi=DPI)
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    (tmp_path / "file").write_text("not a folder")
    with pytest.raises(pdpso.ConfigError, match="path"):
        plots.save_figure(fig, tmp_path / "file" / "run.png")


def test_no_global_matplotlib_state_is_touched(tmp_path, case2, pso):
    before = dict(matplotlib.rcParams)
    had_pyplot = "matplotlib.pyplot" in sys.modules
    backend = matplotlib.get_backend()
    for fig in (plots.tracking(_runs(case2), 0, "error"), plots.cost_curve(pso)):
        plots.save_figure(fig, tmp_path / "fig.png", dpi=DPI)
    assert dict(matplotlib.rcParams) == before
    assert matplotlib.get_backend() == backend
    assert ("matplotlib.pyplot" in sys.modules) == had_pyplot


def test_prismatic_joints_are_labelled_in_metres_and_newtons(case1):
    assert case1.info["units"] == ["rad", "rad"]
    mixed = case1.take([0])
    mixed.info = {**case1.info, "units": ["rad", "m"]}  # joint 2 as a prismatic joint
    fig = plots.tracking(mixed, joint=1, quantity="torque", zoom_after=None)
    assert fig.axes[0].get_ylabel().endswith("[N]")
    fig = plots.tracking(mixed, joint=0, quantity="velocity")
    assert fig.axes[0].get_ylabel().endswith("[rad/s]")
    fig = plots.plot_result(mixed)
    assert "[rad or m]" in fig.axes[0].get_ylabel() and "[N·m or N]" in fig.axes[2].get_ylabel()
    fig = plots.step_response(mixed)
    assert fig.axes[1].get_ylabel().endswith("[m]")
    matplotlib.pyplot.close("all")


def test_cost_curve_marks_the_penalty_level_when_the_search_reached_it():
    """An infeasible search's costs lie at or above the penalty: a dashed line marks it; a
    feasible one's never reach it, and no line is drawn."""
    infeasible = pdpso.optimizers.SearchHistory(
        best=np.array([1500.0, 1200.0, 1100.0]),
        mean=np.array([2000.0, 1500.0, 1300.0]),
        median=np.array([1800.0, 1400.0, 1200.0]),
        diversity=np.ones(3),
    )
    labels = [ln.get_label() for ln in plots.cost_curve(infeasible, penalty=1e3).axes[0].lines]
    assert labels[-1] == "penalty: infeasible above" and len(labels) == 3
    feasible = pdpso.optimizers.SearchHistory(
        best=np.array([0.3, 0.2, 0.1]),
        mean=np.array([0.5, 0.3, 0.2]),
        median=np.array([0.4, 0.3, 0.2]),
        diversity=np.ones(3),
    )
    assert len(plots.cost_curve(feasible, penalty=1e3).axes[0].lines) == 2
