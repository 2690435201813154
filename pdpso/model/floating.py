"""Floating-base robots: which descriptions are, and bolting one at its root.

pdpso tunes fixed-base arms. A legged robot's, a humanoid's or a drone's URDF usually has no joint
to the world: its root link is a base that moves freely, which example-robot-data loads with a
free-flyer root joint. Read as a fixed-base arm it is another machine (solo12 hanging from its
trunk, its tool frame a foot), so a description is refused when it is known to be floating: one
of example-robot-data's floating robots (:data:`~pdpso.model.robots.FLOATING_URDFS`, from its
own loaders) or a URDF whose root joint is marked ``floating`` or ``planar``. A URDF without a
joint to ``world`` is not evidence either way (most arm URDFs have none), so it loads as an arm.
``fixed_base=True`` loads a floating one bolted at its root, with a warning that says so.
"""

from __future__ import annotations

from pathlib import Path

from pdpso.exceptions import URDFError
from pdpso.model.robots import FLOATING_URDFS

#: joint types that give a URDF's root link a floating base
BASE_TYPES = ("floating", "planar")


def known_floating(path: Path) -> str | None:
    """Why ``path`` is one of example-robot-data's floating-base robots, or None.

    Args:
        path: a URDF file; recognised by its place below ``example-robot-data/robots``.
    """
    parts = Path(path).resolve().parts
    if "example-robot-data" not in parts:
        return None
    below = parts[len(parts) - parts[::-1].index("example-robot-data") :]
    if below[:1] != ("robots",) or "/".join(below[1:]) not in FLOATING_URDFS:
        return None
    return "example-robot-data loads it with a free-flyer root joint"


def check_base(path: Path, reason: str | None, base: str, fixed_base: bool) -> str | None:
    """Refuse a floating-base description, or with ``fixed_base`` say how it is loaded.

    Args:
        path: the URDF file, for the message.
        reason: why the description is floating (None: it is not, and nothing happens).
        base: the link that becomes the fixed base.
        fixed_base: True: load it bolted at ``base``; False: refuse it.

    Returns:
        None for a fixed-base description; else the text of the warning that the description
        is loaded bolted at ``base`` (the caller warns with it, as a
        :class:`~pdpso.exceptions.URDFWarning`).

    Raises:
        URDFError: ``reason`` is given and ``fixed_base`` is False.
    """
    if reason is None:
        return None
    if not fixed_base:
        raise URDFError(
            path,
            f"{reason}: a floating-base robot, and pdpso tunes fixed-base arms; "
            f"fixed_base=True (--fixed-base, [arm] fixed_base = true) loads it as an arm bolted "
            f"at its root link {base!r}, with a warning",
        )
    return (
        f"{path}: {reason}; loaded with fixed_base=True as an arm bolted at its root link "
        f"{base!r}: that link cannot move, so these are the dynamics of its limbs with the base "
        "held in place, not those of the free robot"
    )
