"""Validation of a URDF's XML and physics, before and right after Pinocchio builds the model.

urdfdom, the parser inside Pinocchio, logs what it cannot read and carries on: ``ixx="nan"``
drops the link's inertial, ``mass="inf"`` makes the link massless, a link with two parent joints
appears twice, and the run "succeeds" with a different robot. :func:`validate_urdf` reads the file
with lxml and checks everything that reaches the dynamics; :func:`check_dynamics` checks the
model Pinocchio then builds. A failure is a :class:`~pdpso.exceptions.URDFError` of one line that
names the file, the link or joint, the element and the value.

What is accepted:

- numbers are decimal literals (``1``, ``-0.5``, ``2e-3``) and finite: ``nan``, ``inf``, ``1e400``,
  ``abc`` and empty strings are errors, and a vector has exactly 3 of them;
- the links form one tree: unique names, no link with two parent joints, no cycle, one root;
- a joint is fixed, revolute, continuous or prismatic (floating and planar joints need a floating
  base); a moving joint's axis is finite and non-zero; a ``<limit>`` has finite values, effort and
  velocity (which URDF requires) ≥ 0 and, for revolute and prismatic joints, lower ≤ upper;
  ``<dynamics>`` damping and friction are finite and ≥ 0; a ``<mimic>`` names another moving
  joint and has a finite multiplier and offset (:func:`mimic_joints` lists them; the arm locks
  them, as Pinocchio's forward dynamics do not support mimic joints);
- every ``<origin>`` (joint, inertial, visual, collision) has finite xyz and rpy, and the shapes
  of visuals and collisions have finite sizes ≥ 0 (urdfdom drops a shape it cannot read);
- an ``<inertial>`` has one ``<mass>`` ≥ 0 kg and one ``<inertia>`` with all six entries; a link
  without one is massless, which is normal for frames;
- the inertia is physically possible (:func:`inertia_problem`): a zero inertia is a point mass
  (the paper's arm) and mass 0 with zero inertia is an explicit massless frame (UR's ``tool0``);
  otherwise the mass is > 0, the matrix is positive semi-definite (a thin rod has one zero
  principal moment) and each principal moment is at most the sum of the other two (the triangle
  inequality that every mass distribution meets), both up to :data:`INERTIA_RTOL` of the trace
  for rounding in the printed values. With ``inertia="warn"`` an impossible inertia is a warning
  and the file loads as it is; with ``inertia="balance"`` it is a warning and the nearest possible
  inertia is loaded instead (:func:`balanced_inertia`); everything else stays an error;
- the mass matrix at the neutral pose, and at the arm's home pose, is positive definite: a joint
  that moves no mass (massless tip links) would give infinite accelerations, so it is named at
  load time, with the links it moves, instead; and the forward dynamics there are numerically
  sound (:func:`check_dynamics`).
"""

from __future__ import annotations

import re
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from lxml import etree

from pdpso.checks import choice
from pdpso.exceptions import ConfigError, ShapeError, URDFError

#: what :func:`validate_urdf` does with a physically impossible inertia: raise, warn and load it
#: as it is, or warn and load the nearest possible one (:func:`balanced_inertia`)
INERTIA_MODES = ("error", "warn", "balance")

#: tolerance of the inertia checks, relative to the sum of the principal moments: URDF exporters
#: print 6 significant digits or so, and a thin rod's moments (0, I, I) printed that way may miss
#: the triangle inequality by a few 1e-7 of the trace
INERTIA_RTOL = 1e-5

#: the smallest principal moment :func:`balanced_inertia` gives, relative to the largest |moment|:
#: positive, so that the balanced body is strictly positive definite
BALANCE_FLOOR = 1e-6

#: a mass-matrix eigenvalue (or diagonal entry) at most this fraction of the largest is singular;
#: the shipped arms have condition numbers up to ~2e4 at the neutral pose
SINGULAR_RTOL = 1e-10

