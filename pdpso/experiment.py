"""Experiment files: a TOML description of an arm, a reference, a controller and a run.

Used by the command line (``pdpso simulate --config FILE``, ``pdpso tune --config FILE``).
Sections and fields (all optional except where a command needs them)::

    [arm]          robot = "paper" | "ur5" | ...   or   urdf = "path.urdf"
                   package_dirs = [...], locked_joints = [...]
    [reference]    kind = "sine" (amplitude, omega, phase, offset) | "step" (final, initial)
                   | "quintic" (start, end, duration) | "waypoints" (times, positions)
    [controller]   kind = "computed_torque" | "pd_gravity" | "independent_pid"
                   kp, kd, ki, torque_limit ("urdf", a number or a list)
    [simulation]   t_final, dt, q0, v0, integrator ("rk4" | "adaptive" | "vern7" | "dopri5"),
                   rtol, atol, control_rate
    [disturbance]  amplitude, omega, phase          (τ_d = amplitude sin(omega t + phase))
    [friction]     viscous, coulomb, smoothing
    [tuning]       bounds = {kp = [lo, hi], kd = [lo, hi], ki = [lo, hi]}, objective,
                   gains ("shared" | "per_joint"), controller ("pd" | "pid"), effort_weight
    [pso]          n_particles, iterations, c1, c2, inertia, seed, velocity_clamp, topology, ...

Numbers may be written with π, as strings: ``omega = "5*pi"``, ``phase = [0, "pi/2"]``.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from pdpso.control import ComputedTorque, IndependentPID, PDGravity
from pdpso.disturbance import Friction, SineDisturbance
from pdpso.exceptions import ConfigError, PdpsoError
from pdpso.model import Arm
from pdpso.pso import PSOConfig
from pdpso.references import Quintic, Sine, Step, Waypoints

SECTIONS = {
    "arm": {"robot", "urdf", "package_dirs", "locked_joints", "tool_frame"},
    "reference": {
        "kind",
        "amplitude",
        "omega",
        "phase",
        "offset",
        "final",
        "initial",
        "start",
        "end",
        "duration",
        "t_start",
        "times",
        "positions",
        "bc_type",
    },
    "controller": {"kind", "kp", "kd", "ki", "torque_limit"},
    "simulation": {
        "t_final",
        "dt",
        "q0",
        "v0",
        "integrator",
        "rtol",
        "atol",
        "control_rate",
        "error_control",
    },
    "disturbance": {"amplitude", "omega", "phase"},
    "friction": {"viscous", "coulomb", "smoothing"},
    "tuning": {
        "bounds",
        "objective",
        "gains",
        "controller",
        "effort_weight",
        "torque_limit",
        "early_stopping",
    },
    "pso": {f.name for f in fields(PSOConfig)},
}
CONTROLLERS = {
    "computed_torque": ComputedTorque,
    "pd_gravity": PDGravity,
    "independent_pid": IndependentPID,
}
_PI = re.compile(r"^\s*([-+]?[0-9.]*(?:[eE][-+]?[0-9]+)?)\s*\*?\s*pi\s*(?:/\s*([0-9.]+))?\s*$")


def number(value: Any, where: str) -> float:
    """A float from a number or a string such as ``"5*pi"``, ``"-pi/2"`` or ``"0.3"``."""
    if isinstance(value, bool):
        raise ConfigError(where, "a number", value)
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            m = _PI.match(value)
            if m:
                head = m.group(1)
                factor = (
                    float(head) if head not in ("", "+", "-") else (-1.0 if head == "-" else 1.0)
                )
                return factor * np.pi / (float(m.group(2)) if m.group(2) else 1.0)
    raise ConfigError(where, "a number (or a string like '5*pi')", value)


def numbers(value: Any, where: str) -> float | list:
    """A number or a (nested) list of numbers, π strings allowed."""
    if isinstance(value, list | tuple):
        return [numbers(v, f"{where}[{i}]") for i, v in enumerate(value)]
    return number(value, where)


def load(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read and check an experiment file: known sections and fields only."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError("--config", "a readable TOML file", str(path)) from e
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise PdpsoError(f"{path}: not valid TOML: {e}") from e
    for section, body in data.items():
        if section not in SECTIONS:
            raise ConfigError(
                f"{path}: [{section}]", f"a section among {sorted(SECTIONS)}", section
            )
        if not isinstance(body, dict):
            raise ConfigError(f"{path}: {section}", "a [section] table", body)
        for key in body:
            if key not in SECTIONS[section]:
                raise ConfigError(
                    f"{path}: {section}.{key}", f"a field among {sorted(SECTIONS[section])}", key
                )
    data["_source"] = {"path": str(path)}
    return data


def _where(cfg: dict, section: str, key: str) -> str:
    src = cfg.get("_source", {}).get("path")
    return f"{src}: {section}.{key}" if src else f"{section}.{key}"


def _get(cfg: dict, section: str, key: str, default: Any = None, kind: str = "numbers") -> Any:
    value = cfg.get(section, {}).get(key, default)
    if value is None or kind == "raw":
        return value
    where = _where(cfg, section, key)
    if kind == "numbers":
        return numbers(value, where)
    if kind == "str":
        if not isinstance(value, str):
            raise ConfigError(where, "a string", value)
        return value
    raise AssertionError(kind)  # programming error, not user input


def build_arm(cfg: dict) -> Arm:
    """The arm of an experiment (default: the paper's arm)."""
    robot = _get(cfg, "arm", "robot", kind="raw")
    urdf = _get(cfg, "arm", "urdf", kind="raw")
    if robot is not None and urdf is not None:
        raise ConfigError(
            _where(cfg, "arm", "robot"), "either robot or urdf, not both", (robot, urdf)
        )
    locked = _get(cfg, "arm", "locked_joints", kind="raw")
    tool = _get(cfg, "arm", "tool_frame", kind="raw")
    if urdf is not None:
        base = Path(cfg.get("_source", {}).get("path", ".")).parent
        path = Path(urdf) if Path(urdf).is_absolute() else base / urdf
        dirs = _get(cfg, "arm", "package_dirs", kind="raw")
        return Arm.from_urdf(path, package_dirs=dirs, locked_joints=locked, tool_frame=tool)
    kwargs = {"tool_frame": tool} if tool else {}
    if locked is not None:
        kwargs["locked_joints"] = locked
    return Arm.from_robot_data(robot or "paper", **kwargs)


def build_reference(cfg: dict, n: int):
    """The reference trajectory (default: the paper's step to q_d = 1 on every joint)."""
    kind = _get(cfg, "reference", "kind", "step", kind="str")
    g = lambda key, default=None: _get(cfg, "reference", key, default)  # noqa: E731
    if kind == "sine":
        return Sine(g("amplitude", 1.0), g("omega", 1.0), g("phase", 0.0), g("offset", 0.0), n=n)
    if kind == "step":
        return Step(
            np.broadcast_to(g("final", 1.0), (n,)),
            None if g("initial") is None else np.broadcast_to(g("initial"), (n,)),
        )
    if kind == "quintic":
        start, end = g("start", 0.0), g("end", 1.0)
        return Quintic(
            np.broadcast_to(start, (n,)),
            np.broadcast_to(end, (n,)),
            g("duration", 1.0),
            g("t_start", 0.0),
        )
    if kind == "waypoints":
        return Waypoints(
            g("times"), g("positions"), _get(cfg, "reference", "bc_type", "clamped", kind="str")
        )
    raise ConfigError(
        _where(cfg, "reference", "kind"), "'sine', 'step', 'quintic' or 'waypoints'", kind
    )


def build_controller(cfg: dict):
    """The controller (default: computed torque with the paper's PSO gains)."""
    kind = _get(cfg, "controller", "kind", "computed_torque", kind="str")
    if kind not in CONTROLLERS:
        raise ConfigError(_where(cfg, "controller", "kind"), f"one of {sorted(CONTROLLERS)}", kind)
    limit = _get(cfg, "controller", "torque_limit", kind="raw")
    if limit is not None and limit != "urdf":
        limit = numbers(limit, _where(cfg, "controller", "torque_limit"))
    return CONTROLLERS[kind](
        _get(cfg, "controller", "kp", 645.477),
        _get(cfg, "controller", "kd", 43.905),
        _get(cfg, "controller", "ki", 0.0),
        torque_limit=limit,
    )


def build_loads(cfg: dict):
    """(disturbance, friction) or None each."""
    dist = None
    if "disturbance" in cfg:
        dist = SineDisturbance(
            _get(cfg, "disturbance", "amplitude", 0.0),
            _get(cfg, "disturbance", "omega", 1.0),
            _get(cfg, "disturbance", "phase", 0.0),
        )
    fric = None
    if "friction" in cfg:
        fric = Friction(
            _get(cfg, "friction", "viscous", 0.0),
            _get(cfg, "friction", "coulomb", 0.0),
            _get(cfg, "friction", "smoothing", 1e-2),
        )
    return dist, fric


def simulation_kwargs(cfg: dict) -> dict[str, Any]:
    """Keyword arguments for :func:`pdpso.simulate` from [simulation]."""
    out = {
        "t_final": _get(cfg, "simulation", "t_final", 10.0),
        "dt": _get(cfg, "simulation", "dt", 1e-3),
        "q0": _get(cfg, "simulation", "q0"),
        "v0": _get(cfg, "simulation", "v0"),
        "integrator": _get(cfg, "simulation", "integrator", "adaptive", kind="str"),
        "control_rate": _get(cfg, "simulation", "control_rate"),
    }
    for key in ("rtol", "atol"):
        if _get(cfg, "simulation", key) is not None:
            out[key] = _get(cfg, "simulation", key)
    if _get(cfg, "simulation", "error_control", kind="raw") is not None:
        out["error_control"] = _get(cfg, "simulation", "error_control", kind="str")
    return out


def pso_config(cfg: dict) -> PSOConfig:
    """The [pso] section as a :class:`PSOConfig`."""
    body = dict(cfg.get("pso", {}))
    for key, value in body.items():
        if isinstance(value, list):
            body[key] = tuple(numbers(value, _where(cfg, "pso", key)))
    try:
        return PSOConfig(**body)
    except TypeError as e:
        raise ConfigError(_where(cfg, "pso", "?"), "PSOConfig fields", str(e)) from e
