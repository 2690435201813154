"""The ``pdpso`` command line: reproduce, simulate, tune, animate, robots.

User errors (missing files, bad options, bad TOML fields) print one line, ``pdpso: error: ...``,
and exit with status 2: the line names the option (``--dt``) or the field (``file: table.field``)
and says what was expected and what was given. A value given by an option is named by the
option and the field it sets: ``--dt (simulation.dt)``. A tuning whose every gain set diverged
exits with 1, an interrupted run with 130.

A table, field or option that belongs to another command or another kind of reference
(``[pso]`` given to ``simulate``, ``--kp`` to ``tune``, ``amplitude`` on a step) is dropped with
one line, ``pdpso: warning: ...``; ``--strict`` refuses it instead (exit 2).

Nothing is overwritten by surprise, and problems are found before the work starts: the results
folder (``--out``) and the checkpoint's folder are made and checked writable first. A results
folder that holds another run's files (:data:`pdpso.files.RUN_FILES`) is refused unless
``--overwrite``, which first removes those files, and only those, so that a folder holds one
run's files. An
existing ``--checkpoint`` file (other than the one given to ``--resume``) and an existing
``--html`` file are refused unless ``--overwrite``. Every file is written atomically
(:func:`pdpso.files.atomic_write`). Ctrl-C during ``tune`` prints the best gains so far and, without
a checkpoint, writes them to ``interrupted.json`` in the results folder (``pdpso simulate --from``
re-runs them).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from pdpso import config
from pdpso.checks import integer, jsonable, number
from pdpso.exceptions import ConfigError, PdpsoError, TuningInterrupted
from pdpso.experiment import SIMULATION_FIELDS
from pdpso.files import atomic_write, check_writable, clear_run, results_folder
from pdpso.objective import PENALTY
from pdpso.pso import PSOConfig
from pdpso.tune import GAIN_NAMES, KAPPA_RANGE, NATURAL_NAMES, ZETA_RANGE

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


#: the files pdpso's commands write into a results folder (shell patterns), and the figures
#: of ``reproduce`` in its ``figures/`` folder: a folder holding one of them holds another run,
#: and ``--overwrite`` removes these (with the temporary files of interrupted writes), no others
class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_USAGE, f"pdpso: error: {message} (see `{self.prog} --help`)\n")


def _floats(text: str) -> list[float]:
    """'0.5,0' or '5*pi' -> list of floats (π strings allowed)."""
    try:
        return [number(part.strip(), "value") for part in text.split(",")]
    except PdpsoError as e:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from e


def _limit(text: str) -> str | list[float]:
    """'urdf', 'none', or N·m as for :func:`_floats`."""
    if text in ("urdf", "none"):
        return text
    try:
        return _floats(text)
    except argparse.ArgumentTypeError as e:
        raise argparse.ArgumentTypeError(
            f"expected 'urdf', 'none' or N·m (one, or per joint), got {text!r}"
        ) from e


def _rate(text: str) -> str | float:
    """'arm', 'continuous', or a rate [Hz]."""
    if text in ("arm", "continuous"):
        return text
    try:
        return float(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(
            f"expected 'arm', 'continuous' or a rate [Hz], got {text!r}"
        ) from e


def _margin(text: str) -> str | float:
    """``--stability-margin``, ``--phase-margin``: a number, or none."""
    if text == "none":
        return text
    try:
        return float(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"expected a number or none, got {text!r}") from e


def _pair(text: str) -> list[float]:
    values = _floats(text)
    if len(values) != 2:
        raise argparse.ArgumentTypeError(f"expected LO,HI, got {text!r}")
    return values


def _add_model_options(p: argparse.ArgumentParser, *, controller: bool) -> None:
    g = p.add_argument_group("experiment file")
    g.add_argument(
        "--config",
        type=Path,
        metavar="TOML",
        help="experiment file (see examples/); options given here override it",
    )
    if controller:
        g.add_argument(
            "--from",
            dest="from_summary",
            type=Path,
            metavar="SUMMARY",
            help="re-run the experiment and controller of a saved summary.json "
            "(options given here override it)",
        )
    g = p.add_argument_group("arm")
    g.add_argument("--robot", help="arm by name (see `pdpso robots`; default: paper)")
    g.add_argument("--urdf", type=Path, help="arm from a URDF file")
    g.add_argument(
        "--package-dir",
        action="append",
        dest="package_dirs",
        metavar="DIR",
        help="folder for package:// mesh URIs (repeatable)",
    )
    g.add_argument(
        "--lock",
        action="append",
        dest="locked_joints",
        metavar="JOINT",
        help="joint to fix at 0 (repeatable)",
    )
    g = p.add_argument_group("reference")
    g.add_argument(
        "--reference",
        dest="kind",
        choices=["sine", "step", "quintic"],
        help="reference kind (default step; waypoints only in a TOML file)",
    )
    g.add_argument("--amplitude", type=_floats, help="sine amplitude [rad], per joint or one")
    g.add_argument("--omega", type=_floats, help="sine angular frequency [rad/s]")
    g.add_argument("--phase", type=_floats, help="sine phase [rad], e.g. 0,pi/2")
    g.add_argument("--offset", type=_floats, help="sine offset [rad]")
    g.add_argument("--final", type=_floats, help="step target [rad] (default 1 on every joint)")
    g.add_argument("--initial", type=_floats, help="step start [rad] (default 0)")
    g.add_argument("--start", type=_floats, help="quintic start [rad]")
    g.add_argument("--end", type=_floats, help="quintic end [rad]")
    g.add_argument("--duration", type=float, help="quintic motion time [s]")
    # tune takes the controller options too, unlisted, to warn that it does not use them
    g = p.add_argument_group("controller") if controller else p
    hidden = not controller
    g.add_argument(
        "--controller",
        dest="controller_kind",
        choices=sorted(config.CONTROLLERS),
        help=argparse.SUPPRESS if hidden else "control law (default computed_torque)",
    )
    for name, text in (
        ("kp", "proportional gain(s) (default 645.477)"),
        ("kd", "derivative gain(s) (default 43.905)"),
        ("ki", "integral gain(s) (default 0)"),
    ):
        g.add_argument(f"--{name}", type=_floats, help=argparse.SUPPRESS if hidden else text)
    g = p.add_argument_group("the real arm: limits, sampling, sensing")
    g.add_argument(
        "--torque-limit",
        type=_limit,
        help="actuator saturation: 'urdf' (default: the URDF's effort limits), 'none', or N·m "
        "(per joint or one)",
    )
    g.add_argument(
        "--control-rate",
        type=_rate,
        help="zero-order-hold control rate [Hz], 'arm' (default: the robot's own, e.g. UR "
        "500 Hz; the paper's arm is continuous) or 'continuous'",
    )
    g.add_argument("--delay-samples", type=int, help="controller latency [periods] (default 0)")
    g.add_argument(
        "--encoder-resolution",
        type=float,
        help="quantise measured positions to this [rad]; velocity from a filtered difference",
    )
    g.add_argument(
        "--encoder-noise", type=float, help="white noise on measured positions, its std [rad]"
    )
    g.add_argument("--noise-seed", type=int, help="that noise's seed (default 0)")
    g.add_argument("--velocity-cutoff", type=float, help="that velocity filter's cutoff [Hz]")
    g.add_argument(
        "--no-urdf-friction",
        dest="urdf_friction",
        action="store_const",
        const=False,
        help="ignore the URDF's <dynamics damping friction> (default: the plant feels them)",
    )
    g.add_argument(
        "--check-limits",
        choices=["error", "warn", "off"],
        help="a reference leaving position or velocity limits: error (default), warn, off",
    )
    g = p.add_argument_group("simulation")
    g.add_argument(
        "--t-final", type=float, help="simulated time [s] (default: the task's length, or 5)"
    )
    g.add_argument("--dt", type=float, help="sample grid / RK4 step [s] (default 0.001)")
    g.add_argument("--q0", type=_floats, help="initial position [rad] (default q_d(0))")
    g.add_argument("--v0", type=_floats, help="initial velocity [rad/s] (default q̇_d(0))")
    g.add_argument(
        "--integrator",
        choices=["rk4", "adaptive", "vern7", "dopri5"],
        help="default adaptive (= vern7, Verner 7(6)); dopri5 = Dormand-Prince 5(4)",
    )
    g.add_argument("--rtol", type=float, help="adaptive relative tolerance (default 3e-5)")
    g.add_argument("--atol", type=float, help="adaptive absolute tolerance (default 1e-8)")
    g.add_argument(
        "--error-control",
        choices=["position", "state"],
        help="what the adaptive step control measures (default position)",
    )
    g = p.add_argument_group("plant loads (the controller does not know them)")
    g.add_argument(
        "--disturbance",
        type=_floats,
        metavar="AMPLITUDES",
        help="sine disturbance amplitudes [N·m], e.g. 0.4,0.6",
    )
    g.add_argument(
        "--disturbance-omega",
        type=_floats,
        metavar="OMEGA",
        help="its angular frequency [rad/s] (default 5*pi)",
    )
    g.add_argument("--viscous", type=_floats, help="viscous friction [N·m·s/rad]")
    g.add_argument("--coulomb", type=_floats, help="Coulomb friction [N·m]")
    p.add_argument("--out", type=Path, help="results folder (default results/<command>)")
    _add_overwrite(p, also=None if controller else "--checkpoint file")
    p.add_argument(
        "--strict",
        action="store_true",
        help="refuse tables, fields and options this command does not use "
        "(default: warn and ignore them)",
    )
    p.add_argument("--no-figures", action="store_true", help="do not draw PNG figures")


def _add_overwrite(p: argparse.ArgumentParser, also: str | None = None) -> None:
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace another run's results in --out: its files (summary.json, result.npz, "
        "figures, animations, report.md) are removed first, other files are kept"
        + ("" if also is None else f"; also replace an existing {also}"),
    )


def _config(args: argparse.Namespace) -> dict[str, Any]:
    """The experiment file or saved summary (if any) with the command-line options on top.

    ``cfg["_options"]`` maps each field an option set (``"simulation.dt"``) to that option
    (``"--dt"``), for :func:`_named_by_options`.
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
        for key in ("package_dirs", "nq", "srdf", "control_rate"):  # the other arm's
            cfg["arm"].pop(key, None)
    put("arm", "robot", args.robot, "--robot")
    put("arm", "urdf", None if args.urdf is None else str(args.urdf.resolve()), "--urdf")
    dirs = args.package_dirs and [str(Path(d).resolve()) for d in args.package_dirs]
    put("arm", "package_dirs", dirs, "--package-dir")
    put("arm", "locked_joints", args.locked_joints, "--lock")
    if args.kind is not None:
        cfg["reference"] = {}
        put("reference", "kind", args.kind, "--reference")
    for key in config.REFERENCE_FIELDS:  # the file-only fields stay None
        put("reference", key, getattr(args, key, None), option_of(key))
    for key, attr in (("kind", "controller_kind"), ("kp", "kp"), ("kd", "kd"), ("ki", "ki")):
        put("controller", key, getattr(args, attr, None), option_of(attr.removesuffix("_kind")))
    for key in SIMULATION_FIELDS:
        put("simulation", key, getattr(args, key, None), option_of(key))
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
    _write_json(out / "summary.json", summary)


