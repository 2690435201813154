"""Every robot of example-robot-data, loaded as a user would: the guide's table is measured here.

``docs/guide.md`` prints what ``Arm.from_urdf`` does with each URDF file example-robot-data
ships (loads, loads with warnings, refused as a floating base, refused for a reason). The
table there is :func:`outcome_table`'s output, compared in full: run this file
(``python tests/test_robot_data.py``) to print it after a change. Floating-base robots load
with ``fixed_base=True``, with the warning that they are bolted at the root.
"""

from __future__ import annotations

import importlib.metadata
import json
import re
import warnings
from functools import cache
from pathlib import Path

import pytest
from clirun import one_error, run_cli

import pdpso
from pdpso.exceptions import PdpsoError, URDFWarning
from pdpso.model.robots import FLOATING_URDFS, robot_data_share

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guide.md"
BEGIN, END = "<!-- robot-data table: begin -->", "<!-- robot-data table: end -->"


def _robots() -> Path:
    return robot_data_share() / "example-robot-data" / "robots"


def outcome(path: Path, **kwargs) -> str:
    """What loading ``path`` with default settings gives, in the guide's words."""
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            pdpso.Arm.from_urdf(path, package_dirs=[robot_data_share()], **kwargs)
    except PdpsoError as e:
        text = str(e).removeprefix(f"{path}: ")
        if "a floating-base robot" in text:
            return "refused: floating base"
        # the first clause, without the numbers of a pose
        return "refused: `" + re.sub(r" \(q = \[.*?\]\)", "", text.split(";")[0]) + "`"
    kinds = []
    for w in caught:
        text = str(w.message)
        if "<inertia>" in text:
            kinds.append("inertia defect")
        elif "mimic joints locked" in text:
            kinds.append("mimic joints locked")
        elif "have a <mimic>" in text:
            kinds.append("`<mimic>` on fixed joints ignored")
        else:
            kinds.append(text.removeprefix(f"{path}: "))
    if not kinds:
        return "loads"
    counted = [k if kinds.count(k) == 1 else f"{k} ({kinds.count(k)} links)" for k in kinds]
    return "loads with warnings: " + ", ".join(dict.fromkeys(counted))


@cache
def outcomes() -> dict[str, str]:
    """Each URDF below ``example-robot-data/robots`` → :func:`outcome`."""
    robots = _robots()
    return {str(p.relative_to(robots)): outcome(p) for p in sorted(robots.rglob("*.urdf"))}


def outcome_table() -> str:
    """The guide's table: one row per file, its path below ``example-robot-data/robots``."""
    version = importlib.metadata.version("example-robot-data")
    rows = [
        f"| URDF of example-robot-data {version} (below `robots/`) | with default settings |",
        "|---|---|",
    ]
    rows += [f"| `{name}` | {what} |" for name, what in outcomes().items()]
    return "\n".join(rows)


@pytest.mark.slow
def test_the_guide_prints_the_measured_table():
    text = GUIDE.read_text()
    assert BEGIN in text and END in text
    printed = text.split(BEGIN)[1].split(END)[0].strip()
    assert printed == outcome_table(), "run `python tests/test_robot_data.py` and paste its table"


@pytest.mark.slow
def test_floating_robots_are_refused_and_the_others_are_not():
    """Exactly the floating-base table's files are refused for their base."""
    floating = {name for name, what in outcomes().items() if what == "refused: floating base"}
    assert floating == FLOATING_URDFS & set(outcomes())
    assert {
        "solo_description/robots/solo12.urdf",
        "talos_data/robots/talos_reduced.urdf",
    } <= floating


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    ["solo_description/robots/solo12.urdf", "talos_data/robots/talos_full_v2.urdf"],
)
def test_fixed_base_loads_a_floating_robot_with_a_warning(name):
    path = _robots() / name
    with pytest.raises(pdpso.exceptions.URDFError) as err:
        pdpso.Arm.from_urdf(path)
    assert "pdpso tunes fixed-base arms" in err.value.problem
    assert "fixed_base=True" in err.value.problem
    with pytest.warns(URDFWarning, match="bolted at its root link 'base_link'"):
        arm = pdpso.Arm.from_urdf(path, fixed_base=True)
    assert arm.fixed_base and arm.describe()["fixed_base"] is True
    again = pdpso.Arm.from_description(arm.describe())  # a result re-runs as it was loaded
    assert again.fixed_base and again.nq == arm.nq


if __name__ == "__main__":
    print(outcome_table())


@pytest.mark.slow
def test_the_command_line_bolts_a_floating_robot_with_fixed_base(capsys, tmp_path):
    argv = ["simulate", "--urdf", _robots() / "solo_description/robots/solo12.urdf"]
    argv += ["--t-final", "0.05", "--no-figures", "--out"]
    refused = [*argv, tmp_path / "refused"]
    one_error(capsys, refused, "--urdf (arm.urdf)", "pdpso tunes fixed-base arms", "--fixed-base")
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        status, err, _ = run_cli(capsys, *argv, tmp_path / "bolted", "--fixed-base")
    assert status == 0, err
    summary = json.loads((tmp_path / "bolted" / "summary.json").read_text())
    assert summary["experiment"]["arm"]["fixed_base"] is True