#: the largest error of the forward dynamics at the neutral pose, relative to the accelerations;
#: the shipped arms are within 1e-12
DYNAMICS_RTOL = 1e-6

#: joint types a fixed-base arm can have, and those that move
_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
MOVING_TYPES = ("revolute", "continuous", "prismatic")

# A URDF number as urdfdom reads it; Python's float() would also take "nan", "inf" and "1_0".
_DECIMAL = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")

_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
_INERTIA_INDEX = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))

# The sizes of each URDF shape: attribute and number of values (required, finite, >= 0).
_SHAPE_SIZES = {
    "box": (("size", 3),),
    "cylinder": (("radius", 1), ("length", 1)),
    "sphere": (("radius", 1),),
}

# Children that URDF allows once; urdfdom silently takes the first of several.
_SINGLE_CHILDREN = {
    "link": ("inertial",),
    "inertial": ("origin", "mass", "inertia"),
    "joint": (
        "parent",
        "child",
        "origin",
        "axis",
        "limit",
        "dynamics",
        "mimic",
        "calibration",
        "safety_controller",
    ),
    "visual": ("origin", "geometry"),
    "collision": ("origin", "geometry"),
}


def inertia_problem(mass: float, inertia: Sequence[Sequence[float]] | np.ndarray) -> str | None:
    """Why a rigid body's mass and rotational inertia are physically impossible, or None.

    Args:
        mass: the body's mass [kg].
        inertia: its rotational inertia about its centre of mass [kg·m²], (3, 3) symmetric.

    Returns:
        None for a possible body (a zero inertia is a point mass, or with mass 0 a massless
        frame), else the reason in words, e.g. ``"principal moments (1, 1, 5) kg·m² violate the
        triangle inequality (5 > 1 + 1)"``.
    """
    mat = np.asarray(inertia, dtype=float)
    with np.errstate(over="ignore"):  # moments near 1e308 are shown as inf, not warned about
        return _inertia_problem(float(mass), mat)


def _inertia_problem(mass: float, mat: np.ndarray) -> str | None:
    if not (np.isfinite(mass) and np.all(np.isfinite(mat))):
        return f"non-finite mass {mass!r} or inertia {mat.tolist()}"
    if mass < 0:
        return f"negative mass {mass:g} kg"
    if not np.any(mat):
        return None
    if mass == 0:
        return "mass 0 kg with a non-zero inertia"
    # Every test below is homogeneous: on the matrix scaled to entries <= 1, 1e300 cannot overflow.
    peak = float(np.abs(mat).max())
    moments = np.linalg.eigvalsh((mat / peak + mat.T / peak) / 2)
    tol = INERTIA_RTOL * float(np.abs(moments).sum())
    shown = ", ".join(f"{m * peak:.6g}" for m in moments)
    for axis, value in zip(("ixx", "iyy", "izz"), np.diag(mat), strict=True):
        if value / peak < -tol:
            return f"negative moment of inertia {axis} = {value:g} kg·m²"
    if moments[0] < -tol:
        return (
            f"inertia matrix is not positive semi-definite: principal moments ({shown}) kg·m²; "
            "the products ixy, ixz, iyz are too large for the moments"
        )
    small, middle, large = moments
    if large > small + middle + tol:
        return (
            f"principal moments ({shown}) kg·m² violate the triangle inequality "
            f"({large * peak:.6g} > {small * peak:.6g} + {middle * peak:.6g}); "
            "no mass distribution has them"
        )
    return None


