"""Optimisers over a box, all driven by one loop (:func:`minimize`): pdpso's particle swarm
(:class:`PSOConfig`), CMA-ES with IPOP restarts (:class:`CMAESConfig`, from the ``cmaes``
package) and differential evolution (:class:`DEConfig`, scipy's generation). Each proposes a
whole population per iteration and receives its costs from one call of the objective, with the
same early stopping, checkpoints, progress bar, seeds and :class:`SearchResult`. A user's own
optimiser follows :class:`~pdpso.optimizers.base.Optimizer`.
"""

from pdpso.optimizers.base import (
    IterationInfo,
    Optimizer,
    Population,
    SearchHistory,
    SearchResult,
    StopReason,
    UserState,
)
from pdpso.optimizers.cmaes import CMAESConfig
from pdpso.optimizers.de import DEConfig
from pdpso.optimizers.driver import DEFAULT_METHOD, METHODS, minimize
from pdpso.optimizers.pso import Boundary, Init, PSOConfig, Topology

__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "Boundary",
    "CMAESConfig",
    "DEConfig",
    "Init",
    "IterationInfo",
    "Optimizer",
    "PSOConfig",
    "Population",
    "SearchHistory",
    "SearchResult",
    "StopReason",
    "Topology",
    "UserState",
    "minimize",
]
