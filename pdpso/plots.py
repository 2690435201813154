"""Figures of closed-loop runs and of searches (cost per iteration): the paper's Figs. 4–20.

Every function returns a :class:`matplotlib.figure.Figure` drawn on its own Agg canvas: pyplot is
never imported, no window opens, no global style or backend is changed, and a figure is freed
when the caller drops it; a notebook shows it inline. :func:`save_figure` writes one to disk.

Several runs can be overlaid. Wherever a function takes ``runs`` it accepts:

- a :class:`~pdpso.SimResult`: each batch item is a run (labels from ``labels`` or ``item i``);
- a :class:`~pdpso.sim.RunView` (one run);
- a mapping ``label -> SimResult | RunView | (SimResult, item)``; a SimResult with B > 1 items
  becomes the runs ``label [0]``, ``label [1]``, …;
- a sequence of ``(label, SimResult)``, ``(label, SimResult, item)`` or ``(label, RunView)``.

Line order, which the tests rely on: in :func:`tracking` and :func:`step_response` panels with a
reference, ``lines[0]`` is the reference (dashed black, drawn once) and ``lines[1 + i]`` is run
``i``; references of later runs that differ from the first are appended after the runs. Error and
torque panels have no reference: ``lines[i]`` is run ``i``.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from pdpso.checks import strict_keywords
from pdpso.display import figure_png
from pdpso.exceptions import ConfigError, UnknownNameError
from pdpso.files import atomic_write
from pdpso.optimizers import SearchHistory, SearchResult
from pdpso.sim.result import RunView, SimResult

__all__ = [
    "QUANTITIES",
    "cost_curve",
    "disturbance",
    "plot_result",
    "save_figure",
    "step_response",
    "tracking",
]

Array = np.ndarray
Quantity = Literal["position", "velocity", "error", "torque"]
RunLike = SimResult | RunView | tuple[SimResult, int]
Runs = (
    SimResult
    | RunView
    | Mapping[str, RunLike]
    | Sequence[tuple[str, SimResult] | tuple[str, SimResult, int] | tuple[str, RunView]]
)

QUANTITIES: tuple[str, ...] = ("position", "velocity", "error", "torque")

_TITLE_SIZE = 13
_LABEL_SIZE = 12
_TICK_SIZE = 10
_LEGEND_SIZE = 10
_WIDTH = 8.0
_PANEL_HEIGHT = 3.2
_ZOOMED = ("error", "torque")  # quantities whose initial transient hides the rest
_REFERENCE_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.4, "zorder": 3}


@dataclass(frozen=True)
class _Quantity:
    word: str  # "position"
    symbol: str  # mathtext symbol without the joint index
    unit: str
    actual: str  # RunView attribute plotted per run
    desired: str | None  # RunView attribute of the reference, if any

    def ylabel(self, j: int, unit: str | None = None) -> str:
        unit = unit or self.unit
        if self.actual == "error":
            return f"error $e_{j + 1} = q_{{{j + 1},d}} - q_{j + 1}$ [{unit}]"
        return f"{self.word} ${self.symbol}_{j + 1}$ [{unit}]"


_QUANTITY = {
    "position": _Quantity("position", "q", "rad", "q", "q_des"),
    "velocity": _Quantity("velocity", r"\dot{q}", "rad/s", "v", "v_des"),
    "error": _Quantity("position error", "e", "rad", "error", None),
    "torque": _Quantity("control torque", r"\tau", "N·m", "tau", None),
}


@dataclass(frozen=True)
class _Run:
    label: str
    view: RunView
    joint_names: list[str]
    units: tuple[str, ...] = ()  # each joint's position unit, "rad" or "m" (none known: rad)

    def unit(self, j: int, quantity: str = "position") -> str:
        """Joint j's unit of a quantity: a prismatic joint's are m, m/s and N."""
        prismatic = j < len(self.units) and self.units[j] == "m"
        return {
            "position": ("rad", "m"),
            "error": ("rad", "m"),
            "velocity": ("rad/s", "m/s"),
            "torque": ("N·m", "N"),
        }[quantity][prismatic]

    def units_of(self, quantity: str) -> str:
        """The unit of every joint's quantity, or "rad or m" (etc.) when they differ."""
        found = dict.fromkeys(self.unit(j, quantity) for j in range(len(self.joint_names)))
        return " or ".join(found)


# --- public figures ------------------------------------------------------------------------


