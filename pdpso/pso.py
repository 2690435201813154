"""Particle swarm optimisation — the names earlier versions of pdpso had here.

The swarm now lives in :mod:`pdpso.optimizers.pso` and the loop that runs it (and CMA-ES and
differential evolution) in :mod:`pdpso.optimizers.driver`; ``PSOResult`` and ``PSOHistory``
are the result types every method shares (:class:`~pdpso.optimizers.base.SearchResult`,
:class:`~pdpso.optimizers.base.SearchHistory`).
"""

from pdpso.checkpoint import problem_fingerprint
from pdpso.exceptions import SearchInterrupted
from pdpso.optimizers.base import IterationInfo, SearchHistory, SearchResult, StopReason
from pdpso.optimizers.driver import minimize
from pdpso.optimizers.pso import Boundary, Init, PSOConfig, Topology

PSOResult = SearchResult
PSOHistory = SearchHistory

__all__ = [
    "Boundary",
    "Init",
    "IterationInfo",
    "PSOConfig",
    "PSOHistory",
    "PSOResult",
    "SearchInterrupted",
    "StopReason",
    "Topology",
    "minimize",
    "problem_fingerprint",
]
