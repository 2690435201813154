"""Experiment files: a TOML description of an experiment, a controller, and a tuning run.

Used by the command line (``pdpso simulate --config FILE``, ``pdpso tune --config FILE``). The
tables of the experiment are exactly those of :meth:`pdpso.Experiment.to_dict` (so the
``"experiment"`` entry of any ``summary.json`` is a valid file too); the rest belong to the
command::

    [arm]          robot = "paper" | "ur5" | ...   or   urdf = "path.urdf" (relative to the file)
                   package_dirs = [...], locked_joints = [...], tool_frame = "..."
    [plant]        the true arm when it differs: the same fields as [arm], and
                   variants = [{perturbed = {payload = 2.0, mass_scale = 1.1}}]
    [reference]    kind = "sine" (amplitude, omega, phase, offset) | "step" (final, initial)
                   | "quintic" (start, end, duration, t_start) | "waypoints" (times, positions,
                   bc_type)
    [simulation]   t_final, dt, q0, v0, torque_limit ("urdf", a number or a list), control_rate,
                   integrator ("adaptive" | "vern7" | "dopri5" | "rk4"), rtol, atol,
                   error_control ("position" | "state"), max_step, substeps, bound
    [disturbance]  amplitude, omega, phase          (τ_d = amplitude sin(omega t + phase))
    [friction]     viscous, coulomb, smoothing
    [controller]   kind = "computed_torque" | "pd_gravity" | "independent_pid", kp, kd, ki,
                   torque_limit (the controller's own clamp, on top of the actuators')
    [tuning]       bounds = {kp = [lo, hi], kd = [lo, hi], ki = [lo, hi]}, objective,
                   sharing ("shared" | "per_joint"), terms ("pd" | "pid"), effort_weight,
                   early_stopping (true | false)
    [pso]          n_particles, iterations, c1, c2, inertia, seed, velocity_clamp, topology, ...

Numbers may be written with π, as strings: ``omega = "5*pi"``, ``phase = [0, "pi/2"]``.
Every default is :class:`pdpso.Experiment`'s.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from pdpso.checks import choice, flag, numbers
from pdpso.control import ComputedTorque, Controller, IndependentPID, PDGravity
from pdpso.exceptions import ConfigError, PdpsoError
from pdpso.experiment import SECTIONS as EXPERIMENT_SECTIONS
from pdpso.experiment import Experiment
from pdpso.objective import OBJECTIVES
from pdpso.pso import PSOConfig
from pdpso.references import KINDS

#: the command's own tables and their fields (the experiment's tables are checked by Experiment)
COMMAND_SECTIONS: dict[str, tuple[str, ...]] = {
    "controller": ("kind", "kp", "kd", "ki", "torque_limit"),
    "tuning": ("bounds", "objective", "sharing", "terms", "effort_weight", "early_stopping"),
    "pso": tuple(f.name for f in fields(PSOConfig)),
}
#: every field a [reference] table may have, over all kinds
REFERENCE_FIELDS = tuple(sorted({key for keys in KINDS.values() for key in keys}))
CONTROLLERS: dict[str, type[Controller]] = {
    "computed_torque": ComputedTorque,
    "pd_gravity": PDGravity,
    "independent_pid": IndependentPID,
}
#: the default gains of ``pdpso simulate``: the paper's Table 1 PSO gains
DEFAULT_GAINS = {"kp": 645.477, "kd": 43.905, "ki": 0.0}


def load(path: str | Path) -> dict[str, Any]:
    """Read an experiment file: its tables as a dict (checked: known tables, a table each).

    Raises:
        ConfigError: the file cannot be read, is not UTF-8 or not TOML, or has an unknown table;
            the message names the file.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(str(path), "a UTF-8 text file", f"bytes not UTF-8 at {e.start}") from e
    except OSError as e:
        raise ConfigError("--config", "a readable TOML file", f"{path} ({e.strerror})") from e
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise PdpsoError(f"{path}: not valid TOML: {e}") from e
    known = (*EXPERIMENT_SECTIONS, *COMMAND_SECTIONS)
    for section, body in data.items():
        if section not in known:
            raise ConfigError(f"{path}: [{section}]", f"a table among {list(known)}", section)
        if not isinstance(body, dict):
            raise ConfigError(f"{path}: {section}", "a [section] table", body)
    for section, allowed in COMMAND_SECTIONS.items():
        for key in data.get(section, {}):
            if key not in allowed:
                raise ConfigError(f"{path}: {section}.{key}", f"a field among {list(allowed)}", key)
    _resolve_paths(data, path.parent)
    data["_source"] = {"path": str(path)}
    return data


