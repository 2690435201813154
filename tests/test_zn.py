"""Tests of ``pdpso.zn`` (the simulated Ziegler–Nichols experiment) and the paper's Table 1.

The ultimate gain is checked against the exact zero-order-hold discretisation of a damped inertia
J θ̈ + b θ̇ = τ under P control (scipy's ``cont2discrete``): Ku is the gain at which the closed
loop's largest eigenvalue modulus reaches 1, and Tu = 2π T / arg(z) of that eigenvalue.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.signal import cont2discrete

import pdpso
from pdpso.exceptions import ConfigError, UnknownNameError, ZieglerNicholsError
from pdpso.paper import GAIN_SETS, PAPER_PSO, PAPER_ZN, gain_set
from pdpso.zn import ZieglerNicholsResult, ziegler_nichols

RATE = 200.0  # Hz; with dt = 1 / RATE one RK4 step per hold, exact for the held torque


def zoh_ultimate(inertia: float, damping: float, period: float) -> tuple[float, float]:
    """Ku [N·m/rad] and Tu [s] of P control, sampled with a ZOH, of J θ̈ + b θ̇ = τ."""
    a = np.array([[0.0, 1.0], [0.0, -damping / inertia]])
    b = np.array([[0.0], [1.0 / inertia]])
    c = np.array([[1.0, 0.0]])
    ad, bd, *_ = cont2discrete((a, b, c, np.zeros((1, 1))), period, method="zoh")

    def radius_minus_one(kp: float) -> float:
        return float(np.abs(np.linalg.eigvals(ad - kp * bd @ c)).max() - 1.0)

    ku = brentq(radius_minus_one, 1e-6, 1e6)
    z = np.linalg.eigvals(ad - ku * bd @ c)
    return ku, 2 * np.pi * period / float(np.abs(np.angle(z)).max())


@pytest.fixture(scope="module")
def one_link(tmp_path_factory) -> pdpso.Arm:
    """A 1-link arm, 1 kg at 1 m: J = 1 kg·m² about the joint."""
    path = tmp_path_factory.mktemp("urdf") / "one_link.urdf"
    return pdpso.Arm.from_urdf(pdpso.write_planar_arm(path, [1.0], [1.0]))


@pytest.fixture(scope="module")
def heavy_link(tmp_path_factory) -> pdpso.Arm:
    """A 1-link arm, 2 kg at 1 m: J = 2 kg·m²."""
    path = tmp_path_factory.mktemp("urdf") / "heavy_link.urdf"
    return pdpso.Arm.from_urdf(pdpso.write_planar_arm(path, [2.0], [1.0]))


# ---------------------------------------------------------------------------------- Table 1
def test_table1_gain_sets():
    assert (PAPER_PSO.kp, PAPER_PSO.kd, PAPER_PSO.ki) == (645.477, 43.905, 0.0)
    assert (PAPER_ZN.kp, PAPER_ZN.kd, PAPER_ZN.ki) == (310.0, 60.0, 400.0)
    assert set(GAIN_SETS) == {"paper-pso", "paper-zn"}
    assert gain_set("paper-pso") is PAPER_PSO and gain_set("paper-zn") is PAPER_ZN
    ctrl = gain_set("paper-zn").controller()
    assert isinstance(ctrl, pdpso.ComputedTorque)
    assert (float(ctrl.kp), float(ctrl.kd), float(ctrl.ki)) == (310.0, 60.0, 400.0)


def test_unknown_gain_set_lists_the_known_ones():
    with pytest.raises(UnknownNameError) as info:
        gain_set("paper-ga")
    assert isinstance(info.value, KeyError)
    assert "paper-pso" in str(info.value) and "paper-zn" in str(info.value)


# ---------------------------------------------------------------------------------- the table
@pytest.mark.parametrize(
    ("rule", "kp", "ti", "td"),
    [
        ("p", 0.5 * 100.0, None, 0.0),
        ("pi", 0.45 * 100.0, 2.0 / 1.2, 0.0),
        ("pd", 0.8 * 100.0, None, 2.0 / 8),
        ("pid", 0.6 * 100.0, 2.0 / 2, 2.0 / 8),
    ],
)
def test_classic_table(rule, kp, ti, td):
    zn = ZieglerNicholsResult.from_ultimate([100.0, 10.0], [2.0, 0.5], rule=rule)
    assert zn.kp[0] == pytest.approx(kp)
    assert zn.kd[0] == pytest.approx(kp * td)
    assert zn.ki[0] == pytest.approx(0.0 if ti is None else kp / ti)
    # the second joint scales the same way: Kp ∝ Ku, Kd ∝ Ku·Tu, Ki ∝ Ku/Tu
    assert zn.kp[1] == pytest.approx(zn.kp[0] / 10)
    assert zn.kd[1] == pytest.approx(zn.kd[0] / 40)
    assert zn.ki[1] == pytest.approx(zn.ki[0] / 2.5)


def test_paper_zn_gains_are_the_classic_pid_rule():
    """Table 1's ZN row is the PID rule at Ku = 310/0.6 ≈ 516.7 1/s², Tu = 1.55 s."""
    zn = ZieglerNicholsResult.from_ultimate([310 / 0.6], [1.55], loop="computed_torque")
    assert zn.kp[0] == pytest.approx(PAPER_ZN.kp)
    assert zn.ki[0] == pytest.approx(PAPER_ZN.ki)
    assert zn.kd[0] == pytest.approx(PAPER_ZN.kd, rel=2e-3)


