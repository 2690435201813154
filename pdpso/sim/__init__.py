"""One closed-loop run: references and tasks, loads, controllers, the :class:`Experiment` that
holds every setting but the gains (with its :class:`Sampling` and :class:`Solver`), the batched
simulator and its :class:`SimResult`."""

from pdpso.sim import tasks
from pdpso.sim.controllers import ComputedTorque, Controller, GainSet, IndependentPID, PDGravity
from pdpso.sim.costs import EarlyStop
from pdpso.sim.experiment import Experiment
from pdpso.sim.limits import LimitReport
from pdpso.sim.loads import Friction, Loads, SineDisturbance
from pdpso.sim.metrics import Metrics
from pdpso.sim.references import FunctionReference, Moves, Quintic, Sine, Step, Waypoints
from pdpso.sim.result import RunView, SimResult
from pdpso.sim.sampling import Sampling
from pdpso.sim.simulator import simulate
from pdpso.sim.solver import Solver

__all__ = [
    "ComputedTorque",
    "Controller",
    "EarlyStop",
    "Experiment",
    "Friction",
    "FunctionReference",
    "GainSet",
    "IndependentPID",
    "LimitReport",
    "Loads",
    "Metrics",
    "Moves",
    "PDGravity",
    "Quintic",
    "RunView",
    "Sampling",
    "SimResult",
    "Sine",
    "SineDisturbance",
    "Solver",
    "Step",
    "Waypoints",
    "simulate",
    "tasks",
]