def _resolve_paths(data: dict[str, Any], base: Path) -> None:
    """URDF paths in [arm] and [plant] are relative to the file's folder."""
    for section in ("arm", "plant"):
        urdf = data.get(section, {}).get("urdf")
        if isinstance(urdf, str) and not Path(urdf).is_absolute():
            data[section]["urdf"] = str((base / urdf).resolve())


def _where(cfg: dict, section: str, key: str | None = None) -> str:
    src = cfg.get("_source", {}).get("path") or "experiment"
    return f"{src}: {section}" + ("" if key is None else f".{key}")


def build_experiment(cfg: dict) -> Experiment:
    """The experiment of a configuration (default: the paper's arm and a step to 1 rad)."""
    tables = {k: v for k, v in cfg.items() if k in EXPERIMENT_SECTIONS}
    where = cfg.get("_source", {}).get("path") or "experiment"
    return Experiment.from_dict(tables, where)


def build_controller(cfg: dict) -> Controller:
    """The controller of [controller] (default: computed torque with :data:`DEFAULT_GAINS`)."""
    body = cfg.get("controller", {})
    kind = body.get("kind", "computed_torque")
    choice(_where(cfg, "controller", "kind"), kind, tuple(CONTROLLERS))
    gains = {
        k: numbers(body.get(k, v), _where(cfg, "controller", k)) for k, v in DEFAULT_GAINS.items()
    }
    limit = body.get("torque_limit")
    if limit is not None and limit != "urdf":
        limit = numbers(limit, _where(cfg, "controller", "torque_limit"))
    try:
        return CONTROLLERS[kind](**gains, torque_limit=limit)
    except ConfigError as e:
        raise ConfigError(_where(cfg, "controller", e.name), e.expected, e.got) from e


@dataclass(frozen=True)
class TuningOptions:
    """The [tuning] table, checked: keyword arguments of :func:`pdpso.tune` besides ``pso``.

    Attributes:
        bounds: ``{"kp": (lo, hi), ...}`` (checked against the arm by :func:`pdpso.tune`).
        objective: ``"rms"``, ``"iae"``, ``"ise"`` or ``"itae"``.
        sharing: ``"shared"`` or ``"per_joint"``.
        terms: ``"pd"`` or ``"pid"``.
        effort_weight: weight of the RMS torque, >= 0.
        early_stopping: whether to stop hopeless simulations early (exact).
    """

    bounds: dict[str, Any]
    objective: str = "rms"
    sharing: str = "shared"
    terms: str = "pd"
    effort_weight: float = 0.0
    early_stopping: bool = True

    def kwargs(self) -> dict[str, Any]:
        """Keyword arguments for :func:`pdpso.tune`."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: the default search box of ``pdpso tune``
DEFAULT_BOUNDS = {"kp": [1.0, 1000.0], "kd": [1.0, 100.0]}


def tuning_options(cfg: dict) -> TuningOptions:
    """The [tuning] table as :class:`TuningOptions` (every field checked, named on error)."""
    body = cfg.get("tuning", {})
    at = lambda key: _where(cfg, "tuning", key)  # noqa: E731
    bounds = body.get("bounds", DEFAULT_BOUNDS)
    if not isinstance(bounds, dict):
        raise ConfigError(at("bounds"), "a table like {kp = [lo, hi], kd = [lo, hi]}", bounds)
    bounds = {k: numbers(v, f"{at('bounds')}.{k}") for k, v in bounds.items()}
    terms = choice(at("terms"), body.get("terms", "pd"), ("pd", "pid"))
    weight = numbers(body.get("effort_weight", 0.0), at("effort_weight"))
    if isinstance(weight, list) or weight < 0:
        raise ConfigError(at("effort_weight"), "one number >= 0", weight)
    return TuningOptions(
        bounds=bounds,
        objective=choice(at("objective"), body.get("objective", "rms"), OBJECTIVES),
        sharing=choice(at("sharing"), body.get("sharing", "shared"), ("shared", "per_joint")),
        terms=terms,
        effort_weight=weight,
        early_stopping=flag(at("early_stopping"), body.get("early_stopping", True)),
    )


def pso_config(cfg: dict) -> PSOConfig:
    """The [pso] table as a :class:`PSOConfig`."""
    body = dict(cfg.get("pso", {}))
    for key, value in body.items():
        if isinstance(value, list):
            body[key] = tuple(numbers(value, _where(cfg, "pso", key)))
    try:
        return PSOConfig(**body)
    except ConfigError as e:
        raise ConfigError(_where(cfg, "pso", e.name), e.expected, e.got) from e
