"""Small input checks and conversions shared by the modules (no pdpso imports beyond errors)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pdpso.exceptions import ConfigError


def positive(name: str, value: Any) -> float:
    """``value`` as a finite float > 0, or a :class:`ConfigError` naming ``name``."""
    try:
        x = float(value)
    except (TypeError, ValueError) as e:
        raise ConfigError(name, "a finite number > 0", value) from e
    if not math.isfinite(x) or x <= 0:
        raise ConfigError(name, "a finite number > 0", value)
    return x


def jsonable(value: Any) -> Any:
    """Nested dicts, lists, numpy arrays and scalars as plain JSON types; others as repr()."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float | int | str | bool) or value is None:
        return value
    return repr(value)