def _drop_unused(cfg: dict[str, Any], command: str, strict: bool) -> None:
    """Warn about (and drop) what ``command`` does not use in ``cfg``; refuse it if ``strict``."""
    for item in config.unused(cfg, command):
        if strict:
            raise item.error()
        print(f"pdpso: warning: {item.warning()}", file=sys.stderr)
        item.drop(cfg)


def _results_folder(args: argparse.Namespace, command: str) -> tuple[Path, list[Path]]:
    """The results folder (``--out``, default ``results/<command>``), made and checked writable,
    and the files of another run in it (see :func:`pdpso.files.results_folder`)."""
    out = Path("results") / command if args.out is None else args.out
    return results_folder(out, overwrite=args.overwrite, what="--out")


def _check_checkpoint(args: argparse.Namespace) -> None:
    """``--resume`` names an existing file; ``--checkpoint`` a file path in a writable folder,
    new unless it is the file resumed from or ``--overwrite`` is given."""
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
    check_writable(checkpoint.parent, "--checkpoint")
    resumed = resume is not None and checkpoint.exists() and os.path.samefile(checkpoint, resume)
    if checkpoint.exists() and not resumed and not args.overwrite:
        raise ConfigError(
            "--checkpoint",
            "a new file, the file given to --resume, or --overwrite to replace it",
            f"{checkpoint} (exists)",
        )


