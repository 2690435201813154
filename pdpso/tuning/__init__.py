"""Gain tuning over closed-loop simulations: the search space and the cost, the sampled loop's
margins, batch evaluation over plant scenarios on an executor, :func:`tune`, its run options and
its polish, and Ziegler–Nichols."""

from pdpso.tuning.batch import RobustReport
from pdpso.tuning.cost import Aggregate, Cost
from pdpso.tuning.polish import PolishReport
from pdpso.tuning.result import TuningResult
from pdpso.tuning.run import RunOptions
from pdpso.tuning.scenarios import Scenarios
from pdpso.tuning.space import SearchSpace, default_bounds
from pdpso.tuning.tuner import tune
from pdpso.tuning.zn import ziegler_nichols
from pdpso.tuning.zn_table import ZieglerNicholsResult

__all__ = [
    "Aggregate",
    "Cost",
    "PolishReport",
    "RobustReport",
    "RunOptions",
    "Scenarios",
    "SearchSpace",
    "TuningResult",
    "ZieglerNicholsResult",
    "default_bounds",
    "tune",
    "ziegler_nichols",
]
