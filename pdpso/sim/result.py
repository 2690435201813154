"""The result of a (batched) closed-loop simulation, and its NPZ file."""

from __future__ import annotations

import json
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from pdpso.checks import jsonable, strict_keywords
from pdpso.display import sim_result_html
from pdpso.exceptions import ConfigError, PdpsoError
from pdpso.files import atomic_write
from pdpso.sim.limits import LimitReport, report
from pdpso.sim.metrics import Metrics, compute_metrics

Array = np.ndarray
_SERIES = ("q", "v", "tau", "q_des", "v_des", "tau_load")
#: the arrays every file written by :meth:`SimResult.save` holds (older files lack the reasons)
_REQUIRED = ("meta", "t", "diverged", "stopped", "sq_error")
#: what reading a damaged NPZ raises, from zipfile, zlib, numpy's format parser or the JSON
_READ_ERRORS = (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile, zlib.error)
_EXPECTED_FILE = "an NPZ file written by SimResult.save"


@strict_keywords
@dataclass(frozen=True)
class RunView:
    """One batch item's time series, without the batch axis: every array (T, n) except t (T,).

    Attributes:
        t: grid times [s], (T,).
        q, v: joint positions [rad] and velocities [rad/s], (T, n).
        tau: controller torques [N·m], (T, n).
        q_des, v_des: reference position [rad] and velocity [rad/s], (T, n).
        tau_load: disturbance + friction torque on the plant [N·m], (T, n), or None.
        diverged: whether the item went non-finite or beyond the bound.
        divergence_reason: why it diverged, and when (None if it did not).
    """

    t: Array
    q: Array
    v: Array
    tau: Array
    q_des: Array
    v_des: Array
    tau_load: Array | None
    diverged: bool
    divergence_reason: str | None = None

    @property
    def error(self) -> Array:
        """e = q_d − q [rad], (T, n)."""
        return self.q_des - self.q


