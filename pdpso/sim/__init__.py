"""One closed-loop run: references and tasks, loads, controllers, the :class:`Experiment` that
holds every setting but the gains, the batched simulator and its :class:`SimResult`."""

from pdpso.sim import tasks
from pdpso.sim.controllers import ComputedTorque, Controller, GainSet, IndependentPID, PDGravity
from pdpso.sim.costs import EarlyStop
from pdpso.sim.experiment import Experiment
from pdpso.sim.limits import LimitReport
from pdpso.sim.loads import Friction, Loads, SineDisturbance
from pdpso.sim.metrics import Metrics
from pdpso.sim.references import FunctionReference, Moves, Quintic, Sine, Step, Waypoints
from pdpso.sim.result import RunView, SimResult
from pdpso.sim.simulator import simulate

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
    "SimResult",
    "Sine",
    "SineDisturbance",
    "Step",
    "Waypoints",
    "simulate",
    "tasks",
]