@strict_keywords
def tracking(
    runs: Runs,
    joint: int | str = 0,
    quantity: Quantity = "position",
    *,
    title: str | None = None,
    zoom_after: float | None = 1.0,
    labels: Sequence[str] | None = None,
) -> Figure:
    """One joint's desired vs actual position or velocity, its error, or its torque, per run.

    Args:
        runs: the runs to overlay (see the module docstring).
        joint: joint index (0-based; "link j+1" in the paper's words) or joint name.
        quantity: ``"position"`` q and q_d [rad], ``"velocity"`` q̇ and q̇_d [rad/s],
            ``"error"`` e = q_d − q [rad] or ``"torque"`` the controller's τ [N·m].
        title: figure title, e.g. ``"Fig. 6 — Case 1: position tracking, link 1"``; default
            names the quantity and the joint.
        zoom_after: for ``"error"`` and ``"torque"``: add a second panel showing
            t > ``zoom_after`` [s] with its own y scale, since the initial transient dwarfs the
            steady error and the disturbance's ripple. None (or runs shorter than that) gives
            one panel.
        labels: run labels, only when ``runs`` is a single SimResult or RunView.

    Returns:
        The figure; ``fig.axes[0]`` is the full time span, ``fig.axes[1]`` the zoom if any.

    Raises:
        ConfigError: unknown ``quantity``, bad ``runs``/``labels``/``zoom_after``.
        UnknownNameError: a joint name that the arm does not have.
    """
    return _tracking(_as_runs(runs, labels), joint, quantity, title, zoom_after)


def _tracking(
    items: list[_Run], joint: int | str, quantity: str, title: str | None, zoom_after: float | None
) -> Figure:
    if quantity not in _QUANTITY:
        raise ConfigError("quantity", "one of " + ", ".join(map(repr, QUANTITIES)), quantity)
    spec = _QUANTITY[quantity]
    j, name = _joint(items, joint)
    t_end = max(float(r.view.t[-1]) for r in items)
    zoom = None
    if quantity in _ZOOMED and zoom_after is not None:
        zoom = _finite("zoom_after", zoom_after)
        if zoom >= t_end:
            zoom = None
    # the zoom panel has its own x range, so the panels do not share x
    fig, axes = _figure(2 if zoom is not None else 1, sharex=False)
    for ax in axes:
        _draw_joint(ax, items, j, spec)
        ax.set_ylabel(spec.ylabel(j, items[0].unit(j, quantity)), fontsize=_LABEL_SIZE)
    if zoom is not None:
        _zoom(axes[1], zoom, t_end)
        axes[1].set_title(f"zoom: t > {zoom:g} s", fontsize=_LABEL_SIZE)
    axes[0].legend(fontsize=_LEGEND_SIZE, loc="best")
    for ax in axes:
        ax.set_xlabel("time t [s]", fontsize=_LABEL_SIZE)
    default = f"{spec.word.capitalize()} of link {j + 1} ({name})"
    if spec.desired is not None:
        default = f"{spec.word.capitalize()} tracking of link {j + 1} ({name})"
    fig.suptitle(title or default, fontsize=_TITLE_SIZE)
    return fig


@strict_keywords
def step_response(
    result: Runs,
    labels: Sequence[str] | None = None,
    title: str = "Step response",
) -> Figure:
    """Joint positions vs time with the reference (the paper's Fig. 4), one panel per joint.

    Args:
        result: the runs to overlay (see the module docstring), e.g. one SimResult whose batch
            items are several gain sets, or ``{"PSO gains": res1, "Ziegler–Nichols": res2}``.
        labels: run labels, only when ``result`` is a single SimResult or RunView.
        title: figure title.

    Returns:
        The figure; ``fig.axes[j]`` is joint j (lines: reference, then the runs).
    """
    items = _as_runs(result, labels)
    n = _n_joints(items)
    fig, axes = _figure(n)
    for j, ax in enumerate(axes):
        _draw_joint(ax, items, j, _QUANTITY["position"])
        ax.set_ylabel(f"link {j + 1}: $q_{j + 1}$ [{items[0].unit(j)}]", fontsize=_LABEL_SIZE)
    axes[0].legend(fontsize=_LEGEND_SIZE, loc="best")
    axes[-1].set_xlabel("time t [s]", fontsize=_LABEL_SIZE)
    fig.suptitle(title, fontsize=_TITLE_SIZE)
    return fig


