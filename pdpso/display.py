"""How pdpso's objects show in a notebook: HTML tables for ``_repr_html_``, PNG for figures.

Jupyter shows an object by its ``_repr_html_`` when it is the last expression of a cell. Each
function here takes one object and reads only its public attributes, so this module imports no
other part of pdpso (it sits at the base of the layers) and the classes attach a function in one
line (``_repr_html_ = arm_html``). The tables say what matters, not every field: the
``repr`` and ``to_dict`` of the objects hold the rest.
"""

from __future__ import annotations

import html
import io
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

#: batch items a result's table lists before it says how many more there are
MAX_ITEMS = 8
_STYLE = "border-collapse: collapse; text-align: left; margin: 0.3em 0;"


def _number(x: Any, unit: str = "") -> str:
    """A value as short text: 4 significant digits for numbers, with its unit."""
    if isinstance(x, bool) or not isinstance(x, int | float | np.integer | np.floating):
        return str(x)
    return f"{float(x):.4g} {unit}".strip()


def _table(title: str, rows: Iterable[tuple[str, Any]], grid: str = "") -> str:
    """A titled two-column table of (label, value) rows, then an optional ``grid`` table."""
    body = "".join(
        f"<tr><th>{html.escape(label)}</th><td>{html.escape(str(value))}</td></tr>"
        for label, value in rows
    )
    return (
        f'<div class="pdpso"><strong>{html.escape(title)}</strong>'
        f'<table style="{_STYLE}">{body}</table>{grid}</div>'
    )


def _grid(header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A table with a header row (joints as columns, one row per item or quantity)."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    return f'<table style="{_STYLE}"><tr>{head}</tr>{body}</table>'


def figure_png(figure: Any) -> bytes:
    """A matplotlib figure as PNG bytes (the ``_repr_png_`` of :mod:`pdpso.plots`' figures)."""
    out = io.BytesIO()
    figure.savefig(out, format="png", dpi=100)
    return out.getvalue()


def _rate(rate: Any) -> str:
    return "continuous" if rate is None else _number(rate, "Hz")


def arm_html(arm: Any) -> str:
    """An :class:`~pdpso.Arm` as a table: name, joints (kind), tool frame, control rate."""
    kinds = ", ".join(f"{n} ({k})" for n, k in zip(arm.joint_names, arm.joint_kinds, strict=True))
    rows = [
        ("joints", f"{arm.nq}: {kinds}"),
        ("tool frame", arm.tool_frame),
        ("control rate", _rate(arm.control_rate)),
    ]
    if arm.locked_joints:
        rows.append(("locked", ", ".join(f"{k} = {v:g}" for k, v in arm.locked_joints.items())))
    return _table(f"Arm {arm.name}", rows)


def experiment_html(experiment: Any) -> str:
    """An :class:`~pdpso.Experiment` as a table: arm, reference, t_final, dt, sampling, plant."""
    rows = [
        ("arm", f"{experiment.arm.name} ({experiment.arm.nq} joints)"),
        (
            "reference",
            repr(experiment.reference) if experiment.reference is not None else "default task",
        ),
        ("t_final", _number(experiment.t_final, "s") if experiment.t_final is not None else "auto"),
        ("dt", _number(experiment.dt, "s")),
        ("sampling", repr(experiment.sampling)),
        ("torque limit", experiment.torque_limit),
    ]
    if experiment.plant is not None:
        rows.append(("plant", experiment.plant.name))
    return _table("Experiment", rows)


def sim_result_html(result: Any) -> str:
    """A :class:`~pdpso.SimResult` as a table: its grid, then the RMS error per joint and
    whether it diverged, one row per batch item (the first :data:`MAX_ITEMS`)."""
    t = np.asarray(result.t)
    rms = result.rms()
    diverged = np.asarray(result.diverged)
    rows = [
        ("items", result.batch_size),
        ("time", f"{_number(t[0])}–{_number(t[-1], 's')}, dt {_number(result.dt, 's')}"),
        ("diverged", f"{int(diverged.sum())} of {result.batch_size}"),
        ("recorded", "time series" if result.recorded else "costs only"),
    ]
    shown = min(result.batch_size, MAX_ITEMS)
    lines = [
        [str(b), *(_number(x) for x in rms[b]), "yes" if diverged[b] else "no"]
        for b in range(shown)
    ]
    if result.batch_size > shown:
        lines.append([f"… {result.batch_size - shown} more", *[""] * (rms.shape[1] + 1)])
    grid = _grid(["item", *(f"RMS {n}" for n in result.joint_names), "diverged"], lines)
    return _table("SimResult", rows, grid)


def tuning_result_html(result: Any, feasible: bool) -> str:
    """A :class:`~pdpso.TuningResult` as a table: method, iterations, cost and feasibility, then
    the gains and the RMS error per joint.

    Args:
        result: the tuning result.
        feasible: whether its cost is below the penalty of an infeasible run (one that leaves a
            limit or a stability margin; :mod:`pdpso.tuning.cost`).
    """
    search = result.search
    rows = [
        ("method", search.method),
        ("iterations", f"{search.n_iterations} ({search.n_evaluations} evaluations)"),
        ("stopped by", search.stop_reason),
        ("cost", f"{_number(result.cost)} (as searched: penalties included)"),
        ("feasible", "yes" if feasible else "no: the best gains leave a limit or a margin"),
        ("wall time", _number(search.wall_time, "s")),
    ]
    names = result.simulation.joint_names
    rms = result.simulation.rms()[0]
    lines = [
        [k, *(_number(g) for g in np.broadcast_to(v, rms.shape))] for k, v in result.gains.items()
    ]
    lines.append(["RMS error", *(_number(x) for x in rms)])
    return _table("TuningResult", rows, _grid(["", *names], lines))
