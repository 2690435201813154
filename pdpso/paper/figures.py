"""The paper's figures 4–20 as PNG files with stable names (:func:`paper_figures`), drawn with
:mod:`pdpso.plots`: the step response, the cost per iteration and, per case, each link's
position, velocity, error and torque, and case 2's disturbance."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from matplotlib.figure import Figure

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError
from pdpso.optimizers import SearchHistory, SearchResult
from pdpso.plots import (
    Runs,
    _as_runs,
    _disturbance,
    _n_joints,
    _tracking,
    cost_curve,
    save_figure,
    step_response,
)

# (figure number, quantity, joint) of each case's per-link figures, in the paper's order
_CASE_FIGURES = {
    "case1": ((6, "position", 0), (7, "position", 1), (8, "velocity", 0), (9, "velocity", 1),
              (10, "error", 0), (11, "error", 1)),
    "case2": ((12, "position", 0), (13, "position", 1), (14, "velocity", 0), (15, "velocity", 1),
              (16, "error", 0), (17, "error", 1), (19, "torque", 0), (20, "torque", 1)),
}  # fmt: skip
_CASE_TITLES = {"case1": "Case 1", "case2": "Case 2 (with disturbance)"}
_WORDS = {"position": "position tracking", "velocity": "velocity tracking",
          "error": "position error", "torque": "control torque"}  # fmt: skip


@strict_keywords
def paper_figures(
    results: Mapping[str, Runs],
    pso_result: SearchResult | SearchHistory | None,
    out_dir: str | Path,
    step_results: Runs | None = None,
    *,
    dpi: int = 150,
    zoom_after: float | None = 1.0,
    cost_label: str = "cost",
) -> dict[str, Path]:
    """Write the paper's figures 4–20 as PNG files with stable names.

    Args:
        results: ``{"case1": runs, "case2": runs}``, each ``runs`` as in the module docstring,
            typically ``{label: SimResult}`` with one entry per gain set, e.g.
            ``{"paper PSO gains": r1, "PSO gains found here": r2, "Ziegler–Nichols PID": r3}``.
            Case 1: q_d = [sin t, cos t] (Figs. 6–11); case 2: q_d = [sin t, sin t] with the
            disturbance (Figs. 12–17, 18 from its first run that has one, 19–20). A missing case
            is skipped. Runs must be of a 2-joint arm (the paper's numbering).
        pso_result: the tuning's PSO result or history (Fig. 5); None skips it.
        out_dir: folder to write into (created if missing).
        step_results: runs with a step reference (Fig. 4); None skips it.
        dpi: resolution of the PNGs.
        zoom_after: zoom panel of the error and torque figures, see :func:`tracking`.
        cost_label: cost axis label of Fig. 5.

    Returns:
        File stem -> path, in figure order: ``fig04_step_response``, ``fig05_cost``,
        ``fig06_case1_position_link1``, ``fig07_case1_position_link2``,
        ``fig08_case1_velocity_link1``, …, ``fig11_case1_error_link2``,
        ``fig12_case2_position_link1``, …, ``fig17_case2_error_link2``,
        ``fig18_case2_disturbance``, ``fig19_case2_torque_link1``, ``fig20_case2_torque_link2``.

    Raises:
        ConfigError: unknown case names, runs that are not of a 2-joint arm, or case 2 runs
            without a disturbance.
    """
    if not isinstance(results, Mapping) or not set(results) <= set(_CASE_FIGURES):
        got = list(results) if isinstance(results, Mapping) else results
        raise ConfigError("results", "a mapping with keys among 'case1', 'case2'", got)
    # validate everything before writing anything, so a bad call leaves no partial set behind
    cases = {case: _as_runs(results[case]) for case in _CASE_FIGURES if case in results}
    for case, runs in cases.items():
        if _n_joints(runs) != 2:
            raise ConfigError(f"results[{case!r}]", "runs of a 2-joint arm", _n_joints(runs))
    loaded = [r for r in cases.get("case2", []) if r.view.tau_load is not None]
    if "case2" in cases and not loaded:
        expected = "runs simulated with a disturbance (tau_load set)"
        raise ConfigError("results['case2']", expected, [r.label for r in cases["case2"]])

    out = Path(out_dir)
    written: dict[str, Path] = {}

    def write(stem: str, fig: Figure) -> None:
        written[stem] = save_figure(fig, out / f"{stem}.png", dpi=dpi)

    if step_results is not None:
        write("fig04_step_response", step_response(step_results, title="Fig. 4 — Step response"))
    if pso_result is not None:
        fig = cost_curve(pso_result, title="Fig. 5 — PSO cost", ylabel=cost_label)
        write("fig05_cost", fig)
    for case, runs in cases.items():
        for number, quantity, j in _CASE_FIGURES[case]:
            title = f"Fig. {number} — {_CASE_TITLES[case]}: {_WORDS[quantity]}, link {j + 1}"
            fig = _tracking(runs, j, quantity, title, zoom_after)
            write(f"fig{number:02d}_{case}_{quantity}_link{j + 1}", fig)
    if loaded:
        title = f"Fig. 18 — {_CASE_TITLES['case2']}: disturbance torque ({loaded[0].label})"
        write("fig18_case2_disturbance", _disturbance(loaded[0], title))
    return dict(sorted(written.items()))
