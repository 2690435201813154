"""Running costs of a batched simulation: the squared-error sums and early stopping.

The simulator hands every grid point it passes (or, where the reference holds still, whole steps
of dense output) to a :class:`RunningCost`, which keeps Σ_k e(t_k)² per item and joint — the
numerator of the paper's RMS — without storing trajectories. With an :class:`EarlyStop` it also
tells the integrator which items can stop: those whose partial cost already reaches their
threshold. The cost itself is any :class:`PartialCost` (the tuner's
:class:`~pdpso.tuning.cost.Cost` is one); this module knows nothing of tuning.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pdpso.checks import strict_keywords

Array = np.ndarray
_HANKEL = np.add.outer(np.arange(6), np.arange(6))  # m + l


class PartialCost(Protocol):
    """A cost that only grows as a simulation advances, so a partial value bounds the final one.

    Attributes:
        integrals: the running integrals (``"ise"``, ``"iae"``, ``"itae"``, ``"effort"``) the
            simulator must carry for it.
    """

    integrals: tuple[str, ...]

    def partial(
        self, sq_sum: Array, integrals: dict[str, Array], n_samples: int, t_final: float
    ) -> Array:
        """Cost (b,) of the part simulated so far from the running sums (b, n)."""
        ...


@strict_keywords
@dataclass(frozen=True)
class EarlyStop:
    """Stop an item once its partial ``cost`` reaches its ``threshold`` (exact for a
    :class:`PartialCost`: the final cost can only be higher).

    Attributes:
        cost: the cost, evaluated on the running sums.
        thresholds: one threshold per batch item, (B,) (inf: never stop).
    """

    cost: PartialCost
    thresholds: Array


class RunningCost:
    """Σ_{k=1..N} e(t_k)² per item and joint, (B, n), accumulated as the integrator goes.

    Args:
        grid_ref: q_d on the grid t_k = k · dt, (N + 1, n).
        hold_from: q_d is constant for t >= hold_from [s] (None: never); pieces there are summed
            in closed form.
        batch: B.
        t_final: the simulated time [s] (for the partial cost).
        early_stop: thresholds and the cost they apply to, or None.
    """

    def __init__(
        self,
        grid_ref: Array,
        hold_from: float | None,
        batch: int,
        t_final: float,
        early_stop: EarlyStop | None = None,
    ) -> None:
        self.grid_ref = np.ascontiguousarray(grid_ref)
        self.n_samples = grid_ref.shape[0] - 1
        self.t_final = t_final
        self.hold_from = hold_from
        self.sq_sum = np.zeros((batch, grid_ref.shape[1]))
        self.early_stop = early_stop

    def add_points(self, rows: Array, starts: Array, k: Array, q: Array) -> None:
        """Add grid points: items ``rows`` own the runs of ``k`` (grid indices) and ``q``
        (positions, (K, n)) that begin at ``starts``."""
        if k[0] == 0:  # the initial state (k = 0) is recorded, but the paper's sums start at 1
            return
        e = self.grid_ref.take(k, axis=0)
        e -= q
        e *= e
        np.add.at(self.sq_sum, rows, np.add.reduceat(e, starts, axis=0))

    def add_held(self, pieces) -> None:
        """Σ_k e(t_k)² of dense-output pieces where q_d is constant, in closed form.

        e(θ) = q_d − q(θ) = Σ_m d_m θ^m (degree 5), so Σ_k e² = Σ_ml d_m d_l Σ_k θ_k^(m+l):
        a per-step cost instead of a per-grid-point one (the step response's whole run).
        """
        d = -pieces.coef[:, 0]  # (6, p, n)
        d[0] += self.grid_ref[-1]
        hankel = pieces.power_sums(10)[:, _HANKEL]  # (p, 6, 6)
        np.add.at(self.sq_sum, pieces.rows, np.einsum("mpn,pml,lpn->pn", d, hankel, d))

    def should_stop(self, rows: Array, integrals: dict[str, Array]) -> Array:
        """Which of items ``rows`` have reached their threshold, (b,) bool."""
        if self.early_stop is None:
            return np.zeros(rows.size, bool)
        cost = self.early_stop.cost.partial(
            self.sq_sum[rows], integrals, self.n_samples, self.t_final
        )
        return cost >= self.early_stop.thresholds[rows]
