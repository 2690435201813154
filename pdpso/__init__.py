"""pdpso: computed-torque PD/PID control of URDF arms, tuned by particle swarm optimisation."""

from pdpso.baselines import (
    GAIN_SETS,
    PAPER_PSO,
    PAPER_ZN,
    ZieglerNicholsResult,
    gain_set,
    ziegler_nichols,
)
from pdpso.control import ComputedTorque, Controller, GainSet, IndependentPID, PDGravity
from pdpso.disturbance import Friction, Loads, SineDisturbance
from pdpso.exceptions import (
    ConfigError,
    PdpsoError,
    ShapeError,
    UnknownNameError,
    URDFError,
    ZieglerNicholsError,
)
from pdpso.metrics import Metrics, Objective
from pdpso.model import ROBOTS, Arm, paper_arm
from pdpso.pso import IterationInfo, PSOConfig, PSOHistory, PSOResult, minimize
from pdpso.references import FunctionReference, Quintic, Sine, Step, Waypoints
from pdpso.result import RunView, SimResult
from pdpso.simulate import simulate
from pdpso.tune import TuningResult, tune
from pdpso.urdfgen import planar_arm, write_planar_arm

__version__ = "0.1.0"

__all__ = [
    "GAIN_SETS",
    "PAPER_PSO",
    "PAPER_ZN",
    "ROBOTS",
    "Arm",
    "ComputedTorque",
    "ConfigError",
    "Controller",
    "Friction",
    "FunctionReference",
    "GainSet",
    "IndependentPID",
    "IterationInfo",
    "Loads",
    "Metrics",
    "Objective",
    "PDGravity",
    "PSOConfig",
    "PSOHistory",
    "PSOResult",
    "PdpsoError",
    "Quintic",
    "RunView",
    "ShapeError",
    "SimResult",
    "Sine",
    "SineDisturbance",
    "Step",
    "TuningResult",
    "URDFError",
    "UnknownNameError",
    "Waypoints",
    "ZieglerNicholsError",
    "ZieglerNicholsResult",
    "__version__",
    "gain_set",
    "minimize",
    "paper_arm",
    "planar_arm",
    "simulate",
    "tune",
    "write_planar_arm",
    "ziegler_nichols",
]