@strict_keywords
@dataclass
class SimResult:
    """Outcome of :func:`pdpso.simulate` for B batch items.

    Time series are on the uniform grid t_k = k · dt, k = 0 … N, and are None when the
    simulation ran with ``record=False`` (tuning), which keeps only the running sums.

    Attributes:
        t: grid times [s], (T,) with T = N + 1.
        dt: the grid's spacing [s].
        q, v: joint positions [rad] and velocities [rad/s], (B, T, n).
        tau: controller torques [N·m], (B, T, n).
        q_des, v_des: reference position [rad] and velocity [rad/s], (B, T, n).
        tau_load: disturbance + friction torque on the plant [N·m], (B, T, n), or None.
        diverged: (B,) items that went non-finite or beyond the bound, whose step size
            collapsed, or that RK4 could not integrate stably; their metrics are inf.
        stopped: (B,) items stopped early because their cost passed the threshold.
        sq_error: Σ_{k=1..N} e(t_k)², (B, n) (the paper's RMS numerator).
        integrals: running integrals carried as states ("ise", "iae", "itae", "effort"), (B, n).
        joint_names: the arm's joint names.
        info: provenance (integrator, tolerances, evaluation counts, wall time).
        divergence_reason: (B,) why each diverged item diverged and when, e.g. ``"non-finite
            acceleration at t=0.0123 s"``, ``"state beyond bound 1e+04 at t=…"``, ``"step size
            underflow …"``, ``"RK4 unstable: …"``; None for the others (and where unknown).
        limit_stats: the simulator's running limit statistics (:mod:`pdpso.sim.limits`), each
            (B, n): ``peak_v``, ``excursion``, ``peak_tau`` and ``saturated`` (a fraction of
            time; NaN where not measured); empty when the arm has no limits to track.
    """

    t: Array
    dt: float
    diverged: Array
    stopped: Array
    sq_error: Array
    joint_names: list[str]
    q: Array | None = None
    v: Array | None = None
    tau: Array | None = None
    q_des: Array | None = None
    v_des: Array | None = None
    tau_load: Array | None = None
    integrals: dict[str, Array] = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    divergence_reason: list[str | None] | None = None
    limit_stats: dict[str, Array] = field(default_factory=dict)

    _repr_html_ = sim_result_html

    def __post_init__(self) -> None:
        batch = int(np.shape(self.diverged)[0])
        reasons = self.divergence_reason
        if reasons is None:
            reasons = [None] * batch
        reasons = [None if r is None or str(r) == "" else str(r) for r in reasons]
        if len(reasons) != batch:
            raise ConfigError(
                "divergence_reason", f"one reason (or None) per batch item ({batch})", reasons
            )
        self.divergence_reason = reasons

    @property
    def batch_size(self) -> int:
        """B."""
        return int(self.diverged.shape[0])

    @property
    def n_samples(self) -> int:
        """N: number of grid intervals (samples k = 1 … N enter the RMS)."""
        return int(self.t.size - 1)

    @property
    def recorded(self) -> bool:
        """Whether the time series were kept."""
        return self.q is not None

    @property
    def error(self) -> Array:
        """e = q_d − q [rad], (B, T, n)."""
        self._need_series("error")
        return self.q_des - self.q

    def rms(self) -> Array:
        """The paper's RMS error per joint (eqs. (17)–(18)), (B, n); inf for diverged items."""
        out = np.sqrt(self.sq_error / self.n_samples)
        out[self.diverged] = np.inf
        return out

    def metrics(self, settle_fraction: float = 0.02) -> Metrics:
        """All tracking metrics, each (B, n); see :class:`pdpso.sim.metrics.Metrics`."""
        self._need_series("metrics()")
        m = compute_metrics(self.t, self.error, self.tau, self.diverged, settle_fraction)
        for name, value in self.integrals.items():  # exact integrals beat the trapezoid
            if name in ("ise", "iae", "itae"):
                getattr(m, name)[...] = np.where(self.diverged[:, None], np.inf, value)
        return m

    def limits(self) -> LimitReport:
        """How close each item came to the plant's limits, per joint (:mod:`pdpso.sim.limits`):
        peak |τ| / effort limit, the fraction of time saturated, peak |q̇| / velocity limit and
        the worst position-limit excursion. From the time series when recorded (on the sample
        grid; the saturated time exactly under sampled control), else from the simulator's
        running statistics."""
        info = self.info.get("limits") or {}
        units = self.info.get("units") or ["rad"] * len(self.joint_names)
        stats = self.limit_stats or None
        if self.recorded:
            return report(
                self.joint_names, units, info, q=self.q, v=self.v, tau=self.tau, tracked=stats
            )
        if stats is None:  # nothing was tracked (no limit to approach): unknown, not zero
            unknown = np.full(self.sq_error.shape, np.nan)
            stats = {"excursion": np.zeros_like(unknown), "peak_v": unknown}
            stats |= {"peak_tau": unknown, "saturated": unknown}
        return report(self.joint_names, units, info, tracked=stats)

    def take(self, items: slice | Sequence[int]) -> SimResult:
        """Batch items ``items`` (a slice or indices) as a result of their own (shared grid and
        info; the arrays are views or copies as numpy indexing gives them)."""
        index = items if isinstance(items, slice) else np.asarray(items, dtype=int)
        series = {
            name: None if getattr(self, name) is None else getattr(self, name)[index]
            for name in _SERIES
        }
        reasons = list(np.asarray(self.divergence_reason, dtype=object)[index])
        return SimResult(
            t=self.t,
            dt=self.dt,
            diverged=self.diverged[index],
            stopped=self.stopped[index],
            sq_error=self.sq_error[index],
            joint_names=self.joint_names,
            integrals={k: v[index] for k, v in self.integrals.items()},
            info=dict(self.info),
            divergence_reason=reasons,
            limit_stats={k: v[index] for k, v in self.limit_stats.items()},
            **series,
        )

    def item(self, i: int = 0) -> RunView:
        """Batch item ``i`` without the batch axis."""
        self._need_series("item()")
        if not -self.batch_size <= i < self.batch_size:
            raise ConfigError("i", f"an item index in [0, {self.batch_size})", i)
        load = None if self.tau_load is None else self.tau_load[i]
        return RunView(
            self.t,
            self.q[i],
            self.v[i],
            self.tau[i],
            self.q_des[i],
            self.v_des[i],
            load,
            bool(self.diverged[i]),
            self.divergence_reason[i],  # type: ignore[index]
        )

    def _need_series(self, what: str) -> None:
        if self.q is None:
            raise PdpsoError(f"{what} needs time series; simulate with record=True")

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write the result as NPZ (arrays) with its metadata as JSON inside; returns the path.

        The file is replaced atomically (:func:`pdpso.files.atomic_write`): a crash or a SIGKILL
        during the save leaves the previous file whole. Such a kill can leave one hidden
        temporary file ``.<name>.<random>.tmp`` beside it (nothing else does); it is not
        removed later, as it may be another process's save in progress.

        Raises:
            ConfigError: the path is a folder, or its folder is missing or cannot be written.
            OutputError: writing failed (a full disk: the message names the file and errno).
        """
        path = Path(path)
        arrays = {
            "t": self.t,
            "diverged": self.diverged,
            "stopped": self.stopped,
            "sq_error": self.sq_error,
            # "" for None: a string array loads without pickle
            "divergence_reason": np.array(
                ["" if r is None else r for r in self.divergence_reason or ()], dtype=str
            ),
        }
        for name in _SERIES:
            value = getattr(self, name)
            if value is not None:
                arrays[name] = value
        for name, value in self.integrals.items():
            arrays[f"integral_{name}"] = value
        for name, value in self.limit_stats.items():
            arrays[f"limit_{name}"] = value
        meta = {"dt": self.dt, "joint_names": self.joint_names, "info": jsonable(self.info)}

        def write(fh: IO) -> None:
            np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)

        return atomic_write(path, write)  # an OutputError names the file and errno

    @classmethod
    def load(cls, path: str | Path) -> SimResult:
        """Read a result written by :meth:`save`.

        Raises:
            ConfigError: the file is missing, a folder, empty, truncated or otherwise not an
                NPZ file, lacks arrays a result needs, or holds inconsistent ones; the message
                names the file and what is wrong with it.
        """
        path = Path(path)
        if path.is_dir():
            raise ConfigError(str(path), _EXPECTED_FILE, "a folder")
        if not path.is_file():
            raise ConfigError(str(path), _EXPECTED_FILE, "no such file")
        try:
            data = np.load(path, allow_pickle=False)
        except _READ_ERRORS as e:
            raise _damaged(path, e) from e
        if not isinstance(data, np.lib.npyio.NpzFile):  # a bare .npy array
            raise ConfigError(str(path), _EXPECTED_FILE, "a .npy array, not an NPZ archive")
        with data:
            missing = [name for name in _REQUIRED if name not in data.files]
            if missing:
                raise ConfigError(str(path), _EXPECTED_FILE, f"no array {', '.join(missing)}")
            try:  # members are read (and decompressed) only here: damage shows up here too
                meta = json.loads(str(data["meta"]))
                series = {name: data[name] for name in _SERIES if name in data.files}
                integrals = {k[9:]: data[k] for k in data.files if k.startswith("integral_")}
                stats = {k[6:]: data[k] for k in data.files if k.startswith("limit_")}
                reasons = (
                    data["divergence_reason"].tolist()
                    if "divergence_reason" in data.files
                    else None
                )
                fields = {
                    "t": data["t"],
                    "dt": float(meta["dt"]),
                    "diverged": data["diverged"],
                    "stopped": data["stopped"],
                    "sq_error": data["sq_error"],
                    "joint_names": list(meta["joint_names"]),
                    "info": meta.get("info", {}),
                }
            except _READ_ERRORS as e:
                raise _damaged(path, e) from e
        _check_consistent(path, fields, series, reasons)
        try:
            return cls(
                **fields,
                integrals=integrals,
                divergence_reason=reasons,
                limit_stats=stats,
                **series,
            )
        except ConfigError as e:
            raise ConfigError(str(path), _EXPECTED_FILE, f"{e.name}: {e.expected}") from e


def _damaged(path: Path, e: BaseException) -> ConfigError:
    """The error for a file that cannot be read: empty, truncated or corrupt."""
    try:
        empty = path.stat().st_size == 0
    except OSError:  # gone since: say what reading it said
        empty = False
    what = "an empty file" if empty else "a truncated or corrupt file"
    detail = str(e).splitlines()[0] if str(e) else ""
    return ConfigError(str(path), _EXPECTED_FILE, f"{what} ({type(e).__name__}: {detail})")


def _check_consistent(path: Path, fields: dict, series: dict, reasons: list | None) -> None:
    """The arrays of a result agree on B, T and n (a file patched by hand may not)."""
    t, diverged, sq = fields["t"], fields["diverged"], fields["sq_error"]
    problem = None
    if t.ndim != 1 or diverged.ndim != 1 or sq.ndim != 2:
        problem = "arrays t, diverged and sq_error of shapes (T,), (B,) and (B, n)"
    else:
        batch, n = sq.shape
        shapes = {"diverged": (batch,), "stopped": (batch,)}
        shapes.update({name: (batch, t.size, n) for name in series})
        for name, shape in shapes.items():
            value = fields.get(name, series.get(name))
            if np.shape(value) != shape:
                problem = f"{name} of shape {shape}, not {np.shape(value)}"
                break
        if problem is None and reasons is not None and len(reasons) != batch:
            problem = f"{batch} divergence reasons, not {len(reasons)}"
        if problem is None and len(fields["joint_names"]) != n:
            problem = f"{n} joint names, not {len(fields['joint_names'])}"
    if problem is not None:
        raise ConfigError(str(path), f"{_EXPECTED_FILE} (consistent arrays)", problem)
