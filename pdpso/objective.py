"""The tuning cost: a tracking criterion summed over joints, plus an effort penalty.

The paper's RMS error (eqs. (17)–(18)) is taken on the sample grid t_k = k · dt, k = 1 … N;
IAE, ISE and ITAE are exact integrals carried by the simulator as extra states.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError

Array = np.ndarray

#: the tracking criteria an :class:`Objective` can use
OBJECTIVES = ("rms", "iae", "ise", "itae")


@strict_keywords
@dataclass(frozen=True)
class Objective:
    """A tuning cost: the sum over joints of one criterion plus an effort penalty.

    cost = Σ_j criterion_j + effort_weight · Σ_j RMS(τ_j), where RMS(τ_j) = sqrt(∫τ_j² dt / T).
    Every term only grows as the simulation advances, so a partial cost that already exceeds a
    threshold proves the final cost does too (this is what makes early stopping exact: it is a
    :class:`~pdpso.costs.PartialCost`).

    Attributes:
        kind: ``"rms"`` (the paper's eqs. (17)–(18) on the grid), ``"iae"`` ∫|e| dt,
            ``"ise"`` ∫e² dt, ``"itae"`` ∫t|e| dt.
        effort_weight: weight of the RMS torque [rad/(N·m)] (0: pure tracking cost).
    """

    kind: str = "rms"
    effort_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in OBJECTIVES:
            raise ConfigError("objective", f"one of {', '.join(OBJECTIVES)}", self.kind)
        w = self.effort_weight
        if isinstance(w, bool | str) or not isinstance(w, int | float) or not np.isfinite(w):
            raise ConfigError("effort_weight", "a finite weight >= 0", w)
        if w < 0:
            raise ConfigError("effort_weight", "a finite weight >= 0", w)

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
        """The cost (B,) of a finished :class:`~pdpso.result.SimResult` (inf where diverged)."""
        cost = self.partial(result.sq_error, result.integrals, result.n_samples, result.t[-1])
        cost[result.diverged] = np.inf
        return cost
