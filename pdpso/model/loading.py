"""Pinocchio loading: the model and the geometry built from a validated URDF's XML.

Pinocchio reads the XML that :func:`~pdpso.model.urdf.validate_urdf` checked, changed where
pdpso reads a URDF differently: continuous joints become revolute joints without limits (one
angle each, not Pinocchio's (cos, sin) pair) and joint axes are scaled to unit length. Locked
joints, and the mimic joints Pinocchio's forward dynamics do not support, are fixed by
reducing the model (:mod:`~pdpso.model.locking`). A model whose moving links have inertia
defects (loaded as they are, :mod:`~pdpso.model.inertia`) has its dynamics checked over the
reachable range: at :data:`SAMPLED_POSES` poses drawn within the joint limits.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from pdpso.exceptions import URDFError
from pdpso.model.dynamics_check import _check_dynamics, check_dynamics
from pdpso.model.joints import _position_limits
from pdpso.model.locking import _check_locked, _locked_mapping, _locked_q, _mimic_locks, _reduce
from pdpso.model.urdf import MOVING_TYPES, read_urdf

#: how many poses, drawn uniformly within the joint limits (an unbounded angle within ±π), the
#: dynamics of an arm with inertia defects on moving links are checked at
SAMPLED_POSES = 16


def build_model(
    path: Path,
    inertia: str,
    fixed_base: bool,
    locked_joints: Sequence[str] | Mapping[str, float] | None,
) -> tuple[pin.Model, str, dict[str, float]]:
    """The model of a URDF file as :meth:`Arm.from_urdf` loads it, the XML Pinocchio built it
    from, and the joints locked in it (the mimic joints too), name → position."""
    tree, defects = read_urdf(path, inertia, fixed_base)
    xml = _pinocchio_xml(tree)
    try:
        full = pin.buildModelFromXML(xml)
    except (RuntimeError, ValueError) as e:
        raise URDFError(path, f"Pinocchio could not build it: {e}") from e
    locked = _locked_mapping(locked_joints)
    _check_locked(full, locked)  # named against the URDF's joints, before the mimic locks
    locked = {**_mimic_locks(tree, locked, path), **locked}
    model = _reduce(full, locked)
    if defects:
        check_sampled(model, path, defects)
    return model, xml, locked


def check_sampled(model: pin.Model, source: str | Path, defects: Sequence[str]) -> None:
    """Check the dynamics (:mod:`~pdpso.model.dynamics_check`) at the neutral pose, then at
    :data:`SAMPLED_POSES` poses drawn within the joint limits (seed 0: the same poses every
    time); ``defects`` names the links whose inertia defects are the reason, for the message."""
    check_dynamics(model, source)
    low, high = _position_limits(model)
    low = np.where(np.isfinite(low), low, -np.pi)
    high = np.where(np.isfinite(high), high, np.pi)
    rng = np.random.default_rng(0)
    with np.errstate(all="ignore"):
        for k in range(SAMPLED_POSES):
            q = rng.uniform(low, high)
            pose = (
                f"pose {k + 1} of {SAMPLED_POSES} drawn within the joint limits "
                f"(q = {np.round(q, 3).tolist()})"
            )
            try:
                _check_dynamics(model, source, q, pose)
            except URDFError as e:
                named = ", ".join(repr(link) for link in defects)
                raise URDFError(
                    e.path,
                    f"{e.problem}; poses within the limits are checked as links {named} have "
                    "inertia defects",
                ) from None


def build_geometry(
    xml: str,
    kind: str,
    geometry_type: pin.GeometryType,
    package_dirs: Sequence[str],
    locked: Mapping[str, float],
    source: str | Path,
) -> pin.GeometryModel:
    """The visual or collision geometry (``kind``, ``geometry_type``) of the URDF ``xml``,
    reduced by the ``locked`` joints as the model was, meshes resolved through ``package_dirs``;
    ``source`` names the arm in errors."""
    full = pin.buildModelFromXML(xml)
    try:
        geom = pin.buildGeomFromUrdfString(full, xml, geometry_type, package_dirs=package_dirs)
    except (RuntimeError, ValueError) as e:
        raise URDFError(source, f"cannot load {kind} geometry: {e}") from e
    if locked:
        ids = [full.getJointId(n) for n in locked]
        _, geom = pin.buildReducedModel(full, geom, ids, _locked_q(full, locked))
    return geom


def _pinocchio_xml(tree: etree._ElementTree) -> str:
    """A validated URDF's XML with continuous joints made revolute, for Pinocchio."""
    tree = copy.deepcopy(tree)
    for node in tree.getroot().findall("joint"):
        axis = node.find("axis")
        if node.get("type") in MOVING_TYPES and axis is not None and axis.get("xyz") is not None:
            # Pinocchio divides by the norm, which overflows for an axis like (1e200, 0, 0);
            # scaled first, any non-zero axis (the validator ensures it) has a unit direction.
            xyz = np.array([float(x) for x in axis.get("xyz").split()])
            xyz /= np.abs(xyz).max()
            axis.set("xyz", " ".join(repr(float(x)) for x in xyz / np.linalg.norm(xyz)))
        # Continuous joints have (cos, sin) coordinates in Pinocchio (nq != nv); as unbounded
        # revolute joints they keep one angle per joint, which a joint-space controller wants.
        if node.get("type") == "continuous":
            node.set("type", "revolute")
            limit = node.find("limit")
            if limit is None:
                limit = etree.SubElement(node, "limit", effort="0", velocity="0")
            limit.set("lower", "-1e10")
            limit.set("upper", "1e10")
    return etree.tostring(tree, encoding="unicode")
