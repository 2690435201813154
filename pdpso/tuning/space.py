"""The search space of a tuning run: which gains are searched, over which box, shared or not.

A :class:`SearchSpace` says what :func:`pdpso.tune` searches: the gains of the computed-torque
law (``terms="pd"`` or ``"pid"``), one set for every joint or one per joint (``sharing``), and
the box, either in the gains (Kp, Kd, Ki) or in each joint's natural coordinates (ω, ζ, κ):
Kp = ω², Kd = 2ζω, Ki = κω³. Without bounds the box is :func:`default_bounds`, drawn from the
experiment's control rate and latency so that every gain set keeping the cost's gain margin lies
inside it. :class:`GainLayout` maps an optimiser's positions (P, D) to gains (P, n).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from pdpso.checks import choice, strict_keywords
from pdpso.exceptions import ConfigError, ShapeError
from pdpso.sim.experiment import Experiment
from pdpso.tuning.margins import GAIN_MARGIN, stable_bandwidth
from pdpso.values import Settings

Array = np.ndarray
GAIN_NAMES = ("kp", "kd", "ki")
#: the natural coordinates of a joint's gains: Kp = ω², Kd = 2ζω, Ki = κω³
NATURAL_NAMES = ("omega", "zeta", "kappa")
#: the values of ``SearchSpace.sharing`` and ``SearchSpace.terms``
SHARINGS = ("shared", "per_joint")
TERMS = ("pd", "pid")
#: the default box's top natural frequency, as a multiple of the sampled loop's stability limit
BOX_MARGIN = 1.25
#: the default range of each joint's damping ratio, and of its integral ratio κ = Ki / ω³
ZETA_RANGE = (0.3, 2.0)
KAPPA_RANGE = (0.0, 0.5)
#: the default box under continuous control (no rate to scale from): the paper's ranges
CONTINUOUS_BOUNDS = {"kp": (1.0, 1000.0), "kd": (1.0, 100.0), "ki": (0.0, 1000.0)}
#: the damping ratios over which the default box's top ω is the largest stability limit
_ZETA_GRID = np.linspace(*ZETA_RANGE, 35)


@strict_keywords
@dataclass(frozen=True)
class SearchSpace(Settings):
    """What :func:`pdpso.tune` searches.

    Attributes:
        bounds: the box, ``{"kp": (lo, hi), "kd": (lo, hi)}`` (+ ``"ki"`` for PID), or in
            natural coordinates ``{"omega": (lo, hi), "zeta": (lo, hi)}`` (+ ``"kappa"``);
            with ``sharing="per_joint"`` a range may also be n pairs, one per joint; every range
            finite with 0 <= lo < hi. None: :func:`default_bounds` of the experiment tuned on.
        sharing: ``"shared"`` (one gain set for every joint: the paper's 2-D search) or
            ``"per_joint"`` (2n dimensions, 3n for PID). None: shared for an arm of up to 2
            joints, per joint for more.
        terms: ``"pd"`` or ``"pid"``: which gains of the law are searched (Ki = 0 for PD).
    """

    label: ClassVar[str] = "space"

    bounds: Mapping[str, Any] | None = None
    sharing: str | None = None
    terms: str = "pd"

    def __post_init__(self) -> None:
        choice("terms", self.terms, TERMS)
        if self.sharing is not None:
            choice("sharing", self.sharing, SHARINGS)
        if self.bounds is not None:
            object.__setattr__(self, "bounds", _checked_bounds(self.bounds, self.terms))

    def resolve(self, experiment: Experiment, gain_margin: float | None) -> SearchSpace:
        """This space with its defaults filled in for ``experiment``: the sharing from its
        number of joints, the bounds from :func:`default_bounds` (drawn for ``gain_margin``)."""
        sharing = self.sharing
        if sharing is None:
            sharing = "shared" if experiment.n <= 2 else "per_joint"
        bounds = self.bounds
        if bounds is None:
            bounds = default_bounds(experiment, terms=self.terms, gain_margin=gain_margin)
        return replace(self, bounds=bounds, sharing=sharing)

    def layout(self, n: int) -> GainLayout:
        """The positions-to-gains map for an arm of ``n`` joints (a resolved space)."""
        if self.bounds is None or self.sharing is None:
            raise ConfigError("space", "a resolved search space (SearchSpace.resolve)", self)
        names = search_names(self.bounds, self.terms)
        return GainLayout(names, n, per_joint=self.sharing == "per_joint")

    def box(self, n: int) -> list[tuple[float, float]]:
        """The box, one (lo, hi) per coordinate of :meth:`layout` (a resolved space)."""
        return self.layout(n).box(self.bounds)

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON types (each range as a list), the terms first: a checkpoint of
        another problem is refused naming the first field that differs."""
        bounds = None
        if self.bounds is not None:
            bounds = {k: np.asarray(v, dtype=float).tolist() for k, v in self.bounds.items()}
        return {"terms": self.terms, "sharing": self.sharing, "bounds": bounds}


def _checked_bounds(bounds: Any, terms: str) -> dict[str, tuple]:
    """The bounds as (lo, hi) tuples (or tuples of them), every name and range checked."""
    if not isinstance(bounds, Mapping):
        raise ConfigError("bounds", "a mapping like {'kp': (lo, hi), 'kd': (lo, hi)}", bounds)
    names = search_names(bounds, terms)
    for key in bounds:
        if key not in (*GAIN_NAMES, *NATURAL_NAMES):
            raise ConfigError(f"bounds[{key!r}]", f"a key among {', '.join(names)}", key)
    missing = [name for name in names if name not in bounds]
    if missing:
        raise ConfigError("bounds", f"a range for each of {', '.join(names)}", f"no {missing[0]!r}")
    for key in bounds:
        if key not in names:
            expected = f"ranges for {', '.join(names)} only (terms={terms!r})"
            raise ConfigError(f"bounds[{key!r}]", expected, key)
    out: dict[str, tuple] = {}
    for name in names:
        try:
            arr = np.array(bounds[name], dtype=float)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"bounds[{name!r}]", "numbers (lo, hi)", bounds[name]) from e
        if arr.ndim not in (1, 2) or arr.shape[-1] != 2:
            raise ShapeError(f"bounds[{name!r}]", "(lo, hi) or one such pair per joint", arr.shape)
        for lo, hi in arr.reshape(-1, 2):
            if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
                raise ConfigError(
                    f"bounds[{name!r}]", "finite 0 <= lo < hi", (float(lo), float(hi))
                )
        pairs = [(float(lo), float(hi)) for lo, hi in arr.reshape(-1, 2)]
        out[name] = pairs[0] if arr.ndim == 1 else tuple(pairs)
    return out


