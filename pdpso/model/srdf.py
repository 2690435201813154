"""The SRDF beside a URDF: its group states give the arm's home pose, its end effector the
default tool frame.

Only these two are read (collision pairs and groups are not pdpso's business); the group state
is mapped onto the model by joint name, so locked joints and joints of another robot are
skipped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from pdpso.exceptions import ConfigError, URDFError
from pdpso.model.joints import _joint_kind, _position_limits

Array = np.ndarray

#: names of the SRDF group states taken as the home pose, in order of preference (else the
#: file's first group state)
HOME_STATES = ("default", "home", "ready", "neutral")


@dataclass(frozen=True)
class _Srdf:
    """What pdpso reads of an SRDF: the group states in file order and the end effector."""

    path: Path
    states: dict[str, tuple[str, ...]]  # group state name -> the joints it sets, in file order
    end_effector: str | None  # the first <end_effector parent_link>


def _srdf_path(urdf: Path, srdf: str | Path | bool) -> Path | None:
    """The SRDF that ``srdf`` (a path, True: look beside the URDF, False: none) names."""
    if isinstance(srdf, bool):
        if not srdf:
            return None
        for folder in (urdf.parent.parent / "srdf", urdf.parent):
            candidate = folder / f"{urdf.stem}.srdf"
            if candidate.is_file():
                return candidate
        return None
    if not isinstance(srdf, str | Path):
        raise ConfigError("srdf", "an SRDF file, True (look beside the URDF) or False", srdf)
    path = Path(srdf)
    if not path.is_file():
        raise URDFError(path, "no such SRDF file")
    return path


def _read_srdf(path: Path) -> _Srdf:
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, remove_comments=True, remove_pis=True
    )
    try:
        root = etree.parse(str(path), parser).getroot()
    except etree.XMLSyntaxError as e:
        raise URDFError(path, f"malformed XML: {e}") from e
    except OSError as e:
        raise URDFError(path, f"cannot read it: {e}") from e
    if root.tag != "robot":
        raise URDFError(path, f"root element is <{root.tag}>, expected <robot> (an SRDF)")
    states: dict[str, tuple[str, ...]] = {}
    for i, state in enumerate(root.findall("group_state")):
        name = state.get("name")
        if not name:
            raise URDFError(path, f"<group_state> number {i + 1} has no name")
        joints = []
        for joint in state.findall("joint"):
            value = joint.get("value", "")
            try:
                finite = all(math.isfinite(float(x)) for x in value.split()) and bool(value.split())
            except ValueError:
                finite = False
            if not joint.get("name") or not finite:
                raise URDFError(
                    path,
                    f"group_state {name!r} <joint name={joint.get('name')!r} value={value!r}>: "
                    "expected a joint name and a finite number",
                )
            joints.append(joint.get("name"))
        states.setdefault(name, tuple(joints))
    effector = root.find("end_effector")
    return _Srdf(path, states, None if effector is None else effector.get("parent_link"))


def _home(model: pin.Model, srdf: _Srdf | None) -> Array:
    """The SRDF's preferred group state mapped onto ``model`` by joint name, the middle of the
    limits for every joint that it does not set (see :attr:`Arm.home`)."""
    lower, upper = _position_limits(model)
    bounded = np.isfinite(lower) & np.isfinite(upper)
    with np.errstate(invalid="ignore"):  # inf - inf where unbounded, replaced just below
        home = np.where(bounded, (lower + upper) / 2, np.clip(0.0, lower, upper))
    if srdf is None or not srdf.states:
        return home
    state = next((s for s in HOME_STATES if s in srdf.states), next(iter(srdf.states)))
    try:
        pin.loadReferenceConfigurations(model, str(srdf.path), False)
    except (RuntimeError, ValueError) as e:
        raise URDFError(srdf.path, f"Pinocchio could not read its group states: {e}") from e
    values = model.referenceConfigurations[state]
    for name in srdf.states[state]:
        if not model.existJointName(name):  # a locked joint, or one of another robot
            continue
        j = model.getJointId(name)
        i = model.joints[j].idx_q
        value = float(values[i])
        outside = not lower[i] <= value <= upper[i]
        if outside and np.isfinite(lower[i]) and _joint_kind(model, j) == "revolute":
            # the same pose a turn away (Kinova's SRDF has -π/2 for a joint limited to 0.3..6)
            value += 2 * np.pi * math.ceil((lower[i] - value) / (2 * np.pi))
        if not lower[i] <= value <= upper[i]:
            raise URDFError(
                srdf.path,
                f"group_state {state!r} puts joint {name!r} at {float(values[i]):g}, outside its "
                f"limits [{lower[i]:g}, {upper[i]:g}]; fix the SRDF or load with srdf=False",
            )
        home[i] = value
    return home
