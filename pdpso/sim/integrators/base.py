"""What the integrators advance (:class:`System`), what they return (:class:`Outcome`), and the
words of a divergence reason."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from pdpso.sim.integrators.dense import DensePieces

Array = np.ndarray


class System(Protocol):
    """What the integrators advance. ``rows`` are the batch indices of the active items."""

    n_blocks: int  # S
    n_state_blocks: int  # the first blocks that are the physical state (divergence check)
    n_error_blocks: int  # the first blocks that enter the step-size control
    n_observed_blocks: int  # the first blocks that observe() needs on the grid

    def rhs(self, t: Array, y: Array, rows: Array, out: Array | None = None) -> Array:
        """dy/dt (S, b, n) at times t (b,) and states y (S, b, n), into ``out`` if given."""

    def observe(self, rows: Array, counts: Array, starts: Array, k: Array, t: Array, y: Array):
        """States on the grid, P points grouped by item.

        ``rows`` (b,) items, ``counts`` (b,) points of each, ``starts`` (b,) offset of each
        item's first point; ``k`` (P,) grid indices, ``t`` (P,) times, ``y`` (So, P, n) states.
        """

    def observe_dense(self, pieces: DensePieces) -> None:
        """The adaptive integrator's dense output on the grid (``pieces.points()`` evaluates it)."""

    def should_stop(self, rows: Array, y: Array) -> Array:
        """Bool (b,): items whose outcome is decided and that may stop now; y (S, b, n)."""

    def on_breakpoint(self, rows: Array, t: Array, y: Array) -> None:
        """Called when items reach a control sampling instant (zero-order hold update)."""

    # Optional: a system whose right-hand side has kinks (a torque limit under continuous
    # control) sets ``switching = True`` and, after every rhs call, ``margin`` (b, m): signed
    # switching functions of the rows just evaluated; a kink is where one changes sign.


@dataclass
class Outcome:
    """Per-item end state of an integration (arrays over the full batch)."""

    t: Array  # (B,) time reached [s]
    y: Array  # (S, B, n) state reached
    diverged: Array  # (B,) bool: non-finite, beyond the bound, or the step size collapsed
    stopped: Array  # (B,) bool: stopped early by System.should_stop
    n_steps: Array  # (B,) accepted steps
    n_rejected: Array  # (B,) rejected steps
    n_rhs: int  # batched right-hand-side evaluations (stages)
    reason: list[str | None] = field(default_factory=list)  # (B,) why an item diverged, or None


def outcome_arrays(y0: Array) -> tuple[Array, Array, Array, list[str | None], Array]:
    """The per-item arrays an integration of y0 (S, B, n) fills in as items leave: the state
    reached (from y0), the time reached, diverged, the reasons, stopped."""
    B = y0.shape[1]
    return y0.copy(), np.zeros(B), np.zeros(B, bool), [None] * B, np.zeros(B, bool)


#: what the first two blocks' derivatives are (block 1 is the time derivative of block 0)
_RATE_NAMES = ("velocity", "acceleration")


def at_time(t: float) -> str:
    """A time in a reason: ``t=0.0123 s``."""
    return f"t={t:.6g} s"


def nonfinite_reason(stages: Sequence[Array], times: Sequence[float]) -> str | None:
    """Which derivative went non-finite first, and when: the stages (S, n) of one item's step in
    the order they were evaluated, at ``times`` [s]; None if every stage is finite."""
    for stage, t in zip(stages, times, strict=True):
        bad = ~np.isfinite(stage)
        if bad.any():
            block = int(np.flatnonzero(bad.any(axis=1))[0])
            what = _RATE_NAMES[block] if block < 2 else f"derivative of state block {block}"
            return f"non-finite {what} at {at_time(t)}"
    return None


def state_reason(y: Array, bound: float, t: float) -> str:
    """Why a state (S, n) that the divergence check refused is refused."""
    if not np.all(np.isfinite(y)):
        return f"non-finite state at {at_time(t)}"
    return f"state beyond bound {bound:.3g} at {at_time(t)}"