def test_result_methods():
    zn = ZieglerNicholsResult.from_ultimate(
        [400.0, 200.0], [0.7, 0.3], rule="pd", joints=["a", "b"], control_rate=RATE
    )
    gains = zn.gains()
    gains["kp"][0] = -1.0  # a copy
    assert zn.kp[0] == pytest.approx(320.0)
    with pytest.raises(ValueError):
        zn.kp[0] = 0.0  # read-only
    gs = zn.gain_set("mine")
    assert gs.name == "mine" and gs.kp == (320.0, 160.0) and gs.ki == (0.0, 0.0)
    assert "PD" in gs.source and "200 Hz" in gs.source
    data = json.loads(json.dumps(zn.to_dict()))
    assert data["joints"] == ["a", "b"] and data["units"]["kp"] == "N·m/rad"
    assert isinstance(zn.controller(), pdpso.IndependentPID)
    ct = ZieglerNicholsResult.from_ultimate([1.0], [1.0], loop="computed_torque")
    assert isinstance(ct.controller(), pdpso.ComputedTorque) and ct.units[0] == "1/s²"


# ---------------------------------------------------------------------------------- Ku exists
@pytest.mark.parametrize(
    ("loop", "arm_name"), [("independent", "one_link"), ("computed_torque", "heavy_link")]
)
def test_ultimate_gain_matches_the_zoh_discretisation(loop, arm_name, request):
    arm = request.getfixturevalue(arm_name)
    inertia = float(arm.mass_matrix(np.zeros(1))[0, 0])
    zn = ziegler_nichols(
        arm, loop=loop, friction=pdpso.Friction(viscous=1.0), control_rate=RATE, dt=1 / RATE
    )
    ku, tu = zoh_ultimate(inertia, 1.0, 1 / RATE)
    # computed torque multiplies the outer-loop gain by the (exact) inertia: Ku_ct = Ku / J
    expected_ku = ku / inertia if loop == "computed_torque" else ku
    assert zn.ku[0] == pytest.approx(expected_ku, rel=0.02)
    assert zn.tu[0] == pytest.approx(tu, rel=0.02)
    np.testing.assert_allclose(zn.kp, 0.6 * zn.ku)
    np.testing.assert_allclose(zn.kd, zn.kp * zn.tu / 8)
    np.testing.assert_allclose(zn.ki, zn.kp / (zn.tu / 2))
    sweep = zn.sweeps[0]
    assert np.all(np.diff(sweep.kp) > 0)
    below, above = sweep.kp < 0.9 * zn.ku[0], sweep.kp > 1.1 * zn.ku[0]
    judged = ~np.isnan(sweep.growth)
    assert np.all(sweep.growth[below & judged] < 0)
    assert np.all(sweep.growth[above & judged] > 0)


def test_friction_is_taken_per_joint(arm):
    """Viscous [1, 2] N·m·s/rad: joint2 (J = 1 with joint1 locked at 0) sees b = 2."""
    zn = ziegler_nichols(
        arm,
        friction=pdpso.Friction(viscous=[1.0, 2.0]),
        control_rate=RATE,
        dt=1 / RATE,
        joints=["joint2"],
    )
    ku, tu = zoh_ultimate(1.0, 2.0, 1 / RATE)
    assert zn.joints == ("joint2",)
    assert zn.ku[0] == pytest.approx(ku, rel=0.02)
    assert zn.tu[0] == pytest.approx(tu, rel=0.02)


# ---------------------------------------------------------------------------------- no Ku
FAST = {"kp_range": (1.0, 1e3), "t_final": 3.0, "joints": ["joint2"]}


@pytest.mark.parametrize(
    ("options", "phrases"),
    [
        ({"loop": "computed_torque"}, ["ë + Kp e = 0", "every Kp", "sustained"]),
        ({"loop": "independent"}, ["conservative", "sustained"]),
        ({"control_rate": RATE, "dt": 1 / RATE}, ["unstable for every Kp", "double integrator"]),
        ({"friction": pdpso.Friction(viscous=1.0)}, ["stable for every Kp", "control_rate"]),
        (
            {
                "friction": pdpso.Friction(viscous=1.0),
                "control_rate": RATE,
                "dt": 1 / RATE,
                "kp_range": (1.0, 100.0),
            },
            ["still decaying at the top of kp_range"],
        ),
    ],
    ids=["exact-computed-torque", "frictionless", "zoh-undamped", "continuous-damped", "top"],
)
def test_no_ultimate_gain_is_an_error_that_says_why(arm, options, phrases):
    with pytest.raises(ZieglerNicholsError) as info:
        ziegler_nichols(arm, **{**FAST, **options})
    assert isinstance(info.value, RuntimeError)
    message = str(info.value)
    assert "'joint2'" in message and options.get("loop", "independent") in message
    for phrase in phrases:
        assert phrase in message


# ---------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "options",
    [
        {"loop": "pd"},
        {"rule": "pidd"},
        {"step": 0.0},
        {"step": float("nan")},
        {"kp_range": (10.0, 1.0)},
        {"kp_range": (0.0, 1.0)},
        {"kp_range": (1.0,)},
        {"q_op": [0.0]},
        {"friction": 1.0},
        {"joints": []},
        {"n_gains": 2},
        {"refinements": -1},
    ],
)
def test_bad_options(arm, options):
    with pytest.raises(ConfigError):
        ziegler_nichols(arm, **options)


def test_unknown_joint(arm):
    with pytest.raises(UnknownNameError) as info:
        ziegler_nichols(arm, joints=["joint3"])
    assert "joint1" in str(info.value)
