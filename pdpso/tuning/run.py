"""How a tuning run is carried out and reported, as opposed to what it finds.

:class:`RunOptions` holds what :func:`pdpso.tune` does along the way — checkpoints and resuming,
a progress bar, a per-iteration callback, early stopping (exact: the search is the same with or
without it) — and the nominal gains a robust run is compared with. None of it changes the
gains a seeded search ends on.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from pdpso.checks import flag, integer, strict_keywords, text
from pdpso.exceptions import ConfigError, ShapeError
from pdpso.values import Settings

Array = np.ndarray


@strict_keywords
@dataclass(frozen=True)
class RunOptions(Settings):
    """How :func:`pdpso.tune` runs.

    Attributes:
        checkpoint: a file to write the optimiser's state to every ``checkpoint_every``
            iterations (see :func:`pdpso.minimize`); it records the whole tuning problem
            (:func:`pdpso.tuning.tuner.tuning_problem`). None: no checkpoint.
        checkpoint_every: iterations between checkpoints, >= 1.
        resume: a checkpoint file to continue from, written for the same problem (the same
            experiment, search space, cost, scenarios, early stopping and optimiser settings,
            except the optimiser's stopping fields, which may change). None: a new run.
        progress: show a progress bar over the optimiser's iterations.
        callback: called after every iteration with its
            :class:`~pdpso.optimizers.base.IterationInfo` (not recorded by :meth:`to_dict`: a
            function is not data).
        early_stopping: stop simulations whose partial cost reaches their threshold (a
            particle's personal best; exact: the search is unchanged).
        nominal_gains: with scenarios, the nominal-tuned gains the robust report compares with,
            ``{"kp", "kd"[, "ki"]}``, each a number or one per joint; None: found by a nominal
            search with the same settings (1/S of the robust search's work).
    """

    label: ClassVar[str] = "run"

    checkpoint: str | os.PathLike[str] | None = None
    checkpoint_every: int = 10
    resume: str | os.PathLike[str] | None = None
    progress: bool = False
    callback: Callable[[Any], None] | None = None
    early_stopping: bool = True
    nominal_gains: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        for name in ("checkpoint", "resume"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str | os.PathLike):
                raise ConfigError(name, "a file path or None", value)
            if isinstance(value, str):  # Path("") is the current folder, not a file
                text(name, value, "a file path")
        integer("checkpoint_every", self.checkpoint_every, 1)
        flag("progress", self.progress)
        flag("early_stopping", self.early_stopping)
        if self.callback is not None and not callable(self.callback):
            raise ConfigError("callback", "a function of an IterationInfo, or None", self.callback)
        if self.nominal_gains is not None:
            object.__setattr__(self, "nominal_gains", _checked_gains(self.nominal_gains))

    def nominal(self, n: int) -> dict[str, Array] | None:
        """:attr:`nominal_gains` as (n,) arrays per name (``ki`` = 0 when absent), or None."""
        if self.nominal_gains is None:
            return None
        out = {}
        for k in ("kp", "kd", "ki"):
            value = self.nominal_gains.get(k, 0.0)
            try:
                out[k] = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
            except ValueError as e:
                raise ShapeError(
                    f"nominal_gains[{k!r}]", f"a number or ({n},) numbers", value
                ) from e
        return out

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON types, but ``callback``."""
        gains = self.nominal_gains
        return {
            "checkpoint": None if self.checkpoint is None else str(self.checkpoint),
            "checkpoint_every": self.checkpoint_every,
            "resume": None if self.resume is None else str(self.resume),
            "progress": self.progress,
            "early_stopping": self.early_stopping,
            "nominal_gains": None
            if gains is None
            else {k: list(v) if isinstance(v, tuple) else v for k, v in gains.items()},
        }

    @property
    def checkpoint_path(self) -> Path | None:
        """:attr:`checkpoint` as a path."""
        return None if self.checkpoint is None else Path(self.checkpoint)


def _checked_gains(gains: Any) -> dict[str, float | tuple[float, ...]]:
    """Nominal gains as floats or tuples of them (one per joint), finite: data, not arrays."""
    if not isinstance(gains, Mapping) or not {"kp", "kd"} <= set(gains):
        raise ConfigError("nominal_gains", "a mapping with 'kp' and 'kd' (and 'ki')", gains)
    extra = sorted(set(gains) - {"kp", "kd", "ki"})
    if extra:
        raise ConfigError("nominal_gains", "only 'kp', 'kd' and 'ki'", extra)
    out = {}
    for k, value in gains.items():
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"nominal_gains[{k!r}]", "a number or one per joint", value) from e
        if arr.ndim > 1:
            raise ShapeError(f"nominal_gains[{k!r}]", "a number or one per joint", arr.shape)
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"nominal_gains[{k!r}]", "finite gains", value)
        out[k] = float(arr) if arr.ndim == 0 else tuple(arr.tolist())
    return out
