"""Vendor URDFs as a new user brings them: the KUKA iiwa, Franka Panda and xArm6 of pybullet_data.

``tests/data/vendor/`` holds their text as the ``pybullet`` wheel ships it, meshes removed (the
header of each file names its source and licence). Each has inertia defects that Pinocchio,
PyBullet and MuJoCo load: by default pdpso loads them too, with one warning per link naming the
defect and ``inertia='strict'``, and simulates and tunes the arm; ``inertia="strict"`` refuses
them, naming the link.
"""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from clirun import one_error, run_cli

import pdpso
from pdpso.exceptions import URDFError, URDFWarning

VENDOR = Path(__file__).parent / "data" / "vendor"

#: file → the links with an inertia defect, and what each defect is
DEFECTS = {
    "kuka_iiwa.urdf": {"lbr_iiwa_link_0": "mass 0 kg with a non-zero inertia"},
    "franka_panda.urdf": {
        "panda_link8": "mass 0 kg with a non-zero inertia",
        "panda_grasptarget": "mass 0 kg with a non-zero inertia",
    },
    "xarm6.urdf": {
        "link2": "violate the triangle inequality",
        "link3": "violate the triangle inequality",
    },
}


def load(name: str, **kwargs) -> tuple[pdpso.Arm, list[warnings.WarningMessage]]:
    """The arm of a vendor file, with the warnings its loading gave."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        arm = pdpso.Arm.from_urdf(VENDOR / name, **kwargs)
    return arm, list(caught)


@pytest.mark.parametrize("name", sorted(DEFECTS))
def test_vendor_urdf_loads_with_one_warning_per_defect(name):
    arm, caught = load(name)
    assert arm.inertia == "warn"
    defects = [w for w in caught if issubclass(w.category, URDFWarning)]
    named = [re.search(r"link '([^']+)' <inertia>", str(w.message)).group(1) for w in defects]
    assert sorted(named) == sorted(DEFECTS[name])  # one warning per link, each link named
    for w in defects:
        text = str(w.message)
        link = re.search(r"link '([^']+)'", text).group(1)
        assert DEFECTS[name][link] in text
        assert "inertia='strict' refuses it" in text
        assert w.filename == __file__  # pointed at the caller, not at pdpso
    # the base link of the iiwa never moves: its warning says its inertia is irrelevant
    if name == "kuka_iiwa.urdf":
        assert "never moves" in str(defects[0].message)


@pytest.mark.parametrize("name", sorted(DEFECTS))
def test_strict_refuses_a_vendor_urdf_naming_the_link(name):
    with pytest.raises(URDFError) as err:
        pdpso.Arm.from_urdf(VENDOR / name, inertia="strict")
    first = next(iter(DEFECTS[name]))
    assert f"link {first!r} <inertia>" in err.value.problem
    assert "inertia='strict' refuses it" in err.value.problem
    assert "inertia='warn'" in err.value.problem  # and it says what loads it


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(DEFECTS))
def test_vendor_arm_simulates_tunes_and_animates(name, tmp_path):
    """The default experiment (task, limits, sampled control at 1 kHz, URDF friction) runs,
    a tiny tuning budget finds finite gains, and the tuned run animates (without meshes: the
    traces)."""
    arm, _ = load(name, locked_joints=["panda_finger_joint1"] if "panda" in name else None)
    exp = pdpso.Experiment(arm=arm, t_final=0.1)
    ctrl = pdpso.ComputedTorque(kp=100.0, kd=20.0)
    res = pdpso.simulate(exp, ctrl)
    assert np.all(np.isfinite(res.q)) and res.q.shape[-1] == arm.nq
    tuned = pdpso.tune(exp, optimizer=pdpso.PSOConfig(n_particles=4, iterations=2, seed=0))
    assert np.isfinite(tuned.cost)
    assert np.all(np.isfinite(tuned.simulation.q))
    html = pdpso.viz.export_html(arm, tuned.simulation, tmp_path / "tuned.html")
    assert html.stat().st_size > 0


def test_balance_repairs_the_moving_links():
    """xArm6's links 2 and 3 are replaced by possible inertias; the dynamics change a little."""
    warned, _ = load("xarm6.urdf")
    balanced, caught = load("xarm6.urdf", inertia="balance")
    assert sum("replaced by the nearest possible" in str(w.message) for w in caught) == 2
    q = warned.home
    change = np.abs(balanced.mass_matrix(q) - warned.mass_matrix(q)).max()
    assert 0 < change < 1e-2 * np.abs(warned.mass_matrix(q)).max()


def test_the_command_line_loads_warns_and_refuses(capsys, tmp_path):
    """``pdpso simulate`` loads a vendor URDF by default, its warnings naming the links;
    ``--arm-inertia strict`` refuses it; the summary records the mode."""
    argv = ["simulate", "--urdf", VENDOR / "xarm6.urdf", "--t-final", "0.05", "--no-figures"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        status, err, _ = run_cli(capsys, *argv, "--out", tmp_path / "warn")
    shown = err + [str(w.message) for w in caught]  # however the CLI prints warnings
    assert status == 0, err
    for link in DEFECTS["xarm6.urdf"]:
        assert any(f"link '{link}' <inertia>" in line for line in shown), shown
    summary = json.loads((tmp_path / "warn" / "summary.json").read_text())
    assert summary["experiment"]["arm"]["inertia"] == "warn"
    one_error(capsys, [*argv, "--arm-inertia", "strict", "--out", tmp_path / "strict"], "link2")
