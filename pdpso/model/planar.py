"""Builder for planar serial arms with point masses at the link tips (the paper's arm and kin).

The arm moves in the world's x–z plane so that Pinocchio's default gravity (0, 0, −9.81) acts in
its plane: a fixed ``base`` joint turns the arm frame by +90° about x, every revolute joint turns
about its local z axis, and the joint angles are measured from the horizontal. With point masses
``m_i`` at distance ``a_i`` along each link, the model's M, C q̇ and G are the textbook closed forms
(the paper's equations (3)–(5) for two links).
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError

if TYPE_CHECKING:
    import yourdfpy

_LINK_RGBA = (0.55, 0.60, 0.68, 1.0)
_MASS_RGBA = (0.85, 0.35, 0.15, 1.0)
_BASE_RGBA = (0.25, 0.25, 0.28, 1.0)


def _origin(xyz: Sequence[float] = (0.0, 0.0, 0.0), rpy: Sequence[float] = (0.0, 0.0, 0.0)):
    """Homogeneous transform from a URDF-style (xyz, rpy) pair."""
    roll, pitch, yaw = rpy
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    rot = np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = xyz
    return out


def _positive_vector(name: str, value: Sequence[float] | float, n: int | None) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or (n is not None and arr.size not in (1, n)):
        raise ConfigError(name, f"a scalar or {n} values", value)
    if n is not None and arr.size == 1:
        arr = np.full(n, arr[0])
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ConfigError(name, "finite positive values", value)
    return arr


@strict_keywords
def planar_arm(
    masses: Sequence[float],
    lengths: Sequence[float],
    *,
    name: str = "planar_arm",
    effort_limit: float | Sequence[float] | None = None,
    velocity_limit: float | Sequence[float] | None = None,
    position_limit: float | None = None,
    link_radius: float = 0.03,
    mass_radius: float = 0.07,
) -> yourdfpy.URDF:
    """Build the URDF of a planar serial arm with point masses at the link tips.

    Args:
        masses: point mass at the tip of each link [kg], shape (n,).
        lengths: length of each link [m], shape (n,).
        name: robot name written into the URDF.
        effort_limit: joint torque limit [N·m], > 0, scalar or (n,); written as
            ``<limit effort>``. None (default): no limit, written as ``effort="0"``, which
            :class:`~pdpso.Arm` reads as unlimited.
        velocity_limit: joint speed limit [rad/s], > 0, scalar or (n,); None (default): no
            limit, written as ``velocity="0"``.
        position_limit: joint angle limit [rad], > 0; joints span [−limit, +limit]. None
            (default): no ``lower`` and ``upper`` (URDF's default, 0 for both), which
            :class:`~pdpso.Arm` reads as unbounded. The joints stay revolute rather than
            continuous so that plain Pinocchio also gives one angle per joint (nq = nv).
        link_radius: radius of the cylinders drawn for the links [m] (visual only).
        mass_radius: radius of the spheres drawn for the masses [m] (visual only).

    Returns:
        The arm as a ``yourdfpy.URDF``; ``write_xml_file(path)`` saves it. Links are
        ``base_link``, ``link1`` … ``linkN`` and ``tool`` (a frame at the last tip); joints are
        ``joint1`` … ``jointN``. Inertias are exactly zero: the masses are points. The paper's
        arm (:data:`PAPER_MASSES`, :data:`PAPER_LENGTHS`) is built with the default limits:
        the paper states none.
    """
    m = _positive_vector("masses", masses, None)
    a = _positive_vector("lengths", lengths, m.size)
    if a.size != m.size:
        raise ConfigError("lengths", f"{m.size} values (one per mass)", lengths)
    n = m.size
    # 0 is URDF's "no limit" for effort and velocity; a missing lower/upper is 0 for both
    effort = (
        np.zeros(n) if effort_limit is None else _positive_vector("effort_limit", effort_limit, n)
    )
    speed = (
        np.zeros(n)
        if velocity_limit is None
        else _positive_vector("velocity_limit", velocity_limit, n)
    )
    span = (
        None
        if position_limit is None
        else float(_positive_vector("position_limit", position_limit, 1)[0])
    )

    import yourdfpy  # it loads trimesh and networkx: only when an arm is built

    link_mat = yourdfpy.Material(name="link", color=yourdfpy.Color(rgba=np.array(_LINK_RGBA)))
    mass_mat = yourdfpy.Material(name="mass", color=yourdfpy.Color(rgba=np.array(_MASS_RGBA)))
    base_mat = yourdfpy.Material(name="base", color=yourdfpy.Color(rgba=np.array(_BASE_RGBA)))

    links = [
        yourdfpy.Link(name="world"),
        yourdfpy.Link(
            name="base_link",
            visuals=[
                yourdfpy.Visual(
                    name="base",
                    origin=_origin(),
                    geometry=yourdfpy.Geometry(box=yourdfpy.Box(size=np.array([0.2, 0.2, 0.1]))),
                    material=base_mat,
                )
            ],
        ),
    ]
    # The arm plane is the base frame's x–y plane; turning it +90° about x puts it in world x–z.
    joints = [
        yourdfpy.Joint(
            name="base",
            type="fixed",
            parent="world",
            child="base_link",
            origin=_origin(rpy=(np.pi / 2, 0.0, 0.0)),
        )
    ]
    parent = "base_link"
    offset = 0.0
    for i in range(n):
        link = f"link{i + 1}"
        cylinder = yourdfpy.Geometry(
            cylinder=yourdfpy.Cylinder(radius=link_radius, length=float(a[i]))
        )
        sphere = yourdfpy.Geometry(sphere=yourdfpy.Sphere(radius=mass_radius))
        links.append(
            yourdfpy.Link(
                name=link,
                inertial=yourdfpy.Inertial(
                    origin=_origin(xyz=(a[i], 0.0, 0.0)), mass=float(m[i]), inertia=np.zeros((3, 3))
                ),
                visuals=[
                    yourdfpy.Visual(
                        name=f"{link}_rod",
                        origin=_origin(xyz=(a[i] / 2, 0.0, 0.0), rpy=(0.0, np.pi / 2, 0.0)),
                        geometry=cylinder,
                        material=link_mat,
                    ),
                    yourdfpy.Visual(
                        name=f"{link}_mass",
                        origin=_origin(xyz=(a[i], 0.0, 0.0)),
                        geometry=sphere,
                        material=mass_mat,
                    ),
                ],
                collisions=[
                    yourdfpy.Collision(
                        name=f"{link}_rod",
                        origin=_origin(xyz=(a[i] / 2, 0.0, 0.0), rpy=(0.0, np.pi / 2, 0.0)),
                        geometry=cylinder,
                    )
                ],
            )
        )
        joints.append(
            yourdfpy.Joint(
                name=f"joint{i + 1}",
                type="revolute",
                parent=parent,
                child=link,
                origin=_origin(xyz=(offset, 0.0, 0.0)),
                axis=np.array([0.0, 0.0, 1.0]),
                limit=yourdfpy.Limit(
                    effort=float(effort[i]),
                    velocity=float(speed[i]),
                    lower=None if span is None else -span,
                    upper=span,
                ),
            )
        )
        parent, offset = link, float(a[i])
    links.append(yourdfpy.Link(name="tool"))
    joints.append(
        yourdfpy.Joint(
            name="tool_joint",
            type="fixed",
            parent=parent,
            child="tool",
            origin=_origin(xyz=(offset, 0.0, 0.0)),
        )
    )
    robot = yourdfpy.Robot(
        name=name, links=links, joints=joints, materials=[link_mat, mass_mat, base_mat]
    )
    return yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)


#: the keyword-only options of :func:`planar_arm`, which :func:`write_planar_arm` passes on
PLANAR_OPTIONS = tuple(
    name for name, p in inspect.signature(planar_arm).parameters.items() if p.kind is p.KEYWORD_ONLY
)


@strict_keywords(options=PLANAR_OPTIONS)
def write_planar_arm(path: str | Path, masses: Sequence[float], lengths: Sequence[float], **kw):
    """Build a planar arm with :func:`planar_arm` and write it to ``path``; returns the path.

    Args:
        path: the URDF file to write.
        masses: point mass at the tip of each link [kg], shape (n,).
        lengths: length of each link [m], shape (n,).
        **kw: the keyword options of :func:`planar_arm` (``name``, ``effort_limit``, ...).
    """
    path = Path(path)
    planar_arm(masses, lengths, **kw).write_xml_file(str(path))
    return path


#: the paper's point masses m1 = m2 = 1 kg
PAPER_MASSES = (1.0, 1.0)
#: the paper's link lengths a1 = a2 = 1 m
PAPER_LENGTHS = (1.0, 1.0)


if __name__ == "__main__":  # regenerate the committed paper arm: python -m pdpso.model.planar
    # urdf/two_link_arm.urdf is a link to this file; no limits: the paper states none
    target = Path(__file__).resolve().parents[1] / "data" / "two_link_arm.urdf"
    write_planar_arm(target, PAPER_MASSES, PAPER_LENGTHS, name="two_link_arm")
    print(f"wrote {target}")
