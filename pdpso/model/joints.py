"""Joints and frames of a Pinocchio model as pdpso reads them: kinds, units, limits and the
deepest frame (the default tool frame when nothing names one).

pdpso arms have revolute and prismatic joints, one coordinate each (continuous joints are loaded
as revolute joints with placeholder limits ±:data:`UNBOUNDED`). A URDF says "no limit" in two
ways, a range of one point and a 0 effort or velocity; both read as infinite here.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pdpso.checks import strict_keywords

Array = np.ndarray

#: words in a frame name that mark a gripper part, never the default tool frame
GRIPPER_WORDS = ("finger", "gripper", "jaw", "claw")

#: a position limit at least this large is unbounded: continuous joints reach Pinocchio as
#: revolute joints with limits ±1e10 (see :attr:`Arm.position_limits`)
UNBOUNDED = 1e10


@strict_keywords
@dataclass(frozen=True)
class JointUnits:
    """The units of one joint's quantities, for labels in plots and the command line.

    Attributes:
        position: ``"rad"`` (revolute) or ``"m"`` (prismatic).
        velocity: ``"rad/s"`` or ``"m/s"``.
        acceleration: ``"rad/s²"`` or ``"m/s²"``.
        effort: ``"N·m"`` or ``"N"``.
    """

    position: str
    velocity: str
    acceleration: str
    effort: str


#: the units of each joint kind (:attr:`Arm.joint_kinds`)
JOINT_UNITS = {
    "revolute": JointUnits("rad", "rad/s", "rad/s²", "N·m"),
    "prismatic": JointUnits("m", "m/s", "m/s²", "N"),
}

# Pinocchio's joint model names (without "JointModel") of each kind
_KINDS = {
    "revolute": re.compile(r"R[XYZ]|RUB[XYZ]|RevoluteUnaligned|RevoluteUnboundedUnaligned"),
    "prismatic": re.compile(r"P[XYZ]|PrismaticUnaligned"),
}


def _position_limits(model: pin.Model) -> tuple[Array, Array]:
    """:attr:`Arm.position_limits` of a model."""
    lower = model.lowerPositionLimit.copy()
    upper = model.upperPositionLimit.copy()
    lower[lower <= -UNBOUNDED] = -np.inf
    upper[upper >= UNBOUNDED] = np.inf
    point = lower == upper
    lower[point], upper[point] = -np.inf, np.inf
    return lower, upper


def _unlimited_zero(limit: Array) -> Array:
    """A URDF effort or velocity limit with 0 (URDF's "none given") as inf."""
    out = np.array(limit, dtype=float)
    out[out == 0] = np.inf
    return out


def _joint_kind(model: pin.Model, joint: int) -> str | None:
    """``"revolute"``, ``"prismatic"`` or None (another kind) for a joint id."""
    short = model.joints[joint].shortname().removeprefix("JointModel")
    return next((kind for kind, rule in _KINDS.items() if rule.fullmatch(short)), None)


def _deepest_frame(model: pin.Model) -> str:
    """The frame with the most joints between it and the root (the later one on a tie) whose name
    has no :data:`GRIPPER_WORDS`; the last frame if every name has one."""
    depth = [0] * model.njoints
    for j in range(1, model.njoints):
        depth[j] = depth[model.parents[j]] + 1
    best, best_key = model.frames[len(model.frames) - 1].name, (-1, -1)
    for i, frame in enumerate(model.frames):
        if any(word in frame.name.lower() for word in GRIPPER_WORDS):
            continue
        key = (depth[frame.parentJoint], i)
        if key > best_key:
            best, best_key = frame.name, key
    return str(best)
