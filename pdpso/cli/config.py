"""Experiment files: a TOML description of an experiment, a controller, and a tuning run.

Used by the command line (``pdpso simulate --config FILE``, ``pdpso tune --config FILE``). The
experiment's tables are exactly those of :meth:`pdpso.Experiment.to_dict` (``[arm]``,
``[plant]``, ``[reference]``, ``[simulation]``, ``[sampling]``, ``[solver]``, ``[disturbance]``,
``[friction]``, and an optional top-level ``format = "pdpso.experiment/2"``: a file of another
format is refused, naming it), so the ``"experiment"`` entry of any ``summary.json`` is a valid
file too; the rest belong to the command: ``[controller]`` (``law``, ``kp``, ``kd``, ``ki``,
``torque_limit``), ``[tuning]`` (the fields of :class:`pdpso.SearchSpace` and
:class:`pdpso.Cost` by name, ``"none"`` for a margin's None, plus ``early_stopping`` and
``polish``) and ``[pso]`` (the fields of :class:`pdpso.PSOConfig`, over its defaults: the
search :func:`pdpso.tune` runs by default). The guide's Command line section lists every
field. Numbers may be written with π, as strings: ``omega = "5*pi"``, ``phase = [0, "pi/2"]``.

A table or field that no command knows is an error. One that belongs to another command or to
another kind of reference (``[pso]`` in a ``simulate`` file, ``[controller]`` in a ``tune`` file,
``amplitude`` on a step) is found by :func:`unused`: the command line warns and drops it, or
refuses it under ``--strict``.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from pdpso.checks import choice, flag, numbers
from pdpso.exceptions import ConfigError, MemoryCapError, PdpsoError, URDFError
from pdpso.model.arm import Arm
from pdpso.optimizers import PSOConfig
from pdpso.sim.controllers import ComputedTorque, Controller, IndependentPID, PDGravity
from pdpso.sim.experiment import SECTIONS as EXPERIMENT_SECTIONS
from pdpso.sim.experiment import Experiment
from pdpso.sim.references import KINDS
from pdpso.sim.sizes import check_memory
from pdpso.tuning.cost import Cost
from pdpso.tuning.run import RunOptions
from pdpso.tuning.space import SearchSpace

#: the command's own tables and their fields (the experiment's tables are checked by Experiment)
COMMAND_SECTIONS: dict[str, tuple[str, ...]] = {
    "controller": ("law", "kp", "kd", "ki", "torque_limit"),
    "tuning": (
        *(f.name for f in fields(SearchSpace)),
        *(f.name for f in fields(Cost)),
        "early_stopping",
        "polish",
    ),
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
    """Read an experiment file: its tables as a dict (checked by :func:`check_tables`).

    Raises:
        ConfigError: the file cannot be read, is not UTF-8 or not TOML, or has an unknown table
            or field; the message names the file.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:  # missing, a folder, not readable
        raise ConfigError("--config", "a readable TOML file", f"{path} ({e.strerror})") from e
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        where = f"byte {raw[e.start]:#04x} at line {line} (offset {e.start})"
        raise ConfigError(str(path), "a UTF-8 text file", f"{where}, not UTF-8") from e
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise PdpsoError(f"{path}: not valid TOML: {e}") from e
    check_tables(data, str(path))
    _resolve_paths(data, path.parent)
    data["_source"] = {"path": str(path)}
    return data


