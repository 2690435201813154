"""The arm: a URDF (or example-robot-data's robot, or the paper's 2-link arm) loaded by Pinocchio
with its limits, home pose and tool frame, checked for dynamics that cannot be simulated; the
catalogue of named robots with their control rates and rated payloads."""

from pdpso.model.arm import Arm, paper_arm
from pdpso.model.joints import JointUnits
from pdpso.model.planar import planar_arm, write_planar_arm
from pdpso.model.robots import RATED_PAYLOAD, ROBOTS

__all__ = [
    "RATED_PAYLOAD",
    "ROBOTS",
    "Arm",
    "JointUnits",
    "paper_arm",
    "planar_arm",
    "write_planar_arm",
]
