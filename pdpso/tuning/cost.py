"""What a gain set costs: a tracking criterion summed over joints, plus an effort penalty, with
the arm's limits and the sampled loop's margins as constraints, combined over scenarios.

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
rank by how far they are from feasible — the search is pulled towards the feasible region
rather than stopped at its edge. The penalty only adds to the cost, so early stopping stays
exact. Under sampled control the gain and phase margins are constraints of the same kind,
checked in closed form before anything is simulated (:mod:`pdpso.tuning.margins`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from pdpso.checks import choice, real, strict_keywords
from pdpso.exceptions import ConfigError
from pdpso.sim.experiment import Experiment
from pdpso.sim.limits import MAX_SATURATION
from pdpso.tuning.margins import GAIN_MARGIN, PHASE_MARGIN
from pdpso.values import Settings

Array = np.ndarray

#: the tracking criteria a :class:`Cost` can use
CRITERIA = ("rms", "iae", "ise", "itae")
CONSTRAINTS = ("penalty", "off")
#: how a gain set's costs over the scenarios become its cost
AGGREGATES = ("mean", "worst", "cvar")
#: the cost offset of an infeasible gain set (see the module)
PENALTY = 1e3


@strict_keywords
@dataclass(frozen=True)
class Aggregate:
    """One cost per gain set from its costs over S scenarios (:attr:`Cost.combine`).

    Attributes:
        kind: ``"mean"`` (the average), ``"worst"`` (the largest) or ``"cvar"`` (the
            conditional value at risk: the mean of the k = ⌈(1 − alpha) · S⌉ largest costs, so
            ``alpha = 0.9`` averages the worst tenth; k = 1 is ``"worst"``, k = S ``"mean"``).
        alpha: the CVaR level, 0 <= alpha < 1 (read only by ``"cvar"``).
    """

    kind: str = "mean"
    alpha: float = 0.9

    def __post_init__(self) -> None:
        choice("aggregate", self.kind, AGGREGATES)
        alpha = real("alpha", self.alpha, "a level 0 <= alpha < 1")
        if not 0 <= alpha < 1:
            raise ConfigError("alpha", "a level 0 <= alpha < 1", self.alpha)

    def tail(self, n_scenarios: int) -> int:
        """How many of the largest costs the aggregate averages (S for the mean)."""
        if self.kind == "mean":
            return n_scenarios
        if self.kind == "worst":
            return 1
        # the tolerance keeps e.g. (1 - 0.9) * 20 = 2.0000000000000004 at 2
        return max(1, min(n_scenarios, math.ceil((1 - self.alpha) * n_scenarios - 1e-9)))

    def __call__(self, costs: Array) -> Array:
        """The aggregate (P,) of costs (P, S); inf when any scenario's cost is inf and counted."""
        costs = np.asarray(costs, dtype=float)
        k = self.tail(costs.shape[-1])
        if k == costs.shape[-1]:
            return costs.mean(axis=-1)
        largest = -np.partition(-costs, k - 1, axis=-1)[..., :k]
        return largest.mean(axis=-1)

    def scenario_threshold(self, target: Array, n_scenarios: int) -> Array:
        """The cost (P,) that one scenario's run must reach to prove its particle's aggregate
        reaches ``target`` (P,), whatever the other scenarios cost (>= 0): S · target for the
        mean, k · target for CVaR, target for the worst case. A run stopped there is exact:
        its particle cannot beat its personal best."""
        return np.asarray(target, dtype=float) * self.tail(n_scenarios)

    def to_dict(self) -> dict[str, Any]:
        """The kind, and the level for CVaR."""
        out: dict[str, Any] = {"kind": self.kind}
        if self.kind == "cvar":
            out["alpha"] = float(self.alpha)
        return out


