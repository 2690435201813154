"""The draws and the checked values of :class:`~pdpso.tuning.scenarios.Scenarios`: points of the
unit cube, ranges, and the parameters of an explicit point.

``"sobol"`` draws the next power of 2 of scrambled Sobol' points and keeps the first n: a
prefix of the sequence is still low-discrepancy, while ``Sobol.random(n)`` would warn that n
breaks its balance (the full balance holds when n is a power of 2).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pdpso.checks import integer, real
from pdpso.exceptions import ConfigError, ShapeError

Array = np.ndarray

#: the first word of the encoder-noise seeds' stream (apart from the unit cube's)
NOISE_STREAM = 0x6E6F6973
#: the keys of a point's ``disturbance``
DISTURBANCE_KEYS = ("amplitude", "frequency", "phase")


def _noise_seeds(seed: int | np.random.Generator | None, n: int) -> Array:
    """One encoder-noise seed per scenario, from a stream of ``seed`` apart from the unit cube's
    (a Generator seed is drawn from after the cube)."""
    rng = (
        seed
        if isinstance(seed, np.random.Generator)
        else np.random.default_rng([NOISE_STREAM, seed or 0])
    )
    return rng.integers(0, 2**31 - 1, n)


def _noise(name: str, value: Any) -> dict[str, Any]:
    """A point's ``encoder_noise``: ``{"std": [rad or m] >= 0, "seed": int >= 0}``."""
    if not isinstance(value, Mapping) or set(value) != {"std", "seed"}:
        raise ConfigError(name, "a mapping {std, seed}", value)
    std = _at_least(f"{name}.std", value["std"], 0.0, "[rad or m]")
    return {"std": std, "seed": integer(f"{name}.seed", value["seed"], 0)}


def _unit_cube(sampler: str, d: int, n: int, seed: int | np.random.Generator | None) -> Array:
    """n points of the unit cube [0, 1)^d, (n, d)."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if d == 0:
        return np.empty((n, 0))
    from scipy.stats import qmc  # scipy.stats loads when scenarios are drawn

    if sampler == "lhs":
        return qmc.LatinHypercube(d, seed=rng).random(n)
    if sampler == "sobol":
        # a prefix of the next power of 2: Sobol.random(n) warns about the broken balance
        return qmc.Sobol(d, scramble=True, seed=rng).random_base2(math.ceil(math.log2(n)))[:n]
    return rng.random((n, d))


def _at_least(name: str, value: Any, low: float, unit: str, strict: bool = False) -> float:
    """A finite number >= ``low`` (> with ``strict``)."""
    sign = ">" if strict else ">="
    expected = f"a finite number {sign} {low:g}" + (f" {unit}" if unit else "")
    x = real(name, value, expected)
    if x < low or (strict and x == low):
        raise ConfigError(name, expected, value)
    return x


def _range(
    name: str, value: Any, low: float, unit: str, *, strict: bool = False, integral: bool = False
) -> tuple[Any, Any] | None:
    """None, or (lo, hi) with ``low`` <= lo <= hi (``low`` < lo with ``strict``), both finite
    (both integers with ``integral``, returned as ints)."""
    if value is None:
        return None
    sign = "<" if strict else "<="
    kind = "integers" if integral else "finite numbers"
    expected = f"a range (lo, hi) of {kind}, {low:g} {sign} lo <= hi" + (f" {unit}" if unit else "")
    if isinstance(value, str | Mapping) or not isinstance(value, Sequence | np.ndarray):
        raise ConfigError(name, expected, value)
    if len(value) != 2:
        raise ConfigError(name, expected, value)
    lo, hi = (real(name, x, expected) for x in value)
    if lo > hi or lo < low or (strict and lo == low):
        raise ConfigError(name, expected, value)
    if integral and not (lo.is_integer() and hi.is_integer()):
        raise ConfigError(name, expected, value)
    return (int(lo), int(hi)) if integral else (lo, hi)


def _values(name: str, value: Any, size: int, unit: str) -> list[float]:
    """``size`` finite numbers as a list."""
    expected = f"{size} finite numbers {unit}"
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ConfigError(name, expected, value) from e
    if arr.shape != (size,):
        raise ShapeError(name, expected, arr.shape)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(name, expected, value)
    return arr.tolist()


def _disturbance(name: str, value: Any, n: int) -> dict[str, Any]:
    """A point's ``{"amplitude", "frequency"[, "phase"]}`` with the phase one per joint."""
    if not isinstance(value, Mapping):
        raise ConfigError(name, f"a mapping with keys {list(DISTURBANCE_KEYS)}", value)
    for key in value:
        if key not in DISTURBANCE_KEYS:
            raise ConfigError(f"{name}.{key}", f"a key among {list(DISTURBANCE_KEYS)}", key)
    for key in ("amplitude", "frequency"):
        if key not in value:
            raise ConfigError(f"{name}.{key}", "a number >= 0 (it is required)", None)
    phase = value.get("phase", 0.0)
    if np.ndim(phase) == 0:
        phase = [real(f"{name}.phase", phase, "a finite phase [rad]")] * n
    return {
        "amplitude": _at_least(f"{name}.amplitude", value["amplitude"], 0.0, "[N·m]"),
        "frequency": _at_least(f"{name}.frequency", value["frequency"], 0.0, "[Hz]"),
        "phase": _values(f"{name}.phase", phase, n, "[rad]"),
    }
