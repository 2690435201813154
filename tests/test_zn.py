"""Tests of ``pdpso.tuning.zn`` (the simulated Ziegler–Nichols experiment) and the paper's Table 1.

The ultimate gain is checked against the exact zero-order-hold discretisation of a damped inertia
J θ̈ + b θ̇ = τ under P control (scipy's ``cont2discrete``): Ku is the gain at which the closed
loop's largest eigenvalue modulus reaches 1, and Tu = 2π T / arg(z) of that eigenvalue.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.signal import cont2discrete

import pdpso
from pdpso.exceptions import (
    ConfigError,
    UnknownNameError,
    UnknownOptionError,
    ZieglerNicholsError,
)
from pdpso.paper import GAIN_SETS, PAPER_PSO, PAPER_ZN, gain_set
from pdpso.sim import Sampling, Solver
from pdpso.tuning import ZieglerNicholsResult, ziegler_nichols

RATE = 200.0  # Hz; with dt = 1 / RATE one RK4 step per hold, exact for the held torque


def sampled(arm: pdpso.Arm, **changes) -> pdpso.Experiment:
    """The experiment of a ZOH loop at RATE with viscous friction 1 N·m·s/rad (unless changed)."""
    settings = {"friction": pdpso.sim.Friction(viscous=1.0), "dt": 1 / RATE}
    return pdpso.Experiment(arm=arm, sampling=Sampling(rate=RATE), **{**settings, **changes})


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
    return pdpso.Arm.from_urdf(pdpso.model.write_planar_arm(path, [1.0], [1.0]))


@pytest.fixture(scope="module")
def heavy_link(tmp_path_factory) -> pdpso.Arm:
    """A 1-link arm, 2 kg at 1 m: J = 2 kg·m²."""
    path = tmp_path_factory.mktemp("urdf") / "heavy_link.urdf"
    return pdpso.Arm.from_urdf(pdpso.model.write_planar_arm(path, [2.0], [1.0]))


# ---------------------------------------------------------------------------------- Table 1
PAPER_TEXT = Path(__file__).resolve().parents[2] / "shared" / "paper.md"


def _table1_row(label: str) -> list[float]:
    """The numbers of one row of the paper's Table 1, read from the paper's text."""
    for line in PAPER_TEXT.read_text(encoding="utf-8").splitlines():
        if line.strip().startswith(label):
            return [float(x) for x in re.findall(r"\d+(?:\.\d+)?", line.split(label, 1)[1])]
    raise AssertionError(f"no Table 1 row {label!r} in {PAPER_TEXT}")


@pytest.mark.skipif(not PAPER_TEXT.is_file(), reason="the paper's text is not beside the project")
def test_table1_gain_sets_are_transcribed_from_the_paper():
    """The named gain sets carry the numbers printed in Table 1 (a typo here would fail)."""
    assert _table1_row("PSO algorithm") == [PAPER_PSO.kp, PAPER_PSO.kd]
    kp, kd, ki = _table1_row("Ziegler-Nichols approach")[1:]  # after the reference "[1]"
    assert (kp, kd, ki) == (PAPER_ZN.kp, PAPER_ZN.kd, PAPER_ZN.ki)
    assert PAPER_PSO.ki == 0.0  # "-": a PD controller
    assert set(GAIN_SETS) == {"paper-pso", "paper-zn"}


def test_gain_set_controller_runs_the_gains():
    """A gain set's controller is the computed-torque law with those gains on every joint: its
    step response's error obeys ë + Kd ė + Kp e = 0, checked at one time against the closed form."""
    arm = pdpso.paper_arm()
    exp = pdpso.Experiment(
        arm=arm, t_final=0.1, solver=Solver(rtol=1e-10, atol=1e-12, error_control="state")
    )
    res = pdpso.simulate(exp, gain_set("paper-pso").controller())
    kp, kd = PAPER_PSO.kp, PAPER_PSO.kd
    r = np.roots([1.0, kd, kp])  # two real poles for the paper's gains (Kd² > 4 Kp)
    c = np.linalg.solve(np.array([[1.0, 1.0], r]), [1.0, 0.0])  # e(0) = 1, ė(0) = 0
    expected = (c * np.exp(r * res.t[-1])).sum()
    np.testing.assert_allclose(res.error[0, -1], [expected, expected], rtol=1e-6)


def test_unknown_gain_set_lists_the_known_ones():
    with pytest.raises(UnknownNameError) as info:
        gain_set("paper-ga")
    assert isinstance(info.value, KeyError)
    assert "paper-pso" in str(info.value) and "paper-zn" in str(info.value)


# ---------------------------------------------------------------------------------- the table
@pytest.mark.parametrize(
    ("rule", "kp", "kd", "ki"),
    [  # the classic table at Ku = 100, Tu = 2 s, worked out by hand
        ("p", 50.0, 0.0, 0.0),  # Kp = 0.5 Ku
        ("pi", 45.0, 0.0, 27.0),  # Kp = 0.45 Ku, Ti = Tu / 1.2 = 5/3 s
        ("pd", 80.0, 20.0, 0.0),  # Kp = 0.8 Ku, Td = Tu / 8 = 0.25 s
        ("pid", 60.0, 15.0, 60.0),  # Kp = 0.6 Ku, Ti = Tu / 2 = 1 s, Td = 0.25 s
    ],
)
def test_classic_table(rule, kp, kd, ki):
    zn = ZieglerNicholsResult.from_ultimate([100.0, 10.0], [2.0, 0.5], rule=rule)
    assert (zn.kp[0], zn.kd[0], zn.ki[0]) == pytest.approx((kp, kd, ki))
    # the second joint (Ku = 10, Tu = 0.5 s) scales as Kp ∝ Ku, Kd ∝ Ku·Tu, Ki ∝ Ku/Tu
    assert (zn.kp[1], zn.kd[1], zn.ki[1]) == pytest.approx((kp / 10, kd / 40, ki / 2.5))


