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
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pdpso.checks import strict_keywords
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
    def save_gains(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write the gains, keyed by joint name, to a small file for a robot's controller
        configuration: YAML for a ``.yaml``/``.yml`` path, JSON otherwise; written atomically.

        Beside the gains (``joints``: name → ``kp``, ``kd``, ``ki``) the file says what they
        are: ``format`` (:data:`GAINS_FORMAT`), ``feasible`` (False: the search found no gain
        set that keeps the limits and margins; do not use them), ``law`` (the computed-torque
        law whose acceleration gains they are), ``units``, ``control_rate`` [Hz] (None:
        continuous), ``delay`` [control periods] and ``experiment_fingerprint`` (of the
        experiment tuned on, :meth:`Experiment.fingerprint`).

        Args:
            path: the file.
            overwrite: replace an existing file (otherwise that is an error).

        Raises:
            ConfigError: the file exists (without ``overwrite``), or its folder cannot be
                written.
            OutputError: writing failed (a full disk: the message names the file and errno).
        """
        path = Path(path)
        if path.exists() and not overwrite:
            raise ConfigError(str(path), "a new file (or overwrite=True)", "an existing file")
        check_writable(path.parent, "path")
        names = self.simulation.joint_names
        exp = self.experiment
        content = {
            "format": GAINS_FORMAT,
            "feasible": self.feasible,
            "law": self.controller().law,
            "units": dict(GAIN_UNITS),
            "control_rate": exp.rate,
            "delay": exp.sampling.delay,
            "experiment_fingerprint": exp.fingerprint(),
            "joints": {
                name: {k: float(v[j]) for k, v in self.gains.items()}
                for j, name in enumerate(names)
            },
        }
        if path.suffix in (".yaml", ".yml"):
            text = _yaml(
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


#: a key YAML reads as the same text unquoted (a joint name, mostly), and words it would not
_PLAIN = re.compile(r"[A-Za-z_][A-Za-z0-9_.-]*")
_YAML_WORDS = {"true", "false", "null", "yes", "no", "on", "off", "y", "n"}


def _yaml(content: dict[str, Any], title: str, indent: str = "") -> str:
    """``content`` (nested dicts of numbers, texts, bools and None) as YAML, a comment first;
    texts (and keys that are not plain names) are written as JSON strings, which YAML reads as
    they are."""
    lines = [f"# {title}"] if title else []
    for key, value in content.items():
        name = str(key)
        if not _PLAIN.fullmatch(name) or name.lower() in _YAML_WORDS:
            name = json.dumps(name, ensure_ascii=False)
        if isinstance(value, dict):
            lines.append(f"{indent}{name}:")
            lines.append(_yaml(value, "", indent + "  ").rstrip("\n"))
        else:
            lines.append(f"{indent}{name}: {json.dumps(value, ensure_ascii=False)}")
    return "\n".join(lines) + "\n"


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
