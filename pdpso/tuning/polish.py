"""The exact-gradient polish after a global search (``tune(polish=True)``).

From the search's best gains, a bounded quasi-Newton refinement of the tuning cost whose gradient
in the gains is exact — the closed loop's forward sensitivities with Pinocchio's analytical
derivatives (:func:`pdpso.tuning.sensitivity.cost_gradient`), not finite differences — mapped to
the search's coordinates by the chain rule (Kp = ω², Kd = 2ζω, Ki = κω³; summed over the joints
for shared gains). Without margins to keep (continuous control, or the cost's ``gain_margin`` and
``phase_margin`` None) it is scipy's L-BFGS-B inside the search box; under sampled control with
margins, scipy's SLSQP with each joint's margins as smooth inequality constraints (closed forms
of the gains, :mod:`pdpso.tuning.margins`, differentiated by finite differences): with an exact
model the error falls as the gains grow, so the polished optimum usually lies on a margin, where
a penalty (the search's way) would stop a gradient method.

It works in the unit box on the cost divided by the starting cost, so that the tolerances mean the
same on every problem. The polished gains are then simulated the way the search simulates
(limits, penalties, margins included) and replace the search's only if cheaper; if not, the
points halfway back towards the start are tried (:data:`BACKTRACKS`). Where the cost is only
piecewise smooth (saturation; see :mod:`pdpso.tuning.sensitivity`) the line search shortens the
steps that cross a kink, and the verification keeps the result honest.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pdpso.checks import strict_keywords
from pdpso.tuning.margins import gain_margin, phase_margin

if TYPE_CHECKING:
    from scipy.optimize import NonlinearConstraint

Array = np.ndarray
#: refinement iterations at most (each takes one or a few gradient simulations)
MAX_ITERATIONS = 60
#: halvings of the step back towards the start when the polished point is not better
BACKTRACKS = 3
#: the margins are kept with this much to spare, so the verification's strict test holds
GAIN_SLACK = 1e-9  # (relative)
PHASE_SLACK = 1e-6  # [deg]


@strict_keywords
@dataclass(frozen=True)
class PolishReport:
    """What the exact-gradient polish did (:attr:`pdpso.TuningResult.polish`).

    Attributes:
        method: ``"L-BFGS-B"`` or ``"SLSQP"`` (with the margins as constraints).
        cost_before: the global search's best cost.
        cost_after: the cost of the gains the tuning returns (the search's, if the polish did
            not lower it), simulated as the search simulates.
        accepted: whether the polished gains replaced the search's.
        gains_before: the search's best gains, ``{"kp", "kd", "ki"}`` (n,) each.
        position_before, position_after: the search coordinates of both.
        simulations: closed-loop runs of the polish: gradient runs (state and sensitivities
            together) plus verification runs.
        gradient_simulations: of those, the gradient runs.
        search_simulations: the global search's cost evaluations, for comparison.
        iterations: quasi-Newton iterations.
        message: scipy's reason for stopping.
        gradient_norm: the largest |∂cost/∂u| over the coordinates not held by a bound at the
            end (u: the unit box's coordinates), relative to the starting cost; near 0 at an
            interior minimum, not on a margin (SLSQP), where the constraint holds the gains.
        saturated: whether a torque limit clipped somewhere in the last gradient run (the
            gradient there is one-sided, see :mod:`pdpso.tuning.sensitivity`).
        wall_time: seconds the polish took.
    """

    method: str
    cost_before: float
    cost_after: float
    accepted: bool
    gains_before: dict[str, Array]
    position_before: Array
    position_after: Array
    simulations: int
    gradient_simulations: int
    search_simulations: int
    iterations: int
    message: str
    gradient_norm: float
    saturated: bool
    wall_time: float = 0.0

    @property
    def improvement(self) -> float:
        """cost_before − cost_after (>= 0)."""
        return self.cost_before - self.cost_after

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""

        def number(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "method": self.method,
            "cost_before": number(self.cost_before),
            "cost_after": number(self.cost_after),
            "accepted": self.accepted,
            "gains_before": {k: np.asarray(v).tolist() for k, v in self.gains_before.items()},
            "position_before": np.asarray(self.position_before).tolist(),
            "position_after": np.asarray(self.position_after).tolist(),
            "simulations": self.simulations,
            "gradient_simulations": self.gradient_simulations,
            "search_simulations": self.search_simulations,
            "iterations": self.iterations,
            "message": self.message,
            "gradient_norm": number(self.gradient_norm),
            "saturated": self.saturated,
            "wall_time": self.wall_time,
        }


def chain(layout: Any, x: Array, d_kp: Array, d_kd: Array, d_ki: Array) -> Array:
    """∂cost/∂x for a search position x (D,) from ∂cost/∂(kp, kd, ki) (n,) each.

    Args:
        layout: the tuning's :class:`~pdpso.tuning.space.GainLayout`.
        x: the position, shape (D,).
        d_kp, d_kd, d_ki: the cost's gradient with respect to each joint's gains.
    """
    n = layout.n
    width = n if layout.per_joint else 1
    blocks = {name: x[i * width : (i + 1) * width] for i, name in enumerate(layout.names)}
    if layout.natural:
        w = np.broadcast_to(blocks["omega"], (n,))
        zeta = np.broadcast_to(blocks["zeta"], (n,))
        kappa = np.broadcast_to(blocks.get("kappa", np.zeros(1)), (n,))
        per_joint = {"omega": 2 * w * d_kp + 2 * zeta * d_kd + 3 * kappa * w**2 * d_ki}
        per_joint["zeta"] = 2 * w * d_kd
        if "kappa" in blocks:
            per_joint["kappa"] = w**3 * d_ki
    else:
        per_joint = {"kp": d_kp, "kd": d_kd, "ki": d_ki}
    parts = []
    for name in layout.names:
        g = np.asarray(per_joint[name], dtype=float)
        parts.append(g if layout.per_joint else np.array([g.sum()]))
    return np.concatenate(parts)


def refine(
    gradient: Callable[[dict[str, Array]], Any],
    evaluate: Callable[[Array], Array],
    layout: Any,
    box: list[tuple[float, float]],
    x0: Array,
    cost0: float,
    *,
    period: float | None,
    delay: int,
    margin: float | None,
    phase: float | None,
    search_simulations: int,
    max_iterations: int = MAX_ITERATIONS,
) -> tuple[Array, float, PolishReport]:
    """Polish the search's best ``x0`` (cost ``cost0``); see the module.

    Args:
        gradient: gains ``{"kp", "kd", "ki"}`` (n,) → a
        :class:`~pdpso.tuning.sensitivity.CostGradient`.
        evaluate: the search's own cost, positions (P, D) → costs (P,).
        layout: the :class:`~pdpso.tuning.space.GainLayout`.
        box: the search box.
        x0: the search's best position, (D,).
        cost0: its cost.
        period: the control period [s] (None: continuous control, no margins).
        delay: the latency [periods].
        margin: the gain margin to keep (None: none).
        phase: the phase margin to keep [deg] (None: none).
        search_simulations: the search's evaluations, recorded for comparison.
        max_iterations: quasi-Newton iterations at most.

    Returns:
        (the position the tuning returns, its cost, the report).
    """
    import time

    started = time.perf_counter()
    lo = np.array([b[0] for b in box])
    hi = np.array([b[1] for b in box])
    span = hi - lo
    scale = cost0 if math.isfinite(cost0) and cost0 > 0 else 1.0
    counts = {"gradient": 0, "verify": 0}
    last: dict[str, Any] = {"saturated": False, "grad": None}
    memo: dict[bytes, tuple[float, Array]] = {}

    def fun(u: Array) -> tuple[float, Array]:
        key = u.tobytes()
        if key not in memo:
            x = lo + np.clip(u, 0.0, 1.0) * span
            result = gradient(layout.gains(x))
            counts["gradient"] += 1
            last["saturated"] = bool(result.saturated)
            if not math.isfinite(result.cost):
                memo[key] = (1e30, np.zeros_like(u))
            else:
                g = chain(layout, x, result.kp, result.kd, result.ki) * span / scale
                memo[key] = (result.cost / scale, g)
                last["grad"] = (u.copy(), g)
        return memo[key]

    u0 = np.clip((x0 - lo) / span, 0.0, 1.0)
    constrained = period is not None and (margin is not None or phase is not None)
    if constrained:
        method, tolerances = "SLSQP", {"ftol": 1e-12}
        constraints = [_margin_constraint(layout, lo, span, period, delay, margin, phase)]
    else:
        method, tolerances = "L-BFGS-B", {"ftol": 1e-13, "gtol": 1e-10}
        constraints = []
    from scipy.optimize import Bounds  # scipy.optimize loads when a polish runs
    from scipy.optimize import minimize as scipy_minimize

    solution = scipy_minimize(
        fun,
        u0,
        jac=True,
        method=method,
        bounds=Bounds(np.zeros_like(u0), np.ones_like(u0)),
        constraints=constraints,
        options={"maxiter": max_iterations, **tolerances},
    )
    u = np.clip(solution.x, 0.0, 1.0)
    best_x, best_cost = x0, cost0
    step = u - u0
    for _ in range(BACKTRACKS + 1):
        candidate = lo + np.clip(u0 + step, 0.0, 1.0) * span
        counts["verify"] += 1
        cost = float(evaluate(candidate[None, :])[0])
        if cost < best_cost:
            best_x, best_cost = candidate, cost
            break
        step = step / 2
    grad = last["grad"]
    norm = math.nan
    if grad is not None:
        at, g = grad
        free = ~(((at <= 0) & (g > 0)) | ((at >= 1) & (g < 0)))
        norm = float(np.max(np.abs(g[free]))) if free.any() else 0.0
    report = PolishReport(
        method=method,
        cost_before=float(cost0),
        cost_after=float(best_cost),
        accepted=best_cost < cost0,
        gains_before=layout.gains(np.asarray(x0, dtype=float)),
        position_before=np.asarray(x0, dtype=float).copy(),
        position_after=np.asarray(best_x, dtype=float).copy(),
        simulations=counts["gradient"] + counts["verify"],
        gradient_simulations=counts["gradient"],
        search_simulations=search_simulations,
        iterations=int(getattr(solution, "nit", 0)),
        message=str(solution.message),
        gradient_norm=norm,
        saturated=last["saturated"],
        wall_time=time.perf_counter() - started,
    )
    return np.asarray(best_x, dtype=float), float(best_cost), report


def _margin_constraint(
    layout: Any,
    lo: Array,
    span: Array,
    period: float,
    delay: int,
    margin: float | None,
    phase: float | None,
) -> NonlinearConstraint:
    """Each joint's margins as smooth functions of the unit-box coordinates, all >= 0."""

    def values(u: Array) -> Array:
        x = lo + np.clip(u, 0.0, 1.0) * span
        g = layout.gains(x)
        ki = g["ki"] if np.any(g["ki"] != 0) else None
        out = []
        if margin is not None:
            gm = gain_margin(period, delay, g["kp"], g["kd"], ki)
            out.append((gm - margin) / margin - GAIN_SLACK)
        if phase is not None:
            pm, _ = phase_margin(period, delay, g["kp"], g["kd"], ki)
            out.append((pm - phase - PHASE_SLACK) / phase)
        return np.concatenate(out)

    from scipy.optimize import NonlinearConstraint

    return NonlinearConstraint(values, 0.0, np.inf)
