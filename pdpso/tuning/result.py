"""The outcome of :func:`pdpso.tune`: the gains, their closed loop, and every setting.

A :class:`TuningResult` carries what a user keeps from a run: the best gains (as a
:class:`~pdpso.ComputedTorque` and as a gains file for a robot's controller configuration), the
optimiser's :class:`~pdpso.optimizers.base.SearchResult`, the best gains' recorded simulation on
the experiment tuned on, and :meth:`TuningResult.to_dict`, the JSON summary the command line
writes, whose ``config`` is made from the run's value objects.
"""

from __future__ import annotations

import importlib.metadata
import json
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pdpso.checks import choice, strict_keywords
from pdpso.display import tuning_result_html
from pdpso.exceptions import ConfigError
from pdpso.files import atomic_write, check_writable
from pdpso.optimizers import SearchResult
from pdpso.sim.controllers import ComputedTorque
from pdpso.sim.experiment import Experiment
from pdpso.sim.limits import LimitReport
from pdpso.sim.result import SimResult
from pdpso.tuning.batch import RobustReport
from pdpso.tuning.cost import PENALTY
from pdpso.tuning.polish import PolishReport

Array = np.ndarray
#: the layout of :meth:`TuningResult.to_dict` (1: before it recorded one; ``"pso"`` for
#: ``"search"``, flat search settings in ``config``)
RESULT_FORMAT = "pdpso.tuning.result/2"
#: the layout of the gains file :meth:`TuningResult.save_gains` writes
GAINS_FORMAT = "pdpso.gains/1"
#: the units of the computed-torque law's acceleration gains
GAIN_UNITS = {"kp": "1/s²", "kd": "1/s", "ki": "1/s³"}
#: the layout of the torque-equivalent file (``save_gains(kind="impedance")``) and its units
IMPEDANCE_FORMAT = "pdpso.impedance/1"
IMPEDANCE_UNITS = {
    "inertia": "kg·m² (kg for a prismatic joint)",
    "stiffness": "N·m/rad (N/m)",
    "damping": "N·m·s/rad (N·s/m)",
    "integral": "N·m/(rad·s) (N/(m·s))",
}
#: the kinds of file :meth:`TuningResult.save_gains` writes
GAIN_FILES = ("gains", "impedance", "ros2_control")


