"""Gain tuning over closed-loop simulations: the search space and cost, the sampled loop's
margins, batch evaluation over plant scenarios on an executor, :func:`tune` and its polish, and
Ziegler–Nichols."""

from pdpso.tuning.batch import Aggregate, RobustReport
from pdpso.tuning.cost import Objective
from pdpso.tuning.polish import PolishReport
from pdpso.tuning.scenarios import Scenarios
from pdpso.tuning.tuner import TuningResult, default_bounds, tune
from pdpso.tuning.zn import ziegler_nichols
from pdpso.tuning.zn_table import ZieglerNicholsResult

__all__ = [
    "Aggregate",
    "Objective",
    "PolishReport",
    "RobustReport",
    "Scenarios",
    "TuningResult",
    "ZieglerNicholsResult",
    "default_bounds",
    "tune",
    "ziegler_nichols",
]
