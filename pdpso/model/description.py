"""An arm's description: where it came from, JSON-ready, and the arm rebuilt from one.

Results record :func:`describe`'s mapping so that a run can be re-run and re-animated; a named
robot is rebuilt by its name, wherever the package is installed now, a URDF by its path.
:meth:`pdpso.model.Arm.describe` and :meth:`~pdpso.model.Arm.from_description` document the keys.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from pdpso.checks import text
from pdpso.exceptions import ConfigError, UnknownNameError
from pdpso.model.robots import PAPER_ROBOT, _robot_urdf_name

if TYPE_CHECKING:
    from pdpso.model.arm import Arm


def describe(arm: Arm) -> dict:
    """:meth:`Arm.describe`."""
    return {
        "name": arm.name,
        "robot": arm.robot,
        "urdf": None if arm.urdf_path is None else str(arm.urdf_path.resolve()),
        "package_dirs": [str(Path(p).resolve()) for p in arm.package_dirs],
        "srdf": None if arm.srdf_path is None else str(arm.srdf_path.resolve()),
        "locked_joints": locked_at_load(arm),
        "tool_frame": arm._source_tool_frame,
        "inertia": arm.inertia,
        "fixed_base": arm.fixed_base,
        "control_rate": arm.control_rate,
        "nq": arm.nq,
        "variants": [dict(v) for v in arm._variants],
    }


def locked_at_load(arm: Arm) -> dict[str, float]:
    """The joints an arm was loaded with locked, name → position (not those a variant locked)."""
    later = {k for v in arm._variants for k in v.get("locked", {})}
    return {k: x for k, x in arm._locked.items() if k not in later}


#: the description's fields that name something, and what
NAMES = {
    "robot": "a robot name",
    "urdf": "a URDF file",
    "srdf": "an SRDF file",
    "tool_frame": "a frame name",
    "name": "a name",
}


def from_description(cls: type[Arm], d: Mapping, where: str) -> Arm:
    """:meth:`Arm.from_description`: ``cls`` loads the arm (``from_urdf``, ``from_robot_data``).

    Keys: ``robot`` (a :data:`~pdpso.model.ROBOTS` name, or ``"paper"``) or ``urdf`` (a file),
    and optionally ``package_dirs``, ``srdf`` (a file, or None for none; absent: looked for next
    to the URDF), ``locked_joints`` (names or name → position), ``tool_frame``, ``name``,
    ``inertia`` (``"warn"``, the default, ``"strict"`` or ``"balance"``), ``fixed_base`` (default
    false), ``control_rate`` [Hz] (None: continuous; absent: the robot's, or 1000 for a URDF),
    ``nq`` (checked), ``variants`` (a list of ``{"perturbed": {payload, payload_offset,
    mass_scale}}`` or ``{"locked": {joint: position}}``, applied in order). With a ``robot``
    name, the ``urdf``, ``package_dirs`` and ``srdf`` that :meth:`Arm.describe` also records are
    not read: the name is what rebuilds the arm, wherever the package is installed now (a
    ``urdf`` with another file name than the robot's own is an error).
    """
    known = (
        "name",
        "robot",
        "urdf",
        "package_dirs",
        "srdf",
        "locked_joints",
        "tool_frame",
        "inertia",
        "fixed_base",
        "control_rate",
        "nq",
    )
    if not isinstance(d, Mapping):
        raise ConfigError(where, "a table with a 'robot' name or a 'urdf' path", d)
    for key in d:
        if key not in (*known, "variants"):
            raise ConfigError(f"{where}.{key}", f"a field among {[*known, 'variants']}", key)
    robot, urdf = d.get("robot"), d.get("urdf")
    for key, what in NAMES.items():
        if d.get(key) is not None:  # "" names nothing (it would stand for the paper's arm)
            text(f"{where}.{key}", d[key], what)
    if robot is not None and urdf is not None and Path(urdf).name != _robot_urdf_name(robot):
        # describe() records a named robot's own file; another file is a contradiction
        raise ConfigError(
            f"{where}.robot",
            "either robot or urdf (or urdf the robot's own file)",
            (robot, urdf),
        )
    dirs = d.get("package_dirs")
    if dirs is not None and (
        not isinstance(dirs, list | tuple) or not all(isinstance(x, str) and x for x in dirs)
    ):
        raise ConfigError(f"{where}.package_dirs", "a list of folder names", dirs)
    locked = d.get("locked_joints")
    if locked is not None and not (
        isinstance(locked, Mapping)
        or (isinstance(locked, list | tuple) and all(isinstance(x, str) for x in locked))
    ):
        raise ConfigError(
            f"{where}.locked_joints", "a list of joint names or a table name = position", locked
        )
    kwargs = {
        "locked_joints": locked or None,
        "tool_frame": d.get("tool_frame"),
        "inertia": "warn" if d.get("inertia") is None else d["inertia"],
        "fixed_base": False if d.get("fixed_base") is None else d["fixed_base"],
    }
    if "control_rate" in d:
        kwargs["control_rate"] = d["control_rate"]
    try:
        if robot is None and urdf is not None:
            srdf = d.get("srdf", True)
            kwargs["srdf"] = False if srdf is None else srdf
            arm = cls.from_urdf(urdf, package_dirs=dirs, **kwargs)
        else:
            if not kwargs["locked_joints"]:
                kwargs.pop("locked_joints")
            arm = cls.from_robot_data(robot or PAPER_ROBOT, **kwargs)
    except ConfigError as e:  # a bad locked-joint position, say: name this description's field
        raise type(e)(f"{where}.{e.name}", e.expected, e.got) from e
    except UnknownNameError as e:  # the loaders do not know which field held the name
        field = {"robot": "robot", "joint": "locked_joints", "frame": "tool_frame"}
        shown = ", ".join(repr(k) for k in e.known[:20])
        more = "" if len(e.known) <= 20 else f", ... ({len(e.known)} in all)"
        raise ConfigError(
            f"{where}.{field.get(e.kind, e.kind)}", f"a {e.kind} among {shown}{more}", e.name
        ) from e
    if d.get("name") is not None:
        arm.name = str(d["name"])
    variants = d.get("variants") or []
    if not isinstance(variants, list | tuple):
        raise ConfigError(f"{where}.variants", "a list of variants", variants)
    for i, variant in enumerate(variants):
        label = f"{where}.variants[{i}]"
        if not isinstance(variant, Mapping) or len(variant) != 1:
            raise ConfigError(label, "{'perturbed': {...}} or {'locked': {...}}", variant)
        ((kind, args),) = variant.items()
        if kind not in ("perturbed", "locked") or not isinstance(args, Mapping):
            raise ConfigError(label, "{'perturbed': {...}} or {'locked': {...}}", variant)
        if kind == "perturbed":
            extra = set(args) - {"payload", "payload_offset", "mass_scale"}
            if extra:
                raise ConfigError(label, "payload, payload_offset, mass_scale", sorted(extra))
        try:
            arm = arm.perturbed(**args) if kind == "perturbed" else arm.with_locked(args)
        except ConfigError as e:
            raise type(e)(f"{label}.{kind}.{e.name}", e.expected, e.got) from e
        except UnknownNameError as e:
            shown = ", ".join(repr(k) for k in e.known[:20])
            raise ConfigError(f"{label}.{kind}", f"a {e.kind} among {shown}", e.name) from e
    if d.get("nq") is not None and d["nq"] != arm.nq:
        raise ConfigError(f"{where}.nq", f"{arm.nq} (the loaded arm's)", d["nq"])
    return arm