def check_tables(data: dict[str, Any], where: str) -> None:
    """Check the tables of an experiment file (or of a saved summary): every table is known and
    is a table, and the command's own tables hold only their fields (the experiment's fields
    are checked by :meth:`pdpso.Experiment.from_dict`).

    Args:
        data: the tables, ``{"simulation": {...}, ...}``.
        where: the file, for the messages.

    Raises:
        ConfigError: an unknown table or field, or a value where a table goes; the message names
            ``where: table.field``.
    """
    known = (*EXPERIMENT_SECTIONS, *COMMAND_SECTIONS)
    for section, body in data.items():
        if section == "format":  # the experiment's layout version, checked by Experiment
            continue
        if section not in known:
            raise ConfigError(f"{where}: [{section}]", f"a table among {list(known)}", section)
        if not isinstance(body, dict):
            raise ConfigError(f"{where}: {section}", "a [section] table", body)
    for section, allowed in COMMAND_SECTIONS.items():
        for key in data.get(section, {}):
            if key not in allowed:
                raise ConfigError(
                    f"{where}: {section}.{key}", f"a field among {list(allowed)}", key
                )


#: the tables each command does not use, and why
NOT_USED: dict[str, dict[str, str]] = {
    "simulate": {"pso": "is not used by simulate", "tuning": "is not used by simulate"},
    "tune": {"controller": "is not used by tune (it searches the gains)"},
}


@dataclass(frozen=True)
class Unused:
    """A table, field or option that a command does not use (see :func:`unused`).

    Attributes:
        name: where it is: ``"file: [pso]"``, ``"file: reference.amplitude"`` or an option,
            ``"--kp"``.
        reason: why it is not used, completing the name: ``"is not used by simulate"``.
        expected: what ``--strict`` expects there, for its error.
        section: the table it is in (or is).
        key: the field; None for the whole table.
    """

    name: str
    reason: str
    expected: str
    section: str
    key: str | None = None

    def warning(self) -> str:
        """The warning: ``"file: [pso] is not used by simulate; ignored"``."""
        return f"{self.name} {self.reason}; ignored"

    def error(self) -> ConfigError:
        """The error ``--strict`` raises instead."""
        return ConfigError(self.name, f"{self.expected} (--strict)", self.name.rpartition(": ")[2])

    def drop(self, cfg: dict[str, Any]) -> None:
        """Remove it from the configuration ``cfg``."""
        if self.key is None:
            cfg.pop(self.section, None)
        elif isinstance(cfg.get(self.section), dict):
            cfg[self.section].pop(self.key, None)


def unused(cfg: dict[str, Any], command: str) -> list[Unused]:
    """What ``command`` would silently ignore in a configuration: the tables of another command
    (:data:`NOT_USED`) and the [reference] fields of another kind of reference.

    A field set by an option (``cfg["_options"]``, see the command line) is named by the option;
    the rest by ``file: [table]`` or ``file: table.field``. Fields no command knows are not
    listed: they stay errors.

    Args:
        cfg: the configuration (:func:`load`, with the command line's options on top).
        command: ``"simulate"`` or ``"tune"``.
    """
    options: dict[str, str] = cfg.get("_options", {})
    src = cfg.get("_source", {}).get("path") or "experiment"
    found: list[Unused] = []
    for section, reason in NOT_USED.get(command, {}).items():
        body = cfg.get(section)
        if body is None:
            continue
        expected = f"a table that {command} uses"
        keys = list(body) if isinstance(body, dict) else []
        by_option = [k for k in keys if f"{section}.{k}" in options]
        for key in by_option:
            option = options[f"{section}.{key}"]
            found.append(Unused(option, reason, f"an option that {command} uses", section, key))
        if not by_option or len(by_option) < len(keys):
            found.append(Unused(f"{src}: [{section}]", reason, expected, section))
    ref = cfg.get("reference")
    if isinstance(ref, dict):
        kind = ref.get("kind", "step")
        if isinstance(kind, str) and kind in KINDS:
            for key in ref:
                if key == "kind" or key in KINDS[kind] or key not in REFERENCE_FIELDS:
                    continue
                takes = ", ".join(KINDS[kind])
                found.append(
                    Unused(
                        options.get(f"reference.{key}") or f"{src}: reference.{key}",
                        f"is not a field of a {kind} reference ({takes})",
                        f"a field of a {kind} reference ({takes})",
                        "reference",
                        key,
                    )
                )
    return found


