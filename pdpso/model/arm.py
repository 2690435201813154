"""The robot arm: a Pinocchio model loaded from URDF, with batched dynamics.

:class:`Arm` is the fixed-base arm that pdpso simulates and tunes, with its limits, home pose and
tool frame. Every dynamics method accepts one state ``(n,)`` or a batch ``(B, n)`` and returns the
same leading shape; batches go through a ``pinocchio.ModelPool`` with ``rneaInParallel`` /
``abaInParallel``. The steps of loading, the robot catalogue, the description, pickling and
variants of an arm are the modules beside this one.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pdpso.checks import choice, flag, pose, strict_keywords, text
from pdpso.display import arm_html
from pdpso.exceptions import UnknownNameError, URDFError
from pdpso.model.batched import _batched_call, batched_arrays
from pdpso.model.description import describe, from_description
from pdpso.model.dynamics_check import check_dynamics
from pdpso.model.inertia import INERTIA_MODES
from pdpso.model.joints import (
    JOINT_UNITS,
    JointUnits,
    _deepest_frame,
    _joint_kind,
    _position_limits,
    _unlimited_zero,
)
from pdpso.model.loading import build_geometry, build_model
from pdpso.model.locking import _locked_mapping, _reduce
from pdpso.model.pickling import arm_state, rebuild_arm
from pdpso.model.robots import (
    DEFAULT_CONTROL_RATE,
    PAPER_ROBOT,
    PAPER_URDF,
    ROBOTS,
    _control_rate,
    robot_data_share,
)
from pdpso.model.srdf import _home, _read_srdf, _srdf_path
from pdpso.model.variants import perturbed_model
from pdpso.model.xacro import Expansion

Array = np.ndarray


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
        inertia: how the URDF's impossible inertias were treated at load time, ``"warn"``,
            ``"strict"`` or ``"balance"`` (see :meth:`from_urdf`), None for a model not loaded
            from a URDF; :meth:`describe` records it, and ``fixed_base`` (whether a floating
            base was bolted at its root) too.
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
        if tool_frame is not None:  # "" is no frame, not the default one
            text("tool_frame", tool_frame, "a frame name")
        self.tool_frame = self._default_tool_frame() if tool_frame is None else tool_frame
        if not model.existFrame(self.tool_frame):
            known = [f.name for f in model.frames]
            raise UnknownNameError("frame", self.tool_frame, known)
        self._home = _home(model, srdf) if home is None else pose("home", home, model.nq)
        self.num_threads = num_threads
        self.robot: str | None = None  # the example-robot-data name, when loaded by name
        self._source_tool_frame = tool_frame  # as asked at load time (describe() records it)
        self.inertia: str | None = None  # from_urdf sets what it was asked for
        self.fixed_base = False
        self._xacro: Expansion | None = None  # from_urdf sets it for a xacro file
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
        inertia: str = "warn",
        fixed_base: bool = False,
        control_rate: float | None = DEFAULT_CONTROL_RATE,
        srdf: str | Path | bool = True,
        xacro_args: Mapping[str, Any] | None = None,
    ) -> Arm:
        """Load an arm from a URDF file (or a xacro file, expanded first).

        The file is checked before Pinocchio reads it (:func:`~pdpso.model.urdf.validate_urdf`
        lists the rules: finite numbers, one tree, a fixed base, non-zero axes, ordered limits,
        inertia defects) and the model after: its mass matrix at the neutral and home poses (and,
        with inertia defects on moving links, at poses drawn within the limits) must be positive
        definite and its forward dynamics there numerically sound.

        Continuous joints become revolute joints without position limits (one angle each, not
        Pinocchio's (cos, sin) pair). Mimic joints are locked, with a ``UserWarning`` naming
        them, at the position they take with their leader at 0 (or at its locked position):
        Pinocchio's forward dynamics (ABA) do not support mimic joints, and as free joints they
        would be independent degrees of freedom. Locking one yourself silences the warning.

        Args:
            path: the URDF file, or a xacro file (its name ends in ``.xacro``, or its root
                declares and uses ``xmlns:xacro``; see :mod:`pdpso.model.xacro`).
            package_dirs: folders for resolving ``package://`` mesh URIs (visualisation) and
                xacro's ``$(find pkg)``; default: the file's folder and its parents.
            locked_joints: joints to fix (names, fixed at 0, or a mapping name → position [rad
                or m], within the joint's limits); at least one joint must stay free.
            tool_frame: end-effector frame; default: the SRDF's ``<end_effector parent_link>``,
                else ``tool`` if it exists, else the deepest frame of the chain (most joints
                between it and the root, the later frame on a tie) whose name has none of
                :data:`GRIPPER_WORDS`.
            name: display name; default the URDF's robot name.
            inertia: an inertia no body has (mass 0 with a non-zero inertia, a negative
                moment, not positive semi-definite, triangle inequality broken) is loaded as it
                is with a :class:`~pdpso.exceptions.URDFWarning` naming the link and defect
                (``"warn"``), refused (``"strict"``), or replaced by the nearest possible inertia
                with a warning giving the old and new principal moments (``"balance"``). In every
                mode the mass matrix must be positive definite.
            fixed_base: True: a floating-base robot (one of example-robot-data's legged,
                humanoid or flying robots, or a URDF whose root joint is ``floating`` or
                ``planar``) loads as an arm bolted at its root link, with a warning; False: it
                is refused.
            control_rate: the rate the real controller samples at [Hz], finite and > 0; None:
                continuous control. Recorded as :attr:`control_rate`.
            srdf: the SRDF file giving the home pose and the default tool frame; True: the file
                named like the URDF (``arm.urdf`` → ``arm.srdf``) in a ``srdf/`` folder beside
                the URDF's folder or in the URDF's folder, if there is one; False: none.
            xacro_args: values of the xacro file's ``<xacro:arg>`` arguments, name → value;
                given, the file is expanded as xacro whatever its name.

        Raises:
            URDFError: the file (or the SRDF) is missing, malformed, a floating-base robot, has
                a non-finite or inconsistent value (the message names the link or joint and the
                value), or a joint that moves no mass (the message names the joint, the links it
                moves and the pose), or xacro fails on it.
            ConfigError: ``inertia`` is not one of ``"warn"``, ``"strict"``, ``"balance"``,
                ``control_rate`` is not a finite rate > 0 nor None, ``srdf`` is not a path or a
                bool, every joint is locked or one outside its limits, or a xacro argument is
                not one the file has.
            UnknownNameError: a locked joint or the tool frame does not exist.
        """
        path = Path(text("path", path, "a URDF file") if isinstance(path, str) else path)
        inertia = choice("inertia", inertia, INERTIA_MODES)
        fixed_base = flag("fixed_base", fixed_base)
        control_rate = _control_rate(control_rate)
        srdf_path = _srdf_path(path, srdf)
        if package_dirs is None:
            package_dirs = [str(p) for p in path.resolve().parents[:4]]
        dirs = [str(d) for d in package_dirs]
        model, xml, locked, expansion = build_model(
            path, inertia, fixed_base, locked_joints, xacro_args, dirs
        )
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
        arm.inertia, arm.fixed_base, arm._xacro = inertia, fixed_base, expansion
        return arm

    @classmethod
    @strict_keywords(
        options=("locked_joints", "tool_frame", "inertia", "fixed_base", "control_rate")
    )
    def from_robot_data(cls, name: str, **kwargs) -> Arm:
        """Load an arm by name: ``"paper"`` (the paper's 2-link arm, shipped with pdpso) or one
        shipped by example-robot-data (see :data:`ROBOTS`).

        Args:
            name: ``"paper"`` or a :data:`ROBOTS` name (``pdpso robots`` lists them).
            **kwargs: ``locked_joints``, ``tool_frame``, ``inertia``, ``fixed_base`` and
                ``control_rate``, as for :meth:`from_urdf`; by default the robot's own locked
                joints (a gripper's fingers) are fixed and its control rate is the
                :data:`ROBOTS` table's. Every one loads with ``inertia="strict"``.

        Raises:
            UnknownNameError: no robot has this name; the message lists those that do.
            UnknownOptionError: a keyword other than ``locked_joints``, ``tool_frame``,
                ``inertia``, ``fixed_base`` and ``control_rate``.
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
        frame, inertia (``"warn"``, ``"strict"`` or ``"balance"``), fixed_base, control rate
        [Hz] (None: continuous), the xacro arguments and the URDF text they expanded to (None
        for a plain URDF), nq, and the variants (:meth:`perturbed`, :meth:`with_locked`)
        applied since. Stored in results so that they can be re-run and re-animated."""
        return describe(self)

    @classmethod
    @strict_keywords
    def from_description(cls, d: Mapping, where: str = "arm") -> Arm:
        """Rebuild an arm from :meth:`describe`'s mapping (or a hand-written one).

        Keys: those :meth:`describe` writes, all but ``robot`` or ``urdf`` optional; see
        :func:`pdpso.model.description.from_description`.

        Args:
            d: the description, a mapping with the keys above.
            where: the description's name in error messages (``where.field``).

        Raises:
            ConfigError: a malformed description, or an unknown robot, joint or frame; the
                message names ``where.field``.
            URDFError: the URDF (or SRDF) file is missing or does not load (the message names
                it).
        """
        return from_description(cls, d, where)

    _repr_html_ = arm_html

    def __repr__(self) -> str:
        return f"Arm({self.name!r}, nq={self.nq}, joints={self.joint_names})"

    # ------------------------------------------------------------------ pickling
    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]:
        """Pickle as plain data, for worker processes (:mod:`pdpso.tuning.executors`): see
        :func:`~pdpso.model.pickling.arm_state` (no Pinocchio object; unpickling rebuilds the
        model from the URDF text, bit for bit).

        Raises:
            ConfigError: the arm was built from a ``pinocchio.Model``, not loaded from a URDF.
        """
        return (rebuild_arm, (type(self), arm_state(self)))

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

    def rnea_into(self, q: Array, v: Array, a: Array, out: Array) -> None:
        """Batched RNEA into ``out``: (B, n) float arrays (the simulator's hot path)."""
        _batched_call(pin.rneaInParallel, self.num_threads, self._pool, q, v, a, out)

    def aba_into(self, q: Array, v: Array, tau: Array, out: Array) -> None:
        """Batched ABA into ``out``: (B, n) float arrays (the simulator's hot path)."""
        _batched_call(pin.abaInParallel, self.num_threads, self._pool, q, v, tau, out)

    def inverse_dynamics(self, q: Array, v: Array, a: Array) -> Array:
        """Joint torques τ = M(q) a + C(q, q̇) q̇ + G(q) [N·m], shape of ``q``."""
        (q, v, a), single = batched_arrays("inverse_dynamics", self.nq, q, v, a)
        out = np.empty_like(q)
        self.rnea_into(q, v, a, out)
        return out[0] if single else out

    def forward_dynamics(self, q: Array, v: Array, tau: Array) -> Array:
        """Joint accelerations q̈ = M⁻¹(τ − C q̇ − G) [rad/s²], shape of ``q``."""
        (q, v, tau), single = batched_arrays("forward_dynamics", self.nq, q, v, tau)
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
        (q,), single = batched_arrays("mass_matrix", self.nq, q)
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
        (q,), single = batched_arrays("frame_positions", self.nq, q)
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
        model, variant = perturbed_model(
            self.model, self.tool_frame, payload, payload_offset, mass_scale
        )
        arm = copy.copy(self)
        arm.model = model
        arm._data = model.createData()
        arm.__dict__.pop("_pool", None)
        arm._variants = (*self._variants, {"perturbed": variant})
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
            ConfigError: every joint would be locked, or a position is outside its joint's
                limits.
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
        source = self.urdf_path or self.name
        return build_geometry(self._urdf_xml, kind, self.package_dirs, self._locked, source)


@strict_keywords
def paper_arm(
    *,
    locked_joints: Sequence[str] | Mapping[str, float] | None = None,
    tool_frame: str | None = None,
    name: str | None = None,
    inertia: str = "warn",
    fixed_base: bool = False,
    control_rate: float | None = None,
) -> Arm:
    """The paper's 2-link arm: m1 = m2 = 1 kg point masses at the tips, a1 = a2 = 1 m.

    The paper states no joint limits, so the arm has none: its effort, velocity and position
    limits are infinite, and it has no SRDF (its home pose is 0, its tool frame ``tool``).

    Args:
        locked_joints: joints to fix (names, fixed at 0, or a mapping name → angle [rad]).
        tool_frame: end-effector frame; default ``tool``.
        name: display name; default the URDF's robot name.
        inertia: ``"warn"``, ``"strict"`` or ``"balance"``, as for :meth:`Arm.from_urdf`.
        fixed_base: as for :meth:`Arm.from_urdf`. The arm is fixed and its point masses pass
            in every mode; both are accepted so that :meth:`Arm.from_robot_data` takes them.
        control_rate: the controller's sampling rate [Hz]; None (default): continuous control,
            the paper's case.
    """
    arm = Arm.from_urdf(
        PAPER_URDF,
        locked_joints=locked_joints,
        tool_frame=tool_frame,
        name=name,
        inertia=inertia,
        fixed_base=fixed_base,
        control_rate=control_rate,
        srdf=False,
    )
    arm.robot = PAPER_ROBOT
    return arm