@strict_keywords
def cost_curve(
    pso_result: SearchResult | SearchHistory,
    log: bool = True,
    *,
    title: str = "PSO cost",
    ylabel: str = "cost",
    show_mean: bool = True,
    penalty: float | None = None,
) -> Figure:
    """Best cost per iteration (the paper's Fig. 5), with the mean of the personal bests.

    Args:
        pso_result: a :class:`~pdpso.optimizers.SearchResult`, its
            :class:`~pdpso.optimizers.SearchHistory`, or any object
            whose ``search`` attribute is a SearchResult (a :class:`pdpso.tuning.TuningResult`).
        log: logarithmic cost axis; ignored (linear axis) when a plotted cost is <= 0.
        title: figure title.
        ylabel: cost axis label; give the cost's unit, e.g. ``"Σ RMS error [rad]"``.
        show_mean: also draw the mean of the personal-best costs (lighter).
        penalty: the cost from which a gain set is infeasible (``pdpso.tuning.cost.PENALTY``):
            a dashed line marks it when a plotted cost reaches it; None: no line.

    Returns:
        The figure; ``fig.axes[0].lines[0]`` is the best cost, ``lines[1]`` the mean. Iteration
        0 is the initial swarm; non-finite costs are drawn as gaps (NaN).
    """
    history = _history(pso_result)
    x = np.arange(len(history.best))
    fig, (ax,) = _figure(1)
    best = _gaps(history.best)
    ax.plot(x, best, color="C0", linewidth=2.0, label="global best")
    mean = _gaps(history.mean) if show_mean else best[:0]
    if show_mean:
        ax.plot(x, mean, color="C0", alpha=0.4, linewidth=1.2, label="mean of personal bests")
    values = np.concatenate([best, mean])
    values = values[np.isfinite(values)]
    if penalty is not None and values.size and values.max() >= penalty:
        ax.axhline(penalty, color="C3", linestyle="--", label="penalty: infeasible above")
    if log and values.size and np.all(values > 0):
        ax.set_yscale("log")
    ax.set_xlabel("iteration (swarm evaluation)", fontsize=_LABEL_SIZE)
    ax.set_ylabel(ylabel, fontsize=_LABEL_SIZE)
    ax.legend(fontsize=_LEGEND_SIZE, loc="best")
    fig.suptitle(title, fontsize=_TITLE_SIZE)
    return fig


@strict_keywords
def disturbance(
    result: SimResult | RunView, item: int = 0, *, title: str = "Disturbance torque"
) -> Figure:
    """The torque on the plant, τ_d (plus friction, if any), per joint vs time (Fig. 18).

    Args:
        result: a run simulated with a ``disturbance`` (or ``friction``): its ``tau_load``.
        item: batch item, when ``result`` is a SimResult.
        title: figure title.

    Returns:
        The figure; ``fig.axes[0].lines[j]`` is joint j's τ_d [N·m].

    Raises:
        ConfigError: the run carries no ``tau_load``.
    """
    (run,) = _as_runs(result if isinstance(result, RunView) else [("run", result, item)])
    return _disturbance(run, title)


def _disturbance(run: _Run, title: str) -> Figure:
    if run.view.tau_load is None:
        raise ConfigError("result", "a run simulated with a disturbance (tau_load set)", None)
    fig, (ax,) = _figure(1)
    for j, name in enumerate(run.joint_names):
        ax.plot(run.view.t, run.view.tau_load[:, j], color=f"C{j}", label=f"link {j + 1} ({name})")
    ax.set_xlabel("time t [s]", fontsize=_LABEL_SIZE)
    ax.set_ylabel(r"disturbance torque $\tau_d$ [N·m]", fontsize=_LABEL_SIZE)
    ax.legend(fontsize=_LEGEND_SIZE, loc="best")
    fig.suptitle(title, fontsize=_TITLE_SIZE)
    return fig


