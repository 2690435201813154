"""The result of a (batched) closed-loop simulation."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pdpso.checks import jsonable, strict_keywords
from pdpso.exceptions import ConfigError, PdpsoError
from pdpso.metrics import Metrics, compute_metrics

Array = np.ndarray
_SERIES = ("q", "v", "tau", "q_des", "v_des", "tau_load")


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
    """

    t: Array
    q: Array
    v: Array
    tau: Array
    q_des: Array
    v_des: Array
    tau_load: Array | None
    diverged: bool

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
        diverged: (B,) items that went non-finite or beyond the bound; their metrics are inf.
        stopped: (B,) items stopped early because their cost passed the threshold.
        sq_error: Σ_{k=1..N} e(t_k)², (B, n) (the paper's RMS numerator).
        integrals: running integrals carried as states ("ise", "iae", "itae", "effort"), (B, n).
        joint_names: the arm's joint names.
        info: provenance (integrator, tolerances, evaluation counts, wall time).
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
        """All tracking metrics, each (B, n); see :class:`pdpso.metrics.Metrics`."""
        self._need_series("metrics()")
        m = compute_metrics(self.t, self.error, self.tau, self.diverged, settle_fraction)
        for name, value in self.integrals.items():  # exact integrals beat the trapezoid
            if name in ("ise", "iae", "itae"):
                getattr(m, name)[...] = np.where(self.diverged[:, None], np.inf, value)
        return m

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
        )

    def _need_series(self, what: str) -> None:
        if self.q is None:
            raise PdpsoError(f"{what} needs time series; simulate with record=True")

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write the result as NPZ (arrays) with its metadata as JSON inside; returns the path."""
        path = Path(path)
        arrays = {
            "t": self.t,
            "diverged": self.diverged,
            "stopped": self.stopped,
            "sq_error": self.sq_error,
        }
        for name in _SERIES:
            value = getattr(self, name)
            if value is not None:
                arrays[name] = value
        for name, value in self.integrals.items():
            arrays[f"integral_{name}"] = value
        meta = {"dt": self.dt, "joint_names": self.joint_names, "info": jsonable(self.info)}
        try:
            with open(path, "wb") as fh:
                np.savez_compressed(fh, meta=np.array(json.dumps(meta)), **arrays)
        except OSError as e:
            raise ConfigError("path", "a writable file path", str(path)) from e
        return path

    @classmethod
    def load(cls, path: str | Path) -> SimResult:
        """Read a result written by :meth:`save`."""
        path = Path(path)
        try:
            data = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as e:
            raise ConfigError("path", "an NPZ file written by SimResult.save", str(path)) from e
        with data:
            if "meta" not in data or "t" not in data:
                raise ConfigError("path", "an NPZ file written by SimResult.save", str(path))
            meta = json.loads(str(data["meta"]))
            series = {name: data[name] for name in _SERIES if name in data}
            integrals = {k[9:]: data[k] for k in data.files if k.startswith("integral_")}
            return cls(
                t=data["t"],
                dt=float(meta["dt"]),
                diverged=data["diverged"],
                stopped=data["stopped"],
                sq_error=data["sq_error"],
                joint_names=list(meta["joint_names"]),
                integrals=integrals,
                info=meta.get("info", {}),
                **series,
            )