def cmd_simulate(args: argparse.Namespace) -> int:
    import pdpso

    cfg = _config(args)
    _drop_unused(cfg, "simulate", args.strict)
    with _named_by_options(cfg["_options"]):
        exp = config.build_experiment(cfg)
        ctrl = config.build_controller(cfg, exp.arm)
    out, old = _results_folder(args, "simulate")
    clear_run(out, old)
    res = pdpso.simulate(exp, ctrl)
    res.save(out / "result.npz")
    m = res.metrics()
    arm = exp.arm
    summary = {
        "command": "simulate",
        "arm": arm.describe(),
        "experiment": exp.to_dict(),
        "controller": ctrl.to_dict(),
        "solver": exp.solver(),
        "diverged": res.diverged.tolist(),
        "divergence_reason": res.divergence_reason,
        "rms": res.rms().tolist(),
        "metrics": m.to_dict(),
        "limits": res.limits().item(0),
        "info": res.info,
        "files": {"result": "result.npz"},
    }
    if not args.no_figures:
        from pdpso import plots

        plots.save_figure(
            plots.plot_result(res, title=f"{arm.name}: {exp.reference!r}"), out / "overview.png"
        )
        summary["files"]["figures"] = ["overview.png"]
    _write_summary(out, summary)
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
    """One line of a run's use of the limits (a :class:`~pdpso.limits.LimitReport`, item 0)."""
    return (
        f"limits: peak |tau|/limit {np.array2string(use.effort[0], precision=2)}  "
        f"saturated {np.array2string(use.saturated[0], precision=3)}  "
        f"peak |v|/limit {np.array2string(use.velocity[0], precision=2)}"
        + ("" if use.within()[0] else "  (outside the limits)")
    )


