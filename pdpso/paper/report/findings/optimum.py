"""The pure-RMS optimum: what the scan of Kp shows, and why a pure-RMS swarm ends on a bound."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence

from pdpso.paper.report.findings.compare import bound_phrase, bound_side
from pdpso.paper.report.findings.tolerances import KD_RATIO_RTOL
from pdpso.paper.report.formatting import Values


def scan_is_decreasing(scan: Sequence[Mapping[str, float]]) -> bool:
    """Whether the scan's best step cost falls strictly as Kp grows.

    Args:
        scan: rows of ``analysis["pure_rms_optimum_scan"]`` (keys ``kp``, ``cost``).
    """
    costs = [row["cost"] for row in sorted(scan, key=lambda row: row["kp"])]
    return all(b < a for a, b in itertools.pairwise(costs))


def _scan_row_near(scan: Sequence[Mapping[str, float]], kp: float) -> Mapping[str, float]:
    return min(scan, key=lambda row: abs(math.log(row["kp"] / kp)))


def _kd_ratio(row: Mapping[str, float]) -> float:
    return row["best_kd"] / row["sqrt_kp"]


def scan_finding(scan: Sequence[Mapping[str, float]], rtol: float = KD_RATIO_RTOL) -> str:
    """What the pure-RMS scan shows: the cost against Kp, and the best Kd against √Kp.

    Args:
        scan: rows of ``analysis["pure_rms_optimum_scan"]`` (``kp``, ``best_kd``, ``sqrt_kp``,
            ``cost``).
        rtol: relative difference within which best Kd/√Kp is near 1.

    Returns:
        One paragraph ending with a colon (the scan's table follows).
    """
    theory = (
        "**Where the pure-RMS PSO optimum lies, and why.** With the controller's model equal to "
        "the plant and no disturbance, each joint's error obeys ë + Kd ė + Kp e = 0 whatever the "
        "arm, so the step cost depends on Kp and Kd only"
    )
    if scan_is_decreasing(scan):
        cost = " and, in the scan below, falls monotonically as Kp grows (faster poles)."
    else:
        best = min(scan, key=lambda row: row["cost"])
        cost = (
            "; in the scan below it does not fall monotonically as Kp grows (lowest cost at "
            f"Kp = {best['kp']:g})."
        )
    r = [_kd_ratio(row) for row in scan]
    if all(abs(x - 1) <= rtol for x in r):
        kd = (
            " For each Kp the best Kd sits near √Kp (damping ratio ½, the ISE optimum of a "
            "second-order system):"
        )
    else:
        kd = (
            f" The best Kd is not near √Kp for every Kp (best Kd/√Kp from {min(r):.2f} to "
            f"{max(r):.2f}; Kd = √Kp is damping ratio ½, the ISE optimum of a second-order system):"
        )
    return theory + cost + kd


def bound_finding(
    scan: Sequence[Mapping[str, float]],
    kp: float,
    kp_bounds: Values,
    paper_kp: float,
) -> str:
    """Whether a pure-RMS swarm is driven to the upper Kp bound, and whether ours was.

    Args:
        scan: rows of ``analysis["pure_rms_optimum_scan"]``.
        kp: the Kp our swarm ended at [1/s²].
        kp_bounds: the PSO's Kp range (lo, hi) [1/s²].
        paper_kp: the paper's Table 1 Kp [1/s²].

    Returns:
        One or two sentences.
    """
    lo, hi = kp_bounds
    ours_side = bound_side(kp, lo, hi)
    ours = f"Kp = {kp:.3f}, {bound_phrase(kp, lo, hi, 'its')}"
    if not scan_is_decreasing(scan):
        best = min(scan, key=lambda row: row["cost"])
        return (
            "So the scan does not drive a pure-RMS swarm to the upper Kp bound: its lowest cost "
            f"is at Kp = {best['kp']:g}. Ours ended at {ours}."
        )
    top = max(row["kp"] for row in scan)
    if bound_side(top, lo, hi) == "upper":
        first = f"So a pure-RMS swarm is driven to the upper Kp bound ({hi:g}), " + (
            "as ours was." if ours_side == "upper" else f"but ours stopped at {ours}."
        )
    else:
        first = (
            f"So a pure-RMS swarm is driven towards larger Kp, at least up to the scan's "
            f"Kp = {top:g}; ours ended at {ours}."
        )
    example = (
        f" such as the paper's Kp = {paper_kp:g}"
        if lo < paper_kp < hi and bound_side(paper_kp, lo, hi) is None
        else ""
    )
    return (
        f"{first} An interior optimum{example} needs something that penalises high gains: a "
        "torque limit (`torque_limit=`), an effort term (`effort_weight=`), sampled control "
        "(`sampling.rate`) or model mismatch (`plant=`), none of which the paper states."
    )


def kd_ratio_finding(
    paper_kp: float,
    paper_kd: float,
    scan: Sequence[Mapping[str, float]],
    rtol: float = KD_RATIO_RTOL,
) -> str:
    """The paper's Kd/√Kp against the pure-RMS ratio the scan found near the paper's Kp.

    Args:
        paper_kp: the paper's Table 1 Kp [1/s²].
        paper_kd: the paper's Table 1 Kd [1/s].
        scan: rows of ``analysis["pure_rms_optimum_scan"]``.
        rtol: relative difference within which the two ratios agree.

    Returns:
        One sentence.
    """
    ratio = paper_kd / math.sqrt(paper_kp)
    row = _scan_row_near(scan, paper_kp)
    pure = _kd_ratio(row)
    verdict = "matches" if abs(ratio / pure - 1) <= rtol else "is not"
    return (
        f"The paper's Kd/√Kp = {paper_kd:g}/√{paper_kp:g} = {ratio:.2f} {verdict} the pure-RMS "
        f"ratio ({pure:.2f} at Kp = {row['kp']:g} in the scan)."
    )