def balanced_inertia(inertia: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """The physically possible rotational inertia nearest to ``inertia``.

    The principal axes are kept. The principal moments are raised to at least
    :data:`BALANCE_FLOOR` times the largest moment's magnitude, and then, where the largest is
    more than the sum of the other two (the triangle inequality), moved to the nearest moments
    that meet it (the Euclidean projection: the two smaller rise and the largest falls by a third
    of the excess each, so that the largest equals the sum of the others).

    Args:
        inertia: a rotational inertia about the centre of mass [kg·m²], (3, 3), finite; its
            symmetric part is used.

    Returns:
        The balanced inertia [kg·m²], (3, 3) symmetric, positive definite, its principal moments
        meeting the triangle inequality; ``inertia`` itself (symmetrised) when it was possible.

    Raises:
        ConfigError: ``inertia`` is not a finite (3, 3) matrix.
    """
    mat = np.asarray(inertia, dtype=float)
    if mat.shape != (3, 3) or not np.all(np.isfinite(mat)):
        raise ConfigError("inertia", "a finite (3, 3) matrix [kg·m²]", inertia)
    peak = float(np.abs(mat).max())
    if peak == 0 or inertia_problem(1.0, mat) is None:
        return (mat + mat.T) / 2
    # scaled to entries <= 1 so that moments near 1e308 cannot overflow on the way
    moments, axes = np.linalg.eigh((mat / peak + mat.T / peak) / 2)
    moments = np.maximum(moments, BALANCE_FLOOR * float(np.abs(moments).max()))
    excess = moments[2] - moments[0] - moments[1]
    if excess > 0:
        moments += excess / 3 * np.array([1.0, 1.0, -1.0])
    out = axes @ np.diag(moments) @ axes.T
    return (out + out.T) / 2 * peak


def validate_urdf(path: str | Path, *, inertia: str = "error") -> etree._ElementTree:
    """Parse a URDF file and check it (the module docstring lists the rules).

    Args:
        path: the URDF file.
        inertia: ``"error"`` raises on a physically impossible inertia; ``"warn"`` issues a
            ``UserWarning`` naming the file, link and reason, and accepts it; ``"balance"``
            issues a ``UserWarning`` naming the link and its old and new principal moments, and
            replaces the inertia with :func:`balanced_inertia` (mass 0 with a non-zero inertia
            has no balanced form: it is accepted as it is, with the warning saying so).

    Returns:
        The parsed document (lxml), comments and processing instructions removed, balanced
        inertias written into their ``<inertia>`` elements.

    Raises:
        URDFError: the file is missing, is not XML ("malformed XML: ..."), or breaks a rule.
        ConfigError: ``inertia`` is not one of :data:`INERTIA_MODES`.
    """
    choice("inertia", inertia, INERTIA_MODES)
    path = Path(path)
    if not path.is_file():
        raise URDFError(path, "no such file")
    # No entities, no network: a URDF needs neither, and both let a file reach outside itself.
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, remove_comments=True, remove_pis=True
    )
    try:
        tree = etree.parse(str(path), parser)
    except etree.XMLSyntaxError as e:
        raise URDFError(path, f"malformed XML: {e}") from e
    except OSError as e:
        raise URDFError(path, f"cannot read it: {e}") from e
    _Checker(path, inertia).check(tree.getroot())
    return tree


def check_dynamics(
    model: pin.Model, source: str | Path, home: Sequence[float] | np.ndarray | None = None
) -> None:
    """Check the model's dynamics at the neutral pose q₀, and at ``home``, before anything
    simulates it.

    Two checks at each pose q: the joint-space inertia M(q) is positive definite (a moving joint
    whose subtree has no mass, or has it all on the joint axis, makes it singular and the forward
    dynamics infinite), and the forward dynamics as the simulator computes them (Pinocchio's ABA
    in the world convention, which ``abaInParallel`` uses) agree with a direct solve of
    M(q) q̈ = τ − G(q) to :data:`DYNAMICS_RTOL`. The second catches absurd magnitudes (a
    centre of mass 1e24 m away): M stays well conditioned, but ABA's world-frame sums lose every
    digit and return NaN or noise.

    Args:
        model: the Pinocchio model, as simulated (locked joints already removed).
        source: the file or arm name for the message.
        home: a second pose to check [rad or m], (nq,) (the arm's home pose); None: only q₀.

    Raises:
        URDFError: M(q) is not finite, or a joint (named, with the links it moves and whether
            they carry no inertia or have it on the joint axis) moves no inertia, or a
            combination of joints (named) does, or the forward dynamics are unsound; the
            message names the pose.
        ShapeError: ``home`` is not (nq,).
    """
    poses = [("the neutral pose", pin.neutral(model))]
    if home is not None:
        q = np.asarray(home, dtype=float)
        if q.shape != (model.nq,):
            raise ShapeError("home", f"shape ({model.nq},)", q.shape)
        if not np.array_equal(q, poses[0][1]):
            poses.append(("the home pose", q))
    # Absurd magnitudes overflow on the way; the non-finite results are reported, not warned.
    with np.errstate(all="ignore"):
        for pose, q in poses:
            _check_dynamics(model, source, q, pose)


