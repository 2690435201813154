"""Table 1: where the swarm ended, and whether its gains reproduce the paper's."""

from __future__ import annotations

from collections.abc import Mapping

from pdpso.paper.report.findings.compare import bound_phrase
from pdpso.paper.report.findings.tolerances import GAIN_RTOL
from pdpso.paper.report.formatting import Values


def swarm_end_sentence(
    kp: float,
    kd: float,
    bounds: Mapping[str, Values],
    cost_here: float,
    cost_paper: float,
) -> str:
    """Where our swarm ended and how its step cost compares with the paper's gains'.

    Args:
        kp: the tuned proportional gain [1/s²].
        kd: the tuned derivative gain [1/s].
        bounds: the PSO box, ``{"kp": (lo, hi), "kd": (lo, hi)}``.
        cost_here: step cost Σ_j RMS_j of the tuned gains [rad].
        cost_paper: the same for the paper's Table 1 gains [rad].

    Returns:
        One sentence.
    """
    if cost_here < cost_paper:
        versus = "below"
    elif cost_here > cost_paper:
        versus = "above"
    else:
        versus = "equal to"
    return (
        f"Our swarm ended at Kp = {kp:.3f}, {bound_phrase(kp, *bounds['kp'])}, with Kd = {kd:.3f}, "
        f"{bound_phrase(kd, *bounds['kd'])} (√Kp = {kp**0.5:.3f}); its step cost (Σ_j RMS_j) is "
        f"{cost_here:.6f} rad, {versus} the {cost_paper:.6f} rad of the paper's gains."
    )


def gains_finding(
    kp: float, kd: float, paper_kp: float, paper_kd: float, rtol: float = GAIN_RTOL
) -> str:
    """Whether our PSO gains reproduce the paper's Table 1 PSO gains.

    Args:
        kp: our proportional gain [1/s²].
        kd: our derivative gain [1/s].
        paper_kp: the paper's Kp [1/s²].
        paper_kd: the paper's Kd [1/s].
        rtol: relative difference within which a gain is reproduced.

    Returns:
        One sentence.
    """
    dkp, dkd = kp / paper_kp - 1, kd / paper_kd - 1
    kp_ok, kd_ok = abs(dkp) <= rtol, abs(dkd) <= rtol
    diff = f"(ours differ by {dkp:+.1%} and {dkd:+.1%}; we accept {rtol:.0%})"
    if kp_ok and kd_ok:
        return f"This reproduces the paper's Kp = {paper_kp:g} and Kd = {paper_kd:g} {diff}."
    if kp_ok:
        return (
            f"The paper's Kp = {paper_kp:g} is reproduced but its Kd = {paper_kd:g} is not "
            f"{diff}: see the discussion."
        )
    if kd_ok:
        return (
            f"The paper's Kd = {paper_kd:g} is reproduced but its Kp = {paper_kp:g} is not "
            f"{diff}: see the discussion."
        )
    return (
        f"The paper's Kp = {paper_kp:g} and Kd = {paper_kd:g} are not reproduced {diff}: "
        "see the discussion."
    )
