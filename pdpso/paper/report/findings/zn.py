"""Ziegler–Nichols: Table 1's Z–N gains against ref. [1], and the ultimate-gain experiments."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pdpso.paper.report.findings.compare import compared, ratios
from pdpso.paper.report.findings.tolerances import GAIN_RTOL
from pdpso.paper.report.formatting import Values, factors, pair


def ref1_finding(zn_rms: Values, ref1: Values, gains: Mapping[str, float]) -> str:
    """Table 1's Ziegler–Nichols gains in our loop against the paper's ref. [1] RMS.

    Args:
        zn_rms: our case 2 RMS per link with the Table 1 Z–N gains [rad], (n,).
        ref1: the RMS the paper quotes from its ref. [1] [rad], (n,).
        gains: the gains that run used, ``{"kp": ..., "kd": ..., "ki": ...}``.

    Returns:
        One paragraph.
    """
    vs = compared(zn_rms, ref1, "ref. [1]'s")
    return (
        f"**Comparison with ref. [1].** The paper compares its RMS with ref. [1]'s "
        f"{pair(ref1)} rad. Running the Table 1 Ziegler–Nichols gains (Kp = {gains['kp']:g}, "
        f"Kd = {gains['kd']:g}, Ki = {gains['ki']:g}) in the same computed-torque loop gives "
        f"{pair(zn_rms)} rad in case 2 here, {vs}; ref. [1]'s "
        "controller structure is not given in the paper, so this is our reading, not ref. [1]'s "
        "experiment."
    )


def zn_loop_finding(
    result: Mapping[str, Any], table: Mapping[str, float], rtol: float = GAIN_RTOL
) -> str:
    """What the ultimate-gain experiment on the paper's loop says about Table 1's Z–N gains.

    Args:
        result: the summary's ``analysis["ziegler_nichols"]["computed_torque_exact_continuous"]``:
            ``{"found": False, "reason": ...}``, or ``{"found": True}`` and
            :meth:`~pdpso.tuning.ZieglerNicholsResult.to_dict`.
        table: Table 1's Z–N gains, ``{"kp": ..., "kd": ..., "ki": ...}``.
        rtol: relative difference within which a gain matches Table 1's.

    Returns:
        One paragraph.
    """
    head = (
        "**Ziegler–Nichols on the paper's loop.** `pdpso.ziegler_nichols(pdpso.Experiment(arm), "
        'law="computed_torque")` '
    )
    table_text = f"Kp = {table['kp']:g}, Kd = {table['kd']:g}, Ki = {table['ki']:g}"
    law = "(as the outer-loop gains of the same computed-torque law)"
    if not result["found"]:
        return (
            f"{head}answers: “{result['reason']}” So the Table 1 Ziegler–Nichols gains cannot "
            f"come from this loop; we use them as given {law}."
        )
    units = result["units"]
    found = (
        f"{head}finds Ku = {pair(result['ku'])} {units['ku']} and Tu = {pair(result['tu'], 3)} "
        f"s, giving Kp = {pair(result['kp'])} {units['kp']}, Kd = {pair(result['kd'])} "
        f"{units['kd']}, Ki = {pair(result['ki'])} {units['ki']}."
    )
    r = {k: ratios(result[k], [table[k]] * len(result[k])) for k in ("kp", "kd", "ki")}
    if all(abs(x - 1) <= rtol for values in r.values() for x in values):
        return (
            f"{found} These match Table 1's Ziegler–Nichols gains ({table_text}) within "
            f"{rtol:.0%}, so Table 1's can come from this loop."
        )
    off = ", ".join(f"{k.capitalize()} {factors(v)}" for k, v in r.items())
    return (
        f"{found} Table 1's Ziegler–Nichols gains ({table_text}) are not these (ours are {off} "
        f"of Table 1's, beyond {rtol:.0%}); we use Table 1's as given {law}."
    )


def zn_demo_sentence(demo: Mapping[str, Any]) -> str:
    """The ultimate-gain experiment in the setting meant to give it an answer.

    Args:
        demo: ``analysis["ziegler_nichols"]["independent_friction_200hz"]``: its ``setting``
            and ``{"found": False, "reason": ...}``, or ``{"found": True}`` and
            :meth:`~pdpso.tuning.ZieglerNicholsResult.to_dict`.

    Returns:
        One sentence.
    """
    result, setting = demo, demo["setting"]
    if not result["found"]:
        return (
            f"Where the experiment should be meaningful — {setting} — it finds no ultimate gain: "
            f"“{result['reason']}”"
        )
    units = result["units"]
    kind = (
        "torque gains of an independent-joint PID"
        if result["law"] == "independent_pid"
        else "outer-loop gains of the computed-torque law"
    )
    return (
        f"Where the experiment is meaningful — {setting} — it finds "
        f"Ku = {pair(result['ku'])} {units['ku']} and Tu = {pair(result['tu'], 3)} s, giving "
        f"the classic PID gains Kp = {pair(result['kp'])}, Kd = {pair(result['kd'])}, "
        f"Ki = {pair(result['ki'])} ({kind})."
    )
