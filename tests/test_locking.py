"""Tests of ``pdpso.model.locking``: a joint is locked only at a position within its limits, in
the API (:meth:`Arm.from_urdf`, :meth:`Arm.with_locked`, a description) and on the command line
(``--lock JOINT=POSITION``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from clirun import one_error
from test_model_limits import _kinds_file

from pdpso import Arm, ConfigError
from pdpso.cli import commands, config
from pdpso.cli.parser import build_parser

# after 'slide', a revolute joint with limits
_ELBOW = """<link name="d"><inertial><origin xyz="0.1 0 0"/><mass value="0.2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="elbow" type="revolute"><parent link="c"/><child link="d"/>
    <axis xyz="0 0 1"/><limit effort="5" velocity="1" lower="-1" upper="1"/></joint>"""


@pytest.fixture
def urdf(tmp_path: Path) -> Path:
    """Joints 'spin' (a range of one point: unbounded), 'roll' (continuous), 'slide'
    (prismatic, [-0.1, 0.3] m) and 'elbow' (revolute, [-1, 1] rad)."""
    return _kinds_file(tmp_path, _ELBOW)


def test_a_position_within_the_limits_is_locked(urdf):
    locked = {"slide": 0.3, "roll": 7.0, "elbow": -1.0}  # at limits, and unbounded
    arm = Arm.from_urdf(urdf, locked_joints=locked)
    assert arm.joint_names == ["spin"] and arm.locked_joints == locked
    # roll turns the 0.4 m to the slide and its 0.3 m travel by 7 rad
    tip = [0.6 + 0.7 * np.cos(7.0), 0.7 * np.sin(7.0), 0.0]
    np.testing.assert_allclose(arm.frame_positions([0.0], "c"), tip, atol=1e-12)
    with pytest.raises(ConfigError, match="at least one joint left free"):
        arm.with_locked({"spin": 5.0})  # unbounded, but the last free joint
    assert Arm.from_urdf(urdf, locked_joints=["spin", "slide"]).joint_names == ["roll", "elbow"]


def test_a_position_outside_the_limits_is_refused(urdf):
    with pytest.raises(ConfigError) as info:
        Arm.from_urdf(urdf, locked_joints={"slide": 0.5})
    assert info.value.name == "locked_joints['slide']"
    assert "joint 'slide', [-0.1, 0.3] m, got 0.5" in str(info.value)


def test_with_locked_and_descriptions_refuse_it_too(urdf):
    arm = Arm.from_urdf(urdf)
    with pytest.raises(ConfigError, match=r"joint 'elbow', \[-1, 1\] rad, got -1\.5"):
        arm.with_locked({"elbow": -1.5})
    with pytest.raises(ConfigError, match=r"joint 'slide', \[-0.1, 0.3\] m, got nan"):
        arm.with_locked({"slide": float("nan")})
    with pytest.raises(ConfigError) as info:
        Arm.from_description({"urdf": str(urdf), "locked_joints": {"slide": -0.2}})
    assert info.value.name == "arm.locked_joints['slide']"


def test_the_cli_locks_at_a_position(urdf, tmp_path, capsys):
    args = build_parser().parse_args(
        ["simulate", "--urdf", str(urdf), "--lock", "slide=0.2", "--lock", "roll=pi/2"]
    )
    cfg = commands._config(args)
    assert cfg["arm"]["locked_joints"] == {"slide": 0.2, "roll": np.pi / 2}
    assert config.build_experiment(cfg).arm.locked_joints == {"slide": 0.2, "roll": np.pi / 2}
    bare = commands._config(build_parser().parse_args(["simulate", "--lock", "joint2"]))
    assert bare["arm"]["locked_joints"] == {"joint2": 0.0}
    out = tmp_path / "x"
    one_error(
        capsys,
        ["simulate", "--urdf", urdf, "--lock", "slide=0.5", "--out", out],
        "--lock",
        "joint 'slide'",
        "[-0.1, 0.3] m",
        "0.5",
    )
    one_error(capsys, ["simulate", "--lock", "slide=high", "--out", out], "JOINT=POSITION")
