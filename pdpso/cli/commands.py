"""The commands of ``pdpso`` (``tune`` is in :mod:`pdpso.cli.tuning`) and what they share: the
configuration with the options on top, errors named by the option, the results folder."""

from __future__ import annotations

import argparse
import dataclasses
import fnmatch
import json
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from pdpso.checks import integer, jsonable
from pdpso.cli import config
from pdpso.exceptions import ConfigError
from pdpso.files import (
    RUN_FIGURES,
    RUN_FILES,
    atomic_write,
    check_writable,
    results_folder,
    staged_run,
)
from pdpso.sim.experiment import SIMULATION_FIELDS
from pdpso.sim.solver import Solver

EXIT_USAGE = 2
#: ``pdpso tune`` whose best gain set keeps no limit and margin set (feasible: false)
EXIT_INFEASIBLE = 3
#: ``pdpso validate`` whose MuJoCo replay disagrees with the run beyond ``--tolerance``
EXIT_DISAGREES = 4
#: the options (their argparse names) that set the [sampling] table's fields
SAMPLING_OPTIONS = {
    "control_rate": "rate",
    "delay_samples": "delay",
    "encoder_resolution": "encoder_resolution",
    "encoder_noise": "encoder_noise",
    "noise_seed": "noise_seed",
    "velocity_cutoff": "velocity_cutoff",
}
EXIT_INTERRUPTED = 130
#: the layout of the summary.json (and interrupted.json) the commands write and ``--from`` reads
#: (1: before it recorded one)
SUMMARY_FORMAT = "pdpso.summary/2"


def _config(args: argparse.Namespace) -> dict[str, Any]:
    """The experiment file or saved summary (if any) with the command-line options on top.

    ``cfg["_options"]`` maps each field an option set (``"simulation.dt"``,
    ``"sampling.rate"``) to that option (``"--dt"``, ``"--control-rate"``), for
    :func:`_named_by_options`.
    """
    cfg: dict[str, Any] = config.load(args.config) if args.config else {}
    source = getattr(args, "from_summary", None)
    if source is not None:
        if args.config:
            raise ConfigError("--from", "either --from or --config, not both", str(source))
        cfg = _from_summary(source)
    options: dict[str, str] = {}

    def put(section: str, key: str, value: Any, option: str) -> None:
        if value is not None:
            cfg.setdefault(section, {})[key] = value
            options[f"{section}.{key}"] = option

    def option_of(name: str) -> str:
        return "--" + name.replace("_", "-")

    if args.robot is not None or args.urdf is not None:
        cfg["arm"] = {k: v for k, v in (cfg.get("arm") or {}).items() if k not in ("robot", "urdf")}
        for key in ("package_dirs", "nq", "srdf", "control_rate", "xacro_args", "expanded_urdf"):
            cfg["arm"].pop(key, None)
    put("arm", "robot", args.robot, "--robot")
    put("arm", "urdf", None if args.urdf is None else str(args.urdf.resolve()), "--urdf")
    dirs = args.package_dirs and [str(Path(d).resolve()) for d in args.package_dirs]
    put("arm", "package_dirs", dirs, "--package-dir")
    put("arm", "locked_joints", args.locked_joints and dict(args.locked_joints), "--lock")
    put("arm", "inertia", args.arm_inertia, "--arm-inertia")
    put("arm", "fixed_base", args.fixed_base, "--fixed-base")
    if args.xacro_args:  # on top of the file's; another expansion than a recorded one
        table = cfg.setdefault("arm", {})
        table.pop("expanded_urdf", None)
        earlier = table.get("xacro_args")
        given = {**(earlier if isinstance(earlier, dict) else {}), **dict(args.xacro_args)}
        put("arm", "xacro_args", given, "--xacro-arg")
    if args.kind is not None:
        cfg["reference"] = {}
        put("reference", "kind", args.kind, "--reference")
    for key in config.REFERENCE_FIELDS:  # the file-only fields stay None
        put("reference", key, getattr(args, key, None), option_of(key))
    for key, attr in (("law", "controller_law"), ("kp", "kp"), ("kd", "kd"), ("ki", "ki")):
        put("controller", key, getattr(args, attr, None), option_of(attr.removesuffix("_law")))
    for key in SIMULATION_FIELDS:
        put("simulation", key, getattr(args, key, None), option_of(key))
    for option, key in SAMPLING_OPTIONS.items():
        put("sampling", key, getattr(args, option, None), option_of(option))
    for key in (f.name for f in dataclasses.fields(Solver)):
        put("solver", key, getattr(args, key, None), option_of(key))
    put("disturbance", "amplitude", args.disturbance, "--disturbance")
    if args.disturbance is not None or args.disturbance_omega is not None:
        cfg.setdefault("disturbance", {}).setdefault("omega", "5*pi")
    put("disturbance", "omega", args.disturbance_omega, "--disturbance-omega")
    put("friction", "viscous", args.viscous, "--viscous")
    put("friction", "coulomb", args.coulomb, "--coulomb")
    cfg["_options"] = options
    return cfg


