"""The RMS figures: the initial error's share of them, and how they compare with the paper's."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from pdpso.paper.report.findings.compare import compared, ratios, relation
from pdpso.paper.report.findings.tolerances import (
    INTEGRATION_ERROR,
    ORDER_FACTOR,
    RMS_RTOL,
    SETTLED_RATIO,
    SQRT_T_RTOL,
    TRANSIENT_END,
    TRANSIENT_SHARE,
)
from pdpso.paper.report.formatting import (
    Values,
    case_label,
    factors,
    pair,
    percent,
    sci,
    span,
    vector,
)


def initial_error_share(
    rms: Values, rms_after: Values, t_final: float, dt: float, t_split: float = TRANSIENT_END
) -> list[float]:
    """The share of Σ_k e_j(t_k)² (eq. (17)) that falls in t <= ``t_split``, per link.

    Args:
        rms: whole-run RMS per link [rad], (n,).
        rms_after: RMS over t > ``t_split`` per link [rad], (n,).
        t_final: run length [s].
        dt: sample step [s].
        t_split: end of the initial transient [s].

    Returns:
        Shares in [0, 1], (n,) (0 where the run has no error at all).
    """
    n = round(t_final / dt)
    n_after = n - round(t_split / dt)
    return [
        0.0 if whole == 0 else max(0.0, 1 - n_after * after**2 / (n * whole**2))
        for whole, after in zip(rms, rms_after, strict=True)
    ]


def transient_finding(
    shares: Mapping[str, Values], threshold: float = TRANSIENT_SHARE, t_split: float = TRANSIENT_END
) -> str:
    """Whether the initial error dominates the RMS figures.

    Args:
        shares: per case name, :func:`initial_error_share` of the paper's gains, (n,) each.
        threshold: share at or above which the initial error dominates.
        t_split: end of the initial transient [s].

    Returns:
        A bold headline and one sentence with the shares.
    """
    dominated = [s >= threshold for values in shares.values() for s in values]
    detail = " and ".join(
        f"{' / '.join(percent(s) for s in values)} ({case_label(name)})"
        for name, values in shares.items()
    )
    where = f"the samples with t ≤ {t_split:g} s hold {detail} of Σ_k e_j(t_k)²"
    if all(dominated):
        return (
            f"**The RMS figures are dominated by the initial error.** With the paper's gains "
            f"{where}."
        )
    if not any(dominated):
        return (
            "**The RMS figures are not dominated by the initial error.** With the paper's gains "
            f"{where}, below the {percent(threshold)} we call dominant."
        )
    return (
        "**The initial error dominates some of the RMS figures, not all.** With the paper's gains "
        f"{where}; we call it dominant from {percent(threshold)}."
    )


def start_sentence(starts: Mapping[str, tuple[Values, Values]]) -> str:
    """Which cases start away from their reference.

    Args:
        starts: per case name, (q(0), q_d(0)) [rad], (n,) each.

    Returns:
        One sentence listing both states of every case.
    """
    away = [
        name
        for name, (q0, qd0) in starts.items()
        if not all(math.isclose(a, b, abs_tol=1e-12) for a, b in zip(q0, qd0, strict=True))
    ]
    detail = "; ".join(
        f"{case_label(name)}: q(0) = {vector(q0)} while q_d(0) = {vector(qd0)}"
        for name, (q0, qd0) in starts.items()
    )
    if len(away) == len(starts):
        head = "Both cases start" if len(starts) == 2 else "All cases start"
        return f"{head} away from the reference ({detail})."
    if not away:
        head = "Both cases start" if len(starts) == 2 else "All cases start"
        return f"{head} on the reference ({detail})."
    names = ", ".join(case_label(n) for n in away)
    return f"Only {names} starts away from the reference ({detail})."


def is_settled(rms: Values, rms_after: Values, ratio: float = SETTLED_RATIO) -> bool:
    """Whether the error is essentially zero after the transient.

    Args:
        rms: whole-run RMS per link [rad], (n,).
        rms_after: RMS over t > 1 s per link [rad], (n,).
        ratio: ``rms_after / rms`` at or below which a link's error is essentially zero.
    """
    return all(x <= ratio for x in ratios(rms_after, rms))


def decay_sentence(
    rms: Values, rms_after: Values, ratio: float = SETTLED_RATIO, t_split: float = TRANSIENT_END
) -> str:
    """Whether the undisturbed case's error has died out after the transient.

    Args:
        rms: case 1 whole-run RMS per link with the paper's gains [rad], (n,).
        rms_after: the same over t > ``t_split`` [rad], (n,).
        ratio: ``rms_after / rms`` below which the error is essentially zero.
        t_split: end of the initial transient [s].

    Returns:
        One sentence.
    """
    if is_settled(rms, rms_after, ratio):
        return (
            "With the paper's gains the case 1 error decays like the linear error dynamics "
            f"ë + Kd ė + Kp e = 0 within {t_split:g} s and is then essentially zero "
            f"({pair(rms_after, 3)} rad RMS over t > {t_split:g} s)."
        )
    return (
        f"With the paper's gains the case 1 error has not died out after {t_split:g} s: its RMS "
        f"over t > {t_split:g} s is {pair(rms_after, 3)} rad, "
        f"{factors(ratios(rms_after, rms))} of the whole-run value."
    )


def length_scaling_sentence(
    t_final: Values, rms: Sequence[Values], settled: bool, rtol: float = SQRT_T_RTOL
) -> str:
    """Whether the RMS falls like 1/√T with the run length T (the sum of eq. (17) is fixed).

    Args:
        t_final: run lengths T [s], (L,).
        rms: RMS per link at each length [rad], (L, n).
        settled: whether the error is essentially zero after the transient
            (:func:`is_settled`).
        rtol: largest relative spread of RMS·√T that still counts as 1/√T.

    Returns:
        One sentence ending with a colon (the table of lengths follows).
    """
    scaled = [[r * math.sqrt(t) for r in row] for t, row in zip(t_final, rms, strict=True)]
    spread = max(max(col) / min(col) - 1 for col in zip(*scaled, strict=True))
    detail = f"RMS·√T varies by {spread:.1%} over {span(t_final)}"
    if spread > rtol:
        return f"The RMS does not fall like 1/√T with the run length T ({detail}):"
    if settled:
        return (
            "So the sum in eq. (17) is set by the transient and the RMS falls like 1/√T with the "
            f"run length T ({detail}):"
        )
    return f"The RMS falls like 1/√T with the run length T ({detail}):"


def from_reference_sentence(
    rms_case1: Values, rms_case2: Values, floor: float = INTEGRATION_ERROR
) -> str:
    """What is left when the runs start on the reference (no initial error).

    Args:
        rms_case1: case 1 RMS per link started on the reference (exact model, no disturbance)
            [rad], (n,).
        rms_case2: the same for case 2 (with the disturbance) [rad], (n,).
        floor: RMS below which the case 1 residual is integration error [rad].

    Returns:
        One sentence.
    """
    if max(rms_case1) < floor:
        why = "exact model: only integration error is left"
    else:
        why = f"exact model, yet above the {sci(floor)} rad of integration error"
    return (
        f"Started on the reference (q(0) = q_d(0), q̇(0) = q̇_d(0)) the same runs give "
        f"{pair(rms_case1, 3)} rad in case 1 ({why}) and {pair(rms_case2, 3)} rad in case 2 "
        "(what the disturbance alone causes)."
    )


def paper_rms_finding(
    case1: Values, case2: Values, paper1: Values, paper2: Values, rtol: float = RMS_RTOL
) -> str:
    """How our whole-run RMS with the paper's gains and initial states compares with the paper's.

    Args:
        case1: our case 1 RMS per link [rad], (n,).
        case2: our case 2 RMS per link [rad], (n,).
        paper1: the paper's case 1 RMS per link [rad], (n,).
        paper2: the paper's case 2 RMS per link [rad], (n,).
        rtol: relative difference within which an RMS matches.

    Returns:
        A clause (no final full stop).
    """
    vs1 = compared(case1, paper1, "the paper's " + pair(paper1), rtol)
    vs2 = compared(case2, paper2, "the paper's " + pair(paper2), rtol)
    return (
        f"Our whole-run values with the paper's initial states are {pair(case1)} in case 1, "
        f"{vs1}, and {pair(case2)} in case 2, {vs2}"
    )


def run_length_finding(
    t_final: Values, rms: Sequence[Values], paper: Values, rtol: float = RMS_RTOL
) -> str:
    """Whether any run length we tried gives the paper's case 1 RMS.

    Args:
        t_final: run lengths T [s], (L,).
        rms: our case 1 RMS per link at each length, paper's gains and initial state [rad], (L, n).
        paper: the paper's case 1 RMS per link [rad], (n,).
        rtol: relative difference within which an RMS matches.

    Returns:
        A clause (no final full stop).
    """
    rel = [relation(row, paper, rtol) for row in rms]
    matching = [t for t, r in zip(t_final, rel, strict=True) if r == "match"]
    if matching:
        at = ", ".join(f"{t:g}" for t in matching)
        return (
            "with its stated initial states the case 1 RMS matches the paper's within "
            f"{rtol:.0%} at T = {at} s"
        )
    last = max(range(len(t_final)), key=lambda i: t_final[i])
    at, times = f"at {t_final[last]:g} s", factors(ratios(rms[last], paper))
    at_last = f"{at} {times} the paper's"
    if all(r == "above" for r in rel):
        return (
            "the paper's case 1 numbers are not reachable with its stated initial states for any "
            f"run length we tried ({span(t_final)}; {at} still {times} the paper's)"
        )
    if all(r == "below" for r in rel):
        return (
            "our case 1 RMS is below the paper's for every run length we tried "
            f"({span(t_final)}; {at_last})"
        )
    return (
        f"no run length we tried ({span(t_final)}) gives the paper's case 1 numbers on every "
        f"link ({at_last})"
    )


def disturbance_residual_finding(
    rms_after: Values,
    paper: Values,
    disturbance_only: Values,
    factor: float = ORDER_FACTOR,
    rtol: float = RMS_RTOL,
    t_split: float = TRANSIENT_END,
) -> str:
    """Whether the case 2 error after the transient is of the order of the paper's figures.

    Args:
        rms_after: our case 2 RMS over t > ``t_split`` with the paper's gains [rad], (n,).
        paper: the paper's case 2 RMS per link [rad], (n,).
        disturbance_only: case 2 RMS started on the reference, the disturbance's own effect
            [rad], (n,).
        factor: "of the order of" means every link within this factor, either way.
        rtol: relative difference within which ``rms_after`` matches ``disturbance_only``.
        t_split: end of the initial transient [s].

    Returns:
        One paragraph.
    """
    r = ratios(rms_after, paper)
    what = (
        "the disturbance's effect, "
        if relation(rms_after, disturbance_only, rtol) == "match"
        else ""
    )
    head = (
        f"What is left after the transient in case 2 — {what}{pair(rms_after)} rad over "
        f"t > {t_split:g} s — "
    )
    if all(1 / factor <= x <= factor for x in r):
        return (
            head + f"is of the order of the paper's figures ({factors(r)}); an RMS taken after the "
            "initial transient would be consistent with them, but the paper does not say so and "
            "we cannot check it."
        )
    return (
        head + f"is not of the order of the paper's figures ({factors(r)}, beyond a factor "
        f"{factor:g}), so an RMS taken after the initial transient would not explain them either."
    )


def identical_rms_finding(
    paper1: Values, paper2: Values, ours1: Values, ours2: Values, rtol: float = RMS_RTOL
) -> str | None:
    """The paper's two cases' RMS against each other, if that is a finding.

    Args:
        paper1: the paper's case 1 RMS per link [rad], (n,).
        paper2: the paper's case 2 RMS per link [rad], (n,).
        ours1: our case 1 RMS with the paper's gains [rad], (n,).
        ours2: our case 2 RMS with the paper's gains [rad], (n,).
        rtol: relative difference within which our two cases agree.

    Returns:
        A paragraph when the paper reports identical values for both cases; None when its two
        cases differ (nothing to remark).
    """
    if list(paper1) != list(paper2):
        return None
    setting = (
        "Case 1 and case 2 have different references, initial velocities and a disturbance in "
        f"case 2; we obtain {pair(ours1)} and {pair(ours2)} rad"
    )
    if relation(ours1, ours2, rtol) == "match":
        return (
            "**The paper reports identical RMS for the two cases, and ours agree too.** "
            f"{setting}, within {rtol:.0%} of each other."
        )
    same = " / ".join(f"{v:g}" for v in paper1)
    return (
        f"**The paper reports identical RMS for two different cases.** {setting}. Identical "
        f"values ({same}) for two different experiments cannot both be right; the paper does not "
        "say which run produced them."
    )