@strict_keywords
def plot_result(result: SimResult | RunView, item: int = 0, *, title: str | None = None) -> Figure:
    """Overview of one run: positions with references, errors and torques, all joints.

    Args:
        result: a recorded run.
        item: batch item, when ``result`` is a SimResult.
        title: figure title (default notes a diverged run).

    Returns:
        The figure with three panels sharing the time axis. ``axes[0].lines[2j]`` is q_j and
        ``lines[2j + 1]`` its reference (dashed, same colour); ``axes[1].lines[j]`` is e_j;
        ``axes[2].lines[j]`` is τ_j.
    """
    (run,) = _as_runs(result if isinstance(result, RunView) else [("run", result, item)])
    view = run.view
    fig, axes = _figure(3)
    for j, name in enumerate(run.joint_names):
        color, link = f"C{j}", f"link {j + 1} ({name})"
        axes[0].plot(view.t, view.q[:, j], color=color, label=link)
        axes[0].plot(view.t, view.q_des[:, j], color=color, linestyle="--", alpha=0.7)
        axes[1].plot(view.t, view.error[:, j], color=color, label=link)
        axes[2].plot(view.t, view.tau[:, j], color=color, label=link)
    axes[0].plot([], [], color="black", linestyle="--", alpha=0.7, label="desired")
    axes[0].set_ylabel(f"position $q$ [{run.units_of('position')}]", fontsize=_LABEL_SIZE)
    axes[1].set_ylabel(f"error $e = q_d - q$ [{run.units_of('error')}]", fontsize=_LABEL_SIZE)
    axes[2].set_ylabel(rf"torque $\tau$ [{run.units_of('torque')}]", fontsize=_LABEL_SIZE)
    axes[2].set_xlabel("time t [s]", fontsize=_LABEL_SIZE)
    axes[0].legend(fontsize=_LEGEND_SIZE, loc="best")
    default = "Closed-loop run" + (" (diverged)" if view.diverged else "")
    fig.suptitle(title or default, fontsize=_TITLE_SIZE)
    return fig


