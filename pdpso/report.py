"""The reproduction report: Markdown rendered from the summary of :func:`pdpso.paper.reproduce`.

Every number in the report is read from the summary, and every sentence that states a finding is
chosen by those numbers: each finding is a small pure function below that takes the numbers and
returns the sentence. The tolerances that decide "matches", "on the bound", "of the order of" and
the like are the module constants, so a reader can see what each word means.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

from pdpso import integrators

# ------------------------------------------------------- what the report's words mean, in numbers
GAIN_RTOL = 0.05  # a gain reproduces another within 5 % (relative difference)
RMS_RTOL = 0.10  # an RMS matches another when every link is within 10 % (relative) of it
ORDER_FACTOR = 10.0  # "of the order of": every link within this factor, either way
BOUND_RTOL = 1e-3  # "on a bound": within this fraction of the search range from it
KD_RATIO_RTOL = 0.10  # a Kd/√Kp ratio is near another within 10 % (relative)
TRANSIENT_SHARE = 0.9  # the initial error dominates an RMS when t <= 1 s holds >= 90 % of Σ e²
SETTLED_RATIO = 1e-3  # "essentially zero" after 1 s: RMS there below 0.1 % of the whole run's
SQRT_T_RTOL = 0.05  # "falls like 1/√T": RMS·√T varies by at most 5 % over the run lengths
INTEGRATION_ERROR = 1e-6  # [rad] an RMS left by an exact model on its reference, if below this
TRANSIENT_END = 1.0  # [s] where the summary's ``rms_after_1s`` starts
ZN_LEGACY_FOUND = "unexpectedly found an ultimate gain"  # old summaries' string when Z–N found Ku

FIGURE_TITLES = {
    "fig04_step_response": "Fig. 4 — step response",
    "fig05_fitness": "Fig. 5 — PSO fitness (best cost per iteration)",
    "fig06_case1_position_link1": "Fig. 6 — case 1, position, link 1",
    "fig07_case1_position_link2": "Fig. 7 — case 1, position, link 2",
    "fig08_case1_velocity_link1": "Fig. 8 — case 1, velocity, link 1",
    "fig09_case1_velocity_link2": "Fig. 9 — case 1, velocity, link 2",
    "fig10_case1_error_link1": "Fig. 10 — case 1, position error, link 1",
    "fig11_case1_error_link2": "Fig. 11 — case 1, position error, link 2",
    "fig12_case2_position_link1": "Fig. 12 — case 2, position, link 1",
    "fig13_case2_position_link2": "Fig. 13 — case 2, position, link 2",
    "fig14_case2_velocity_link1": "Fig. 14 — case 2, velocity, link 1",
    "fig15_case2_velocity_link2": "Fig. 15 — case 2, velocity, link 2",
    "fig16_case2_error_link1": "Fig. 16 — case 2, position error, link 1",
    "fig17_case2_error_link2": "Fig. 17 — case 2, position error, link 2",
    "fig18_case2_disturbance": "Fig. 18 — case 2, disturbance torque",
    "fig19_case2_torque_link1": "Fig. 19 — case 2, control torque, link 1",
    "fig20_case2_torque_link2": "Fig. 20 — case 2, control torque, link 2",
}

Values = Sequence[float]


# ------------------------------------------------------------------------------------ formatting
def _g(x: float | None, digits: int = 4) -> str:
    return "—" if x is None else f"{x:.{digits}g}"


def _pair(values: Values, digits: int = 4) -> str:
    return " / ".join(_g(v, digits) for v in values)


def _vector(values: Values) -> str:
    return "[" + ", ".join(f"{v:g}" for v in values) + "]"


def _percent(share: float) -> str:
    return f"{100 * share:.3g}%"


def _integrator_name(name: str) -> str:
    return "fixed-step RK4" if name == "rk4" else integrators.tableau(name).title


def _sci(x: float) -> str:
    """A number as %g without the exponent's padding: 3e-05 -> 3e-5."""
    text = f"{x:g}"
    if "e" not in text:
        return text
    mantissa, exponent = text.split("e")
    return f"{mantissa}e{int(exponent)}"


def _case_label(name: str) -> str:
    """``"case1"`` -> ``"case 1"`` for prose."""
    return re.sub(r"(?<=\D)(?=\d)", " ", name, count=1)


def _lengths(t_final: Values) -> str:
    return f"T = {min(t_final):g}–{max(t_final):g} s"


