"""The tuning cost: a tracking criterion summed over joints, plus an effort penalty, with the
arm's limits as constraints.

The paper's RMS error (eqs. (17)–(18)) is taken on the sample grid t_k = k · dt, k = 1 … N;
IAE, ISE and ITAE are exact integrals carried by the simulator as extra states.

Constraints (``constraints="penalty"``, the default): a gain set whose run leaves a position
limit, exceeds a velocity limit or saturates an actuator longer than ``max_saturation`` of the
time (on any joint) is infeasible, and costs

    :data:`PENALTY` · (1 + violation) + cost,

where violation = Σ_j excursion_j / range_j + max(0, |q̇|max_j / limit_j − 1) +
max(0, saturated_j − max_saturation) (:meth:`pdpso.sim.limits.LimitReport.violation`; range_j is
the joint's position range, 1 where unbounded). Every feasible cost is far below
:data:`PENALTY` (a summed RMS error of 1 000 rad or more cannot happen inside position
limits), so every feasible gain set ranks before every infeasible one, and infeasible ones
rank by how far they are from feasible — the swarm is pulled towards the feasible region
rather than stopped at its edge. The penalty only adds to the cost, so early stopping stays
exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError

Array = np.ndarray

#: the tracking criteria an :class:`Objective` can use
OBJECTIVES = ("rms", "iae", "ise", "itae")
CONSTRAINTS = ("penalty", "off")
#: the cost offset of an infeasible gain set (see the module)
PENALTY = 1e3


@strict_keywords
@dataclass(frozen=True)
class Objective:
    """A tuning cost: the sum over joints of one criterion plus an effort penalty.

    cost = Σ_j criterion_j + effort_weight · Σ_j RMS(τ_j), where RMS(τ_j) = sqrt(∫τ_j² dt / T).
    Every term only grows as the simulation advances, so a partial cost that already exceeds a
    threshold proves the final cost does too (this is what makes early stopping exact: it is a
    :class:`~pdpso.sim.costs.PartialCost`).

    Attributes:
        kind: ``"rms"`` (the paper's eqs. (17)–(18) on the grid), ``"iae"`` ∫|e| dt,
            ``"ise"`` ∫e² dt, ``"itae"`` ∫t|e| dt.
        effort_weight: weight of the RMS torque [rad/(N·m)] (0: pure tracking cost).
        constraints: ``"penalty"`` (limits as constraints, see the module) or ``"off"``.
        max_saturation: the largest feasible fraction of time an actuator saturates, in [0, 1].
    """

    kind: str = "rms"
    effort_weight: float = 0.0
    constraints: str = "penalty"
    max_saturation: float = 0.01

    def __post_init__(self) -> None:
        if self.kind not in OBJECTIVES:
            raise ConfigError("objective", f"one of {', '.join(OBJECTIVES)}", self.kind)
        w = self.effort_weight
        if isinstance(w, bool | str) or not isinstance(w, int | float) or not np.isfinite(w):
            raise ConfigError("effort_weight", "a finite weight >= 0", w)
        if w < 0:
            raise ConfigError("effort_weight", "a finite weight >= 0", w)
        if self.constraints not in CONSTRAINTS:
            raise ConfigError("constraints", " or ".join(map(repr, CONSTRAINTS)), self.constraints)
        m = self.max_saturation
        if isinstance(m, bool | str) or not isinstance(m, int | float) or not 0 <= m <= 1:
            raise ConfigError("max_saturation", "a fraction in [0, 1]", m)

    @property
    def integrals(self) -> tuple[str, ...]:
        """The running integrals the simulator must carry for this objective."""
        need = [] if self.kind == "rms" else [self.kind]
        if self.effort_weight > 0:
            need.append("effort")
        return tuple(need)

    def partial(self, sq_sum: Array, integrals: dict[str, Array], n_samples: int, t_final: float):
        """Cost (b,) of the part simulated so far, from the running sums (b, n)."""
        if self.kind == "rms":
            cost = np.sqrt(sq_sum / n_samples).sum(axis=-1)
        else:
            cost = integrals[self.kind].sum(axis=-1)
        if self.effort_weight > 0:
            cost = cost + self.effort_weight * np.sqrt(
                np.maximum(integrals["effort"], 0.0) / t_final
            ).sum(axis=-1)
        return cost

    def of(self, result) -> Array:
        """The cost (B,) of a finished :class:`~pdpso.sim.result.SimResult` (inf where diverged)."""
        cost = self.partial(result.sq_error, result.integrals, result.n_samples, result.t[-1])
        if self.constraints == "penalty" and (result.limit_stats or result.recorded):
            violation = self.violation(result)
            cost = np.where(violation > 0, PENALTY * (1.0 + violation) + cost, cost)
        cost[result.diverged] = np.inf
        return cost

    def violation(self, result) -> Array:
        """How far each item's run (B,) is from the limits (0: feasible; see the module)."""
        return np.nan_to_num(result.limits().violation(self.max_saturation), nan=0.0)
