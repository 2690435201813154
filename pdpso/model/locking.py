"""Locked joints: fixing joints of a Pinocchio model at given positions, and the mimic joints
that must be fixed because Pinocchio's forward dynamics (ABA) do not support them.

A locked joint leaves the model (``pinocchio.buildReducedModel``); the others keep their
order. Names, and positions against the joints' limits, are checked against the full model,
before the reduction.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from pdpso.checks import caller_level, number
from pdpso.exceptions import ConfigError, UnknownNameError
from pdpso.model.joints import JOINT_UNITS, _joint_kind, _position_limits
from pdpso.model.urdf import mimic_joints

Array = np.ndarray


def _locked_mapping(locked: Sequence[str] | Mapping[str, float] | None) -> dict[str, float]:
    if locked is None:
        return {}
    if isinstance(locked, str):
        raise ConfigError("locked_joints", "a list of joint names or a mapping", locked)
    if isinstance(locked, Mapping):
        return {str(k): number(v, f"locked_joints[{k!r}]") for k, v in locked.items()}
    return {str(k): 0.0 for k in locked}


def _locked_q(full: pin.Model, locked: Mapping[str, float]) -> Array:
    q = pin.neutral(full)
    for name, value in locked.items():
        q[full.joints[full.getJointId(name)].idx_q] = value
    return q


def _check_locked(full: pin.Model, locked: Mapping[str, float]) -> None:
    """Every locked joint exists, is locked within its position limits, and at least one joint
    stays free."""
    known = [str(n) for n in list(full.names)[1:]]
    lower, upper = _position_limits(full)
    for name, value in locked.items():
        if name not in known:
            raise UnknownNameError("joint", name, known)
        j = full.getJointId(name)
        i = full.joints[j].idx_q
        if not lower[i] <= value <= upper[i]:
            kind = _joint_kind(full, j)
            unit = "" if kind is None else f" {JOINT_UNITS[kind].position}"
            limits = f"[{lower[i]:g}, {upper[i]:g}]{unit}"
            raise ConfigError(
                f"locked_joints[{name!r}]",
                f"a position within the limits of joint {name!r}, {limits}",
                value,
            )
    if not set(known) - set(locked):
        # A model without joints has nq = 0; the simulator would divide by it.
        raise ConfigError("locked_joints", "at least one joint left free", sorted(locked))


def _reduce(full: pin.Model, locked: Mapping[str, float]) -> pin.Model:
    if not locked:
        return full
    _check_locked(full, locked)
    ids = [full.getJointId(n) for n in locked]
    return pin.buildReducedModel(full, ids, _locked_q(full, locked))


def _mimic_locks(
    tree: etree._ElementTree, locked: Mapping[str, float], path: Path
) -> dict[str, float]:
    """The mimic joints that the caller left free, each at its position with the leader at its
    locked position (0 when free), with a warning naming them."""
    mimics = [m for m in mimic_joints(tree) if m.joint not in locked]
    if not mimics:
        return {}
    found = {m.joint: m.position(locked.get(m.leader, 0.0)) for m in mimics}
    shown = ", ".join(f"{m.joint!r} (follows {m.leader!r}) at {found[m.joint]:g}" for m in mimics)
    warnings.warn(
        f"{path}: mimic joints locked: {shown}; Pinocchio {pin.__version__}'s forward dynamics "
        "(ABA) do not support mimic joints, and as free joints they would be independent degrees "
        "of freedom (lock them yourself to silence this)",
        UserWarning,
        stacklevel=caller_level(),
    )
    return found
