"""pdpso: computed-torque PD/PID control of URDF arms, tuned by particle swarm optimisation.

General names live here; the paper's own (Table 1, its cases, the reproduction) are reached
through :mod:`pdpso.paper`.
"""

from pdpso import paper, tasks
from pdpso.control import ComputedTorque, Controller, GainSet, IndependentPID, PDGravity
from pdpso.costs import EarlyStop
from pdpso.disturbance import Friction, Loads, SineDisturbance
from pdpso.exceptions import (
    CheckpointError,
    ConfigError,
    PdpsoError,
    SearchInterrupted,
    ShapeError,
    TuningInterrupted,
    UnknownNameError,
    UnknownOptionError,
    URDFError,
    ZieglerNicholsError,
)
from pdpso.experiment import Experiment
from pdpso.limits import LimitReport
from pdpso.metrics import Metrics
from pdpso.model import ROBOTS, Arm, JointUnits, paper_arm
from pdpso.objective import Objective
from pdpso.optimizers import CMAESConfig, DEConfig, SearchHistory, SearchResult
from pdpso.polish import PolishReport
from pdpso.pso import IterationInfo, PSOConfig, PSOHistory, PSOResult, minimize
from pdpso.references import FunctionReference, Moves, Quintic, Sine, Step, Waypoints
from pdpso.result import RunView, SimResult
from pdpso.robust import Aggregate, RobustReport
from pdpso.scenarios import RATED_PAYLOAD, Scenarios
from pdpso.simulate import simulate
from pdpso.tune import TuningResult, default_bounds, tune
from pdpso.urdfgen import planar_arm, write_planar_arm
from pdpso.zn import ZieglerNicholsResult, ziegler_nichols

__version__ = "0.1.0"

__all__ = [
    "RATED_PAYLOAD",
    "ROBOTS",
    "Aggregate",
    "Arm",
    "CMAESConfig",
    "CheckpointError",
    "ComputedTorque",
    "ConfigError",
    "Controller",
    "DEConfig",
    "EarlyStop",
    "Experiment",
    "Friction",
    "FunctionReference",
    "GainSet",
    "IndependentPID",
    "IterationInfo",
    "JointUnits",
    "LimitReport",
    "Loads",
    "Metrics",
    "Moves",
    "Objective",
    "PDGravity",
    "PSOConfig",
    "PSOHistory",
    "PSOResult",
    "PdpsoError",
    "PolishReport",
    "Quintic",
    "RobustReport",
    "RunView",
    "Scenarios",
    "SearchHistory",
    "SearchInterrupted",
    "SearchResult",
    "ShapeError",
    "SimResult",
    "Sine",
    "SineDisturbance",
    "Step",
    "TuningInterrupted",
    "TuningResult",
    "URDFError",
    "UnknownNameError",
    "UnknownOptionError",
    "Waypoints",
    "ZieglerNicholsError",
    "ZieglerNicholsResult",
    "__version__",
    "default_bounds",
    "minimize",
    "paper",
    "paper_arm",
    "planar_arm",
    "simulate",
    "tasks",
    "tune",
    "write_planar_arm",
    "ziegler_nichols",
]
