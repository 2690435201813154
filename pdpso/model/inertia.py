"""Physically possible rigid-body inertias: which are not, and the nearest one that is.

A URDF exporter can print an inertia no mass distribution has (a negative moment, a matrix that
is not positive semi-definite, principal moments that break the triangle inequality); urdfdom
loads it and the simulation runs a different robot. :func:`inertia_problem` says why one is
impossible, :func:`balanced_inertia` gives the nearest possible one, and :data:`INERTIA_MODES`
are what :meth:`pdpso.model.Arm.from_urdf` can do about it. Such a defect is common in vendor
URDFs and harmless to the dynamics as long as the mass matrix stays positive definite, which
:mod:`pdpso.model.dynamics_check` checks; so by default it loads, with a warning.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pdpso.exceptions import ConfigError

#: what :func:`~pdpso.model.urdf.validate_urdf` does with a physically impossible inertia: warn
#: and load it as it is (the default), refuse it, or warn and load the nearest possible one
#: (:func:`balanced_inertia`)
INERTIA_MODES = ("warn", "strict", "balance")

#: tolerance of the inertia checks, relative to the sum of the principal moments: URDF exporters
#: print 6 significant digits or so, and a thin rod's moments (0, I, I) printed that way may miss
#: the triangle inequality by a few 1e-7 of the trace
INERTIA_RTOL = 1e-5

#: the smallest principal moment :func:`balanced_inertia` gives, relative to the largest |moment|:
#: positive, so that the balanced body is strictly positive definite
BALANCE_FLOOR = 1e-6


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
    # a moment within rounding of 0 (anymal's -5.8e-22 beside 3e-6) is shown, and judged, as 0
    moments = np.where(np.abs(moments) <= tol, 0.0, moments)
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


def _moments(inertia: np.ndarray) -> str:
    """The principal moments of a (3, 3) inertia, ascending, for a message."""
    peak = max(float(np.abs(inertia).max()), np.finfo(float).tiny)
    moments = np.linalg.eigvalsh((inertia / peak + inertia.T / peak) / 2) * peak
    return ", ".join(f"{m:.6g}" for m in moments)
