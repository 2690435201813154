"""The robot arm: a Pinocchio model loaded from URDF, with batched dynamics.

:class:`Arm` is the only place pdpso talks to Pinocchio's model API. Every dynamics method accepts
one state ``(n,)`` or a batch ``(B, n)`` and returns the same leading shape; batches go through a
``pinocchio.ModelPool`` with ``rneaInParallel`` / ``abaInParallel``.
"""

from __future__ import annotations

import copy
import hashlib
import importlib.metadata
import math
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from lxml import etree

from pdpso.checks import choice, number, pose, real, strict_keywords
from pdpso.exceptions import ConfigError, ShapeError, UnknownNameError, URDFError
from pdpso.model.urdf import (
    INERTIA_MODES,
    MOVING_TYPES,
    caller_level,
    check_dynamics,
    mimic_joints,
    validate_urdf,
)

Array = np.ndarray


def robot_data_share() -> Path:
    """The ``share`` folder of the installed ``example-robot-data`` package.

    Its ``package://example-robot-data/...`` mesh URIs resolve with this folder in
    ``package_dirs``. Found through ``importlib.metadata``, not a fixed path.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as e:
        raise URDFError(
            "example-robot-data", "not installed; run `pip install example-robot-data`"
        ) from e
    for f in dist.files or ():
        parts = Path(str(f)).parts
        if "example-robot-data" in parts and "share" in parts:
            share = Path(str(dist.locate_file(Path(*parts[: parts.index("share") + 1]))))
            if share.is_dir():
                return share
    raise URDFError("example-robot-data", "installed, but its share/ folder was not found")


@dataclass(frozen=True)
class RobotSpec:
    """An arm shipped by example-robot-data (or by pdpso itself).

    Attributes:
        name: the name users type (``pdpso robots`` lists them).
        urdf: path of the URDF below ``share/example-robot-data/robots``.
        locked_joints: joints fixed at 0 so that only the arm remains (grippers, fingers).
        description: one line for listings.
        control_rate: the rate the robot's real controller samples at [Hz] (the manufacturer's
            control loop), None for continuous control.
        srdf: path of the SRDF below ``share/example-robot-data/robots`` when it is not named
            like the URDF (:meth:`Arm.from_urdf` finds those); None: look for one.
    """

    name: str
    urdf: str
    locked_joints: tuple[str, ...] = ()
    description: str = ""
    control_rate: float | None = 1000.0
    srdf: str | None = None


#: The arms :meth:`Arm.from_robot_data` loads by name, name → :class:`RobotSpec`.
#:
#: Control rates (``Arm.control_rate``, the rate the real controller samples at):
#:
#: ===================  =========  ==============================================
#: robot                rate [Hz]  source
#: ===================  =========  ==============================================
#: ``paper``            None       continuous control, as in the paper
#: ``ur3/ur5/ur10``     500        the e-Series control loop (RTDE, servoj)
#: ``panda``            1000       Franka Control Interface (libfranka)
#: every other one      1000       a typical joint-torque loop; not a datasheet
#: ===================  =========  ==============================================
#:
#: SRDFs (home pose, end effector): the ones example-robot-data ships next to the URDF are found
#: by name (panda, kinova, xarm7, z1); UR5's is named explicitly (``ur5.srdf``, which holds only
#: collision pairs, so UR5's home is the middle of its limits).
ROBOTS: dict[str, RobotSpec] = {
    spec.name: spec
    for spec in (
        RobotSpec(
            "ur3",
            "ur_description/urdf/ur3_robot.urdf",
            (),
            "Universal Robots UR3, 6-DOF",
            control_rate=500.0,
        ),
        RobotSpec(
            "ur5",
            "ur_description/urdf/ur5_robot.urdf",
            (),
            "Universal Robots UR5, 6-DOF",
            control_rate=500.0,
            srdf="ur_description/srdf/ur5.srdf",
        ),
        RobotSpec(
            "ur10",
            "ur_description/urdf/ur10_robot.urdf",
            (),
            "Universal Robots UR10, 6-DOF",
            control_rate=500.0,
        ),
        RobotSpec(
            "panda",
            "panda_description/urdf/panda.urdf",
            ("panda_finger_joint1", "panda_finger_joint2"),
            "Franka Emika Panda, 7-DOF (fingers locked)",
            control_rate=1000.0,
        ),
        RobotSpec("kinova", "kinova_description/robots/kinova.urdf", (), "Kinova Jaco arm"),
        RobotSpec("xarm7", "xarm_description/urdf/xarm7.urdf", (), "UFactory xArm7, 7-DOF"),
        RobotSpec("so100", "so_arm_description/urdf/so100.urdf", (), "SO-100 arm"),
        RobotSpec("z1", "z1_description/urdf/z1.urdf", (), "Unitree Z1 arm"),
        RobotSpec(
            "double_pendulum",
            "double_pendulum_description/urdf/double_pendulum.urdf",
            (),
            "Double pendulum (2-DOF)",
        ),
    )
}

#: the control rate [Hz] of an arm loaded from a user's own URDF, unless told otherwise
DEFAULT_CONTROL_RATE = 1000.0

#: a position limit at least this large is unbounded: continuous joints reach Pinocchio as
#: revolute joints with limits ±1e10 (see :attr:`Arm.position_limits`)
UNBOUNDED = 1e10

#: names of the SRDF group states taken as the home pose, in order of preference (else the
#: file's first group state)
HOME_STATES = ("default", "home", "ready", "neutral")

#: words in a frame name that mark a gripper part, never the default tool frame
GRIPPER_WORDS = ("finger", "gripper", "jaw", "claw")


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


@strict_keywords
class Arm:
    """A fixed-base robot arm: a Pinocchio model with batched dynamics.

    Build it with :meth:`from_urdf`, :meth:`from_robot_data` or :func:`paper_arm`.

    Attributes:
        model: the ``pinocchio.Model`` (escape hatch for anything pdpso does not wrap); when the
            arm has an SRDF, ``model.referenceConfigurations`` holds its group states.
        name: the robot's name.
        urdf_path: the URDF file it came from, or None.
        srdf_path: the SRDF file its home pose and default tool frame came from, or None.
        package_dirs: folders against which ``package://`` mesh URIs are resolved.
        tool_frame: name of the frame used as end effector (payload, traces).
        control_rate: the rate the real controller samples at [Hz], None for continuous control
            (the paper's case); see :data:`ROBOTS`. Informational: an
            :class:`~pdpso.Experiment` samples at its own ``control_rate``.
        inertia: how the URDF's impossible inertias were treated at load time, ``"error"``,
            ``"warn"`` or ``"balance"`` (see :meth:`from_urdf`), None for a model not loaded
            from a URDF; :meth:`describe` records it.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str | None = None,
        urdf_path: str | Path | None = None,
        urdf_xml: str | None = None,
        package_dirs: Sequence[str | Path] = (),
        locked_joints: Mapping[str, float] | None = None,
        tool_frame: str | None = None,
        num_threads: int = 1,
        srdf_path: str | Path | None = None,
        home: Sequence[float] | Array | None = None,
        control_rate: float | None = None,
    ) -> None:
        """Wrap a Pinocchio model (the constructors above load one and call this).

        Args:
            model: the ``pinocchio.Model``, one coordinate per joint (nq = nv), revolute and
                prismatic joints only.
            name: display name; default the model's name.
            urdf_path: the URDF file the model was built from, or None.
            urdf_xml: that URDF's XML, from which :meth:`geometry_model` builds the geometry;
                None: the arm has no geometry.
            package_dirs: folders for resolving ``package://`` mesh URIs.
            locked_joints: joints already fixed in ``model``, name → position [rad] (the
                geometry is reduced the same way; :meth:`describe` records them).
            tool_frame: end-effector frame; default: the SRDF's end effector, else ``tool`` if
                it exists, else the deepest frame that is no gripper part (:meth:`from_urdf`).
            num_threads: number of threads of the batched dynamics (a ``pinocchio.ModelPool``).
            srdf_path: an SRDF file for the home pose and the default tool frame, or None.
            home: the home pose [rad or m], (n,); default: the SRDF's group state (see
                :attr:`home`), else the middle of the position limits.
            control_rate: the rate the real controller samples at [Hz], > 0 and finite; None:
                continuous control.

        Raises:
            URDFError: the model has nq != nv, a joint other than revolute or prismatic, or the
                SRDF is missing, malformed or has a non-finite joint value.
            UnknownNameError: the tool frame does not exist.
            ConfigError: ``control_rate`` is not a finite rate > 0 nor None, or ``home`` is not
                finite.
            ShapeError: ``home`` is not (n,).
        """
        if model.nq != model.nv:
            raise URDFError(urdf_path or model.name, f"nq = {model.nq} != nv = {model.nv}")
        for j in range(1, model.njoints):
            if _joint_kind(model, j) is None:
                raise URDFError(
                    urdf_path or model.name,
                    f"joint {model.names[j]!r} is a {model.joints[j].shortname()}; pdpso arms "
                    "have revolute and prismatic joints",
                )
        self.model = model
        self.name = name or model.name
        self.urdf_path = Path(urdf_path) if urdf_path is not None else None
        self._urdf_xml = urdf_xml
        self.package_dirs = [str(p) for p in package_dirs]
        self._locked = dict(locked_joints or {})
        self.control_rate = _control_rate(control_rate)
        srdf = None if srdf_path is None else _read_srdf(Path(srdf_path))
        self.srdf_path = None if srdf is None else srdf.path
        self._srdf_tool = None if srdf is None else srdf.end_effector
        self.tool_frame = tool_frame or self._default_tool_frame()
        if not model.existFrame(self.tool_frame):
            known = [f.name for f in model.frames]
            raise UnknownNameError("frame", self.tool_frame, known)
        self._home = _home(model, srdf) if home is None else pose("home", home, model.nq)
        self.num_threads = num_threads
        self.robot: str | None = None  # the example-robot-data name, when loaded by name
        self._source_tool_frame = tool_frame  # as asked at load time (describe() records it)
        self.inertia: str | None = None  # from_urdf sets what it was asked for
        self._variants: tuple[dict, ...] = ()  # perturbed()/with_locked() since loading, in order
        self._data = model.createData()

    # ------------------------------------------------------------------ construction
    @classmethod
    @strict_keywords
    def from_urdf(
        cls,
        path: str | Path,
        package_dirs: Sequence[str | Path] | None = None,
        locked_joints: Sequence[str] | Mapping[str, float] | None = None,
        *,
        tool_frame: str | None = None,
        name: str | None = None,
        inertia: str = "error",
        control_rate: float | None = DEFAULT_CONTROL_RATE,
        srdf: str | Path | bool = True,
    ) -> Arm:
        """Load an arm from a URDF file.

        The file is checked before Pinocchio reads it (:mod:`pdpso.model.urdf` lists the rules:
        finite numbers, one tree, possible inertias, non-zero axes, ordered limits) and the
        model after: its mass matrix at the neutral pose and at the home pose must be positive
        definite and its forward dynamics there numerically sound.

        Continuous joints become revolute joints without position limits (one angle each, not
        Pinocchio's (cos, sin) pair). Mimic joints are locked, with a ``UserWarning`` naming
        them, at the position they take with their leader at 0 (or at its locked position):
        Pinocchio's forward dynamics (ABA) do not support mimic joints, and as free joints they
        would be independent degrees of freedom. Locking one yourself silences the warning.

        Args:
            path: the URDF file.
            package_dirs: folders for resolving ``package://`` mesh URIs (visualisation only);
                default: the file's folder and its parents.
            locked_joints: joints to fix (names, fixed at 0, or a mapping name → angle [rad]);
                at least one joint must stay free.
            tool_frame: end-effector frame; default: the SRDF's ``<end_effector parent_link>``,
                else ``tool`` if it exists, else the deepest frame of the chain (most joints
                between it and the root, the later frame on a tie) whose name has none of
                :data:`GRIPPER_WORDS`.
            name: display name; default the URDF's robot name.
            inertia: a physically impossible inertia (negative moment, not positive
                semi-definite, triangle inequality broken, mass 0 with a non-zero inertia) is an
                error (``"error"``), or a ``UserWarning`` naming the link, loaded as it is
                (``"warn"``), or a ``UserWarning`` naming the link and its old and new principal
                moments, replaced by the nearest possible inertia (``"balance"``, see
                :func:`pdpso.model.urdf.balanced_inertia`). Either way the mass matrix must be
                positive definite.
            control_rate: the rate the real controller samples at [Hz], finite and > 0; None:
                continuous control. Recorded as :attr:`control_rate`.
            srdf: the SRDF file giving the home pose and the default tool frame; True: the file
                named like the URDF (``arm.urdf`` → ``arm.srdf``) in a ``srdf/`` folder beside
                the URDF's folder or in the URDF's folder, if there is one; False: none.

        Raises:
            URDFError: the file (or the SRDF) is missing, malformed, not a fixed-base arm, has a
                non-finite, impossible or inconsistent value (the message names the link or
                joint and the value), or a joint that moves no mass at the neutral or home pose
                (the message names the joint and the links it moves).
            ConfigError: ``inertia`` is not one of ``"error"``, ``"warn"``, ``"balance"``,
                ``control_rate`` is not a finite rate > 0 nor None, ``srdf`` is not a path or a
                bool, or every joint is locked.
            UnknownNameError: a locked joint or the tool frame does not exist.
        """
        path = Path(path)
        inertia = choice("inertia", inertia, INERTIA_MODES)
        control_rate = _control_rate(control_rate)
        srdf_path = _srdf_path(path, srdf)
        tree = validate_urdf(path, inertia=inertia)
        xml = _pinocchio_xml(tree)
        try:
            full = pin.buildModelFromXML(xml)
        except (RuntimeError, ValueError) as e:
            raise URDFError(path, f"Pinocchio could not build it: {e}") from e
        locked = _locked_mapping(locked_joints)
        _check_locked(full, locked)  # named against the URDF's joints, before the mimic locks
        locked = {**_mimic_locks(tree, locked, path), **locked}
        model = _reduce(full, locked)
        if package_dirs is None:
            package_dirs = [str(p) for p in path.resolve().parents[:4]]
        arm = cls(
            model,
            name=name,
            urdf_path=path,
            urdf_xml=xml,
            package_dirs=package_dirs,
            locked_joints=locked,
            tool_frame=tool_frame,
            srdf_path=srdf_path,
            control_rate=control_rate,
        )
        check_dynamics(model, path, arm.home)
        arm.inertia = inertia
        return arm

    @classmethod
    @strict_keywords(options=("locked_joints", "tool_frame", "inertia", "control_rate"))
    def from_robot_data(cls, name: str, **kwargs) -> Arm:
        """Load an arm by name: ``"paper"`` (the paper's 2-link arm, shipped with pdpso) or one
        shipped by example-robot-data (see :data:`ROBOTS`).

        Args:
            name: ``"paper"`` or a :data:`ROBOTS` name (``pdpso robots`` lists them).
            **kwargs: ``locked_joints``, ``tool_frame``, ``inertia`` and ``control_rate``, as
                for :meth:`from_urdf`; by default the robot's own locked joints (a gripper's
                fingers) are fixed and its control rate is the :data:`ROBOTS` table's. Every
                shipped robot loads with the default ``inertia="error"``.

        Raises:
            UnknownNameError: no robot has this name; the message lists those that do.
            UnknownOptionError: a keyword other than ``locked_joints``, ``tool_frame``,
                ``inertia`` and ``control_rate``.
        """
        if name == PAPER_ROBOT:
            return paper_arm(**kwargs)
        if name not in ROBOTS:
            raise UnknownNameError("robot", name, [PAPER_ROBOT, *sorted(ROBOTS)])
        spec = ROBOTS[name]
        share = robot_data_share()
        robots = share / "example-robot-data" / "robots"
        kwargs.setdefault("locked_joints", spec.locked_joints or None)
        kwargs.setdefault("name", spec.name)
        kwargs.setdefault("control_rate", spec.control_rate)
        srdf = True if spec.srdf is None else robots / spec.srdf
        arm = cls.from_urdf(robots / spec.urdf, package_dirs=[share], srdf=srdf, **kwargs)
        arm.robot = spec.name
        return arm

    def _default_tool_frame(self) -> str:
        if self._srdf_tool is not None and self.model.existFrame(self._srdf_tool):
            return self._srdf_tool
        if self.model.existFrame("tool"):
            return "tool"
        return _deepest_frame(self.model)

    # ------------------------------------------------------------------ description
    @property
    def nq(self) -> int:
        """Number of joint coordinates."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Number of joint velocities (equal to nq: pdpso arms have one coordinate per joint)."""
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        """Names of the actuated joints, in q order."""
        return [str(n) for n in list(self.model.names)[1:]]

    @property
    def joint_kinds(self) -> list[str]:
        """``"revolute"`` or ``"prismatic"`` for each joint, in q order (continuous joints are
        revolute)."""
        return [str(_joint_kind(self.model, j)) for j in range(1, self.model.njoints)]

    @property
    def joint_units(self) -> list[JointUnits]:
        """The units of each joint's position, velocity, acceleration and effort, in q order:
        ``rad, rad/s, rad/s², N·m`` (revolute) or ``m, m/s, m/s², N`` (prismatic)."""
        return [JOINT_UNITS[kind] for kind in self.joint_kinds]

    @property
    def position_limits(self) -> tuple[Array, Array]:
        """Lower and upper joint position limits [rad or m] from the URDF, each (n,).

        Unbounded joints have (−inf, inf): continuous joints (loaded with ±:data:`UNBOUNDED`
        placeholders), and revolute or prismatic joints whose ``<limit>`` has lower = upper
        (a range of one point is meaningless; URDF's default when lower and upper are missing
        is 0 for both)."""
        return _position_limits(self.model)

    @property
    def velocity_limits(self) -> Array:
        """Joint velocity limits [rad/s or m/s] from the URDF, (n,); inf where the URDF gives
        none or 0."""
        return _unlimited_zero(self.model.velocityLimit)

    @property
    def effort_limits(self) -> Array:
        """Joint effort limits [N·m or N] from the URDF, (n,); inf where the URDF gives none
        or 0."""
        return _unlimited_zero(self.model.effortLimit)

    @property
    def damping(self) -> Array:
        """Viscous joint damping [N·m·s/rad or N·s/m] from the URDF's ``<dynamics damping>``,
        (n,); 0 where absent."""
        return self.model.damping.copy()

    @property
    def coulomb_friction(self) -> Array:
        """Coulomb (dry) joint friction [N·m or N] from the URDF's ``<dynamics friction>``,
        (n,); 0 where absent."""
        return self.model.friction.copy()

    @property
    def home(self) -> Array:
        """The home pose [rad or m], (n,).

        With an SRDF (:attr:`srdf_path`): its group state named ``default``, ``home``,
        ``ready`` or ``neutral`` (the first of these that it has), else its first group state,
        read by ``pinocchio.loadReferenceConfigurations`` and mapped by joint name (locked
        joints are left out; a revolute angle outside the limits is moved by whole turns into
        them, the same pose). Joints that the state does not set, and arms without an SRDF or
        whose SRDF has no group state, take the middle of their position limits (0 where a
        limit is infinite, clipped into the limits)."""
        return self._home.copy()

    @property
    def locked_joints(self) -> dict[str, float]:
        """Joints fixed when the arm was loaded, name → position."""
        return dict(self._locked)

    def describe(self) -> dict:
        """Where the arm came from, JSON-ready, enough for :meth:`from_description` to rebuild it:
        name, robot (a :data:`ROBOTS` name or ``"paper"``, else None), the absolute urdf path,
        package_dirs and srdf path (also for a named robot, for the record), locked joints, tool
        frame, inertia (``"error"``, ``"warn"`` or ``"balance"``), control rate [Hz] (None:
        continuous), nq, and the variants (:meth:`perturbed`, :meth:`with_locked`) applied since.
        Stored in results so that they can be re-run and re-animated."""
        return {
            "name": self.name,
            "robot": self.robot,
            "urdf": None if self.urdf_path is None else str(self.urdf_path.resolve()),
            "package_dirs": [str(Path(p).resolve()) for p in self.package_dirs],
            "srdf": None if self.srdf_path is None else str(self.srdf_path.resolve()),
            "locked_joints": self._locked_at_load(),
            "tool_frame": self._source_tool_frame,
            "inertia": self.inertia,
            "control_rate": self.control_rate,
            "nq": self.nq,
            "variants": [dict(v) for v in self._variants],
        }

    def _locked_at_load(self) -> dict[str, float]:
        later = {k for v in self._variants for k in v.get("locked", {})}
        return {k: x for k, x in self._locked.items() if k not in later}

    @classmethod
    @strict_keywords
    def from_description(cls, d: Mapping, where: str = "arm") -> Arm:
        """Rebuild an arm from :meth:`describe`'s mapping (or a hand-written one).

        Keys: ``robot`` (a :data:`ROBOTS` name, or ``"paper"``) or ``urdf`` (a file), and
        optionally ``package_dirs``, ``srdf`` (a file, or None for none; absent: looked for next
        to the URDF), ``locked_joints`` (names or name → position), ``tool_frame``, ``name``,
        ``inertia`` (``"error"``, the default, ``"warn"`` or ``"balance"``), ``control_rate``
        [Hz] (None: continuous; absent: the robot's, or 1000 for a URDF), ``nq`` (checked),
        ``variants`` (a list of ``{"perturbed": {payload, payload_offset, mass_scale}}`` or
        ``{"locked": {joint: position}}``, applied in order). With a ``robot`` name, the
        ``urdf``, ``package_dirs`` and ``srdf`` that :meth:`describe` also records are not read:
        the name is what rebuilds the arm, wherever the package is installed now (a ``urdf``
        with another file name than the robot's own is an error).

        Args:
            d: the description, a mapping with the keys above.
            where: the description's name in error messages (``where.field``).

        Raises:
            ConfigError: a malformed description, or an unknown robot, joint or frame; the
                message names ``where.field``.
            URDFError: the URDF (or SRDF) file is missing or does not load (the message names
                it).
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
            "control_rate",
            "nq",
        )
        if not isinstance(d, Mapping):
            raise ConfigError(where, "a table with a 'robot' name or a 'urdf' path", d)
        for key in d:
            if key not in (*known, "variants"):
                raise ConfigError(f"{where}.{key}", f"a field among {[*known, 'variants']}", key)
        robot, urdf = d.get("robot"), d.get("urdf")
        for key in ("robot", "urdf", "srdf", "tool_frame"):
            value = d.get(key)
            if value is not None and not isinstance(value, str):
                raise ConfigError(f"{where}.{key}", "a string", value)
        if robot is not None and urdf is not None and Path(urdf).name != _robot_urdf_name(robot):
            # describe() records a named robot's own file; another file is a contradiction
            raise ConfigError(
                f"{where}.robot",
                "either robot or urdf (or urdf the robot's own file)",
                (robot, urdf),
            )
        dirs = d.get("package_dirs")
        if dirs is not None and (
            not isinstance(dirs, list | tuple) or not all(isinstance(x, str) for x in dirs)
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
            "inertia": "error" if d.get("inertia") is None else d["inertia"],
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

    def __repr__(self) -> str:
        return f"Arm({self.name!r}, nq={self.nq}, joints={self.joint_names})"

    # ------------------------------------------------------------------ pickling
    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]:
        """Pickle as plain data, for worker processes (:mod:`pdpso.tuning.executors`): the URDF text
        Pinocchio built the arm from, the joints locked at load (mimic joints too), the variants
        applied since, and the values its files gave (home pose, tool frame, paths as strings);
        no Pinocchio object. Unpickling builds the model from the text again, as
        :meth:`from_urdf` did, without reading any file, and applies the variants again in
        order: the same dynamics, bit for bit (checked against a digest of the model).

        Raises:
            ConfigError: the arm was built from a ``pinocchio.Model``, not loaded from a URDF.
        """
        if self._urdf_xml is None:
            raise ConfigError(
                f"arm {self.name!r}",
                "an arm loaded from a URDF (Arm.from_urdf, Arm.from_robot_data, paper_arm) to "
                "send it to worker processes: they rebuild arms from their URDF text, as no "
                "Pinocchio object is pickled (or run it with the 'local' executor)",
                "an arm built from a pinocchio.Model, which has no URDF text",
            )
        refs = self.model.referenceConfigurations
        state = {
            "urdf_xml": self._urdf_xml,
            "locked_at_load": self._locked_at_load(),
            "variants": [dict(v) for v in self._variants],
            "name": self.name,
            "robot": self.robot,
            "urdf_path": None if self.urdf_path is None else str(self.urdf_path),
            "package_dirs": list(self.package_dirs),
            "srdf_path": None if self.srdf_path is None else str(self.srdf_path),
            "srdf_tool": self._srdf_tool,
            "source_tool_frame": self._source_tool_frame,
            "tool_frame": self.tool_frame,
            "home": dict(zip(self.joint_names, self._home.tolist(), strict=True)),
            "control_rate": self.control_rate,
            "inertia": self.inertia,
            "num_threads": self.num_threads,
            "reference_configurations": {str(e.key()): np.array(e.data()) for e in refs},
            "pinocchio": pin.__version__,
            "digest": _model_digest(self.model),
        }
        return (_rebuild_arm, (state,))

    def __copy__(self) -> Arm:
        # as before __reduce__ existed (copy.copy would rebuild through it): the model is shared
        arm = object.__new__(type(self))
        arm.__dict__.update(self.__dict__)
        return arm

    def __deepcopy__(self, memo: dict[int, Any]) -> Arm:
        arm = object.__new__(type(self))
        memo[id(self)] = arm
        arm.__dict__.update(copy.deepcopy(self.__dict__, memo))
        return arm

    # ------------------------------------------------------------------ dynamics
    @cached_property
    def _pool(self) -> pin.ModelPool:
        return pin.ModelPool(self.model, max(1, self.num_threads))

    def _batched(self, name: str, *arrays: Array) -> tuple[list[Array], bool]:
        out, single = [], None
        for label, arr in zip(("q", "v", "third"), arrays, strict=False):
            a = np.asarray(arr, dtype=float)
            if a.ndim not in (1, 2) or a.shape[-1] != self.nq:
                raise ShapeError(
                    f"{name}: {label}", f"shape ({self.nq},) or (B, {self.nq})", a.shape
                )
            single = a.ndim == 1 if single is None else single
            out.append(np.ascontiguousarray(np.atleast_2d(a)))
        batch = {a.shape[0] for a in out}
        if len(batch) > 1:
            raise ShapeError(name, "the same batch size for every argument", sorted(batch))
        return out, bool(single)

    def rnea_into(self, q: Array, v: Array, a: Array, out: Array) -> None:
        """Batched RNEA into ``out``: (B, n) float arrays (the simulator's hot path)."""
        _batched_call(pin.rneaInParallel, self.num_threads, self._pool, q, v, a, out)

    def aba_into(self, q: Array, v: Array, tau: Array, out: Array) -> None:
        """Batched ABA into ``out``: (B, n) float arrays (the simulator's hot path)."""
        _batched_call(pin.abaInParallel, self.num_threads, self._pool, q, v, tau, out)

    def inverse_dynamics(self, q: Array, v: Array, a: Array) -> Array:
        """Joint torques τ = M(q) a + C(q, q̇) q̇ + G(q) [N·m], shape of ``q``."""
        (q, v, a), single = self._batched("inverse_dynamics", q, v, a)
        out = np.empty_like(q)
        self.rnea_into(q, v, a, out)
        return out[0] if single else out

    def forward_dynamics(self, q: Array, v: Array, tau: Array) -> Array:
        """Joint accelerations q̈ = M⁻¹(τ − C q̇ − G) [rad/s²], shape of ``q``."""
        (q, v, tau), single = self._batched("forward_dynamics", q, v, tau)
        out = np.empty_like(q)
        self.aba_into(q, v, tau, out)
        return out[0] if single else out

    def nonlinear_effects(self, q: Array, v: Array) -> Array:
        """C(q, q̇) q̇ + G(q) [N·m], shape of ``q``."""
        q = np.asarray(q, dtype=float)
        return self.inverse_dynamics(q, v, np.zeros_like(q))

    def gravity(self, q: Array) -> Array:
        """G(q) [N·m], shape of ``q``."""
        q = np.asarray(q, dtype=float)
        return self.inverse_dynamics(q, np.zeros_like(q), np.zeros_like(q))

    def mass_matrix(self, q: Array) -> Array:
        """Joint-space inertia M(q) [kg·m²], (n, n) or (B, n, n)."""
        (q,), single = self._batched("mass_matrix", q)
        out = np.empty((q.shape[0], self.nq, self.nq))
        for i, qi in enumerate(q):
            m = pin.crba(self.model, self._data, qi)
            out[i] = np.triu(m) + np.triu(m, 1).T
        return out[0] if single else out

    def frame_positions(self, q: Array, frame: str | None = None) -> Array:
        """World position [m] of ``frame`` (default the tool frame), (3,) or (B, 3)."""
        frame = frame or self.tool_frame
        if not self.model.existFrame(frame):
            raise UnknownNameError("frame", frame, [f.name for f in self.model.frames])
        fid = self.model.getFrameId(frame)
        (q,), single = self._batched("frame_positions", q)
        out = np.empty((q.shape[0], 3))
        for i, qi in enumerate(q):
            pin.framesForwardKinematics(self.model, self._data, qi)
            out[i] = self._data.oMf[fid].translation
        return out[0] if single else out

    # ------------------------------------------------------------------ variants
    @strict_keywords
    def perturbed(
        self,
        *,
        payload: float = 0.0,
        payload_offset: Sequence[float] = (0.0, 0.0, 0.0),
        mass_scale: float | Sequence[float] = 1.0,
    ) -> Arm:
        """A copy with different inertial parameters, for plant/controller mismatch.

        Args:
            payload: point mass added at the tool frame [kg].
            payload_offset: position of the payload in the tool frame [m], (3,).
            mass_scale: factor on every link's mass and rotational inertia, scalar or one per
                joint (n,) (the body moved by that joint).

        Returns:
            A new :class:`Arm`; this one is unchanged.
        """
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
            np.broadcast_to(np.asarray(mass_scale, dtype=float), (self.nq,))
            if np.ndim(mass_scale) == 0
            else np.asarray(mass_scale, dtype=float)
        )
        if scale.shape != (self.nq,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise ConfigError("mass_scale", f"a positive scalar or ({self.nq},) values", mass_scale)
        offset = np.asarray(payload_offset, dtype=float)
        if offset.shape != (3,):
            raise ShapeError("payload_offset", "shape (3,)", offset.shape)
        model = self.model.copy()
        for j in range(1, model.njoints):
            inertia = model.inertias[j]
            s = float(scale[j - 1])
            model.inertias[j] = pin.Inertia(inertia.mass * s, inertia.lever, inertia.inertia * s)
        if payload > 0:
            frame = model.frames[model.getFrameId(self.tool_frame)]
            placement = frame.placement * pin.SE3(np.eye(3), offset)
            joint = frame.parentJoint
            model.inertias[joint] = model.inertias[joint] + pin.Inertia(
                payload, np.zeros(3), np.zeros((3, 3))
            ).se3Action(placement)
        arm = copy.copy(self)
        arm.model = model
        arm._data = model.createData()
        arm.__dict__.pop("_pool", None)
        arm._variants = (
            *self._variants,
            {
                "perturbed": {
                    "payload": float(payload),
                    "payload_offset": offset.tolist(),
                    "mass_scale": scale.tolist(),
                }
            },
        )
        return arm

    @strict_keywords
    def with_locked(self, joints: Sequence[str] | Mapping[str, float]) -> Arm:
        """A copy with more joints fixed.

        Args:
            joints: joint names (fixed at 0) or a mapping name → position [rad or m].

        Returns:
            A new :class:`Arm` with those joints fixed; this one is unchanged. The other joints
            keep their home positions. A tool frame that the reduction removed is replaced by
            the default one.

        Raises:
            UnknownNameError: a joint that this arm does not have.
            ConfigError: every joint would be locked.
        """
        locked = _locked_mapping(joints)
        arm = copy.copy(self)
        arm.model = _reduce(self.model, locked)
        home = dict(zip(self.joint_names, self._home, strict=True))
        arm._home = np.array([home[n] for n in arm.joint_names])
        # Fixing joints away from 0 evaluates the rest at a new pose, which a 0 check did not see.
        check_dynamics(arm.model, self.urdf_path or self.name, arm._home)
        arm._data = arm.model.createData()
        arm._locked = {**self._locked, **locked}
        arm._variants = (*self._variants, {"locked": dict(locked)})
        arm.__dict__.pop("_pool", None)
        if not arm.model.existFrame(arm.tool_frame):
            arm.tool_frame = arm._default_tool_frame()
        return arm

    # ------------------------------------------------------------------ geometry
    def geometry_model(self, kind: str = "visual") -> pin.GeometryModel:
        """The arm's visual or collision geometry, meshes resolved through ``package_dirs``."""
        kinds = {"visual": pin.GeometryType.VISUAL, "collision": pin.GeometryType.COLLISION}
        if kind not in kinds:
            raise UnknownNameError("geometry kind", kind, list(kinds))
        if self._urdf_xml is None:
            raise URDFError(self.name, "this arm was not loaded from a URDF; it has no geometry")
        full = pin.buildModelFromXML(self._urdf_xml)
        try:
            geom = pin.buildGeomFromUrdfString(
                full, self._urdf_xml, kinds[kind], package_dirs=self.package_dirs
            )
        except (RuntimeError, ValueError) as e:
            raise URDFError(self.urdf_path or self.name, f"cannot load {kind} geometry: {e}") from e
        if self._locked:
            ids = [full.getJointId(n) for n in self._locked]
            _, geom = pin.buildReducedModel(full, geom, ids, _locked_q(full, self._locked))
        return geom


def _batched_call(fn, threads: int, pool, q: Array, v: Array, x: Array, out: Array) -> None:
    """Call a Pinocchio ``*InParallel`` function on (B, n) arrays.

    Pinocchio reads an (n, B) column-major matrix, which is the transpose of a C-contiguous
    (B, n) array. A strided view would be copied on the way in and, as an output, written to a
    temporary (or worse), so inputs are made contiguous and a strided output is written back.
    """
    if not q.flags.c_contiguous:
        q = np.ascontiguousarray(q)
    if not v.flags.c_contiguous:
        v = np.ascontiguousarray(v)
    if not x.flags.c_contiguous:
        x = np.ascontiguousarray(x)
    if out.flags.c_contiguous:
        fn(threads, pool, q.T, v.T, x.T, out.T)
    else:
        tmp = np.empty(out.shape)
        fn(threads, pool, q.T, v.T, x.T, tmp.T)
        out[...] = tmp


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


def _robot_urdf_name(robot: str) -> str | None:
    """The file name of a named robot's URDF (None for an unknown name)."""
    if robot == PAPER_ROBOT:
        return PAPER_URDF.name
    return Path(ROBOTS[robot].urdf).name if robot in ROBOTS else None


def _check_locked(full: pin.Model, locked: Mapping[str, float]) -> None:
    """Every locked joint exists and at least one joint stays free."""
    known = [str(n) for n in list(full.names)[1:]]
    for name in locked:
        if name not in known:
            raise UnknownNameError("joint", name, known)
    if not set(known) - set(locked):
        # A model without joints has nq = 0; the simulator would divide by it.
        raise ConfigError("locked_joints", "at least one joint left free", sorted(locked))


def _reduce(full: pin.Model, locked: Mapping[str, float]) -> pin.Model:
    if not locked:
        return full
    _check_locked(full, locked)
    ids = [full.getJointId(n) for n in locked]
    return pin.buildReducedModel(full, ids, _locked_q(full, locked))


def _model_digest(model: pin.Model) -> str:
    """SHA-256 of the model's serialisation: equal for models equal in every number."""
    return hashlib.sha256(model.saveToString().encode()).hexdigest()


def _rebuild_arm(state: dict[str, Any]) -> Arm:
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
    arm = Arm(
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
    arm.robot, arm.inertia = state["robot"], state["inertia"]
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


def _control_rate(rate: float | None) -> float | None:
    expected = "a finite rate > 0 [Hz], or None for continuous control"
    if rate is None:
        return None
    value = real("control_rate", rate, expected)
    if value <= 0:
        raise ConfigError("control_rate", expected, rate)
    return value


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


# ---------------------------------------------------------------------- SRDF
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


PAPER_URDF = Path(__file__).resolve().parents[1] / "data" / "two_link_arm.urdf"


PAPER_ROBOT = "paper"


@strict_keywords
def paper_arm(
    *,
    locked_joints: Sequence[str] | Mapping[str, float] | None = None,
    tool_frame: str | None = None,
    name: str | None = None,
    inertia: str = "error",
    control_rate: float | None = None,
) -> Arm:
    """The paper's 2-link arm: m1 = m2 = 1 kg point masses at the tips, a1 = a2 = 1 m.

    The paper states no joint limits, so the arm has none: its effort, velocity and position
    limits are infinite, and it has no SRDF (its home pose is 0, its tool frame ``tool``).

    Args:
        locked_joints: joints to fix (names, fixed at 0, or a mapping name → angle [rad]).
        tool_frame: end-effector frame; default ``tool``.
        name: display name; default the URDF's robot name.
        inertia: ``"error"``, ``"warn"`` or ``"balance"``, as for :meth:`Arm.from_urdf` (the
            arm's point masses pass either way; accepted so that :meth:`Arm.from_robot_data`
            takes it for every name).
        control_rate: the controller's sampling rate [Hz]; None (default): continuous control,
            the paper's case.
    """
    arm = Arm.from_urdf(
        PAPER_URDF,
        locked_joints=locked_joints,
        tool_frame=tool_frame,
        name=name,
        inertia=inertia,
        control_rate=control_rate,
        srdf=False,
    )
    arm.robot = PAPER_ROBOT
    return arm
