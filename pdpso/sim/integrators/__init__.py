"""Batched time integrators: fixed-step RK4 (:mod:`.fixed_step`), RK4 per control period for
sampled control (:mod:`.zoh`), and embedded Runge–Kutta pairs with per-item steps
(:mod:`.embedded`, their dense output in :mod:`.dense`, which :mod:`.zoh` uses too).

Both advance a batch of independent systems together. The state is an array ``y`` of shape
(S, b, n): S blocks (position, velocity, integral of the error, running integrals ...), b active
batch items, n joints; block 1 is the time derivative of block 0 (q̇ of q). Keeping every block a
C-contiguous (b, n) array lets Pinocchio's batched calls read and write them without copies.

The adaptive pairs are Verner's 7(6) (the default: fewest stages at the tolerances tuning and
reproduction use) and Dormand–Prince 5(4), whose coefficients :mod:`pdpso.sim.tableaus`
holds. Every active item takes the same stages at once — one batched right-hand side per
stage — with a step size of its own, accepted or rejected on its own error estimate
(Gustafsson's PI control).

Each item lives on the uniform output grid t_k = k · dt (k = 0 … N). RK4 hands the states at the
grid instants to :meth:`System.observe`; the adaptive integrator hands
:meth:`System.observe_dense` the dense output of its steps (quintic Hermite interpolation of q
from q, q̇, q̈ at both step ends), so metrics and recordings do not depend on where the steps fell.
"""

from pdpso.sim.integrators.base import Outcome, System
from pdpso.sim.integrators.dense import DensePieces
from pdpso.sim.integrators.embedded import EVENT_TOL, MIN_MAX_STEPS, STEPS_PER_SAMPLE, adaptive
from pdpso.sim.integrators.fixed_step import rk4
from pdpso.sim.integrators.zoh import zoh
from pdpso.sim.tableaus import TABLEAUS, tableau

__all__ = [
    "EVENT_TOL",
    "MIN_MAX_STEPS",
    "STEPS_PER_SAMPLE",
    "TABLEAUS",
    "DensePieces",
    "Outcome",
    "System",
    "adaptive",
    "rk4",
    "tableau",
    "zoh",
]
