"""pdpso: computed-torque PD/PID control of URDF arms, tuned by particle swarm optimisation.

The names here are the ones a run needs; the rest are reached through the subpackage of their
stage (:mod:`pdpso.model`, :mod:`pdpso.sim`, :mod:`pdpso.tuning`, :mod:`pdpso.optimizers`,
:mod:`pdpso.paper`, :mod:`pdpso.viz`, :mod:`pdpso.plots`). Every name and subpackage is imported
on first use, so ``import pdpso`` loads none of Pinocchio, numba, matplotlib or meshcat.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pdpso.exceptions import ConfigError, PdpsoError
    from pdpso.model import Arm, paper_arm
    from pdpso.optimizers import CMAESConfig, DEConfig, PSOConfig, minimize
    from pdpso.sim import (
        ComputedTorque,
        Experiment,
        IndependentPID,
        PDGravity,
        SimResult,
        simulate,
    )
    from pdpso.tuning import (
        Cost,
        RunOptions,
        Scenarios,
        SearchSpace,
        TuningResult,
        tune,
        ziegler_nichols,
    )
    from pdpso.validation import Validation, validate

__version__ = "0.1.0"

#: where each public name is defined, by subpackage
_HOMES = {
    "Arm": "model",
    "paper_arm": "model",
    "Experiment": "sim",
    "ComputedTorque": "sim",
    "IndependentPID": "sim",
    "PDGravity": "sim",
    "SimResult": "sim",
    "simulate": "sim",
    "tune": "tuning",
    "TuningResult": "tuning",
    "Scenarios": "tuning",
    "SearchSpace": "tuning",
    "Cost": "tuning",
    "RunOptions": "tuning",
    "ziegler_nichols": "tuning",
    "validate": "validation",
    "Validation": "validation",
    "minimize": "optimizers",
    "PSOConfig": "optimizers",
    "CMAESConfig": "optimizers",
    "DEConfig": "optimizers",
    "PdpsoError": "exceptions",
    "ConfigError": "exceptions",
}
_SUBPACKAGES = (
    "cli",
    "exceptions",
    "model",
    "optimizers",
    "paper",
    "plots",
    "sim",
    "tuning",
    "validation",
    "viz",
)

__all__ = [
    "Arm",
    "CMAESConfig",
    "ComputedTorque",
    "ConfigError",
    "Cost",
    "DEConfig",
    "Experiment",
    "IndependentPID",
    "PDGravity",
    "PSOConfig",
    "PdpsoError",
    "RunOptions",
    "Scenarios",
    "SearchSpace",
    "SimResult",
    "TuningResult",
    "Validation",
    "__version__",
    "minimize",
    "paper_arm",
    "simulate",
    "tune",
    "validate",
    "ziegler_nichols",
]


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        value = getattr(importlib.import_module(f"pdpso.{_HOMES[name]}"), name)
    elif name in _SUBPACKAGES:
        value = importlib.import_module(f"pdpso.{name}")
    else:
        raise AttributeError(f"module 'pdpso' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__, *_SUBPACKAGES})