@dataclass(frozen=True)
class GainLayout:
    """How an optimiser's coordinates map to gains.

    ``per_joint=False``: one kp, kd (, ki) for every joint — the paper's 2-dimensional search;
    ``per_joint=True``: kp_1 … kp_n, kd_1 … kd_n (, ki_1 … ki_n). With the natural names
    (``omega``, ``zeta``, ``kappa``) the coordinates are each joint's error-loop natural
    frequency ω [rad/s], damping ratio ζ and integral ratio κ: Kp = ω², Kd = 2ζω, Ki = κω³.

    Attributes:
        names: the coordinates' names, (kp, kd[, ki]) or (omega, zeta[, kappa]).
        n: the arm's number of joints.
        per_joint: one value of each name per joint, or one for all.
    """

    names: tuple[str, ...]
    n: int
    per_joint: bool

    @property
    def dim(self) -> int:
        """The search's dimension D."""
        return len(self.names) * (self.n if self.per_joint else 1)

    def labels(self) -> list[str]:
        """The coordinates' labels, ``["kp", "kd"]`` or ``["kp[0]", "kp[1]", ...]``."""
        if not self.per_joint:
            return list(self.names)
        return [f"{g}[{j}]" for g in self.names for j in range(self.n)]

    @property
    def natural(self) -> bool:
        """Whether the coordinates are (ω, ζ, κ) rather than (Kp, Kd, Ki)."""
        return self.names[0] == "omega"

    def split(self, x: Array) -> dict[str, Array]:
        """Positions (P, D) -> gains (P, n) per name (ki = 0 when not searched)."""
        x = np.atleast_2d(x)
        width = self.n if self.per_joint else 1
        out = {}
        for i, name in enumerate(self.names):
            block = x[:, i * width : (i + 1) * width]
            out[name] = np.ascontiguousarray(np.broadcast_to(block, (x.shape[0], self.n)))
        if self.natural:
            w, zeta = out.pop("omega"), out.pop("zeta")
            kappa = out.pop("kappa", None)
            out = {"kp": w * w, "kd": 2 * zeta * w}
            if kappa is not None:
                out["ki"] = kappa * w**3
        out.setdefault("ki", np.zeros((x.shape[0], self.n)))
        return out

    def gains(self, position: Array) -> dict[str, Array]:
        """One position (D,) -> gains (n,) per name (``kp``, ``kd``, ``ki``)."""
        return {k: v[0] for k, v in self.split(np.asarray(position)[None, :]).items()}

    def box(self, bounds: Mapping[str, Any]) -> list[tuple[float, float]]:
        """Checked bounds (:class:`SearchSpace`'s) -> one (lo, hi) per coordinate."""
        box: list[tuple[float, float]] = []
        for name in self.names:
            arr = np.asarray(bounds[name], dtype=float)
            if arr.shape == (2,):
                pairs = np.tile(arr, (self.n if self.per_joint else 1, 1))
            elif self.per_joint and arr.shape == (self.n, 2):
                pairs = arr
            else:
                want = f"(lo, hi) or {self.n} such pairs" if self.per_joint else "(lo, hi)"
                raise ShapeError(f"bounds[{name!r}]", want, arr.shape)
            box += [(float(lo), float(hi)) for lo, hi in pairs]
        return box