def cmd_tune(args: argparse.Namespace) -> int:
    import pdpso

    cfg = _tune_config(args)
    _drop_unused(cfg, "tune", args.strict)
    with _named_by_options(cfg["_options"]):
        exp = config.build_experiment(cfg)
        options = config.tuning_options(cfg, exp.n)
        pso = config.pso_config(cfg)
    search = _search_options(args, cfg)
    robust = _robust_options(args, exp)
    out, old = _results_folder(args, "tune")
    _check_checkpoint(args)
    clear_run(out, old)
    try:
        with _named_by_options(
            {
                "resume": "--resume",
                "checkpoint": "--checkpoint",
                "aggregate": "--aggregate",
                "alpha": "--alpha",
                "executor": "--executor/--scheduler",
                "workers": "--workers",
                "polish": "--polish",
                "objective": cfg["_options"].get("tuning.objective", "[tuning] objective"),
            }
        ):
            result = pdpso.tune(
                exp,
                **options.kwargs(),
                **robust,
                **search,
                pso=pso if "optimizer" not in search else None,
                progress=not args.no_progress,
                checkpoint=args.checkpoint,
                resume=args.resume,
            )
    except TuningInterrupted as e:
        _interrupted(out, e, exp.to_dict(), options, pso)
        return EXIT_INTERRUPTED
    result.simulation.save(out / "result.npz")
    result.save_gains(out / "gains.json", overwrite=True)  # the folder is this run's
    summary = {
        "command": "tune",
        "arm": exp.arm.describe(),
        "experiment": exp.to_dict(),
        "controller": result.controller().to_dict(),
        "tuning": result.to_dict(),
        "files": {"result": "result.npz", "gains": "gains.json"},
    }
    if not args.no_figures:
        from pdpso import plots

        plots.save_figure(
            plots.fitness_curve(result.pso, title=f"{result.pso.method} fitness"),
            out / "fitness.png",
        )
        plots.save_figure(
            plots.plot_result(result.simulation, title="best gains"), out / "overview.png"
        )
        summary["files"]["figures"] = ["fitness.png", "overview.png"]
    _write_summary(out, summary)
    if result.diverged:
        print(
            f"pdpso: error: every gain set diverged ({result.pso.n_evaluations} simulations; "
            f"e.g. {result.simulation.divergence_reason[0]}); no gains found; "
            f"details in {out}/",
            file=sys.stderr,
        )
        return 1
    gains = "  ".join(f"{k} = {np.array2string(v, precision=4)}" for k, v in result.gains.items())
    print(
        f"best {gains}  cost {result.cost:.6g} ({result.pso.n_iterations} iterations, "
        f"stopped by {result.pso.stop_reason}, {result.timings['search']:.1f} s); "
        f"results in {out}/"
    )
    print(_limits_row(result.limits))
    if result.cost >= PENALTY:
        # a finding about the run, beside the limits row (not a warning about the options)
        print(
            f"infeasible: no gain set the search tried was feasible (cost >= {PENALTY:g}: the "
            "best leaves a limit, saturates too long or lacks the stability margins); try a "
            "larger swarm (--particles, --iterations)"
        )
    if result.polish is not None:
        print(_polish_row(result.polish))
    if result.robust is not None:
        print(_robust_row(result.robust))
    return 0


