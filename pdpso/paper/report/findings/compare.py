"""Comparing our numbers with the paper's, link by link, and placing a value in a search box."""

from __future__ import annotations

import math

from pdpso.paper.report.findings.tolerances import BOUND_RTOL, RMS_RTOL
from pdpso.paper.report.formatting import Values, factors


def _ratio(ours: float, theirs: float) -> float:
    if theirs == 0:
        return 1.0 if ours == 0 else math.inf
    return ours / theirs


def ratios(ours: Values, theirs: Values) -> list[float]:
    """Link-by-link ratios ``ours / theirs``.

    Args:
        ours: values per link, (n,).
        theirs: reference values per link, (n,).

    Returns:
        ``ours[j] / theirs[j]`` per link (inf where only ``theirs[j]`` is 0, 1 where both are).
    """
    return [_ratio(o, t) for o, t in zip(ours, theirs, strict=True)]


def relation(ours: Values, theirs: Values, rtol: float = RMS_RTOL) -> str:
    """How ``ours`` compares with ``theirs``, link by link.

    Args:
        ours: values per link, (n,).
        theirs: reference values per link, (n,).
        rtol: relative difference within which a link matches.

    Returns:
        ``"match"`` if every link is within ``rtol`` of ``theirs``; ``"above"`` or ``"below"``
        if every link is above or below by more than that; ``"mixed"`` otherwise.
    """
    r = ratios(ours, theirs)
    if all(abs(x - 1) <= rtol for x in r):
        return "match"
    if all(x > 1 + rtol for x in r):
        return "above"
    if all(x < 1 - rtol for x in r):
        return "below"
    return "mixed"


def compared(ours: Values, theirs: Values, name: str, rtol: float = RMS_RTOL) -> str:
    """``ours`` against ``theirs`` in words: "above the paper's 0.0016 / ... (×20 / ×156)"."""
    times = factors(ratios(ours, theirs))
    return {
        "match": f"matching {name} within {rtol:.0%}",
        "above": f"above {name} ({times})",
        "below": f"below {name} ({times})",
        "mixed": f"at {times} of {name}",
    }[relation(ours, theirs, rtol)]


def bound_side(value: float, lo: float, hi: float, rtol: float = BOUND_RTOL) -> str | None:
    """Which bound of ``[lo, hi]`` a value sits on.

    Args:
        value: the value, e.g. a gain the swarm ended at.
        lo: lower bound.
        hi: upper bound.
        rtol: distance from a bound, as a fraction of ``hi - lo``, that still counts as on it.

    Returns:
        ``"upper"``, ``"lower"``, or None when the value is inside the box.
    """
    tol = rtol * (hi - lo)
    if hi - value <= tol:
        return "upper"
    if value - lo <= tol:
        return "lower"
    return None


def bound_phrase(value: float, lo: float, hi: float, whose: str = "the") -> str:
    """Where a value sits in ``[lo, hi]``: "inside the bounds [1, 1000]", "on its upper bound 1000".

    ``whose`` is the determiner before "bounds" ("the", "its").
    """
    side = bound_side(value, lo, hi)
    if side is None:
        return f"inside {whose} bounds [{lo:g}, {hi:g}]"
    return f"on {whose} {side} bound {hi if side == 'upper' else lo:g}"