@strict_keywords
def default_bounds(
    experiment: Experiment, terms: str = "pd", gain_margin: float | None = GAIN_MARGIN
) -> dict[str, tuple[float, float]]:
    """The search box :func:`pdpso.tune` uses when none is given.

    Under sampled control (period T, latency d periods) the box is in each joint's natural
    coordinates (see :class:`GainLayout`): ζ in :data:`ZETA_RANGE`, κ in :data:`KAPPA_RANGE`
    for PID, and ω in [1, :data:`BOX_MARGIN` · ω_m] with ω_m the largest natural frequency at
    which the zero-order-hold, delayed loop keeps the gain margin ``gain_margin`` for some ζ of
    that range (:func:`~pdpso.tuning.margins.stable_bandwidth`; with the default margin 2 and no
    latency ω_m ≈ √2/T, at ζ ≈ 1/(2√2); with one period of latency 0.35/T). Every gain set that
    keeps the margin is inside the box, so the margin, not the box, bounds the search from above
    (with an exact model the error falls with the gains right up to the stability limit; the
    guide's Tuning section shows where real-arm searches end). Under continuous control the
    paper's (Kp, Kd, Ki) ranges are used (:data:`CONTINUOUS_BOUNDS`).

    Args:
        experiment: the experiment (its resolved control rate and latency).
        terms: ``"pd"`` or ``"pid"``.
        gain_margin: the gain margin the box is drawn for (None: 1, the stability limit).
    """
    choice("terms", terms, TERMS)
    if experiment.rate is None:
        names = GAIN_NAMES if terms == "pid" else GAIN_NAMES[:2]
        return {k: CONTINUOUS_BOUNDS[k] for k in names}
    period, delay = experiment.control_period, experiment.sampling.delay
    margin = 1.0 if gain_margin is None else gain_margin
    w = BOX_MARGIN * float(np.max(stable_bandwidth(period, delay, _ZETA_GRID, margin)))
    box = {"omega": (1.0, float(w)), "zeta": ZETA_RANGE}
    if terms == "pid":
        box["kappa"] = KAPPA_RANGE
    return box


def search_names(bounds: Any, terms: str) -> tuple[str, ...]:
    """The coordinates a bounds mapping asks for: natural (omega, zeta[, kappa]) when it names
    them, else the gains (kp, kd[, ki])."""
    natural = isinstance(bounds, Mapping) and any(k in NATURAL_NAMES for k in bounds)
    if natural:
        return NATURAL_NAMES if terms == "pid" else NATURAL_NAMES[:2]
    return GAIN_NAMES if terms == "pid" else GAIN_NAMES[:2]