def _robust_options(args: argparse.Namespace, exp) -> dict[str, Any]:
    """tune()'s scenario and executor keywords from --robust, --scenarios, --aggregate, ..."""
    from pdpso.scenarios import Scenarios

    out: dict[str, Any] = {}
    if args.scheduler is not None and args.executor is not None:
        raise ConfigError("--scheduler", "no --executor beside it", f"--executor {args.executor}")
    if args.scheduler is not None:
        out["executor"] = args.scheduler
    elif args.executor is not None:
        out["executor"] = args.executor
    if args.workers is not None:
        if out.get("executor") != "processes":
            raise ConfigError("--workers", "--executor processes beside it", "no worker processes")
        out["workers"] = args.workers
    robust_only = {
        "--scenarios": args.scenarios,
        "--aggregate": args.aggregate,
        "--alpha": args.alpha,
    }
    if not args.robust:
        given = [name for name, value in robust_only.items() if value is not None]
        if given:
            raise ConfigError(given[0], "--robust beside it", "no --robust")
        return out
    with _named_by_options({"n": "--scenarios", "seed": "--seed"}):
        seed = 0 if args.seed is None else args.seed
        scenarios = Scenarios(exp, n=20 if args.scenarios is None else args.scenarios, seed=seed)
    out["scenarios"] = scenarios
    if args.aggregate is not None:
        out["aggregate"] = args.aggregate
    if args.alpha is not None:
        out["alpha"] = args.alpha
    return out


def _robust_row(report) -> str:
    """One line: the robust and the nominal-tuned gains' mean and worst cost over the
    scenarios."""
    stats = report.summary()

    def show(x):
        return "inf" if x is None else f"{x:.4g}"

    return (
        f"over {len(report.scenarios)} scenarios: robust-tuned mean {show(stats['robust']['mean'])}"
        f", worst {show(stats['robust']['worst'])}; nominal-tuned mean "
        f"{show(stats['nominal']['mean'])}, worst {show(stats['nominal']['worst'])}"
    )


def _search_options(args: argparse.Namespace, cfg: dict[str, Any]) -> dict[str, Any]:
    """``tune``'s optimizer= from --optimizer, --evaluations and --restarts; a swarm option
    beside another optimiser is refused, naming it."""
    import pdpso

    out: dict[str, Any] = {}
    method = args.optimizer or "pso"
    if method == "pso":
        for flag_name, value in (
            ("--evaluations", args.evaluations),
            ("--restarts", args.restarts),
        ):
            if value is not None:
                raise ConfigError(flag_name, "--optimizer cmaes or de", "--optimizer pso")
        return out
    swarm = sorted(k for k in cfg.get("pso", {}) if k != "seed")  # --seed seeds any method
    if swarm:
        shown = cfg["_options"].get(f"pso.{swarm[0]}", f"[pso] {swarm[0]}")
        raise ConfigError(shown, "only with --optimizer pso", f"--optimizer {method}")
    settings: dict[str, Any] = {}
    if args.seed is not None:
        settings["seed"] = args.seed
    if args.evaluations is not None:
        settings["max_evaluations"] = args.evaluations
    if method == "cmaes":
        settings["restarts"] = 9 if args.restarts is None else args.restarts
        out["optimizer"] = pdpso.CMAESConfig(**settings)
    else:
        if args.restarts is not None:
            raise ConfigError("--restarts", "--optimizer cmaes", f"--optimizer {method}")
        out["optimizer"] = pdpso.DEConfig(**settings)
    return out


