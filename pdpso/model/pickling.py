"""Arms as plain data, for worker processes: the URDF text and the steps that made the arm from it.

No Pinocchio object is pickled: :func:`arm_state` records the URDF text Pinocchio built the arm
from, the joints locked at load, the variants applied since and the values its files gave;
:func:`rebuild_arm` builds the model from the text again, without reading any file, and checks
it against a digest of the original, bit for bit.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from pdpso.exceptions import ConfigError
from pdpso.model.description import locked_at_load
from pdpso.model.locking import _reduce
from pdpso.model.srdf import _home

if TYPE_CHECKING:
    from pdpso.model.arm import Arm


def arm_state(arm: Arm) -> dict[str, Any]:
    """What :func:`rebuild_arm` needs of an arm loaded from a URDF, as plain data: the URDF
    text Pinocchio built the arm from, the joints locked at load (mimic joints too), the
    variants applied since, and the values its files gave (home pose, tool frame, paths as
    strings). Rebuilding reads no file and applies the variants again in order: the same
    dynamics, bit for bit (checked against a digest of the model).

    Raises:
        ConfigError: the arm was built from a ``pinocchio.Model``, which has no URDF text.
    """
    if arm._urdf_xml is None:
        raise ConfigError(
            f"arm {arm.name!r}",
            "an arm loaded from a URDF (Arm.from_urdf, Arm.from_robot_data, paper_arm) to "
            "send it to worker processes: they rebuild arms from their URDF text, as no "
            "Pinocchio object is pickled (or run it with the 'local' executor)",
            "an arm built from a pinocchio.Model, which has no URDF text",
        )
    refs = arm.model.referenceConfigurations
    return {
        "urdf_xml": arm._urdf_xml,
        "locked_at_load": locked_at_load(arm),
        "variants": [dict(v) for v in arm._variants],
        "name": arm.name,
        "robot": arm.robot,
        "urdf_path": None if arm.urdf_path is None else str(arm.urdf_path),
        "package_dirs": list(arm.package_dirs),
        "srdf_path": None if arm.srdf_path is None else str(arm.srdf_path),
        "srdf_tool": arm._srdf_tool,
        "source_tool_frame": arm._source_tool_frame,
        "tool_frame": arm.tool_frame,
        "home": dict(zip(arm.joint_names, arm._home.tolist(), strict=True)),
        "control_rate": arm.control_rate,
        "inertia": arm.inertia,
        "fixed_base": arm.fixed_base,
        "num_threads": arm.num_threads,
        "reference_configurations": {str(e.key()): np.array(e.data()) for e in refs},
        "pinocchio": pin.__version__,
        "digest": _model_digest(arm.model),
    }


def rebuild_arm(cls: type[Arm], state: dict[str, Any]) -> Arm:
    """Unpickle an :class:`Arm` (see :meth:`Arm.__reduce__`): the model built from the URDF text
    and reduced as :meth:`Arm.from_urdf` did, the variants applied again in order."""
    xml, locked = state["urdf_xml"], state["locked_at_load"]
    model = _reduce(pin.buildModelFromXML(xml), locked)
    # The home of a joint that a variant locks later is never used again, so it is not sent.
    home = _home(model, None)
    for i, name in enumerate(list(model.names)[1:]):
        home[i] = state["home"].get(str(name), home[i])
    tool, srdf_tool = state["source_tool_frame"], state["srdf_tool"]
    if tool is None and srdf_tool is not None and model.existFrame(srdf_tool):
        tool = srdf_tool  # the default the SRDF gave at load time
    arm = cls(
        model,
        name=state["name"],
        urdf_path=state["urdf_path"],
        urdf_xml=xml,
        package_dirs=state["package_dirs"],
        locked_joints=locked,
        tool_frame=tool,
        num_threads=state["num_threads"],
        home=home,
        control_rate=state["control_rate"],
    )
    arm.srdf_path = None if state["srdf_path"] is None else Path(state["srdf_path"])
    arm._srdf_tool, arm._source_tool_frame = srdf_tool, state["source_tool_frame"]
    arm.robot, arm.inertia, arm.fixed_base = state["robot"], state["inertia"], state["fixed_base"]
    for variant in state["variants"]:
        ((kind, args),) = variant.items()
        arm = arm.perturbed(**args) if kind == "perturbed" else arm.with_locked(args)
    arm.tool_frame = state["tool_frame"]
    arm._home = np.array([state["home"][n] for n in arm.joint_names])
    for name, q in state["reference_configurations"].items():
        arm.model.referenceConfigurations[name] = q
    if _model_digest(arm.model) != state["digest"]:
        raise ConfigError(
            f"arm {state['name']!r}",
            "the model its URDF text and variants give (it was pickled with Pinocchio "
            f"{state['pinocchio']}, rebuilt with {pin.__version__}); an arm whose model was "
            "changed after loading cannot be sent to worker processes",
            "a rebuilt model that differs from the pickled one",
        )
    return arm


def _model_digest(model: pin.Model) -> str:
    """SHA-256 of the model's serialisation: equal for models equal in every number."""
    return hashlib.sha256(model.saveToString().encode()).hexdigest()