def _resolve_paths(data: dict[str, Any], base: Path) -> None:
    """URDF and SRDF paths and package folders in [arm] and [plant] are relative to the file's
    folder."""
    for section in ("arm", "plant"):
        table = data.get(section) or {}
        for key in ("urdf", "srdf"):
            path = table.get(key)
            if isinstance(path, str) and not Path(path).is_absolute():
                table[key] = str((base / path).resolve())
        dirs = table.get("package_dirs")
        if isinstance(dirs, list):
            table["package_dirs"] = [
                str((base / d).resolve()) if isinstance(d, str) and not Path(d).is_absolute() else d
                for d in dirs
            ]


def _where(cfg: dict, section: str, key: str | None = None) -> str:
    src = cfg.get("_source", {}).get("path") or "experiment"
    return f"{src}: {section}" + ("" if key is None else f".{key}")


def build_experiment(cfg: dict) -> Experiment:
    """The experiment of a configuration (default: the paper's arm and a step to 1 rad).

    Raises:
        ConfigError: a bad table or field, a missing URDF file or an unknown robot, joint or
            frame; the message names ``file: table.field``.
    """
    tables = {k: v for k, v in cfg.items() if k in (*EXPERIMENT_SECTIONS, "format")}
    where = cfg.get("_source", {}).get("path") or "experiment"
    try:
        return Experiment.from_dict(tables, where)
    except URDFError as e:  # it names the file; name the field that gave it, too
        for table in ("arm", "plant"):
            body = tables.get(table)
            if isinstance(body, dict) and body.get("urdf") is not None:
                if Path(str(body["urdf"])) == Path(str(e.path)):
                    expected = "a URDF file pdpso can load"
                    raise ConfigError(f"{where}: {table}.urdf", expected, str(e)) from e
        robot = next((t for t in ("arm", "plant") if (tables.get(t) or {}).get("robot")), None)
        if robot is None:
            raise
        raise ConfigError(f"{where}: {robot}.robot", "a loadable robot", str(e)) from e


def build_controller(cfg: dict, arm: Arm | None = None) -> Controller:
    """The controller of [controller] (default: computed torque with :data:`DEFAULT_GAINS`).

    Args:
        cfg: the configuration.
        arm: when given, the gains and the torque limit are also checked against this arm (as
            a simulation will), so that a wrong width names the field.
    """
    body = cfg.get("controller", {})
    law = body.get("law", "computed_torque")
    choice(_where(cfg, "controller", "law"), law, tuple(CONTROLLERS))
    gains = {
        k: numbers(body.get(k, v), _where(cfg, "controller", k)) for k, v in DEFAULT_GAINS.items()
    }
    limit = body.get("torque_limit")
    if limit is not None and limit != "urdf":
        limit = numbers(limit, _where(cfg, "controller", "torque_limit"))
    try:
        ctrl = CONTROLLERS[law](**gains, torque_limit=limit)
        if arm is not None:
            ctrl.bind(arm)
    except ConfigError as e:
        raise type(e)(_where(cfg, "controller", e.name), e.expected, e.got) from e
    return ctrl


@dataclass(frozen=True)
class TuningTable:
    """The [tuning] table, checked: the value objects :func:`pdpso.tune` takes.

    Attributes:
        space: the search space (its fields ``bounds``, ``sharing``, ``terms``).
        cost: the cost (its fields ``criterion``, ``effort_weight``, ``constraints``,
            ``max_saturation``, ``gain_margin``, ``phase_margin``, ``aggregate``, ``alpha``).
        run: the run options (``early_stopping``; the command line adds the rest).
        polish: refine the search's best gains with exact gradients (``tune(polish=True)``).
    """

    space: SearchSpace
    cost: Cost
    run: RunOptions
    polish: bool = False