def _polish_row(report: Any) -> str:
    """One line: the polish's costs before and after and the simulations each took."""
    kept = "kept" if report.accepted else "not better: the search's gains kept"
    return (
        f"polish ({report.method}): cost {report.cost_before:.6g} -> {report.cost_after:.6g} "
        f"({kept}; {report.simulations} simulations, the search {report.search_simulations})"
    )


def _interrupted(
    out: Path,
    e: TuningInterrupted,
    experiment: dict[str, Any],
    options: config.TuningOptions,
    pso: PSOConfig,
) -> None:
    """Ctrl-C stopped the search: one line with the best gains so far, which (without a
    checkpoint to resume from) are also written to ``interrupted.json`` in the results folder."""
    done = f"pdpso: interrupted after {e.n_iterations} iterations"
    if e.gains is None:
        print(f"{done}, before any gains were found", file=sys.stderr)
        return
    from pdpso.control import ComputedTorque

    shown = "  ".join(
        f"{k} = {np.array2string(np.asarray(v), precision=4)}" for k, v in e.gains.items()
    )
    best = f"{done}; best {shown}  cost {e.cost:.6g}"
    if e.checkpoint is not None:
        print(f"{best}; continue with --resume {e.checkpoint}", file=sys.stderr)
        return
    path = out / "interrupted.json"
    _write_json(
        path,
        {
            "command": "tune",
            "interrupted": True,
            "experiment": experiment,
            "controller": ComputedTorque(**e.gains).to_dict(),  # so that --from re-runs them
            "tuning": {
                "gains": e.gains,
                "cost": e.cost if np.isfinite(e.cost) else None,
                "n_iterations": e.n_iterations,
                "options": options.kwargs(),
                "pso": dataclasses.asdict(pso),
            },
        },
    )
    print(f"{best}; written to {path}", file=sys.stderr)


def _tune_config(args: argparse.Namespace) -> dict[str, Any]:
    """:func:`_config` with the search options on top: [pso] and [tuning]."""
    cfg = _config(args)
    options = cfg["_options"]
    inertia = args.inertia
    for key, value, option in (
        ("n_particles", args.particles, "--particles"),
        ("iterations", args.iterations, "--iterations"),
        ("c1", args.c1, "--c1"),
        ("c2", args.c2, "--c2"),
        ("seed", args.seed, "--seed"),
        (
            "inertia",
            None if inertia is None else inertia[0] if len(inertia) == 1 else inertia,
            "--inertia",
        ),
    ):
        if value is not None:
            cfg.setdefault("pso", {})[key] = value
            options[f"pso.{key}"] = option
    tuning = cfg.setdefault("tuning", {})
    given = {
        key: value
        for key in (*GAIN_NAMES, *NATURAL_NAMES)
        if (value := getattr(args, f"bounds_{key}")) is not None
    }
    if given:
        natural = any(key in NATURAL_NAMES for key in given)
        base = {"zeta": list(ZETA_RANGE)} if natural else None
        if natural and (args.terms or tuning.get("terms")) == "pid":
            base["kappa"] = list(KAPPA_RANGE)
        bounds = tuning.get("bounds", base or config.DEFAULT_BOUNDS)
        # a file's bounds that are not a table stay as they are, for tuning_options to name
        tuning["bounds"] = {**bounds, **given} if isinstance(bounds, dict) else bounds
        options.update({f"tuning.bounds.{key}": f"--bounds-{key}" for key in given})
    keys = ("objective", "sharing", "terms", "effort_weight", "constraints", "max_saturation")
    for key in (*keys, "stability_margin", "phase_margin"):
        if getattr(args, key) is not None:
            tuning[key] = getattr(args, key)
            options[f"tuning.{key}"] = "--" + key.replace("_", "-")
    if args.polish:
        tuning["polish"] = True
        options["tuning.polish"] = "--polish"
    return cfg


