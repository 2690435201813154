"""The checks of a model's dynamics right after Pinocchio builds it, before anything simulates it.

A joint that moves no inertia makes the mass matrix singular and the forward dynamics infinite;
absurd magnitudes (a centre of mass 1e24 m away) keep M well conditioned but make ABA's
world-frame sums lose every digit. :func:`check_dynamics` names the joint, the links it moves
and the pose, at load time, instead of a simulation that returns NaN.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from pdpso.exceptions import ShapeError, URDFError

#: a mass-matrix eigenvalue (or diagonal entry) at most this fraction of the largest is singular;
#: the shipped arms have condition numbers up to ~2e4 at the neutral pose
SINGULAR_RTOL = 1e-10

#: the largest error of the forward dynamics at the neutral pose, relative to the accelerations;
#: the shipped arms are within 1e-12
DYNAMICS_RTOL = 1e-6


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
    pin.forwardKinematics(model, data, q0)
    for i, value in enumerate(diag):
        if value <= SINGULAR_RTOL * scale:
            # a joint that moves inertia of its own, lost beside another's huge entry: the
            # fault is the link that makes that entry huge, not the joint
            if value > SINGULAR_RTOL * _spread(model, data, owner[i], model.subtrees[owner[i]]):
                raise _outweighed(model, data, source, pose, owner, diag, i)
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
    for i, value in enumerate(diag):
        if value <= SINGULAR_RTOL * _spread(model, data, owner[i], model.subtrees[owner[i]]):
            raise _moves_no_inertia(model, source, pose, i, owner[i], value)


def _spread(model: pin.Model, data: pin.Data, joint: int, bodies: Sequence[int]) -> float:
    """The inertia the bodies (joint ids) could have about joint ``joint`` (all of it at right
    angles to the axis) [kg·m²], at the pose of ``data``'s kinematics."""
    origin = data.oMi[joint].translation
    spread = 0.0
    for k in bodies:
        inertia = model.inertias[k]
        arm = data.oMi[k].act(inertia.lever) - origin
        spread += inertia.mass * float(arm @ arm) + float(np.trace(inertia.inertia))
    return spread


def _outweighed(
    model: pin.Model,
    data: pin.Data,
    source: str | Path,
    pose: str,
    owner: list[int],
    diag: np.ndarray,
    i: int,
) -> URDFError:
    """The error of a joint whose entry M[i, i] is lost beside the largest entry: it names the
    link that holds most of the largest entry's inertia."""
    top = int(np.argmax(diag))
    j = owner[top]
    alone = {k: _spread(model, data, j, [k]) for k in model.subtrees[j]}
    heavy = max(alone, key=lambda k: alone[k])
    named = " and ".join(f"link {name!r}" for name in _links_of(model, heavy))
    return URDFError(
        source,
        f"{named} (mass {model.inertias[heavy].mass:.3g} kg) outweighs the rest of the arm: at "
        f"{pose} joint {model.names[owner[i]]!r} moves {diag[i]:.3g} kg·m² (M[{i},{i}]) beside "
        f"the {diag[top]:.3g} of joint {model.names[j]!r}, a ratio below {SINGULAR_RTOL:g} that "
        f"rounding loses; check the <inertial> of {named}",
    )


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
    links = [name for k in model.subtrees[joint] for name in _links_of(model, k)]
    named = " and ".join(f"link {name!r}" for name in dict.fromkeys(links))
    if not singular:
        return f"the links it moves, {named}, have an impossible inertia among them"
    # Pinocchio sums the links fixed to a joint into the joint's body: that sum tells apart
    # links without any inertia from links whose mass lies on the joint axis
    body = [model.inertias[k] for k in model.subtrees[joint]]
    if all(b.mass == 0 and not np.any(b.inertia) for b in body):
        return f"the links it moves, {named}, carry no inertia"
    return f"the links it moves, {named}, have all their mass on the joint axis"


def _links_of(model: pin.Model, joint: int) -> list[str]:
    """The links fixed to a joint (whose inertias Pinocchio sums into its body), its child link
    first."""
    links = [_child_link(model, joint)]
    for frame in model.frames:
        if frame.parentJoint == joint and frame.type == pin.FrameType.BODY:
            if str(frame.name) not in links:
                links.append(str(frame.name))
    return links


def _child_link(model: pin.Model, joint: int) -> str:
    """The link a joint moves: the first body frame attached to it (fixed children come later)."""
    for frame in model.frames:
        if frame.parentJoint == joint and frame.type == pin.FrameType.BODY:
            return str(frame.name)
    return str(model.names[joint])