#: the ranges ``--bounds-kp`` / ``--bounds-kd`` / ``--bounds-ki`` complete when only some are
#: given (without any, ``pdpso tune`` uses :func:`pdpso.tuning.default_bounds`)
DEFAULT_BOUNDS = {"kp": [1.0, 1000.0], "kd": [1.0, 100.0]}
#: the [tuning] fields that may be ``"none"`` in a file (TOML has no null)
NONE_FIELDS = ("gain_margin", "phase_margin")
#: the [tuning] fields that are real numbers, where π strings are read
TUNING_REALS = ("effort_weight", "max_saturation", "gain_margin", "phase_margin", "alpha")


def tuning_table(cfg: dict, experiment: Experiment | None = None) -> TuningTable:
    """The [tuning] table as value objects (every field checked, named ``file: tuning.field``).

    Args:
        cfg: the configuration.
        experiment: when given, the bounds are also checked against its arm (as
            :func:`pdpso.tune` will), so that a wrong width names the field.
    """
    body = dict(cfg.get("tuning", {}))
    at = lambda key: _where(cfg, "tuning", key)  # noqa: E731
    bounds = body.get("bounds")
    if bounds is not None and not isinstance(bounds, dict):
        raise ConfigError(at("bounds"), "a table like {kp = [lo, hi], kd = [lo, hi]}", bounds)
    if bounds is not None:
        body["bounds"] = {k: numbers(v, f"{at('bounds')}.{k}") for k, v in bounds.items()}
    for key in TUNING_REALS:
        value = body.get(key)
        if key in NONE_FIELDS and value == "none":
            body[key] = None
        elif value is not None:
            body[key] = numbers(value, at(key))
    polish = flag(at("polish"), body.pop("polish", False))
    early = flag(at("early_stopping"), body.pop("early_stopping", True))
    fields_of = {kind: [f.name for f in fields(kind)] for kind in (SearchSpace, Cost)}
    try:
        space = SearchSpace(**{k: v for k, v in body.items() if k in fields_of[SearchSpace]})
        cost = Cost(**{k: v for k, v in body.items() if k in fields_of[Cost]})
        if experiment is not None:
            space.resolve(experiment, cost.margins(experiment)[0]).box(experiment.n)
    except ConfigError as e:  # its names are fields, bounds or bounds['kp']
        field = re.sub(r"\['(\w+)'\]", r".\1", e.name)
        raise type(e)(at(field), e.expected, e.got) from e
    return TuningTable(space, cost, RunOptions(early_stopping=early), polish)


#: the [pso] fields that are real numbers, where π strings are read (the others are names,
#: integers or flags)
PSO_REALS = ("c1", "c2", "inertia", "velocity_clamp", "ftol", "time_limit")


def pso_config(cfg: dict, experiment: Experiment | None = None) -> PSOConfig:
    """The [pso] table as a :class:`PSOConfig`: its fields over the defaults, the search
    :func:`pdpso.tune` runs by default (one search for the API and the command line).

    Args:
        cfg: the configuration.
        experiment: when given, a batch of the whole swarm on it is also checked against the
            memory cap (as :func:`pdpso.tune` will), so that a too large swarm names the field.
    """
    body = dict(cfg.get("pso", {}))
    for key, value in body.items():
        if isinstance(value, list):
            body[key] = tuple(numbers(value, _where(cfg, "pso", key)))
        elif isinstance(value, str) and key in PSO_REALS:
            body[key] = numbers(value, _where(cfg, "pso", key))
    try:
        pso = PSOConfig(**body)
    except ConfigError as e:
        raise type(e)(_where(cfg, "pso", e.name), e.expected, e.got) from e
    if experiment is not None:
        try:
            check_memory(experiment, pso.n_particles, record=False, batch_setting="n_particles")
        except MemoryCapError as e:
            if e.name != "n_particles":
                raise
            raise type(e)(_where(cfg, "pso", e.name), e.expected, e.got) from e
    return pso