@contextmanager
def _named_by_options(options: dict[str, str]) -> Iterator[None]:
    """Re-raise a :class:`ConfigError` about a field an option set under the option's name.

    Args:
        options: field (``"simulation.dt"``, or a bare ``"iterations"``) -> option (``"--dt"``).
    """
    try:
        yield
    except ConfigError as e:
        field = e.name.rpartition(": ")[2]  # the name is "source: table.field[...]"
        for key, option in options.items():
            if field == key or field.startswith((f"{key}[", f"{key}.")):
                bare = option.removeprefix("--").replace("-", "_")
                name = option if field == bare else f"{option} ({field})"
                raise _renamed(e, name) from e
        raise


def _renamed(e: ConfigError, name: str) -> ConfigError:
    """``e`` under another name: of the same class (whose constructor may take other arguments,
    like :class:`~pdpso.exceptions.CheckpointError`'s), with the same data and message."""
    new = type(e).__new__(type(e))
    new.__dict__.update(e.__dict__)
    new.name = name
    message = str(e)
    rest = message[len(e.name) :] if message.startswith(e.name) else f": {message}"
    new.args = (f"{name}{rest}",)
    return new


def _from_summary(path: Path) -> dict[str, Any]:
    """The experiment and controller tables of a summary.json written by ``pdpso simulate`` or
    ``pdpso tune``."""
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:  # missing, a folder, not readable
        raise ConfigError("--from", "a readable summary.json", f"{path} ({e.strerror})") from e
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ConfigError("--from", "a summary.json (JSON)", f"{path}: {e}") from e
    if not isinstance(summary, dict) or not isinstance(summary.get("experiment"), dict):
        raise ConfigError(
            "--from",
            "a summary.json with an 'experiment' entry (pdpso simulate or tune)",
            str(path),
        )
    found = summary.get("format", "pdpso.summary/1")
    if found != SUMMARY_FORMAT:
        raise ConfigError(
            "--from",
            f"a summary of format {SUMMARY_FORMAT!r}, not {found!r} (an earlier pdpso wrote it)",
            str(path),
        )
    cfg = {k: v for k, v in summary["experiment"].items() if v is not None}
    ctrl = summary.get("controller")
    if isinstance(ctrl, dict):
        cfg["controller"] = {k: v for k, v in ctrl.items() if v is not None}
    elif ctrl is not None:
        cfg["controller"] = ctrl  # for check_tables to refuse, naming it
    config.check_tables(cfg, str(path))
    cfg["_source"] = {"path": str(path)}
    return cfg


def _write_json(path: Path, content: dict[str, Any]) -> None:
    atomic_write(path, json.dumps(jsonable(content), indent=2))


def _write_summary(out: Path, summary: dict[str, Any]) -> None:
    _write_json(out / "summary.json", {"format": SUMMARY_FORMAT, **summary})


def _drop_unused(cfg: dict[str, Any], command: str, strict: bool) -> None:
    """Warn about (and drop) what ``command`` does not use in ``cfg``; refuse it if ``strict``."""
    for item in config.unused(cfg, command):
        if strict:
            raise item.error()
        print(f"pdpso: warning: {item.warning()}", file=sys.stderr)
        item.drop(cfg)


def _out(args: argparse.Namespace, command: str) -> Path:
    """The results folder: ``--out``, default ``results/<command>``."""
    return Path("results") / command if args.out is None else args.out


