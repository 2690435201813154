"""The reproduction report: every sentence that states a finding follows the run's numbers.

The fixture is the summary of a real ``pdpso reproduce --quick`` run (trimmed to the keys the
report reads); each test changes the numbers behind one finding and checks that the sentence
changes with them.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import pytest

from pdpso.paper.report import FIGURE_TITLES, render_report
from pdpso.paper.report.findings import bound_side, initial_error_share, relation

ZN_REASON = (
    "no ultimate gain for joint 'joint1' (computed_torque loop, continuous control). Observed "
    "over Kp in [0.1, 1e+05]: sustained at 15 gains in [22.28, 1e+05]. Why: every gain gave a "
    "sustained oscillation."
)


def _case(name: str, kp: float, kd: float, ki: float, **numbers: list[float]) -> dict[str, Any]:
    trajectory = name.split("/")[0]
    return {
        "name": name,
        "gain_set": name.split("/")[1],
        "trajectory": trajectory,
        "gains": {"kp": [kp, kp], "kd": [kd, kd], "ki": [ki, ki]},
        "t_final": 10.0,
        "dt": 0.001,
        "q0": [0.5, 0.0],
        "v0": [0.1, 0.1] if trajectory == "case1" else [0.0, 0.0],
        "disturbance": trajectory == "case2",
        "diverged": False,
        **numbers,
    }


def quick_summary() -> dict[str, Any]:
    """The summary of ``pdpso reproduce --quick`` (seed 0), as far as the report reads it."""
    return {
        "paper": {
            "table1": {
                "pso": {"kp": 645.477, "kd": 43.905},
                "ziegler_nichols": {"kp": 310.0, "kd": 60.0, "ki": 400.0},
            },
            "rms_case1": [0.0016, 0.00042775],
            "rms_case2": [0.0016, 0.00042775],
            "rms_ref1": [0.02445, 0.0233],
        },
        "settings": {
            "arm": "m1 = m2 = 1 kg point masses at the tips, a1 = a2 = 1 m, g = 9.81 m/s²",
            "control_law": "τ = M(q)(q̈_d + Kp e + Kd ė + Ki ∫e) + C(q, q̇) q̇ + G(q), e = q_d − q",
            "disturbance": "τ_d = [0.4, 0.6] sin(5πt) on the plant only: M q̈ + C q̇ + G = τ − τ_d",
            "tuning_bounds": {"kp": [1.0, 1000.0], "kd": [1.0, 100.0]},
            "tuning_t_final": 5.0,
            "tracking_t_final": 10.0,
            "dt": 0.001,
            "pso": {
                "n_particles": 50,
                "iterations": 30,
                "c1": 1.5,
                "c2": 0.75,
                "inertia": [0.9, 0.4],
                "seed": 0,
                "velocity_clamp": 0.5,
                "topology": "global",
                "boundary": "reflect",
            },
            "quick": True,
            "accurate": {"integrator": "adaptive", "rtol": 1e-08, "atol": 1e-10},
            "rms_definition": "eqs. (17)-(18) over t_k = k dt, k = 1..N (t = 0 excluded)",
        },
        "tuning": {
            "gains": {
                "kp": [999.9884911684475] * 2,
                "kd": [31.472395955451915] * 2,
                "ki": [0.0, 0.0],
            },
            "cost": 0.1577930943355395,
            "config": {
                "solver": {
                    "integrator": "adaptive",
                    "rtol": 3e-05,
                    "atol": 1e-08,
                    "error_control": "position",
                }
            },
        },
        "cases": [
            _case(
                "case1/paper-pso",
                645.477,
                43.905,
                0.0,
                rms=[0.03246797855760374, 0.06689037737906622],
                rms_after_1s=[1.1672292741105377e-11, 2.471261586356995e-11],
                peak_torque=[110.1197452035662, 82.2475849321446],
            ),
            _case(
                "case1/pso-here",
                999.9884911684475,
                31.472395955451915,
                0.0,
                rms=[0.02709938682773019, 0.055698735603223935],
                rms_after_1s=[3.440013240505498e-09, 6.891765267294965e-09],
                peak_torque=[340.83568817934673, 74.78697847977197],
            ),
            _case(
                "case1/paper-zn",
                310.0,
                60.0,
                400.0,
                rms=[0.050267491359770794, 0.10324156310358948],
                rms_after_1s=[0.011224291852227168, 0.02312150076617262],
                peak_torque=[126.82725479643366, 109.60908493214455],
            ),
            _case(
                "case2/paper-pso",
                645.477,
                43.905,
                0.0,
                rms=[0.03237647583994805, 0.0020153852619595658],
                rms_after_1s=[0.0004755442401506153, 0.0013969317210623272],
                peak_torque=[1280.5302452035662, 505.15291506785536],
            ),
            _case(
                "case2/pso-here",
                999.9884911684475,
                31.472395955451915,
                0.0,
                rms=[0.027004894334730727, 0.0017847736519035875],
                rms_after_1s=[0.0004207269977228038, 0.001235738828027902],
                peak_torque=[2253.8372014365214, 896.9622183699471],
            ),
            _case(
                "case2/paper-zn",
                310.0,
                60.0,
                400.0,
                rms=[0.05018478320468117, 0.002254585951159524],
                rms_after_1s=[0.011211100289423003, 0.0012928834127579503],
                peak_torque=[329.17274520356636, 121.39091506785545],
            ),
        ],
        "analysis": {
            "rms_vs_length_case1": {
                "t_final": [5.0, 10.0, 20.0, 40.0],
                "rms": [
                    [0.04591665562056696, 0.09459727888511765],
                    [0.0324679785587103, 0.0668903773814617],
                    [0.02295832781028348, 0.047298639442558826],
                    [0.01623398927935515, 0.03344518869073085],
                ],
            },
            "rms_case1_from_reference_state": {
                "q0": [0.0, 1.0],
                "v0": [1.0, 6.123233995736766e-17],
                "rms": [2.583984150672335e-12, 2.6186568829142802e-12],
            },
            "rms_case2_from_reference_state": {
                "q0": [0.0, 0.0],
                "v0": [1.0, 1.0],
                "rms": [0.0004838184138599504, 0.0014159751586922387],
            },
            "pure_rms_optimum_scan": [
                {"kp": 100.0, "best_kd": 10.0, "sqrt_kp": 10.0, "cost": 0.28213471968027337},
                {
                    "kp": 300.0,
                    "best_kd": 17.320508075688775,
                    "sqrt_kp": 17.320508075688775,
                    "cost": 0.21398135800453238,
                },
                {
                    "kp": 645.477,
                    "best_kd": 25.406239391141696,
                    "sqrt_kp": 25.406239391141696,
                    "cost": 0.17631882510526106,
                },
                {
                    "kp": 1000.0,
                    "best_kd": 31.622776601683793,
                    "sqrt_kp": 31.622776601683793,
                    "cost": 0.15779170246391033,
                },
            ],
            "step_cost_paper_gains": 0.18952141188540075,
            "step_cost_tuned_gains": 0.1577930943355395,
            "ziegler_nichols": {
                "computed_torque_exact_continuous": {
                    "setting": "computed-torque P control of the paper's arm, exact model, "
                    "continuous control",
                    "found": False,
                    "reason": ZN_REASON,
                },
                "independent_friction_200hz": {
                    "setting": "independent-joint P control, viscous friction 1 N·m·s/rad in "
                    "the plant, zero-order hold at 200 Hz",
                    "found": True,
                    "joints": ["joint1", "joint2"],
                    "rule": "pid",
                    "law": "independent_pid",
                    "control_rate": 200.0,
                    "ku": [400.0560235504587, 400.31521416108933],
                    "tu": [0.7019420575921955, 0.3143954873509463],
                    "kp": [240.0336141302752, 240.18912849665358],
                    "kd": [21.061211124237058, 9.439297263763057],
                    "ki": [683.9129000294967, 1527.9425956170974],
                    "units": {
                        "ku": "N·m/rad",
                        "tu": "s",
                        "kp": "N·m/rad",
                        "kd": "N·m·s/rad",
                        "ki": "N·m/(rad·s)",
                    },
                },
            },
        },
        "files": {
            "figures": {stem: f"figures/{stem}.png" for stem in FIGURE_TITLES},
            "results": ["step.npz", "case1.npz", "case2.npz"],
            "animations": {},
        },
        "versions": {
            "python": "3.11.7",
            "pdpso": "0.1.0",
            "pin": "4.1.0",
            "numpy": "2.4.6",
            "scipy": "1.17.1",
        },
        "wall_time": 8.5,
    }


@pytest.fixture
def summary() -> dict[str, Any]:
    return quick_summary()


def _case_of(s: dict[str, Any], name: str) -> dict[str, Any]:
    return next(c for c in s["cases"] if c["name"] == name)


def _variant(s: dict[str, Any]) -> dict[str, Any]:
    return copy.deepcopy(s)


# ---------------------------------------------------------------------------- the whole report
def test_real_shaped_summary_renders_every_section(summary):
    text = render_report(summary, figure_prefix="img/")
    headings = [
        "# Reproduction of “Design and Simulation of Robotic Arm PD Controller Based on PSO”",
        "## What the paper leaves open, and what we chose",
        "## Table 1: gains",
        "## RMS tracking errors",
        "## Discussion: what reproduces and what does not",
        "## Figures",
    ]
    for heading in headings:
        assert f"\n{heading}\n" in f"\n{text}"
    for stem, title in FIGURE_TITLES.items():
        assert f"### {title}" in text
        assert f"![{title}](img/{stem}.png)" in text
    assert "**999.988**" in text and "645.477" in text
    assert text.endswith("\n") and "None" not in text


# ------------------------------------------------------------------------------ Table 1: gains
def test_kp_reproduced_only_when_close_to_table1(summary):
    assert "are not reproduced" in render_report(summary)
    s = _variant(summary)
    s["tuning"]["gains"]["kp"] = [645.477 * 1.01] * 2
    s["tuning"]["gains"]["kd"] = [43.905 * 0.99] * 2
    text = render_report(s)
    assert "not reproduced" not in text
    assert "This reproduces the paper's Kp = 645.477 and Kd = 43.905" in text
    s["tuning"]["gains"]["kd"] = [30.0] * 2
    text = render_report(s)
    assert "The paper's Kp = 645.477 is reproduced but its Kd = 43.905 is not" in text


def test_swarm_inside_the_box_is_not_said_to_be_on_the_bound(summary):
    text = render_report(summary)
    assert "on the upper bound 1000" in text and "as ours was." in text
    s = _variant(summary)
    s["tuning"]["gains"]["kp"] = [700.0] * 2
    s["tuning"]["gains"]["kd"] = [100.0] * 2
    text = render_report(s)
    assert "as ours was" not in text and "on the upper bound 1000" not in text
    assert "Our swarm ended at Kp = 700.000, inside the bounds [1, 1000]" in text
    assert "with Kd = 100.000, on the upper bound 100" in text
    assert "but ours stopped at Kp = 700.000, inside its bounds [1, 1000]" in text


def test_step_cost_comparison_follows_the_costs(summary):
    assert "below the 0.189521 rad of the paper's gains" in render_report(summary)
    s = _variant(summary)
    s["analysis"]["step_cost_tuned_gains"] = 0.2
    text = render_report(s)
    assert "0.200000 rad, above the 0.189521 rad of the paper's gains" in text


# -------------------------------------------------------------------------- the RMS discussion
def test_transient_dominance_follows_the_shares(summary):
    # case 2, link 2: the disturbance leaves 57 % of Σ e² after the first second
    text = render_report(summary)
    assert "**The initial error dominates some of the RMS figures, not all.**" in text
    assert "56.8%" in text
    s = _variant(summary)
    c2 = _case_of(s, "case2/paper-pso")
    c2["rms_after_1s"] = [x * 1e-3 for x in c2["rms"]]
    assert "**The RMS figures are dominated by the initial error.**" in render_report(s)
    for name in ("case1/paper-pso", "case2/paper-pso"):
        c = _case_of(s, name)
        c["rms_after_1s"] = list(c["rms"])
    assert "**The RMS figures are not dominated by the initial error.**" in render_report(s)


def test_decay_and_one_over_sqrt_t_follow_the_numbers(summary):
    text = render_report(summary)
    assert "is then essentially zero" in text
    assert "So the sum in eq. (17) is set by the transient and the RMS falls like 1/√T" in text
    s = _variant(summary)
    c1 = _case_of(s, "case1/paper-pso")
    c1["rms_after_1s"] = [0.5 * x for x in c1["rms"]]
    s["analysis"]["rms_vs_length_case1"]["rms"] = [list(c1["rms"])] * 4
    text = render_report(s)
    assert "essentially zero" not in text and "has not died out after 1 s" in text
    assert "The RMS does not fall like 1/√T" in text and "set by the transient" not in text


def test_start_states_are_read_from_the_summary(summary):
    assert "Both cases start away from the reference" in render_report(summary)
    s = _variant(summary)
    for name in ("case1/paper-pso", "case2/paper-pso"):
        ref = s["analysis"][f"rms_{name.split('/')[0]}_from_reference_state"]
        _case_of(s, name)["q0"] = list(ref["q0"])
    text = render_report(s)
    assert "Both cases start on the reference" in text and "start away" not in text


def test_integration_error_only_when_the_residual_is_tiny(summary):
    assert "only integration error is left" in render_report(summary)
    s = _variant(summary)
    s["analysis"]["rms_case1_from_reference_state"]["rms"] = [1e-3, 2e-3]
    assert "only integration error" not in render_report(s)


def test_rms_matching_the_paper_is_said_to_match(summary):
    text = render_report(summary)
    assert "in case 1, above the paper's 0.0016 / 0.0004278" in text
    assert "for any run length we tried (T = 5–40 s; at 40 s still ×10.1 / ×78.2" in text
    s = _variant(summary)
    paper = s["paper"]["rms_case1"]
    _case_of(s, "case1/paper-pso")["rms"] = [x * 1.03 for x in paper]
    _case_of(s, "case2/paper-pso")["rms"] = [x * 0.98 for x in paper]
    s["analysis"]["rms_vs_length_case1"]["rms"][1] = [x * 1.03 for x in paper]
    text = render_report(s)
    assert "above the paper's" not in text and "far above" not in text
    assert "in case 1, matching the paper's 0.0016 / 0.0004278 within 10%" in text
    assert "in case 2, matching the paper's 0.0016 / 0.0004278 within 10%" in text
    assert "for any run length we tried" not in text
    assert "matches the paper's within 10% at T = 10 s" in text


def test_any_run_length_only_when_every_length_is_above(summary):
    s = _variant(summary)
    # the longest run drops below the paper's on link 1, stays above on link 2
    s["analysis"]["rms_vs_length_case1"]["rms"][-1] = [0.001, 0.01]
    text = render_report(s)
    assert "for any run length we tried" not in text
    assert "no run length we tried (T = 5–40 s) gives the paper's case 1 numbers" in text


def test_disturbance_residual_of_the_order_only_within_a_factor_ten(summary):
    text = render_report(summary)
    assert "— the disturbance's effect, 0.0004755 / 0.001397 rad over t > 1 s —" in text
    assert "is of the order of the paper's figures" in text
    s = _variant(summary)
    c2 = _case_of(s, "case2/paper-pso")
    c2["rms_after_1s"] = [x * 100 for x in c2["rms_after_1s"]]
    text = render_report(s)
    assert "is of the order" not in text and "the disturbance's effect" not in text
    assert "is not of the order of the paper's figures (×29.7 / ×327, beyond a factor 10)" in text


def test_identical_paper_rms_remark_needs_identical_paper_values(summary):
    text = render_report(summary)
    assert "**The paper reports identical RMS for two different cases.**" in text
    assert "Identical values (0.0016 / 0.00042775)" in text
    s = _variant(summary)
    s["paper"]["rms_case2"] = [0.0021, 0.0005]
    assert "identical" not in render_report(s).lower()
    s = _variant(summary)
    _case_of(s, "case2/paper-pso")["rms"] = list(_case_of(s, "case1/paper-pso")["rms"])
    text = render_report(s)
    assert "cannot both be right" not in text
    assert "**The paper reports identical RMS for the two cases, and ours agree too.**" in text


# ------------------------------------------------------------------- the pure-RMS optimum
def test_upper_bound_claim_needs_a_decreasing_scan(summary):
    text = render_report(summary)
    assert "falls monotonically as Kp grows" in text
    assert "So a pure-RMS swarm is driven to the upper Kp bound (1000), as ours was." in text
    s = _variant(summary)
    s["analysis"]["pure_rms_optimum_scan"][2]["cost"] = 0.1  # the optimum at Kp = 645.477
    text = render_report(s)
    assert "driven to the upper Kp bound" not in text and "An interior optimum" not in text
    assert "does not fall monotonically as Kp grows (lowest cost at Kp = 645.477)" in text
    assert "its lowest cost is at Kp = 645.477. Ours ended at Kp = 999.988, on its upper" in text


def test_best_kd_near_sqrt_kp_follows_the_scan(summary):
    assert "For each Kp the best Kd sits near √Kp" in render_report(summary)
    s = _variant(summary)
    row = s["analysis"]["pure_rms_optimum_scan"][0]
    row["best_kd"] = 1.5 * row["sqrt_kp"]
    text = render_report(s)
    assert "sits near √Kp" not in text
    assert "The best Kd is not near √Kp for every Kp (best Kd/√Kp from 1.00 to 1.50" in text


def test_kd_ratio_is_read_from_table1_and_compared_with_the_scan(summary):
    text = render_report(summary)
    assert "Kd/√Kp = 43.905/√645.477 = 1.73 is not the pure-RMS ratio (1.00 at Kp = 645.477" in text
    s = _variant(summary)
    s["paper"]["table1"]["pso"]["kd"] = round(math.sqrt(645.477), 3)
    text = render_report(s)
    assert "43.905/√645.477" not in text
    assert "Kd/√Kp = 25.406/√645.477 = 1.00 matches the pure-RMS ratio" in text


# --------------------------------------------------------------------------- Ziegler–Nichols
def test_ref1_paragraph_reads_the_gains_that_ran(summary):
    text = render_report(summary)
    assert "(Kp = 310, Kd = 60, Ki = 400) in the same computed-torque loop" in text
    s = _variant(summary)
    _case_of(s, "case2/paper-zn")["gains"] = {"kp": [311.0] * 2, "kd": [61.0] * 2, "ki": [0.0] * 2}
    assert "(Kp = 311, Kd = 61, Ki = 0) in the same computed-torque loop" in render_report(s)


def _zn_found(kp: float, kd: float, ki: float) -> dict[str, Any]:
    return {
        "found": True,
        "joints": ["joint1", "joint2"],
        "rule": "pid",
        "law": "computed_torque",
        "control_rate": None,
        "ku": [kp / 0.6] * 2,
        "tu": [0.5, 0.5],
        "kp": [kp] * 2,
        "kd": [kd] * 2,
        "ki": [ki] * 2,
        "units": {"ku": "1/s²", "tu": "s", "kp": "1/s²", "kd": "1/s", "ki": "1/s³"},
    }


def test_zn_without_ultimate_gain_quotes_the_reason(summary):
    text = render_report(summary)
    assert f"answers: “{ZN_REASON}” So the Table 1 Ziegler–Nichols gains cannot come" in text


def test_zn_with_ultimate_gain_gives_the_gains_and_compares_with_table1(summary):
    s = _variant(summary)
    zn = s["analysis"]["ziegler_nichols"]
    zn["computed_torque_exact_continuous"] = _zn_found(120.0, 7.5, 480.0)
    text = render_report(s)
    assert "cannot come from this loop" not in text
    assert "finds Ku = 200 / 200 1/s² and Tu = 0.5 / 0.5 s" in text
    assert "Kp = 120 / 120 1/s², Kd = 7.5 / 7.5 1/s, Ki = 480 / 480 1/s³" in text
    assert "(Kp = 310, Kd = 60, Ki = 400) are not these" in text
    zn["computed_torque_exact_continuous"] = _zn_found(310.0, 60.0 * 1.01, 400.0)
    text = render_report(s)
    assert "These match Table 1's Ziegler–Nichols gains (Kp = 310, Kd = 60, Ki = 400)" in text
    assert "are not these" not in text


def test_zn_demo_sentence_follows_whether_it_found_a_gain(summary):
    text = render_report(summary)
    assert "Where the experiment is meaningful — independent-joint P control" in text
    assert "Ku = 400.1 / 400.3 N·m/rad and Tu = 0.702 / 0.314 s" in text
    s = _variant(summary)
    demo = s["analysis"]["ziegler_nichols"]["independent_friction_200hz"]
    for key in ("ku", "tu", "kp", "kd", "ki", "units"):
        del demo[key]
    demo.update(found=False, reason="no ultimate gain for joint 'joint2'")
    text = render_report(s)
    assert "is meaningful" not in text and "Ku = 400.1" not in text
    assert "it finds no ultimate gain: “no ultimate gain for joint 'joint2'”" in text


# ------------------------------------------------------------------------------- the helpers
def test_relation_and_bound_side():
    assert relation([1.05, 0.95], [1.0, 1.0], rtol=0.1) == "match"
    assert relation([2.0, 3.0], [1.0, 1.0], rtol=0.1) == "above"
    assert relation([0.5, 0.2], [1.0, 1.0], rtol=0.1) == "below"
    assert relation([2.0, 1.0], [1.0, 1.0], rtol=0.1) == "mixed"
    assert bound_side(999.5, 1.0, 1000.0) == "upper"
    assert bound_side(1.5, 1.0, 1000.0) == "lower"
    assert bound_side(998.0, 1.0, 1000.0) is None


def test_initial_error_share_against_closed_forms():
    # no error after the split: all of Σ e² is in the first second
    assert initial_error_share([0.3], [0.0], t_final=10.0, dt=1e-3) == [1.0]
    # a constant error: the first second holds its share of the samples, 1000 of 10000
    assert initial_error_share([0.3], [0.3], t_final=10.0, dt=1e-3) == pytest.approx([0.1])
    assert initial_error_share([0.0], [0.0], t_final=10.0, dt=1e-3) == [0.0]


def _robustness_rows(robust_worst: float, robust_mean: float) -> dict[str, Any]:
    row = dict(kp=1000.0, kd=40.0, ki=0.0, cvar=0.19, diverged=0)
    return {
        "paper-pso": {**row, "mean": 0.2, "worst": 0.22},
        "pso-here": {**row, "mean": 0.175, "worst": 0.2},
        "pso-robust": {**row, "mean": robust_mean, "worst": robust_worst},
    }


def test_robustness_finding_follows_the_held_out_costs(summary):
    from pdpso.paper.report.findings import robustness_finding

    better = robustness_finding(_robustness_rows(0.19, 0.176))
    assert "worst cost (0.19) is below" in better and "(0.176) is above" in better
    assert "lowest worst-case cost is pso-robust's" in better
    worse = robustness_finding(_robustness_rows(0.21, 0.175))
    assert "(0.21) is above" in worse and "(0.175) matches" in worse
    assert "lowest worst-case cost is pso-here's" in worse
    s = copy.deepcopy(summary)
    s["robustness"] = {
        "scenarios": {
            "payload": [0, 0.5],
            "mass_scale": [0.8, 1.2],
            "disturbance_amplitude": [0, 1],
            "disturbance_frequency": [0.5, 3],
        },
        "training": {"n": 20, "seed": 1, "aggregate": "cvar", "alpha": 0.9},
        "holdout": {"n": 100, "seed": 2},
        "gain_sets": _robustness_rows(0.19, 0.176),
    }
    text = render_report(s)
    assert "## Robustness over plant scenarios" in text and "| pso-robust | 1000 | 40 | 0 |" in text
    assert "## Robustness" not in render_report(summary)
