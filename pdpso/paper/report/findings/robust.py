"""The robustness table's finding: do the robust-tuned gains beat the nominal-tuned ones on
scenarios neither was tuned on, and which gain set fares best in the worst case?"""

from __future__ import annotations

from typing import Any

from pdpso.paper.report.findings.tolerances import COST_RTOL
from pdpso.paper.report.formatting import number


def _versus(ours: float, theirs: float, rtol: float) -> str:
    if abs(ours - theirs) <= rtol * abs(theirs):
        return "matches"
    return "is below" if ours < theirs else "is above"


def robustness_finding(rows: dict[str, dict[str, Any]], *, rtol: float = COST_RTOL) -> str:
    """One paragraph from the held-out costs of each gain set.

    Args:
        rows: gain set name → ``{"mean", "worst", "cvar", "diverged"}`` over the held-out
            scenarios (``"pso-robust"`` and ``"pso-here"`` must be among them).
        rtol: relative difference within which two costs match.
    """
    robust, nominal = rows["pso-robust"], rows["pso-here"]
    best = min(rows, key=lambda name: rows[name]["worst"])
    worst_word = _versus(robust["worst"], nominal["worst"], rtol)
    mean_word = _versus(robust["mean"], nominal["mean"], rtol)
    text = (
        f"On the held-out scenarios, the robust-tuned gains' worst cost "
        f"({number(robust['worst'])}) {worst_word} the nominal-tuned gains' "
        f"({number(nominal['worst'])}), and their mean ({number(robust['mean'])}) {mean_word} "
        f"theirs ({number(nominal['mean'])}). The lowest worst-case cost is {best}'s "
        f"({number(rows[best]['worst'])})."
    )
    diverged = [name for name, row in rows.items() if row["diverged"]]
    if diverged:
        text += " Diverged in some scenarios: " + ", ".join(diverged) + "."
    return text