def _staged(args: argparse.Namespace, command: str) -> Any:
    """The results folder, locked and staged for this run (:func:`pdpso.files.staged_run`)."""
    out = _out(args, command)
    return staged_run(out, overwrite=args.overwrite, what="--out", command=command)


@contextmanager
def _interrupts_counted() -> Iterator[list[int]]:
    """Count the Ctrl-Cs (SIGINT) that come while the block runs, still raising
    KeyboardInterrupt for each: a library that swallows one (matplotlib's ``except Exception``
    around an import the interrupt broke) cannot make the run finish as if none came. The
    block calls :func:`_unless_interrupted` before its results are committed."""
    seen: list[int] = []
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield seen  # not ours to watch (a thread), or ignored (a background job)
        return

    def counted(signum: int, frame: Any) -> None:
        seen.append(signum)
        previous(signum, frame)

    signal.signal(signal.SIGINT, counted)
    try:
        yield seen
    finally:
        signal.signal(signal.SIGINT, previous)


def _unless_interrupted(seen: list[int]) -> None:
    """Raise the KeyboardInterrupt of a Ctrl-C that something swallowed."""
    if seen:
        raise KeyboardInterrupt


def _check_checkpoint(args: argparse.Namespace, out: Path) -> None:
    """``--resume`` names an existing file; ``--checkpoint`` a file path in a writable folder,
    new unless it is the file resumed from or ``--overwrite`` is given, and not a file the run
    writes into ``out``."""
    resume, checkpoint = args.resume, args.checkpoint
    if resume is not None:
        if resume.is_dir():
            raise ConfigError("--resume", "a checkpoint file, not a folder", str(resume))
        if not resume.is_file():
            expected = "an existing checkpoint file (written by --checkpoint)"
            raise ConfigError("--resume", expected, f"{resume} (no such file)")
    if checkpoint is None:
        return
    if checkpoint.is_dir():
        raise ConfigError("--checkpoint", "a file path, not a folder", str(checkpoint))
    _not_an_output(checkpoint, out)
    check_writable(checkpoint.parent, "--checkpoint")
    resumed = resume is not None and checkpoint.exists() and os.path.samefile(checkpoint, resume)
    if checkpoint.exists() and not resumed and not args.overwrite:
        raise ConfigError(
            "--checkpoint",
            "a new file, the file given to --resume, or --overwrite to replace it",
            f"{checkpoint} (exists)",
        )


def _not_an_output(checkpoint: Path, out: Path) -> None:
    """Refuse a ``--checkpoint`` path that is (or may become) one of the run's own files."""
    where = checkpoint.resolve().parent
    top, figures = out.resolve(), out.resolve() / "figures"
    name = checkpoint.name
    outputs = (*RUN_FILES, ".pdpso*")  # and the lock file
    ours = (where == top and any(fnmatch.fnmatchcase(name, p) for p in outputs)) or (
        where == figures and any(fnmatch.fnmatchcase(name, p) for p in RUN_FIGURES)
    )
    if ours:
        raise ConfigError(
            "--checkpoint",
            f"a file other than the run's outputs in --out ({', '.join(RUN_FILES[:4])}, ...)",
            str(checkpoint),
        )