@strict_keywords
@dataclass
class TuningResult:
    """Outcome of :func:`tune`.

    Attributes:
        gains: the best gains, ``{"kp", "kd", "ki"}`` arrays of shape (n,).
        cost: their cost (:class:`~pdpso.tuning.cost.Cost`, as evaluated inside the search).
        search: the optimiser's :class:`~pdpso.optimizers.base.SearchResult` (history,
            evaluations, stop reason, ``method``), whichever optimiser ran.
        simulation: the best gains' closed loop, recorded, on the same experiment.
        experiment: the experiment tuned on; ``simulate(result.experiment,
            result.controller())`` re-runs the best gains.
        config: every setting of the run (JSON-ready): the experiment's dict, the search
            space's, the cost's, the optimiser's and the rest of :func:`pdpso.tune`'s arguments.
        versions: pdpso, Pinocchio, numpy, scipy and Python versions.
        timings: wall times [s] of the search and of the final simulation.
        early_stopped: how many simulations stopped early because they could not win.
        robust: with ``scenarios``: the best and the nominal-tuned gains' costs on every
            scenario (:class:`pdpso.tuning.batch.RobustReport`); None otherwise.
        polish: with ``polish=True``: the exact-gradient refinement's
            :class:`~pdpso.tuning.polish.PolishReport` (the cost before and after, the simulations
            each took); None otherwise.
    """

    gains: dict[str, Array]
    cost: float
    search: SearchResult
    simulation: SimResult
    experiment: Experiment
    config: dict[str, Any]
    versions: dict[str, str]
    timings: dict[str, float] = field(default_factory=dict)
    early_stopped: int = 0
    robust: RobustReport | None = None
    polish: PolishReport | None = None

    def _repr_html_(self) -> str:
        return tuning_result_html(self, feasible=self.feasible)

    def controller(self) -> ComputedTorque:
        """A :class:`ComputedTorque` with the tuned gains (the experiment's torque limit applies
        when it is simulated on :attr:`experiment`)."""
        return ComputedTorque(self.gains["kp"], self.gains["kd"], self.gains["ki"])

    @property
    def diverged(self) -> bool:
        """Whether no gain set in the search gave a finite cost."""
        return not np.isfinite(self.cost)

    @property
    def feasible(self) -> bool:
        """Whether the best gain set keeps every limit and margin the cost required (its cost
        is below :data:`~pdpso.tuning.cost.PENALTY`): False means the search found none."""
        return bool(self.cost < PENALTY)

    @property
    def limits(self) -> LimitReport:
        """How the best gains' run used the plant's limits (:meth:`SimResult.limits`)."""
        return self.simulation.limits()

    def joints(self) -> dict[str, dict[str, Any]]:
        """Per joint (name → values, JSON-ready): the gains, RMS and peak tracking error
        [rad or m], peak |τ| [N·m or N] and its ratio to the effort limit, the fraction of time
        saturated, peak |q̇| over the velocity limit and the worst position-limit excursion."""
        sim = self.simulation
        rms = sim.rms()[0]
        peak_e = np.nanmax(np.abs(sim.error[0]), axis=0)
        peak_tau = np.nanmax(np.abs(sim.tau[0]), axis=0)
        use = sim.limits().item(0)
        out = {}
        for j, name in enumerate(sim.joint_names):
            out[name] = {
                **{k: float(v[j]) for k, v in self.gains.items()},
                "rms_error": _finite_or_none(rms[j]),
                "peak_error": _finite_or_none(peak_e[j]),
                "peak_torque": _finite_or_none(peak_tau[j]),
                "torque_ratio": use[name]["effort"],
                "saturated": use[name]["saturated"],
                "velocity_ratio": use[name]["velocity"],
                "position_excursion": use[name]["excursion"],
            }
        return out

    @strict_keywords
    def save_gains(self, path: str | Path, *, kind: str = "gains", overwrite: bool = False) -> Path:
        """Write the tuned gains to a file for a robot's controller configuration, atomically.

        Every kind says what its gains are: ``feasible`` (False: the search found no gain set
        that keeps the limits and margins; do not use them), the ``law`` whose gains they are,
        their units, ``control_rate`` [Hz] (None: continuous), ``delay`` [control periods] and
        the ``experiment_fingerprint`` (:meth:`Experiment.fingerprint`).

        Args:
            path: the file.
            kind: ``"gains"``: the computed-torque law's acceleration gains under ``joints``
                (name → ``kp``, ``kd``, ``ki``), format :data:`GAINS_FORMAT`; YAML for a
                ``.yaml``/``.yml`` path, JSON otherwise. ``"impedance"``: their torque
                equivalents for a joint-impedance controller (JSON,
                :func:`~pdpso.tuning.export.torque_equivalent`: stiffness and damping at the
                home pose and their range over the run). ``"ros2_control"``: a ros2_control
                parameters YAML for ``joint_trajectory_controller`` with an effort interface
                (:func:`~pdpso.tuning.export.ros2_control_yaml`; sampled control only).
            overwrite: replace an existing file (otherwise that is an error).

        Raises:
            ConfigError: an unknown ``kind``, the file exists (without ``overwrite``), its
                folder cannot be written, or ``"ros2_control"`` for continuous control.
            OutputError: writing failed (a full disk: the message names the file and errno).
        """
        from pdpso.tuning import export

        choice("kind", kind, GAIN_FILES)
        path = Path(path)
        if path.exists() and not overwrite:
            raise ConfigError(str(path), "a new file (or overwrite=True)", "an existing file")
        check_writable(path.parent, "path")
        if kind == "ros2_control":
            return atomic_write(path, export.ros2_control_yaml(self))
        about = export.provenance(self)
        if kind == "impedance":
            content = {
                "format": IMPEDANCE_FORMAT,
                **about,
                "units": dict(IMPEDANCE_UNITS),
                "joints": export.torque_equivalent(self),
            }
        else:
            names = self.simulation.joint_names
            content = {
                "format": GAINS_FORMAT,
                **about,
                "units": dict(GAIN_UNITS),
                "joints": {
                    name: {k: float(v[j]) for k, v in self.gains.items()}
                    for j, name in enumerate(names)
                },
            }
        if kind == "gains" and path.suffix in (".yaml", ".yml"):
            text = export.yaml_text(
                content, "gains tuned by pdpso: acceleration gains of the computed-torque law"
            )
        else:
            text = json.dumps(content, indent=2, ensure_ascii=False) + "\n"
        return atomic_write(path, text)  # an OutputError names the file and errno

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no time series), in format :data:`RESULT_FORMAT`."""
        return {
            "format": RESULT_FORMAT,
            "gains": {k: v.tolist() for k, v in self.gains.items()},
            "joints": self.joints() if self.simulation.recorded else None,
            "controller": self.controller().to_dict(),
            "cost": _finite_or_none(self.cost),
            "feasible": self.feasible,
            "rms": [_finite_or_none(x) for x in self.simulation.rms()[0]],
            "search": self.search.to_dict(),
            "early_stopped_simulations": self.early_stopped,
            "robust": None if self.robust is None else self.robust.to_dict(),
            "polish": None if self.polish is None else self.polish.to_dict(),
            "config": self.config,
            "versions": self.versions,
            "timings": self.timings,
        }


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def versions() -> dict[str, str]:
    """Versions of the libraries a result depends on."""
    out = {"python": platform.python_version()}
    for dist in ("pdpso", "pin", "numpy", "scipy"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = "unknown"
    return out
