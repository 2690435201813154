"""Reading a URDF: its XML checked before Pinocchio builds a model from it.

urdfdom, the parser inside Pinocchio, logs what it cannot read and carries on: ``ixx="nan"``
drops the link's inertial, ``mass="inf"`` makes the link massless, a link with two parent joints
appears twice, and the run "succeeds" with a different robot. :func:`validate_urdf` reads the file
with lxml and checks everything that reaches the dynamics (its docstring lists the rules; the
inertias are checked by :mod:`pdpso.model.inertia`, the model built from the file by
:mod:`pdpso.model.dynamics_check`). A failure is a :class:`~pdpso.exceptions.URDFError` of one
line that names the file, the link or joint, the element and the value; what loads but not as
written (an inertia defect, a floating base bolted in place) is a
:class:`~pdpso.exceptions.URDFWarning`. :func:`mimic_joints` lists the ``<mimic>`` joints, which
the arm locks.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lxml import etree

from pdpso.checks import caller_level, choice
from pdpso.exceptions import URDFError, URDFWarning
from pdpso.model.floating import BASE_TYPES, check_base, known_floating
from pdpso.model.inertia import INERTIA_MODES, _moments, balanced_inertia, inertia_problem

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


def validate_urdf(
    path: str | Path,
    *,
    inertia: str = "warn",
    fixed_base: bool = False,
    text: str | None = None,
) -> etree._ElementTree:
    """Parse a URDF file and check everything in it that reaches the dynamics.

    The rules:

    - numbers are decimal literals (``1``, ``-0.5``, ``2e-3``) and finite: ``nan``, ``inf``,
      ``1e400``, ``abc`` and empty strings are errors, and a vector has exactly 3 of them;
    - the links form one tree: unique names, no link with two parent joints, no cycle, one root;
    - the base is fixed (:mod:`~pdpso.model.floating`): the file is not one of
      example-robot-data's floating-base robots and its root joint is not ``floating`` or
      ``planar`` — unless ``fixed_base=True``, which bolts such a base in place, with a warning;
    - a joint is fixed, revolute, continuous or prismatic; a moving joint's axis is finite and
      non-zero; a ``<limit>`` has finite
      values, effort and velocity (which URDF requires) ≥ 0 and, for revolute and prismatic
      joints, lower ≤ upper; ``<dynamics>`` damping and friction are finite and ≥ 0; a
      ``<mimic>`` names another moving joint and has a finite multiplier and offset
      (:func:`mimic_joints` lists them; the arm locks them, as Pinocchio's forward dynamics do
      not support mimic joints); a ``<mimic>`` on a fixed joint means nothing and is dropped,
      with a warning;
    - every ``<origin>`` (joint, inertial, visual, collision) has finite xyz and rpy, and the
      shapes of visuals and collisions have finite sizes ≥ 0 (urdfdom drops a shape it cannot
      read);
    - an ``<inertial>`` has one ``<mass>`` ≥ 0 kg and one ``<inertia>`` with all six entries; a
      link without one is massless, which is normal for frames;
    - an inertia that no body has is a defect (:func:`~pdpso.model.inertia.inertia_problem`:
      mass 0 with a non-zero inertia, a negative moment, a matrix that is not positive
      semi-definite, moments that break the triangle inequality, each up to
      :data:`~pdpso.model.inertia.INERTIA_RTOL` of the trace for rounding in the printed
      values; a zero inertia is a point mass, and mass 0 with zero inertia a massless frame).
      Vendor URDFs have them (KUKA's base link, Panda's ``panda_link8``, xArm6's links 2 and 3)
      and other simulators load them: by default (``inertia="warn"``) each is one
      :class:`~pdpso.exceptions.URDFWarning` naming the link, the defect and whether the link
      ever moves (a link fixed to the root never enters the dynamics), and the file loads as it
      is; ``inertia="strict"`` refuses it; ``inertia="balance"`` loads the nearest possible
      inertia (:func:`~pdpso.model.inertia.balanced_inertia`) instead. What makes the dynamics
      impossible — a non-finite number, a negative mass, and (checked on the model,
      :mod:`~pdpso.model.dynamics_check`) a mass matrix that is not positive definite — is an
      error in every mode.

    The model Pinocchio then builds is checked by
    :func:`~pdpso.model.dynamics_check.check_dynamics`.

    Args:
        path: the URDF file.
        inertia: what an inertia defect does (:data:`~pdpso.model.inertia.INERTIA_MODES`):
            ``"warn"`` (default) loads it as it is, with a warning naming the file, link and
            defect; ``"strict"`` raises; ``"balance"`` warns naming the link and its old and new
            principal moments, and replaces the inertia with :func:`balanced_inertia` (mass 0
            with a non-zero inertia has no balanced form: it is loaded as it is, the warning
            saying so).
        fixed_base: True: a floating-base description loads bolted at its root link (a root
            ``floating`` or ``planar`` joint becomes fixed), with a warning; False (default):
            it is refused.
        text: the file's XML when it was read already (a xacro file's expansion,
            :func:`~pdpso.model.xacro.expand_xacro`); None: read from ``path``.

    Returns:
        The parsed document (lxml), comments and processing instructions removed, balanced
        inertias written into their ``<inertia>`` elements, a bolted base's joint made fixed,
        ``<mimic>`` elements of fixed joints dropped.

    Raises:
        URDFError: the file is missing, is not XML ("malformed XML: ..."), breaks a rule, or
            describes a floating-base robot (without ``fixed_base``).
        ConfigError: ``inertia`` is not one of :data:`INERTIA_MODES`.
    """
    return read_urdf(path, inertia, fixed_base, text)[0]


def read_urdf(
    path: str | Path, inertia: str, fixed_base: bool, text: str | None = None
) -> tuple[etree._ElementTree, list[str]]:
    """:func:`validate_urdf`, and the links with an inertia defect that move (whose defects the
    mass matrix must be checked for)."""
    choice("inertia", inertia, INERTIA_MODES)
    path = Path(path)
    if text is None and not path.is_file():
        raise URDFError(path, "no such file")
    # No entities, no network: a URDF needs neither, and both let a file reach outside itself.
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, remove_comments=True, remove_pis=True
    )
    try:
        if text is None:
            tree = etree.parse(str(path), parser)
        else:
            tree = etree.ElementTree(etree.fromstring(text.encode(), parser))
    except etree.XMLSyntaxError as e:
        raise URDFError(path, f"malformed XML: {e}") from e
    except OSError as e:
        raise URDFError(path, f"cannot read it: {e}") from e
    checker = _Checker(path, inertia, fixed_base)
    checker.check(tree.getroot())
    return tree, checker.moving_defects


class _Checker:
    """The checks of one file; ``fail`` raises the error naming it."""

    def __init__(self, path: Path, inertia: str, fixed_base: bool) -> None:
        self.path = path
        self.inertia = inertia
        self.fixed_base = fixed_base
        self.root = ""  # the root link, once tree() found it
        self.still: set[str] = set()  # the links that never move: the root and those fixed to it
        self.moving_defects: list[str] = []  # links that move and have an inertia defect
        self.fixed_mimics: list[str] = []  # fixed joints whose <mimic> was dropped

    def fail(self, problem: str) -> None:
        raise URDFError(self.path, problem)

    def warn(self, problem: str) -> None:
        warnings.warn(f"{self.path}: {problem}", URDFWarning, stacklevel=caller_level())

    def defect(
        self, link: str, problem: str, mass: float, matrix: np.ndarray, element: etree._Element
    ) -> None:
        """An inertia no body has: an error with ``inertia="strict"``, else one warning (and with
        ``inertia="balance"`` the nearest possible inertia written into ``element``)."""
        problem = f"link {link!r} <inertia>: {problem}"
        still = link in self.still
        if still:
            where = (
                "the link never moves (it is the root link)"
                if link == self.root
                else f"the link never moves (it is fixed to the root link {self.root!r})"
            )
            effect = f"{where}, so its inertia does not enter the dynamics"
        else:
            self.moving_defects.append(link)
            effect = (
                "the link moves, and the arm's mass matrix is checked to stay positive definite"
            )
        if self.inertia == "strict":
            since = " as the link never moves" if still else ""
            self.fail(
                f"{problem}; inertia='strict' refuses it (the default, inertia='warn', loads it "
                f"with a warning{since}; inertia='balance' loads the nearest possible inertia)"
            )
        note = (
            f"loaded as it is: {effect} (inertia='strict' refuses it, inertia='balance' loads "
            "the nearest possible inertia)"
        )
        if self.inertia == "balance":
            note = f"mass 0 has no balanced form; loaded as it is: {effect} (inertia='balance')"
            if mass > 0:
                new = balanced_inertia(matrix)
                for key, (row, col) in zip(_INERTIA_KEYS, _INERTIA_INDEX, strict=True):
                    element.set(key, repr(float(new[row, col])))
                before, after = (_moments(m) for m in (np.asarray(matrix), new))
                note = (
                    f"principal moments ({before}) kg·m² replaced by the nearest possible "
                    f"({after}) kg·m² (inertia='balance')"
                )
        self.warn(f"{problem}; {note}")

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
        if self.fixed_mimics:
            named = ", ".join(repr(j) for j in self.fixed_mimics)
            self.warn(
                f"fixed joints {named} have a <mimic>, which means nothing on a fixed joint; "
                "ignored"
            )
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
            if kind not in (*_JOINT_TYPES, *BASE_TYPES):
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
        self.root = roots[0]
        self.base(joints, parent_link)
        children: dict[str, list[str]] = {}
        for child, parent in parent_link.items():
            if joints[parent_joint[child]].get("type") == "fixed":
                children.setdefault(parent, []).append(child)
        stack = [self.root]
        while stack:
            link = stack.pop()
            self.still.add(link)
            stack.extend(children.get(link, ()))

    def base(self, joints: dict[str, etree._Element], parent_link: dict[str, str]) -> None:
        """A floating base (:mod:`~pdpso.model.floating`) is refused, or with ``fixed_base``
        bolted: its root joint made fixed, with a warning."""
        reason, base = known_floating(self.path), self.root
        marked = None
        for name, joint in joints.items():
            kind = joint.get("type")
            if kind not in BASE_TYPES:
                continue
            child = joint.find("child").get("link")
            if parent_link[child] != self.root:
                self.fail(
                    f"joint {name!r} is {kind} inside the chain (its parent link "
                    f"{parent_link[child]!r} is not the root link {self.root!r}); pdpso arms "
                    f"have {', '.join(_JOINT_TYPES)} joints"
                )
            if marked is not None:
                self.fail(f"joints {marked!r} and {name!r} are both {kind}: a robot has one base")
            marked, reason, base = name, f"its root joint {name!r} is {kind}", child
            joint.set("type", "fixed")
        note = check_base(self.path, reason, base, self.fixed_base)
        if note is not None:
            warnings.warn(note, URDFWarning, stacklevel=caller_level())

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
            self.defect(name, problem, mass, np.array(matrix), inertia_element)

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
        if joint.get("type") == "fixed":  # talos's grippers have some
            joint.remove(mimic)
            self.fixed_mimics.append(name)
            return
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
