"""Variants of an arm's model for plant/controller mismatch: a payload at the tool frame and
factors on the links' masses (:meth:`pdpso.model.Arm.perturbed`).

The variant is a new ``pinocchio.Model``; the arm it came from is unchanged, and the variant's
parameters are recorded, JSON-ready, so that :meth:`~pdpso.model.Arm.describe` and pickling can
apply it again.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from pdpso.checks import real
from pdpso.exceptions import ConfigError, ShapeError


def perturbed_model(
    model: pin.Model,
    tool_frame: str,
    payload: float,
    payload_offset: Sequence[float],
    mass_scale: float | Sequence[float],
) -> tuple[pin.Model, dict[str, Any]]:
    """:meth:`Arm.perturbed`'s model and the record of the variant (payload [kg], payload_offset
    [m] (3,), mass_scale (n,)), checked as that method says."""
    payload = real("payload", payload, "a finite mass >= 0 [kg]")
    if payload < 0:
        raise ConfigError("payload", "a finite mass >= 0 [kg]", payload)
    try:
        np.asarray(mass_scale, dtype=float), np.asarray(payload_offset, dtype=float)
    except (TypeError, ValueError) as e:
        raise ConfigError(
            "mass_scale, payload_offset", "numbers", (mass_scale, payload_offset)
        ) from e
    scale = (
        np.broadcast_to(np.asarray(mass_scale, dtype=float), (model.nq,))
        if np.ndim(mass_scale) == 0
        else np.asarray(mass_scale, dtype=float)
    )
    if scale.shape != (model.nq,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
        raise ConfigError("mass_scale", f"a positive scalar or ({model.nq},) values", mass_scale)
    offset = np.asarray(payload_offset, dtype=float)
    if offset.shape != (3,):
        raise ShapeError("payload_offset", "shape (3,)", offset.shape)
    model = model.copy()
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        s = float(scale[j - 1])
        model.inertias[j] = pin.Inertia(inertia.mass * s, inertia.lever, inertia.inertia * s)
    if payload > 0:
        frame = model.frames[model.getFrameId(tool_frame)]
        placement = frame.placement * pin.SE3(np.eye(3), offset)
        joint = frame.parentJoint
        model.inertias[joint] = model.inertias[joint] + pin.Inertia(
            payload, np.zeros(3), np.zeros((3, 3))
        ).se3Action(placement)
    return model, {
        "payload": float(payload),
        "payload_offset": offset.tolist(),
        "mass_scale": scale.tolist(),
    }