def _check_dynamics(model: pin.Model, source: str | Path, q0: np.ndarray, pose: str) -> None:
    data = model.createData()
    m = pin.crba(model, data, q0)
    m = np.triu(m) + np.triu(m, 1).T
    if not np.all(np.isfinite(m)):
        raise URDFError(
            source,
            f"the mass matrix at {pose} is not finite; a length, mass, inertia or axis "
            "is absurdly large",
        )
    owner: list[int] = [0] * model.nv  # joint id of each velocity coordinate
    for j in range(1, model.njoints):
        joint = model.joints[j]
        for k in range(joint.nv):
            owner[joint.idx_v + k] = j
    diag = np.diag(m)
    scale = max(float(np.abs(diag).max(initial=0.0)), np.finfo(float).tiny)
    for i, value in enumerate(diag):
        if value <= SINGULAR_RTOL * scale:
            raise _moves_no_inertia(model, source, pose, i, owner[i], value)
    # scaled to entries <= 1 (the test is homogeneous), LAPACK converges even near 1e308
    moments, vectors = np.linalg.eigh(m / scale)
    moments *= scale
    if moments[0] <= SINGULAR_RTOL * moments[-1]:
        v = np.abs(vectors[:, 0])
        joints = [owner[i] for i in np.flatnonzero(v > 0.1 * v.max())]
        named = ", ".join(f"{model.names[j]!r} (link {_child_link(model, j)!r})" for j in joints)
        kind = "singular" if moments[0] >= 0 else "not positive definite"
        raise URDFError(
            source,
            f"the mass matrix at {pose} is {kind} (eigenvalues {moments[0]:.3g} to "
            f"{moments[-1]:.3g}): together, joints {named} move no inertia; check their links' "
            "inertials",
        )
    # A torque that gives unit accelerations on top of free fall: a test of every joint.
    tau = m @ np.ones(model.nv)
    try:
        fall = np.linalg.solve(m, -pin.computeGeneralizedGravity(model, data, q0))
    except np.linalg.LinAlgError:  # singular to working precision after all: unsound below
        fall = np.full(model.nv, np.nan)
    got = pin.aba(model, data, q0, np.zeros(model.nv), tau, pin.Convention.WORLD)
    error = float(np.max(np.abs(got - (1.0 + fall))))
    if not error <= DYNAMICS_RTOL * (1.0 + float(np.max(np.abs(fall)))):
        raise URDFError(
            source,
            f"the forward dynamics at {pose} are numerically unsound (ABA is off by "
            f"{error:.3g} rad/s² from M⁻¹(τ − G)); a length, mass or inertia is absurdly large "
            "or small",
        )
    # Relative to the largest entry, a one-joint arm's M[0,0] is never small. Relative to the
    # inertia its subtree could have about the joint (all of it at right angles to the axis), a
    # mass on the axis gives rounding noise (1e-33 for 1 kg at 1 m), and the accelerations of
    # any torque are then noise too.
    pin.forwardKinematics(model, data, q0)
    for i, value in enumerate(diag):
        j = owner[i]
        origin = data.oMi[j].translation
        spread = 0.0
        for k in model.subtrees[j]:
            body = model.inertias[k]
            arm = data.oMi[k].act(body.lever) - origin
            spread += body.mass * float(arm @ arm) + float(np.trace(body.inertia))
        if value <= SINGULAR_RTOL * spread:
            raise _moves_no_inertia(model, source, pose, i, j, value)