def cmd_simulate(args: argparse.Namespace) -> int:
    import pdpso

    cfg = _config(args)
    _drop_unused(cfg, "simulate", args.strict)
    with _named_by_options(cfg["_options"]):
        exp = config.build_experiment(cfg)
        ctrl = config.build_controller(cfg, exp.arm)
    with _interrupts_counted() as interrupts, _staged(args, "simulate") as stage:
        res = pdpso.simulate(exp, ctrl, progress=not args.no_progress and sys.stderr.isatty())
        res.save(stage.folder / "result.npz")
        arm = exp.arm
        summary = {
            "command": "simulate",
            "arm": arm.describe(),
            "experiment": exp.to_dict(),
            "controller": ctrl.to_dict(),
            "solver": exp.solver_used(),
            "diverged": res.diverged.tolist(),
            "divergence_reason": res.divergence_reason,
            "rms": res.rms().tolist(),
            "metrics": res.metrics().to_dict(),
            "limits": res.limits().item(0),
            "info": res.info,
            "files": {"result": "result.npz"},
        }
        if not args.no_figures:
            from pdpso import plots

            title = f"{arm.name}: {exp.reference!r}"
            plots.save_figure(plots.plot_result(res, title=title), stage.folder / "overview.png")
            summary["files"]["figures"] = ["overview.png"]
        _write_summary(stage.folder, summary)
        _unless_interrupted(interrupts)
    out = stage.out
    units = [u.position for u in arm.joint_units]
    if len(set(units)) == 1:
        rms = "[" + ", ".join(f"{x:.4g}" for x in res.rms()[0]) + f"] {units[0]}"
    else:  # prismatic joints in m beside revolute ones in rad
        pairs = zip(res.rms()[0], units, strict=True)
        rms = "[" + ", ".join(f"{x:.4g} {u}" for x, u in pairs) + "]"
    print(
        f"{arm.name}: RMS error per joint {rms}"
        + (f" (DIVERGED: {res.divergence_reason[0]})" if res.diverged[0] else "")
        + f"; results in {out}/"
    )
    print(_limits_row(res.limits()))
    return 0


def _limits_row(use) -> str:
    """One line of a run's use of the limits (a :class:`~pdpso.sim.limits.LimitReport`, item 0)."""
    return (
        f"limits: peak |tau|/limit {np.array2string(use.effort[0], precision=2)}  "
        f"saturated {np.array2string(use.saturated[0], precision=3)}  "
        f"peak |v|/limit {np.array2string(use.velocity[0], precision=2)}"
        + ("" if use.within()[0] else "  (outside the limits)")
    )


def cmd_reproduce(args: argparse.Namespace) -> int:
    from pdpso import paper

    names = {"iterations": "--iterations", "seed": "--seed", "out_dir": "--out"}
    with _named_by_options({**names, "overwrite": "--overwrite"}):
        # before the long run starts
        if args.iterations is not None:
            integer("iterations", args.iterations, 1)
        integer("seed", args.seed, 0)
        # refused here, before anything is imported (reproduce locks and stages it)
        out, _ = results_folder(_out(args, "paper"), overwrite=args.overwrite, what="--out")
        paper.reproduce(
            out,
            overwrite=args.overwrite,
            quick=args.quick,
            seed=args.seed,
            iterations=args.iterations,
            progress=not args.no_progress,
            animate=not args.no_animation,
        )
    return 0


def cmd_animate(args: argparse.Namespace) -> int:
    from pdpso import viz

    names = {"html": "--html", "item": "--item", "urdf": "--urdf", "package_dirs": "--package-dir"}
    names |= {"fps": "--fps", "camera": "--camera", "at": "--at"}
    scene = {k: getattr(args, k) for k in ("fps", "camera", "at") if getattr(args, k) is not None}
    scene["progress"] = sys.stderr.isatty()  # a bar on a terminal, once posing takes 2 s
    with _named_by_options(names):
        path = viz.animate_cli(
            args.result,
            html=args.html,
            open_browser=args.open,
            live=args.live,
            overwrite=args.overwrite,
            urdf=args.urdf,
            package_dirs=args.package_dirs,
            item=args.item,
            **scene,
        )
    if path is not None:
        print(f"wrote {path}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from pdpso.validation import validate

    path = args.result / "result.npz" if args.result.is_dir() else args.result
    names = {"item": "--item", "tolerance": "--tolerance", "timestep": "--timestep"}
    with _named_by_options(names):
        report = validate(
            path,
            engine=args.engine,
            item=args.item,
            tolerance=args.tolerance,
            timestep=args.timestep,
        )
    print(report)
    return 0 if report.passed else EXIT_DISAGREES


def cmd_robots(args: argparse.Namespace) -> int:
    from pdpso.model.robots import PAPER_ROBOT, ROBOTS

    rows = [(PAPER_ROBOT, "the paper's 2-link planar arm (m = 1 kg, a = 1 m), shipped with pdpso")]
    rows += [(name, spec.description) for name, spec in sorted(ROBOTS.items())]
    width = max(len(r[0]) for r in rows)
    for name, text in rows:
        print(f"{name:<{width}}  {text}")
    return 0