@strict_keywords
def save_figure(fig: Figure, path: str | Path, dpi: int = 150) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix, PNG by default); returns the path.

    Missing parent folders are created. The figure is drawn in memory, then written atomically
    (:func:`pdpso.files.atomic_write`): a crash or a full disk leaves the previous file whole.

    Args:
        fig: the figure.
        path: the file to write; its suffix (``.png``, ``.pdf``, ``.svg``, ...) is the format.
        dpi: resolution of raster formats [dots per inch].

    Raises:
        ConfigError: ``path`` cannot be written, or its suffix is not a format matplotlib writes.
    """
    path = Path(path)
    fmt = path.suffix.removeprefix(".").lower() or "png"
    if fmt not in (formats := fig.canvas.get_supported_filetypes()):
        raise ConfigError("path", f"a file name ending in one of {sorted(formats)}", str(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError("path", "a folder that can be made", f"{path} ({e.strerror})") from e
    image = io.BytesIO()  # matplotlib's PNG writer fails obscurely on a full disk: not here
    fig.savefig(image, dpi=dpi, format=fmt)
    try:
        atomic_write(path, image.getvalue())
    except ConfigError as e:  # it names the file; the argument is `path`
        raise ConfigError("path", "a writable file path", f"{path} ({e.got})") from e
    return path


# --- helpers -------------------------------------------------------------------------------


class _Figure(Figure):  # on its own Agg canvas: no pyplot, registry or backend switch
    _repr_png_ = figure_png  # so a notebook shows it by itself


def _figure(rows: int, sharex: bool = True) -> tuple[Figure, list[Axes]]:
    fig = _Figure(figsize=(_WIDTH, 1.3 + _PANEL_HEIGHT * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = list(np.atleast_1d(fig.subplots(rows, 1, sharex=sharex, squeeze=False)[:, 0]))
    for ax in axes:
        ax.grid(True, alpha=0.35)
        ax.tick_params(labelsize=_TICK_SIZE)
    return fig, axes


def _draw_joint(ax: Axes, runs: list[_Run], j: int, spec: _Quantity) -> None:
    """Reference of the first run (if any), every run, then references that differ."""
    references: list[tuple[Array, Array]] = []
    if spec.desired is not None:
        first = runs[0].view
        ax.plot(first.t, getattr(first, spec.desired)[:, j], label="desired", **_REFERENCE_STYLE)
        references.append((first.t, getattr(first, spec.desired)[:, j]))
    for i, run in enumerate(runs):
        label = run.label + (" (diverged)" if run.view.diverged else "")
        ax.plot(run.view.t, getattr(run.view, spec.actual)[:, j], color=f"C{i}", label=label)
    if spec.desired is None:
        return
    for run in runs[1:]:
        t, ref = run.view.t, getattr(run.view, spec.desired)[:, j]
        if not any(t.shape == t0.shape and np.allclose(ref, r0) for t0, r0 in references):
            ax.plot(t, ref, label=f"desired ({run.label})", **{**_REFERENCE_STYLE, "color": "0.5"})
            references.append((t, ref))


def _zoom(ax: Axes, after: float, t_end: float) -> None:
    """Limit ``ax`` to t in [after, t_end] and fit its y range to the data there."""
    ax.set_xlim(after, t_end)
    window = [
        line.get_ydata()[(line.get_xdata() >= after) & (line.get_xdata() <= t_end)]
        for line in ax.lines
    ]
    values = np.concatenate([np.asarray(w, dtype=float) for w in window]) if window else []
    values = values[np.isfinite(values)] if len(values) else values
    if len(values):
        lo, hi = float(values.min()), float(values.max())
        pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1e-12)
        ax.set_ylim(lo - pad, hi + pad)


def _as_runs(runs: Runs, labels: Sequence[str] | None = None) -> list[_Run]:
    expected = (
        "a SimResult, a RunView, a mapping label -> SimResult | RunView | (SimResult, item), "
        "or a sequence of (label, SimResult[, item]) / (label, RunView)"
    )
    if isinstance(runs, SimResult | RunView):
        out = _expand(None, runs)
        if labels is not None:
            labels = list(labels)
            if len(labels) != len(out):
                raise ConfigError("labels", f"{len(out)} labels, one per run", labels)
            out = [
                _Run(str(lab), r.view, r.joint_names, r.units)
                for lab, r in zip(labels, out, strict=True)
            ]
        return out
    if labels is not None:
        raise ConfigError("labels", "None when the runs carry their own labels", labels)
    if isinstance(runs, Mapping):
        entries = [(label, value) for label, value in runs.items()]
    elif isinstance(runs, Sequence) and not isinstance(runs, str):
        entries = []
        for entry in runs:
            if not (isinstance(entry, tuple) and len(entry) in (2, 3)):
                raise ConfigError("runs", expected, entry)
            entries.append((entry[0], entry[1] if len(entry) == 2 else (entry[1], entry[2])))
    else:
        raise ConfigError("runs", expected, runs)
    out = [run for label, value in entries for run in _expand(str(label), value)]
    if not out:
        raise ConfigError("runs", "at least one run", runs)
    sizes = [(r.label, r.view.q.shape[1]) for r in out]
    if len({n for _, n in sizes}) != 1:
        raise ConfigError("runs", "runs of arms with the same number of joints", sizes)
    return out


def _expand(label: str | None, value: RunLike) -> list[_Run]:
    """One entry of ``runs`` -> its runs (a SimResult without an item gives all its items)."""
    if isinstance(value, RunView):
        names = [f"joint{j + 1}" for j in range(value.q.shape[1])]
        return [_Run(label or "run", value, names)]
    if isinstance(value, tuple) and len(value) == 2 and isinstance(value[0], SimResult):
        result, item = value
        units = tuple(result.info.get("units") or ())
        return [_Run(label or f"item {item}", result.item(item), list(result.joint_names), units)]
    if isinstance(value, SimResult):
        b = value.batch_size
        if b == 1:
            names = [label or "run"]
        else:
            names = [f"item {i}" if label is None else f"{label} [{i}]" for i in range(b)]
        units = tuple(value.info.get("units") or ())
        return [_Run(names[i], value.item(i), list(value.joint_names), units) for i in range(b)]
    raise ConfigError(f"runs[{label!r}]", "a SimResult, a RunView or (SimResult, item)", value)


def _n_joints(runs: list[_Run]) -> int:
    return int(runs[0].view.q.shape[1])


def _joint(runs: list[_Run], joint: int | str) -> tuple[int, str]:
    names = runs[0].joint_names
    if isinstance(joint, str):
        if joint not in names:
            raise UnknownNameError("joint", joint, names)
        return names.index(joint), joint
    n = len(names)
    if isinstance(joint, bool) or not isinstance(joint, int | np.integer) or not -n <= joint < n:
        raise ConfigError("joint", f"a joint index in [0, {n}) or a name in {names}", joint)
    j = int(joint) % n
    return j, names[j]


def _history(value: SearchResult | SearchHistory) -> SearchHistory:
    if isinstance(value, SearchHistory):
        return value
    if isinstance(value, SearchResult):
        return value.history
    inner = getattr(value, "search", None)
    if isinstance(inner, SearchResult):
        return inner.history
    raise ConfigError("pso_result", "a SearchResult, a SearchHistory or a TuningResult", value)


def _gaps(values: Array) -> Array:
    out = np.array(values, dtype=float)
    out[~np.isfinite(out)] = np.nan
    return out


def _finite(name: str, value: float) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as e:
        raise ConfigError(name, "a finite number [s] or None", value) from e
    if not np.isfinite(x):
        raise ConfigError(name, "a finite number [s] or None", value)
    return x
