"""Tests of ``pdpso.model.xacro``: a xacro arm (tests/data/xacro) expanded with its arguments,
``$(find pkg)`` resolved from the package folders, xacro's errors as one-line URDF errors, the
hint for a plain URDF that is xacro, the expansion a result records, and the command line."""

from __future__ import annotations

import json
import pickle
import shutil
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from clirun import one_error, run_cli
from xacro import substitution_args

from pdpso import Arm, ConfigError
from pdpso.exceptions import URDFError
from pdpso.model.xacro import xacro_arguments

DATA = Path(__file__).parent / "data" / "xacro"
ARM = DATA / "arm.urdf.xacro"


def _variant(tmp_path: Path, old: str, new: str, name: str = "arm.urdf.xacro") -> Path:
    """A copy of the xacro arm (and its included file) with ``old`` replaced by ``new``."""
    shutil.copy(DATA / "link.xacro", tmp_path / "link.xacro")
    text = ARM.read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def test_arguments_change_the_model():
    default = Arm.from_urdf(ARM)  # L = 0.3 m, mass 1 kg: the <xacro:arg> defaults
    longer = Arm.from_urdf(ARM, xacro_args={"L": 0.4, "mass": 2})
    assert default.joint_names == longer.joint_names == ["shoulder", "elbow"]
    # the tool sits at 2 L; the included macro puts each rod's centre of mass at L/2
    np.testing.assert_allclose(default.frame_positions([0.0, 0.0]), [0.6, 0, 0], atol=1e-12)
    np.testing.assert_allclose(longer.frame_positions([0.0, 0.0]), [0.8, 0, 0], atol=1e-12)
    # link2 (mass m/2, a rod: m L²/12 about its centre) about the elbow: m/2 (L²/4 + L²/12)
    np.testing.assert_allclose(default.mass_matrix([0.0, 0.0])[1, 1], 0.5 * 0.09 / 3)
    np.testing.assert_allclose(longer.mass_matrix([0.0, 0.0])[1, 1], 1.0 * 0.16 / 3)
    lower, upper = default.position_limits  # ${-pi/2}
    np.testing.assert_allclose([lower[1], upper[1]], [-np.pi / 2, np.pi / 2])


def test_the_expansion_is_recorded_and_rebuilds_the_arm(tmp_path):
    arm = Arm.from_urdf(ARM, xacro_args={"L": 0.4})
    d = arm.describe()
    assert d["xacro_args"] == {"L": "0.4"}
    text = d["expanded_urdf"]
    assert "<xacro:" not in text and 'xyz="0.4 0 0"' in text and "${" not in text
    assert json.loads(json.dumps(d)) == d
    assert Arm.from_description(d).describe() == d
    assert pickle.loads(pickle.dumps(arm)).describe() == d  # what worker processes rebuild
    # the file expanding to another text since it was recorded is refused, naming the field
    with pytest.raises(ConfigError, match=r"arm\.expanded_urdf"):
        Arm.from_description({**d, "xacro_args": {"L": "0.5"}})
    with pytest.raises(ConfigError, match=r"arm\.xacro_args: expected none without a urdf"):
        Arm.from_description({"robot": "paper", "xacro_args": {"L": "0.4"}})
    # a URDF that xacro wrote keeps xmlns:xacro but uses none of it: not expanded
    plain = Arm.from_robot_data("ur5")
    assert plain.describe()["xacro_args"] is None and plain.describe()["expanded_urdf"] is None


def test_find_uses_the_package_folders_and_is_restored(tmp_path):
    before = (substitution_args._eval_find, substitution_args._eval_dict["find"])
    arm = Arm.from_urdf(ARM, package_dirs=[DATA])  # DATA/armparts holds tool.xacro
    assert arm.tool_frame == "tool"
    # the same folders resolve the package://armparts mesh that tool.xacro draws the tool with
    (tip,) = arm.geometry_model("visual").geometryObjects
    assert Path(tip.meshPath).resolve() == DATA / "armparts" / "meshes" / "tip.stl"
    with pytest.raises(URDFError) as info:
        Arm.from_urdf(ARM, package_dirs=[tmp_path])
    message = str(info.value)
    assert "$(find armparts)" in message and str(tmp_path) in message and "\n" not in message
    assert (substitution_args._eval_find, substitution_args._eval_dict["find"]) == before