# ------------------------------------------------------------------------------------ comparisons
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


def _times(r: Values) -> str:
    return " / ".join(f"×{_g(x, 3)}" for x in r)


def _compared(ours: Values, theirs: Values, name: str, rtol: float = RMS_RTOL) -> str:
    """``ours`` against ``theirs`` in words: "above the paper's 0.0016 / ... (×20 / ×156)"."""
    times = _times(ratios(ours, theirs))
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


def _where(value: float, lo: float, hi: float, whose: str = "the") -> str:
    side = bound_side(value, lo, hi)
    if side is None:
        return f"inside {whose} bounds [{lo:g}, {hi:g}]"
    return f"on {whose} {side} bound {hi if side == 'upper' else lo:g}"


def scan_is_decreasing(scan: Sequence[Mapping[str, float]]) -> bool:
    """Whether the scan's best step cost falls strictly as Kp grows.

    Args:
        scan: rows of ``analysis["pure_rms_optimum_scan"]`` (keys ``kp``, ``cost``).

    Returns:
        True if the cost is strictly decreasing in Kp over the rows.
    """
    costs = [row["cost"] for row in sorted(scan, key=lambda row: row["kp"])]
    return all(b < a for a, b in itertools.pairwise(costs))


def _scan_row_near(scan: Sequence[Mapping[str, float]], kp: float) -> Mapping[str, float]:
    return min(scan, key=lambda row: abs(math.log(row["kp"] / kp)))


def _kd_ratio(row: Mapping[str, float]) -> float:
    return row["best_kd"] / row["sqrt_kp"]


# ------------------------------------------------------------------------------ Table 1: gains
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
        f"Our swarm ended at Kp = {kp:.3f}, {_where(kp, *bounds['kp'])}, with Kd = {kd:.3f}, "
        f"{_where(kd, *bounds['kd'])} (√Kp = {kp**0.5:.3f}); its step cost (Σ_j RMS_j) is "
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


# ------------------------------------------------------------------- discussion: the RMS figures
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
        f"{' / '.join(_percent(s) for s in values)} ({_case_label(name)})"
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
            f"{where}, below the {_percent(threshold)} we call dominant."
        )
    return (
        "**The initial error dominates some of the RMS figures, not all.** With the paper's gains "
        f"{where}; we call it dominant from {_percent(threshold)}."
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
        f"{_case_label(name)}: q(0) = {_vector(q0)} while q_d(0) = {_vector(qd0)}"
        for name, (q0, qd0) in starts.items()
    )
    if len(away) == len(starts):
        head = "Both cases start" if len(starts) == 2 else "All cases start"
        return f"{head} away from the reference ({detail})."
    if not away:
        head = "Both cases start" if len(starts) == 2 else "All cases start"
        return f"{head} on the reference ({detail})."
    names = ", ".join(_case_label(n) for n in away)
    return f"Only {names} starts away from the reference ({detail})."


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
    r = ratios(rms_after, rms)
    if all(x <= ratio for x in r):
        return (
            "With the paper's gains the case 1 error decays like the linear error dynamics "
            f"ë + Kd ė + Kp e = 0 within {t_split:g} s and is then essentially zero "
            f"({_pair(rms_after, 3)} rad RMS over t > {t_split:g} s)."
        )
    return (
        f"With the paper's gains the case 1 error has not died out after {t_split:g} s: its RMS "
        f"over t > {t_split:g} s is {_pair(rms_after, 3)} rad, {_times(r)} of the whole-run value."
    )