@strict_keywords
@dataclass(frozen=True)
class Cost(Settings):
    """What a gain set costs in :func:`pdpso.tune`.

    cost = Σ_j criterion_j + effort_weight · Σ_j RMS(τ_j), where RMS(τ_j) = sqrt(∫τ_j² dt / T),
    plus the penalty of an infeasible run (see the module); over scenarios, the ``aggregate`` of
    each scenario's cost. Every term only grows as the simulation advances, so a partial cost
    that already exceeds a threshold proves the final cost does too (this is what makes early
    stopping exact: a Cost is a :class:`~pdpso.sim.costs.PartialCost`).

    Attributes:
        criterion: ``"rms"`` (the paper's eqs. (17)–(18) on the grid), ``"iae"`` ∫|e| dt,
            ``"ise"`` ∫e² dt, ``"itae"`` ∫t|e| dt.
        effort_weight: weight of the RMS torque [rad/(N·m)], >= 0 (0: pure tracking cost).
        constraints: ``"penalty"`` (the limits and margins as constraints, see the module) or
            ``"off"`` (the limits only saturate; no margins).
        max_saturation: the largest feasible fraction of time an actuator saturates, in [0, 1].
        gain_margin: under sampled control, with ``constraints="penalty"``: a gain set whose
            sampled loop (zero-order hold, the experiment's latency, an exact model) is not
            stable with its gains and with every gain multiplied by this factor (>= 1) is
            infeasible, costs :data:`PENALTY` · (1 + Σ_j (margin − g_j) / margin) over the
            joints short of it, g_j their :func:`~pdpso.tuning.margins.gain_margin` (plus any
            phase-margin shortfall), and is not simulated.
            2 (6 dB) keeps the gains stable on a plant of half the modelled inertia. None: the
            loop only has to be stable in simulation.
        phase_margin: under sampled control, with ``constraints="penalty"``: the phase margin
            [deg] in (0, 180) every joint's sampled loop keeps
            (:func:`pdpso.tuning.margins.phase_margin`); a joint short of it adds
            (required − its margin) / required to the violation, and the set is not simulated.
            A gain margin alone allows lightly damped loops. None: none.
        aggregate: ``"mean"``, ``"worst"`` or ``"cvar"``: how a gain set's costs over the
            scenarios become its cost (:class:`Aggregate`; read only with scenarios).
        alpha: the CVaR level, 0 <= alpha < 1 (``aggregate="cvar"``: the mean of the worst
            ⌈(1 − alpha) S⌉ costs).
    """

    label: ClassVar[str] = "cost"

    criterion: str = "rms"
    effort_weight: float = 0.0
    constraints: str = "penalty"
    max_saturation: float = MAX_SATURATION
    gain_margin: float | None = GAIN_MARGIN
    phase_margin: float | None = PHASE_MARGIN
    aggregate: str = "mean"
    alpha: float = 0.9

    def __post_init__(self) -> None:
        choice("criterion", self.criterion, CRITERIA)
        w = real("effort_weight", self.effort_weight, "a finite weight >= 0")
        if w < 0:
            raise ConfigError("effort_weight", "a finite weight >= 0", self.effort_weight)
        choice("constraints", self.constraints, CONSTRAINTS)
        m = real("max_saturation", self.max_saturation, "a fraction in [0, 1]")
        if not 0 <= m <= 1:
            raise ConfigError("max_saturation", "a fraction in [0, 1]", self.max_saturation)
        if self.gain_margin is not None:
            g = real("gain_margin", self.gain_margin, "a factor >= 1 or None")
            if g < 1:
                raise ConfigError("gain_margin", "a factor >= 1 or None", self.gain_margin)
        if self.phase_margin is not None:
            expected = "an angle in (0, 180) [deg] or None"
            p = real("phase_margin", self.phase_margin, expected)
            if not 0 < p < 180:
                raise ConfigError("phase_margin", expected, self.phase_margin)
        Aggregate(self.aggregate, self.alpha)
        for name in ("effort_weight", "max_saturation", "gain_margin", "phase_margin", "alpha"):
            value = getattr(self, name)
            if value is not None:  # 0 and 0.0 are one setting, and one checkpoint problem
                object.__setattr__(self, name, float(value))

    @property
    def combine(self) -> Aggregate:
        """How the scenarios' costs combine (``aggregate``, ``alpha``)."""
        return Aggregate(self.aggregate, self.alpha)

    def margins(self, experiment: Experiment) -> tuple[float | None, float | None]:
        """The (gain, phase) margins a gain set must keep on ``experiment``: this cost's under
        sampled control with ``constraints="penalty"``, else (None, None)."""
        if self.constraints != "penalty" or experiment.rate is None:
            return None, None
        gain = None if self.gain_margin is None else float(self.gain_margin)
        phase = None if self.phase_margin is None else float(self.phase_margin)
        return gain, phase

    @property
    def integrals(self) -> tuple[str, ...]:
        """The running integrals the simulator must carry for this cost."""
        need = [] if self.criterion == "rms" else [self.criterion]
        if self.effort_weight > 0:
            need.append("effort")
        return tuple(need)

    def partial(self, sq_sum: Array, integrals: dict[str, Array], n_samples: int, t_final: float):
        """Cost (b,) of the part simulated so far, from the running sums (b, n); no penalty."""
        if self.criterion == "rms":
            cost = np.sqrt(sq_sum / n_samples).sum(axis=-1)
        else:
            cost = integrals[self.criterion].sum(axis=-1)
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