def test_expansions_in_threads_keep_their_own_arguments():
    lengths = [0.2, 0.3, 0.4, 0.5] * 2
    with ThreadPoolExecutor(4) as pool:
        arms = list(pool.map(lambda L: Arm.from_urdf(ARM, xacro_args={"L": L}), lengths))
    tips = [arm.frame_positions([0.0, 0.0])[0] for arm in arms]
    np.testing.assert_allclose(tips, 2 * np.array(lengths), atol=1e-12)


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ('<xacro:rod name="link2"', '<xacro:rood name="link2"', "unknown macro name: xacro:rood"),
        ("${m/2}", "${mass2/2}", "name 'mass2' is not defined"),
        ('filename="link.xacro"', 'filename="links.xacro"', "links.xacro: No such file"),
        ("$(arg mass)", "$(arg weight)", "weight"),
        ('name="elbow" type="revolute">', 'name="elbow" type="revolute" x="${1/0}">', "division"),
    ],
    ids=["macro", "property", "include", "argument", "expression"],
)
def test_xacro_errors_are_one_line_naming_the_file(tmp_path, old, new, needle):
    path = _variant(tmp_path, old, new)
    with pytest.raises(URDFError) as info:
        Arm.from_urdf(path, package_dirs=[DATA])
    message = str(info.value)
    assert message.startswith(f"{path}: xacro: ") and needle in message and "\n" not in message


def test_an_argument_the_file_does_not_have_is_refused():
    with pytest.raises(ConfigError) as info:
        Arm.from_urdf(ARM, xacro_args={"lenght": 0.4})
    assert info.value.name == "xacro_args['lenght']" and "it has: L, mass" in str(info.value)
    with pytest.raises(ConfigError, match=r"xacro_args\['L'\]: expected a string, number"):
        Arm.from_urdf(ARM, xacro_args={"L": [0.4]})
    assert xacro_arguments({"on": True, "n": 3, "x": 0.5}) == {"on": "true", "n": "3", "x": "0.5"}


def test_xacro_warnings_come_as_one_warning(tmp_path):
    path = _variant(tmp_path, 'filename="link.xacro"', 'filename="link.xacro" colour="red"')
    with pytest.warns(UserWarning, match=r"xacro: .*unknown attribute\(s\): colour") as caught:
        Arm.from_urdf(path, package_dirs=[DATA])
    assert len([w for w in caught if "xacro" in str(w.message)]) == 1


def test_a_urdf_named_file_is_expanded_by_its_namespace_or_arguments(tmp_path):
    declared = _variant(tmp_path, "<!--", "<!--", name="declared.urdf")
    assert Arm.from_urdf(declared, package_dirs=[DATA]).nq == 2
    xmlns = ' xmlns:xacro="http://www.ros.org/wiki/xacro"'
    bare = _variant(tmp_path, xmlns, "", name="bare.urdf")  # xacro elements, no namespace
    with pytest.raises(URDFError) as info:
        Arm.from_urdf(bare, package_dirs=[DATA])
    message = str(info.value)
    assert "malformed XML" in message and "looks like xacro" in message
    assert "xmlns:xacro" in message and "--xacro-arg" in message


def test_an_unexpanded_expression_names_xacro(tmp_path):
    text = (Path(__file__).parents[1] / "urdf" / "two_link_arm.urdf").read_text()
    path = tmp_path / "props.urdf"
    path.write_text(text.replace('<origin xyz="1.0 0.0 0.0"', '<origin xyz="$(arg L) 0 0"', 1))
    hint = r"expected 3 finite numbers; it looks like xacro \(\$\(arg L"
    with pytest.raises(URDFError, match=hint):
        Arm.from_urdf(path)
    # xacro_args have it expanded (xacro needs no namespace for $(arg ...) alone)
    arm = Arm.from_urdf(path, xacro_args={"L": 0.5})
    assert arm.describe()["xacro_args"] == {"L": "0.5"}
    # a plain URDF that fails for another reason gets no hint
    path.write_text(text.replace('<mass value="1.0"/>', '<mass value="-1"/>', 1))
    with pytest.raises(URDFError) as info:
        Arm.from_urdf(path)
    assert "xacro" not in str(info.value)


def test_the_cli_tunes_a_xacro_arm(tmp_path, capsys):
    out = tmp_path / "run"
    small = "--particles 4 --iterations 2 --t-final 0.2 --control-rate continuous --seed 0"
    bounds = "--bounds-kp 10,100 --bounds-kd 1,20 --no-progress --no-figures"
    xacro_args = "--xacro-arg L=0.4 --xacro-arg mass=2"
    argv = ["tune", "--urdf", ARM, *f"{xacro_args} {small} {bounds}".split(), "--out", out]
    status, err, _ = run_cli(capsys, *argv)
    assert status == 0, err
    arm = json.loads((out / "summary.json").read_text())["arm"]
    assert arm["xacro_args"] == {"L": "0.4", "mass": "2"}
    assert 'xyz="0.4 0 0"' in arm["expanded_urdf"] and 'value="2"' in arm["expanded_urdf"]
    assert Arm.from_description(arm).frame_positions([0.0, 0.0])[0] == pytest.approx(0.8)
    one_error(
        capsys,
        ["simulate", "--urdf", ARM, "--xacro-arg", "lenght=1", "--out", tmp_path / "x"],
        "--xacro-arg",
        "lenght",
    )
    one_error(capsys, ["simulate", "--urdf", ARM, "--xacro-arg", "L"], "NAME=VALUE")