def _moves_no_inertia(
    model: pin.Model, source: str | Path, pose: str, i: int, joint: int, value: float
) -> URDFError:
    """The error of a joint whose own entry M[i, i] of the mass matrix is (nearly) 0 or < 0."""
    what = "moves no inertia" if value >= 0 else "has negative inertia"
    return URDFError(
        source,
        f"joint {model.names[joint]!r} {what} at {pose} (M[{i},{i}] = {value:.3g}): "
        f"{_moved_links(model, joint, value >= 0)}; give them an <inertial> or lock the joint",
    )


def _moved_links(model: pin.Model, joint: int, singular: bool) -> str:
    """What is wrong with the links a joint moves (its child link first), for a message."""
    subtree = set(model.subtrees[joint])
    links = [_child_link(model, joint)]
    for frame in model.frames:
        if frame.parentJoint in subtree and frame.type == pin.FrameType.BODY:
            if str(frame.name) not in links:
                links.append(str(frame.name))
    named = " and ".join(f"link {name!r}" for name in links)
    if not singular:
        return f"the links it moves, {named}, have an impossible inertia among them"
    # Pinocchio sums the links fixed to a joint into the joint's body: that sum tells apart
    # links without any inertia from links whose mass lies on the joint axis
    body = [model.inertias[k] for k in subtree]
    if all(b.mass == 0 and not np.any(b.inertia) for b in body):
        return f"the links it moves, {named}, carry no inertia"
    return f"the links it moves, {named}, have all their mass on the joint axis"


def _child_link(model: pin.Model, joint: int) -> str:
    """The link a joint moves: the first body frame attached to it (fixed children come later)."""
    for frame in model.frames:
        if frame.parentJoint == joint and frame.type == pin.FrameType.BODY:
            return str(frame.name)
    return str(model.names[joint])


