"""The arm: a URDF (or example-robot-data's robot, or the paper's 2-link arm) loaded by Pinocchio
with its limits, home pose and tool frame, checked for dynamics that cannot be simulated."""

from pdpso.model.arm import ROBOTS, Arm, JointUnits, paper_arm
from pdpso.model.planar import planar_arm, write_planar_arm

__all__ = ["ROBOTS", "Arm", "JointUnits", "paper_arm", "planar_arm", "write_planar_arm"]