def test_paper_zn_gains_are_the_classic_pid_rule():
    """Table 1's ZN row is the PID rule at Ku = 310/0.6 ≈ 516.7 1/s², Tu = 1.55 s."""
    zn = ZieglerNicholsResult.from_ultimate([310 / 0.6], [1.55], law="computed_torque")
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
    ct = ZieglerNicholsResult.from_ultimate([1.0], [1.0], law="computed_torque")
    assert isinstance(ct.controller(), pdpso.ComputedTorque) and ct.units[0] == "1/s²"


# ---------------------------------------------------------------------------------- Ku exists
@pytest.mark.parametrize(
    ("law", "arm_name"), [("independent_pid", "one_link"), ("computed_torque", "heavy_link")]
)
def test_ultimate_gain_matches_the_zoh_discretisation(law, arm_name, request):
    arm = request.getfixturevalue(arm_name)
    inertia = float(arm.mass_matrix(np.zeros(1))[0, 0])
    zn = ziegler_nichols(sampled(arm), law=law)
    ku, tu = zoh_ultimate(inertia, 1.0, 1 / RATE)
    # computed torque multiplies the outer-loop gain by the (exact) inertia: Ku_ct = Ku / J
    expected_ku = ku / inertia if law == "computed_torque" else ku
    assert zn.ku[0] == pytest.approx(expected_ku, rel=0.02)
    assert zn.tu[0] == pytest.approx(tu, rel=0.02)
    assert zn.law == law and zn.control_rate == RATE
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
    exp = sampled(arm, friction=pdpso.sim.Friction(viscous=[1.0, 2.0]))
    zn = ziegler_nichols(exp, joints=["joint2"])
    ku, tu = zoh_ultimate(1.0, 2.0, 1 / RATE)
    assert zn.joints == ("joint2",)
    assert zn.ku[0] == pytest.approx(ku, rel=0.02)
    assert zn.tu[0] == pytest.approx(tu, rel=0.02)


# ---------------------------------------------------------------------------------- no Ku
FAST = {"kp_range": (1.0, 1e3), "joints": ["joint2"]}
DAMPED = pdpso.sim.Friction(viscous=1.0)


@pytest.mark.parametrize(
    ("settings", "options", "phrases"),
    [
        ({}, {"law": "computed_torque"}, ["ë + Kp e = 0", "every Kp", "sustained"]),
        ({}, {"law": "independent_pid"}, ["conservative", "sustained"]),
        (
            {"sampling": Sampling(rate=RATE), "dt": 1 / RATE},
            {},
            ["unstable for every Kp", "double integrator"],
        ),
        ({"friction": DAMPED}, {}, ["stable for every Kp", "Sampling(rate="]),
        (
            {"friction": DAMPED, "sampling": Sampling(rate=RATE), "dt": 1 / RATE},
            {"kp_range": (1.0, 100.0)},
            ["still decaying at the top of kp_range"],
        ),
    ],
    ids=["exact-computed-torque", "frictionless", "zoh-undamped", "continuous-damped", "top"],
)
def test_no_ultimate_gain_is_an_error_that_says_why(arm, settings, options, phrases):
    exp = pdpso.Experiment(arm=arm, t_final=3.0, **settings)
    with pytest.raises(ZieglerNicholsError) as info:
        ziegler_nichols(exp, **{**FAST, **options})
    assert isinstance(info.value, RuntimeError)
    message = str(info.value)
    assert "'joint2'" in message and options.get("law", "independent_pid") in message
    for phrase in phrases:
        assert phrase in message


# ---------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "options",
    [
        {"law": "independent"},  # the law's name is independent_pid, as everywhere
        {"law": "pd"},
        {"rule": "pidd"},
        {"step": 0.0},
        {"step": float("nan")},
        {"kp_range": (10.0, 1.0)},
        {"kp_range": (0.0, 1.0)},
        {"kp_range": (1.0,)},
        {"joints": []},
        {"n_gains": 2},
        {"refinements": -1},
    ],
)
def test_bad_options(arm, options):
    with pytest.raises(ConfigError):
        ziegler_nichols(pdpso.Experiment(arm=arm), **options)


def test_experiment_settings_are_not_options(arm):
    """One form: the experiment carries the friction, rate, grid and operating point."""
    for key, value in [("friction", DAMPED), ("control_rate", RATE), ("dt", 1e-3), ("q_op", [0])]:
        with pytest.raises(UnknownOptionError, match=key):
            ziegler_nichols(pdpso.Experiment(arm=arm), **{key: value})
    with pytest.raises(ConfigError) as info:
        ziegler_nichols(pdpso.Experiment(arm=arm, q0=np.zeros((2, 2))))  # one operating point
    assert info.value.name == "q0"


def test_unknown_joint(arm):
    with pytest.raises(UnknownNameError) as info:
        ziegler_nichols(pdpso.Experiment(arm=arm), joints=["joint3"])
    assert "joint1" in str(info.value)