class _Checker:
    """The checks of one file; ``fail`` raises the error naming it."""

    def __init__(self, path: Path, inertia: str) -> None:
        self.path = path
        self.inertia = inertia

    def fail(self, problem: str) -> None:
        raise URDFError(self.path, problem)

    def impossible(
        self, problem: str, mass: float, matrix: np.ndarray, element: etree._Element
    ) -> None:
        """A physically impossible inertia: an error, or a warning with ``inertia="warn"`` (and
        with ``inertia="balance"`` the nearest possible inertia written into ``element``)."""
        if self.inertia == "error":
            self.fail(f"{problem} (inertia='warn' or inertia='balance' loads it anyway)")
        note = "loaded as it is (inertia='warn')"
        if self.inertia == "balance":
            note = "mass 0 has no balanced form; loaded as it is (inertia='balance')"
            if mass > 0:
                new = balanced_inertia(matrix)
                for key, (row, col) in zip(_INERTIA_KEYS, _INERTIA_INDEX, strict=True):
                    element.set(key, repr(float(new[row, col])))
                before, after = (_moments(m) for m in (np.asarray(matrix), new))
                note = (
                    f"principal moments ({before}) kg·m² replaced by the nearest possible "
                    f"({after}) kg·m² (inertia='balance')"
                )
        warnings.warn(f"{self.path}: {problem}; {note}", UserWarning, stacklevel=caller_level())

    # ------------------------------------------------------------------ structure
    def check(self, root: etree._Element) -> None:
        if root.tag != "robot":
            self.fail(f"root element is <{root.tag}>, expected <robot>")
        if not root.get("name"):
            self.fail("<robot> has no name")
        links = self.named(root, "link")
        joints = self.named(root, "joint")
        if not links:
            self.fail("has no <link>")
        for element in (*links.values(), *joints.values()):
            self.single_children(element)
            for inner in element.iterchildren(*_SINGLE_CHILDREN):
                self.single_children(inner)
        self.tree(links, joints)
        for name, link in links.items():
            self.link(name, link)
        for name, joint in joints.items():
            self.joint(name, joint)
            self.mimic(name, joint, joints)
        if not any(j.get("type") in MOVING_TYPES for j in joints.values()):
            self.fail("has no revolute, continuous or prismatic joint")

    def named(self, root: etree._Element, tag: str) -> dict[str, etree._Element]:
        """The root's ``<tag>`` children by name (urdfdom reads only the root's own children;
        a ``<transmission>`` has ``<joint>`` elements of its own)."""
        found: dict[str, etree._Element] = {}
        for i, element in enumerate(root.findall(tag)):
            name = element.get("name")
            if not name:
                self.fail(f"<{tag}> number {i + 1} has no name")
            if name in found:
                self.fail(f"{tag} {name!r} is defined twice")
            found[name] = element
        return found

    def single_children(self, element: etree._Element) -> None:
        for tag in _SINGLE_CHILDREN[element.tag]:
            count = len(element.findall(tag))
            if count > 1:
                self.fail(f"{_owner(element)} has {count} <{tag}> elements; URDF allows one")

    def tree(self, links: dict[str, etree._Element], joints: dict[str, etree._Element]) -> None:
        """One tree: known links, at most one parent joint per link, no cycle, one root."""
        parent_joint: dict[str, str] = {}  # child link -> the joint that holds it
        parent_link: dict[str, str] = {}  # child link -> that joint's parent link
        for name, joint in joints.items():
            kind = joint.get("type")
            if kind in ("floating", "planar"):
                self.fail(f"joint {name!r} is {kind}; pdpso needs a fixed base")
            if kind not in _JOINT_TYPES:
                self.fail(f"joint {name!r} has type {kind!r}, expected one of {_JOINT_TYPES}")
            ends = {}
            for role in ("parent", "child"):
                element = joint.find(role)
                link = None if element is None else element.get("link")
                if not link:
                    self.fail(f"joint {name!r} has no <{role} link=...>")
                if link not in links:
                    self.fail(f"joint {name!r} names unknown {role} link {link!r}")
                ends[role] = link
            child = ends["child"]
            if child in parent_joint:
                self.fail(
                    f"link {child!r} has two parent joints, {parent_joint[child]!r} and "
                    f"{name!r}; a URDF is a tree"
                )
            parent_joint[child], parent_link[child] = name, ends["parent"]
        done: set[str] = set()
        for start in links:
            walk: list[str] = []
            link = start
            while link in parent_link and link not in done:
                if link in walk:
                    cycle = walk[walk.index(link) :]
                    named_joints = ", ".join(repr(parent_joint[lk]) for lk in cycle)
                    named_links = ", ".join(repr(lk) for lk in cycle)
                    self.fail(
                        f"joints {named_joints} form a cycle through links {named_links}; "
                        "a URDF is a tree"
                    )
                walk.append(link)
                link = parent_link[link]
            done.update(walk)
        roots = [name for name in links if name not in parent_joint]
        if len(roots) != 1:
            shown = ", ".join(repr(r) for r in roots)
            self.fail(
                f"has {len(roots)} root links ({shown}), links that no joint holds; "
                "a URDF is one tree"
            )

    # ------------------------------------------------------------------ values
    def link(self, name: str, link: etree._Element) -> None:
        owner = f"link {name!r}"
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                self.origin(f"{owner} <{tag}>", element)
                self.geometry(f"{owner} <{tag}>", element.find("geometry"))
        inertial = link.find("inertial")
        if inertial is None:
            return
        self.origin(f"{owner} <inertial>", inertial)
        mass_element, inertia_element = inertial.find("mass"), inertial.find("inertia")
        if mass_element is None or inertia_element is None:
            missing = "<mass>" if mass_element is None else "<inertia>"
            self.fail(f"{owner} has an <inertial> without {missing}")
        mass = self.number(owner, mass_element, "value")
        if mass < 0:
            self.fail(f"{owner} <mass value={mass_element.get('value')!r}>: a mass must be >= 0")
        i = {key: self.number(owner, inertia_element, key) for key in _INERTIA_KEYS}
        matrix = [
            [i["ixx"], i["ixy"], i["ixz"]],
            [i["ixy"], i["iyy"], i["iyz"]],
            [i["ixz"], i["iyz"], i["izz"]],
        ]
        problem = inertia_problem(mass, matrix)
        if problem is not None:
            self.impossible(
                f"{owner} <inertia>: {problem}", mass, np.array(matrix), inertia_element
            )

    def joint(self, name: str, joint: etree._Element) -> None:
        owner = f"joint {name!r}"
        kind = joint.get("type")
        self.origin(owner, joint)
        if kind in MOVING_TYPES:
            axis_element = joint.find("axis")
            if axis_element is not None:  # URDF's default axis is (1, 0, 0)
                axis = self.vector(owner, axis_element, "xyz", default=(1.0, 0.0, 0.0))
                if not np.any(axis):
                    self.fail(f"{owner} <axis xyz={axis_element.get('xyz')!r}>: a zero axis")
        limit = joint.find("limit")
        if limit is None and kind in ("revolute", "prismatic"):
            self.fail(f"{owner} is {kind} but has no <limit effort=... velocity=...>")
        if limit is not None:
            for key in ("effort", "velocity"):
                value = self.number(owner, limit, key)
                if value < 0:
                    self.fail(f"{owner} <limit {key}={limit.get(key)!r}>: must be >= 0")
            lower = self.number(owner, limit, "lower", 0.0)
            upper = self.number(owner, limit, "upper", 0.0)
            if kind in ("revolute", "prismatic") and lower > upper:
                self.fail(f"{owner} <limit lower={lower:g} upper={upper:g}>: lower > upper")
        dynamics = joint.find("dynamics")
        if dynamics is not None:
            for key in ("damping", "friction"):
                if self.number(owner, dynamics, key, 0.0) < 0:
                    self.fail(f"{owner} <dynamics {key}={dynamics.get(key)!r}>: must be >= 0")

    def mimic(self, name: str, joint: etree._Element, joints: dict[str, etree._Element]) -> None:
        """A ``<mimic>`` names another moving joint and has finite multiplier and offset."""
        mimic = joint.find("mimic")
        if mimic is None:
            return
        owner = f"joint {name!r}"
        leader = mimic.get("joint")
        if joint.get("type") not in MOVING_TYPES:
            self.fail(f"{owner} is {joint.get('type')} and cannot <mimic> another joint")
        if leader == name or leader not in joints or joints[leader].get("type") not in MOVING_TYPES:
            self.fail(f"{owner} <mimic joint={leader!r}>: expected another moving joint's name")
        self.number(owner, mimic, "multiplier", 1.0)
        self.number(owner, mimic, "offset", 0.0)

    def geometry(self, owner: str, geometry: etree._Element | None) -> None:
        """Shape sizes: urdfdom drops a visual or collision whose size it cannot read."""
        if geometry is None:
            return
        for shape, sizes in _SHAPE_SIZES.items():
            for element in geometry.findall(shape):
                for key, count in sizes:
                    values = self.vector(owner, element, key, count, None)
                    if np.any(values < 0):
                        self.fail(f"{owner} <{shape} {key}={element.get(key)!r}>: must be >= 0")
        for mesh in geometry.findall("mesh"):
            self.vector(owner, mesh, "scale", 3, (1.0, 1.0, 1.0))

    def origin(self, owner: str, parent: etree._Element) -> None:
        origin = parent.find("origin")
        if origin is not None:
            for key in ("xyz", "rpy"):
                self.vector(owner, origin, key)

    def number(
        self, owner: str, element: etree._Element, key: str, default: float | None = None
    ) -> float:
        """Attribute ``key`` of ``element`` as a finite float; ``default`` when it is absent
        (None: the attribute is required)."""
        fallback = None if default is None else (default,)
        return float(self.vector(owner, element, key, 1, fallback)[0])

    def vector(
        self,
        owner: str,
        element: etree._Element,
        key: str,
        count: int = 3,
        default: tuple[float, ...] | None = (0.0, 0.0, 0.0),
    ) -> np.ndarray:
        """Attribute ``key`` of ``element`` as ``count`` finite floats; ``default`` when it is
        absent (None: the attribute is required)."""
        raw = element.get(key)
        if raw is None:
            if default is None:
                self.fail(f"{owner} <{element.tag}> has no {key}=...")
            return np.array(default, dtype=float)
        tokens = raw.split()
        expected = "a finite number" if count == 1 else f"{count} finite numbers"
        # 1e400 is a decimal literal too, and infinite once read
        if len(tokens) != count or not all(_DECIMAL.fullmatch(t) for t in tokens):
            self.fail(f"{owner} <{element.tag} {key}={raw!r}>: expected {expected}")
        values = np.array([float(t) for t in tokens])
        if not np.all(np.isfinite(values)):
            self.fail(f"{owner} <{element.tag} {key}={raw!r}>: expected {expected}")
        return values