def length_scaling_sentence(
    t_final: Values, rms: Sequence[Values], settled: bool, rtol: float = SQRT_T_RTOL
) -> str:
    """Whether the RMS falls like 1/√T with the run length T (the sum of eq. (17) is fixed).

    Args:
        t_final: run lengths T [s], (L,).
        rms: RMS per link at each length [rad], (L, n).
        settled: whether the error is essentially zero after the transient
            (see :func:`decay_sentence`).
        rtol: largest relative spread of RMS·√T that still counts as 1/√T.

    Returns:
        One sentence ending with a colon (the table of lengths follows).
    """
    scaled = [[r * math.sqrt(t) for r in row] for t, row in zip(t_final, rms, strict=True)]
    spread = max(max(col) / min(col) - 1 for col in zip(*scaled, strict=True))
    detail = f"RMS·√T varies by {spread:.1%} over {_lengths(t_final)}"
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
        why = f"exact model, yet above the {_sci(floor)} rad of integration error"
    return (
        f"Started on the reference (q(0) = q_d(0), q̇(0) = q̇_d(0)) the same runs give "
        f"{_pair(rms_case1, 3)} rad in case 1 ({why}) and {_pair(rms_case2, 3)} rad in case 2 "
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
    vs1 = _compared(case1, paper1, "the paper's " + _pair(paper1), rtol)
    vs2 = _compared(case2, paper2, "the paper's " + _pair(paper2), rtol)
    return (
        f"Our whole-run values with the paper's initial states are {_pair(case1)} in case 1, "
        f"{vs1}, and {_pair(case2)} in case 2, {vs2}"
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
    at, times = f"at {t_final[last]:g} s", _times(ratios(rms[last], paper))
    at_last = f"{at} {times} the paper's"
    if all(r == "above" for r in rel):
        return (
            "the paper's case 1 numbers are not reachable with its stated initial states for any "
            f"run length we tried ({_lengths(t_final)}; {at} still {times} the paper's)"
        )
    if all(r == "below" for r in rel):
        return (
            "our case 1 RMS is below the paper's for every run length we tried "
            f"({_lengths(t_final)}; {at_last})"
        )
    return (
        f"no run length we tried ({_lengths(t_final)}) gives the paper's case 1 numbers on every "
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
        f"What is left after the transient in case 2 — {what}{_pair(rms_after)} rad over "
        f"t > {t_split:g} s — "
    )
    if all(1 / factor <= x <= factor for x in r):
        return (
            head + f"is of the order of the paper's figures ({_times(r)}); an RMS taken after the "
            "initial transient would be consistent with them, but the paper does not say so and "
            "we cannot check it."
        )
    return (
        head + f"is not of the order of the paper's figures ({_times(r)}, beyond a factor "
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
        f"case 2; we obtain {_pair(ours1)} and {_pair(ours2)} rad"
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


# --------------------------------------------------------------- discussion: the pure-RMS optimum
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
    ours = f"Kp = {kp:.3f}, {_where(kp, lo, hi, 'its')}"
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
        "(`control_rate=`) or model mismatch (`plant=`), none of which the paper states."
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


# ------------------------------------------------------------------ discussion: Ziegler–Nichols
def ref1_finding(zn_rms: Values, ref1: Values, gains: Mapping[str, float]) -> str:
    """Table 1's Ziegler–Nichols gains in our loop against the paper's ref. [1] RMS.

    Args:
        zn_rms: our case 2 RMS per link with the Table 1 Z–N gains [rad], (n,).
        ref1: the RMS the paper quotes from its ref. [1] [rad], (n,).
        gains: the gains that run used, ``{"kp": ..., "kd": ..., "ki": ...}``.

    Returns:
        One paragraph.
    """
    vs = _compared(zn_rms, ref1, "ref. [1]'s")
    return (
        f"**Comparison with ref. [1].** The paper compares its RMS with ref. [1]'s "
        f"{_pair(ref1)} rad. Running the Table 1 Ziegler–Nichols gains (Kp = {gains['kp']:g}, "
        f"Kd = {gains['kd']:g}, Ki = {gains['ki']:g}) in the same computed-torque loop gives "
        f"{_pair(zn_rms)} rad in case 2 here, {vs}; ref. [1]'s "
        "controller structure is not given in the paper, so this is our reading, not ref. [1]'s "
        "experiment."
    )


def zn_loop_result(entry: str | Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The Ziegler–Nichols entry of a summary in its dict form.

    Args:
        entry: ``analysis["ziegler_nichols"]["computed_torque_exact_continuous"]``: a dict
            ``{"found": False, "reason": ...}`` or ``{"found": True, "ku": ..., ...}``; or, in
            summaries written before that, the error message (no ultimate gain) or
            :data:`ZN_LEGACY_FOUND`.

    Returns:
        A dict with at least ``"found"``; None when the summary has no entry.
    """
    if entry is None:
        return None
    if isinstance(entry, str):
        if entry == ZN_LEGACY_FOUND:
            return {"found": True}
        return {"found": False, "reason": entry}
    result = dict(entry)
    result["found"] = bool(result.get("found", "ku" in result))
    return result


def zn_loop_finding(
    result: Mapping[str, Any], table: Mapping[str, float], rtol: float = GAIN_RTOL
) -> str:
    """What the ultimate-gain experiment on the paper's loop says about Table 1's Z–N gains.

    Args:
        result: :func:`zn_loop_result` of the summary's entry.
        table: Table 1's Z–N gains, ``{"kp": ..., "kd": ..., "ki": ...}``.
        rtol: relative difference within which a gain matches Table 1's.

    Returns:
        One paragraph.
    """
    head = (
        "**Ziegler–Nichols on the paper's loop.** `pdpso.ziegler_nichols(arm, "
        'loop="computed_torque")` '
    )
    table_text = f"Kp = {table['kp']:g}, Kd = {table['kd']:g}, Ki = {table['ki']:g}"
    law = "(as the outer-loop gains of the same computed-torque law)"
    if not result["found"]:
        reason = result.get("reason")
        said = f"answers: “{reason}”" if reason else "finds no ultimate gain."
        return (
            f"{head}{said} So the Table 1 Ziegler–Nichols gains cannot come from this loop; "
            f"we use them as given {law}."
        )
    if "ku" not in result:
        return (
            f"{head}reports an ultimate gain, but this summary does not record it, so Table 1's "
            f"Ziegler–Nichols gains ({table_text}) cannot be compared with it; we use them as "
            f"given {law}."
        )
    units = result.get("units") or {}

    def unit(key: str) -> str:
        return f" {units[key]}" if key in units else ""

    found = (
        f"{head}finds Ku = {_pair(result['ku'])}{unit('ku')} and Tu = {_pair(result['tu'], 3)} s, "
        f"giving Kp = {_pair(result['kp'])}{unit('kp')}, Kd = {_pair(result['kd'])}{unit('kd')}, "
        f"Ki = {_pair(result['ki'])}{unit('ki')}."
    )
    r = {k: ratios(result[k], [table[k]] * len(result[k])) for k in ("kp", "kd", "ki")}
    if all(abs(x - 1) <= rtol for values in r.values() for x in values):
        return (
            f"{found} These match Table 1's Ziegler–Nichols gains ({table_text}) within "
            f"{rtol:.0%}, so Table 1's can come from this loop."
        )
    off = ", ".join(f"{k.capitalize()} {_times(v)}" for k, v in r.items())
    return (
        f"{found} Table 1's Ziegler–Nichols gains ({table_text}) are not these (ours are {off} "
        f"of Table 1's, beyond {rtol:.0%}); we use Table 1's as given {law}."
    )


def zn_demo_sentence(demo: Mapping[str, Any]) -> str:
    """The ultimate-gain experiment in the setting meant to give it an answer.

    Args:
        demo: ``analysis["ziegler_nichols"]["independent_friction_200hz"]``: its ``setting`` and
            either :meth:`~pdpso.ZieglerNicholsResult.to_dict` (``found`` true or absent) or
            ``{"found": False, "reason": ...}``.

    Returns:
        One sentence.
    """
    result = zn_loop_result(demo) or {"found": False}
    setting = demo.get("setting", "independent-joint P control")
    if not result["found"] or "ku" not in result:
        reason = result.get("reason")
        return (
            f"Where the experiment should be meaningful — {setting} — it finds no ultimate gain"
            + (f": “{reason}”" if reason else ".")
        )
    units = {"ku": "N·m/rad", "kp": "", "kd": "", "ki": "", **(result.get("units") or {})}
    kind = (
        "torque gains of an independent-joint PID"
        if result.get("loop", "independent") == "independent"
        else "outer-loop gains of the computed-torque law"
    )
    return (
        f"Where the experiment is meaningful — {setting} — it finds "
        f"Ku = {_pair(result['ku'])} {units['ku']} and Tu = {_pair(result['tu'], 3)} s, giving "
        f"the classic PID gains Kp = {_pair(result['kp'])}, Kd = {_pair(result['kd'])}, "
        f"Ki = {_pair(result['ki'])} ({kind})."
    )


# ---------------------------------------------------------------------------------- the report
def render_report(s: dict[str, Any], figure_prefix: str = "figures/") -> str:
    """Markdown text of the reproduction report.

    Args:
        s: the summary :func:`pdpso.paper.reproduce` returns (and writes as ``summary.json``).
        figure_prefix: path prepended to each figure's file name in the links.

    Returns:
        The report, ending with a newline.
    """
    paper, st, tun, an = s["paper"], s["settings"], s["tuning"], s["analysis"]
    cases = {c["name"]: c for c in s["cases"]}
    kp_here, kd_here = tun["gains"]["kp"][0], tun["gains"]["kd"][0]
    bounds = st["tuning_bounds"]
    t1 = paper["table1"]
    paper_kp, paper_kd = t1["pso"]["kp"], t1["pso"]["kd"]
    pso = st["pso"]
    v = s["versions"]
    lines: list[str] = []
    add = lines.append
    add("# Reproduction of “Design and Simulation of Robotic Arm PD Controller Based on PSO”")
    add("")
    add(
        f"Generated by `pdpso reproduce` ({'quick mode, ' if st['quick'] else ''}"
        f"{pso['n_particles']} particles × {pso['iterations']} iterations, seed {pso['seed']}) "
        f"in {s['wall_time']:.0f} s with pdpso {v.get('pdpso')}, Pinocchio {v.get('pin')}, "
        f"numpy {v.get('numpy')}, scipy {v.get('scipy')}, Python {v.get('python')}. "
        "Every number below was computed in that run and read from its `summary.json`; "
        "`make reproduce && make publish` regenerates this page and its figures."
    )
    add("")
    add("## What the paper leaves open, and what we chose")
    add("")
    add("| item | paper | here |")
    add("|---|---|---|")
    add(f"| arm | m1 = m2 = 1 kg, a1 = a2 = 1 m | {st['arm']} (URDF built by `pdpso.planar_arm`) |")
    add("| control law | eqs. (11)–(14), with sign and dot typos | " + st["control_law"] + " |")
    add(
        "| disturbance (21) | `0.4 sin(5π)`, `0.6 sin(5π)` (constant 0 as printed) | "
        + st["disturbance"]
        + " |"
    )
    add(f"| PSO bounds | not given | Kp ∈ {bounds['kp']}, Kd ∈ {bounds['kd']} |")
    add(
        f"| PSO inertia, velocity clamp | not given | w = {pso['inertia'][0]} → "
        f"{pso['inertia'][1]} linearly; velocity clamp {pso['velocity_clamp']} of the range; "
        f"{pso['topology']} topology, {pso['boundary']} at the bounds |"
    )
    add(
        f"| PSO swarm | 50 particles, 300 iterations, c1 = 1.5, c2 = 0.75 | "
        f"{pso['n_particles']} particles, {pso['iterations']} iterations, c1 = {pso['c1']}, "
        f"c2 = {pso['c2']} |"
    )
    add(
        f"| step-response length for the cost | not given | {st['tuning_t_final']:g} s, from rest "
        "to q_d = [1, 1] rad |"
    )
    add(f"| tracking-case length | not given | {st['tracking_t_final']:g} s |")
    add(
        f"| time step / RMS grid | not given (Simulink) | {st['dt'] * 1e3:g} ms; "
        f"{st['rms_definition']} |"
    )
    # summaries before the Experiment object keep the solver settings at the config's top level
    tc, acc = tun["config"].get("solver", tun["config"]), st["accurate"]
    add(
        f"| integrator | not given | tuning: {_integrator_name(tc['integrator'])} with "
        f"per-particle steps and dense output on the grid (rtol {_sci(tc['rtol'])}, "
        f"{tc['error_control']} error control); cases and analysis: "
        f"{_integrator_name(acc['integrator'])} at rtol {_sci(acc['rtol'])} |"
    )
    add("")
    add("## Table 1: gains")
    add("")
    add("| gains | Kp | Kd | Ki |")
    add("|---|---|---|---|")
    add(f"| paper, PSO | {paper_kp} | {paper_kd} | – |")
    add(f"| **here, PSO** | **{kp_here:.3f}** | **{kd_here:.3f}** | – |")
    zn_table = t1["ziegler_nichols"]
    add(
        f"| paper, Ziegler–Nichols (its ref. [1]) | {zn_table['kp']:g} | {zn_table['kd']:g} | "
        f"{zn_table['ki']:g} |"
    )
    add("")
    add(
        swarm_end_sentence(
            kp_here, kd_here, bounds, an["step_cost_tuned_gains"], an["step_cost_paper_gains"]
        )
        + " "
        + gains_finding(kp_here, kd_here, paper_kp, paper_kd)
    )
    add("")
    add("## RMS tracking errors")
    add("")
    add(
        "RMS_j = sqrt(Σ_k e_j(t_k)² / N) over the whole run (eqs. (17)–(18)), and the same over "
        "t > 1 s only (after the initial transient). Values in rad, link 1 / link 2."
    )
    add("")
    add("| case | gains | RMS (whole run) | RMS (t > 1 s) | peak torque [N·m] |")
    add("|---|---|---|---|---|")
    for name in ("case1", "case2"):
        add(f"| {name} | paper reports | {_pair(paper[f'rms_{name}'])} | | |")
        for key in ("paper-pso", "pso-here", "paper-zn"):
            c = cases.get(f"{name}/{key}")
            if c:
                add(
                    f"| {name} | {key} | {_pair(c['rms'])} | {_pair(c['rms_after_1s'])} | "
                    f"{_pair(c['peak_torque'], 3)} |"
                )
    add(f"| case2 | paper's ref. [1] | {_pair(paper['rms_ref1'])} | | |")
    add("")
    add("## Discussion: what reproduces and what does not")
    add("")
    c1, c2 = cases["case1/paper-pso"], cases["case2/paper-pso"]
    r1 = an["rms_case1_from_reference_state"]
    r2 = an["rms_case2_from_reference_state"]
    lv = an["rms_vs_length_case1"]
    shares = {
        c["trajectory"]: initial_error_share(c["rms"], c["rms_after_1s"], c["t_final"], c["dt"])
        for c in (c1, c2)
    }
    settled = all(x <= SETTLED_RATIO for x in ratios(c1["rms_after_1s"], c1["rms"]))
    add(
        " ".join(
            (
                transient_finding(shares),
                start_sentence({"case1": (c1["q0"], r1["q0"]), "case2": (c2["q0"], r2["q0"])}),
                decay_sentence(c1["rms"], c1["rms_after_1s"]),
                length_scaling_sentence(lv["t_final"], lv["rms"], settled),
            )
        )
    )
    add("")
    add("| T [s] | " + " | ".join(f"{t:g}" for t in lv["t_final"]) + " |")
    add("|---|" + "---|" * len(lv["t_final"]))
    add("| case 1 RMS, paper gains | " + " | ".join(_pair(r) for r in lv["rms"]) + " |")
    add("")
    add(
        from_reference_sentence(r1["rms"], r2["rms"])
        + " "
        + paper_rms_finding(c1["rms"], c2["rms"], paper["rms_case1"], paper["rms_case2"])
        + "; "
        + run_length_finding(lv["t_final"], lv["rms"], paper["rms_case1"])
        + ", and its simulation length is not given."
    )
    add("")
    add(disturbance_residual_finding(c2["rms_after_1s"], paper["rms_case2"], r2["rms"]))
    add("")
    identical = identical_rms_finding(paper["rms_case1"], paper["rms_case2"], c1["rms"], c2["rms"])
    if identical:
        add(identical)
        add("")
    scan = an["pure_rms_optimum_scan"]
    add(scan_finding(scan))
    add("")
    add("| Kp | best Kd (scan) | √Kp | step cost Σ_j RMS_j [rad] |")
    add("|---|---|---|---|")
    for row in scan:
        add(f"| {row['kp']:g} | {row['best_kd']:.3f} | {row['sqrt_kp']:.3f} | {row['cost']:.6f} |")
    add("")
    add(
        bound_finding(scan, kp_here, bounds["kp"], paper_kp)
        + " "
        + kd_ratio_finding(paper_kp, paper_kd, scan)
    )
    add("")
    zn_c2 = cases.get("case2/paper-zn")
    if zn_c2:
        gains = {k: zn_c2["gains"][k][0] for k in ("kp", "kd", "ki")}
        add(ref1_finding(zn_c2["rms"], paper["rms_ref1"], gains))
        add("")
    zn = an.get("ziegler_nichols", {})
    zn_loop = zn_loop_result(zn.get("computed_torque_exact_continuous"))
    if zn_loop is not None:
        add(zn_loop_finding(zn_loop, zn_table))
        add("")
    demo = zn.get("independent_friction_200hz")
    if demo:
        add(zn_demo_sentence(demo))
        add("")
    add("## Figures")
    add("")
    for stem, rel in s["files"]["figures"].items():
        name = rel.split("/")[-1]
        add(f"### {FIGURE_TITLES.get(stem, stem)}")
        add("")
        add(f"![{FIGURE_TITLES.get(stem, stem)}]({figure_prefix}{name})")
        add("")
    anim = s["files"].get("animations") or {}
    if anim:
        add("Animations (open in a browser): " + ", ".join(f"`{v}`" for v in anim.values()) + ".")
        add("")
    return "\n".join(lines) + "\n"