def cmd_reproduce(args: argparse.Namespace) -> int:
    from pdpso import paper

    names = {"iterations": "--iterations", "seed": "--seed", "out_dir": "--out"}
    with _named_by_options({**names, "overwrite": "--overwrite"}):
        # before the long run starts
        if args.iterations is not None:
            integer("iterations", args.iterations, 1)
        integer("seed", args.seed, 0)
        out, _ = _results_folder(args, "paper")  # refused here, before anything is imported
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
        )
    if path is not None:
        print(f"wrote {path}")
    return 0


def cmd_robots(args: argparse.Namespace) -> int:
    from pdpso.model import PAPER_ROBOT, ROBOTS

    rows = [(PAPER_ROBOT, "the paper's 2-link planar arm (m = 1 kg, a = 1 m), shipped with pdpso")]
    rows += [(name, spec.description) for name, spec in sorted(ROBOTS.items())]
    width = max(len(r[0]) for r in rows)
    for name, text in rows:
        print(f"{name:<{width}}  {text}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="pdpso",
        description="Computed-torque PD/PID control of URDF arms, "
        "tuned by particle swarm optimisation.",
    )
    from pdpso import __version__

    parser.add_argument("--version", action="version", version=f"pdpso {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper into a results folder",
        description="Run the paper reproduction: PSO tuning, cases 1 and 2, "
        "figures, summary.json, report.md and animations.",
    )
    p.add_argument("--out", type=Path, help="results folder (default results/paper)")
    p.add_argument(
        "--quick", action="store_true", help="fewer PSO iterations (30 instead of 300), same cases"
    )
    p.add_argument("--seed", type=int, default=0, help="PSO seed (default 0)")
    p.add_argument("--iterations", type=int, help="PSO iterations (overrides --quick)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-animation", action="store_true", help="skip the HTML animations")
    _add_overwrite(p)
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser(
        "simulate",
        help="simulate one closed loop",
        description="Simulate a closed loop and write summary.json, result.npz "
        "and overview.png into the results folder.",
    )
    _add_model_options(p, controller=True)
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "tune",
        help="tune gains by PSO",
        description="Tune computed-torque gains by PSO over batched closed-loop "
        "simulations; writes summary.json, result.npz (best gains' run) and "
        "figures.",
    )
    _add_model_options(p, controller=False)
    g = p.add_argument_group("search")
    g.add_argument(
        "--bounds-kp",
        type=_pair,
        metavar="LO,HI",
        help="Kp range (default: from the control rate; 1,1000 under continuous control)",
    )
    g.add_argument(
        "--bounds-kd",
        type=_pair,
        metavar="LO,HI",
        help="Kd range (default: from the control rate; 1,100 under continuous control)",
    )
    g.add_argument("--bounds-ki", type=_pair, metavar="LO,HI", help="Ki range (PID only)")
    for name, text in (
        ("omega", "natural frequency range [rad/s] of each joint's loop (Kp = omega^2)"),
        ("zeta", "damping ratio range (Kd = 2 zeta omega; default 0.3,2 with --bounds-omega)"),
        ("kappa", "integral ratio range (Ki = kappa omega^3; PID; default 0,0.5)"),
    ):
        g.add_argument(f"--bounds-{name}", type=_pair, metavar="LO,HI", help=text)
    g.add_argument("--objective", choices=["rms", "iae", "ise", "itae"], help="default rms")
    g.add_argument(
        "--sharing",
        choices=["shared", "per_joint"],
        help="the same gains on every joint, or one set per joint (default: shared for up to "
        "2 joints, per joint for more)",
    )
    g.add_argument(
        "--constraints",
        choices=["penalty", "off"],
        help="leaving a position/velocity limit or saturating too long is infeasible "
        "(penalty, default) or only saturates (off)",
    )
    g.add_argument(
        "--max-saturation", type=float, help="feasible saturated fraction of time (default 0.01)"
    )
    g.add_argument(
        "--stability-margin",
        type=_margin,
        metavar="FACTOR|none",
        help="under sampled control, gain sets must stay stable with their gains times this "
        "(default 2: 6 dB); none: no margin",
    )
    g.add_argument(
        "--phase-margin",
        type=_margin,
        metavar="DEG|none",
        help="under sampled control, the phase margin gain sets must keep (default 45); none",
    )
    g.add_argument("--terms", choices=["pd", "pid"], help="gains searched (default pd)")
    g.add_argument("--effort-weight", type=float, help="weight of Σ RMS torque (default 0)")
    g = p.add_argument_group("swarm")
    g.add_argument("--particles", type=int, help="swarm size (default 50)")
    g.add_argument("--iterations", type=int, help="swarm evaluations (default 300)")
    g.add_argument("--c1", type=float, help="cognitive coefficient (default 1.5)")
    g.add_argument("--c2", type=float, help="social coefficient (default 0.75)")
    g.add_argument("--inertia", type=_floats, help="w, or START,END (default 0.9,0.4)")
    g.add_argument("--seed", type=int, help="random seed")
    g.add_argument(
        "--optimizer",
        choices=["pso", "cmaes", "de"],
        help="the global search: pso (default; the options above), cmaes (CMA-ES with IPOP "
        "restarts) or de (differential evolution)",
    )
    g.add_argument(
        "--evaluations",
        type=int,
        help="simulations the cmaes or de search may spend (default 15000, the paper's 50 x 300)",
    )
    g.add_argument("--restarts", type=int, help="cmaes's IPOP restarts (default 9)")
    g.add_argument(
        "--polish",
        action="store_true",
        help="refine the best gains with exact gradients (forward sensitivities) after the search",
    )
    g.add_argument(
        "--checkpoint",
        type=Path,
        help="write the swarm state here regularly (a new file, or the --resume file)",
    )
    g.add_argument("--resume", type=Path, help="continue from a checkpoint file")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g = p.add_argument_group("robust tuning and scale-out")
    g.add_argument(
        "--robust",
        action="store_true",
        help="tune over plant scenarios around the experiment (the robot's defaults: payload up "
        "to its rated one, link masses within 10 %%); compares with nominal-tuned gains",
    )
    g.add_argument("--scenarios", type=int, help="number of scenarios (default 20; --robust)")
    g.add_argument(
        "--aggregate",
        choices=["mean", "worst", "cvar"],
        help="cost over the scenarios (default mean; --robust)",
    )
    g.add_argument("--alpha", type=float, help="CVaR level (default 0.9; --aggregate cvar)")
    g.add_argument(
        "--executor",
        choices=["local", "processes"],
        help="where simulations run: this process (default) or worker processes",
    )
    g.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    g.add_argument(
        "--scheduler", metavar="ADDRESS", help="a Dask scheduler to run on (tcp://host:8786)"
    )
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser(
        "animate",
        help="write a browser animation of a run",
        description="Write a self-contained HTML meshcat animation of a "
        "simulation result (a results folder or a result.npz).",
    )
    p.add_argument("result", type=Path, metavar="RESULTS_DIR|result.npz")
    p.add_argument("--html", type=Path, help="output file (default next to the result)")
    p.add_argument("--item", type=int, default=0, help="batch item to show (default 0)")
    p.add_argument("--open", action="store_true", help="open it in the default browser")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --html file")
    p.add_argument(
        "--live",
        action="store_true",
        help="play it live in a local meshcat viewer instead (Ctrl-C to stop)",
    )
    p.add_argument(
        "--urdf", type=Path, help="the arm's URDF, if it moved since the run (default: as recorded)"
    )
    p.add_argument(
        "--package-dir",
        action="append",
        default=[],
        type=Path,
        dest="package_dirs",
        metavar="DIR",
        help="folder for package:// mesh URIs, searched before the recorded ones (repeatable)",
    )
    p.set_defaults(func=cmd_animate)

    p = sub.add_parser(
        "robots",
        help="list the arms pdpso can load by name",
        description="List the arms available to --robot.",
    )
    p.set_defaults(func=cmd_robots)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run a command; returns the exit status (0 done, 1 every gain set diverged, 2 bad input,
    130 interrupted). Only pdpso's own errors become a one-line message: any other exception is
    a bug and keeps its traceback."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, or a usage error argparse has reported
        return e.code if isinstance(e.code, int) else 0
    try:
        return args.func(args)
    except PdpsoError as e:
        message = " ".join(str(e).splitlines())  # one line, whatever the message holds
        print(f"pdpso: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("pdpso: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