@dataclass(frozen=True)
class Mimic:
    """A URDF ``<mimic>``: ``joint`` follows ``leader`` as q = multiplier · q_leader + offset.

    Attributes:
        joint: the mimicking joint's name.
        leader: the joint it follows.
        multiplier: the factor on the leader's position (dimensionless, or m/rad between kinds).
        offset: the position when the leader is at 0 [rad or m].
    """

    joint: str
    leader: str
    multiplier: float
    offset: float

    def position(self, leader: float) -> float:
        """The mimic joint's position [rad or m] when the leader is at ``leader``."""
        return self.multiplier * leader + self.offset


def mimic_joints(tree: etree._ElementTree) -> list[Mimic]:
    """The mimic joints of a URDF that :func:`validate_urdf` accepted, in file order."""
    found = []
    for joint in tree.getroot().findall("joint"):
        mimic = joint.find("mimic")
        if mimic is not None:
            found.append(
                Mimic(
                    joint.get("name"),
                    mimic.get("joint"),
                    float(mimic.get("multiplier", "1")),
                    float(mimic.get("offset", "0")),
                )
            )
    return found


def caller_level() -> int:
    """The ``stacklevel`` that points a warning at the first caller outside pdpso."""
    package = str(Path(__file__).resolve().parents[1])
    frame, level = sys._getframe(1), 1
    while frame is not None and frame.f_code.co_filename.startswith(package):
        frame, level = frame.f_back, level + 1
    return level


def _moments(inertia: np.ndarray) -> str:
    """The principal moments of a (3, 3) inertia, ascending, for a message."""
    peak = max(float(np.abs(inertia).max()), np.finfo(float).tiny)
    moments = np.linalg.eigvalsh((inertia / peak + inertia.T / peak) / 2) * peak
    return ", ".join(f"{m:.6g}" for m in moments)


def _owner(element: etree._Element) -> str:
    """``link 'l1' <inertial>`` for an element inside a named link or joint."""
    parts = []
    while element is not None and element.tag != "robot":
        name = element.get("name")
        if element.tag in ("link", "joint") and name:
            parts.append(f"{element.tag} {name!r}")
            break
        parts.append(f"<{element.tag}>")
        element = element.getparent()
    return " ".join(reversed(parts))
