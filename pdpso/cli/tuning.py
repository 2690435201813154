"""``pdpso tune``: the value objects of :func:`pdpso.tune` from the experiment file and the
options, the run, its results folder and its one-line report."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from pdpso.checks import integer
from pdpso.cli import config
from pdpso.cli.commands import (
    EXIT_INFEASIBLE,
    EXIT_INTERRUPTED,
    SUMMARY_FORMAT,
    _check_checkpoint,
    _config,
    _drop_unused,
    _interrupts_counted,
    _limits_row,
    _named_by_options,
    _out,
    _staged,
    _unless_interrupted,
    _write_json,
    _write_summary,
)
from pdpso.exceptions import ConfigError, TuningInterrupted
from pdpso.optimizers import Optimizer
from pdpso.tuning.cost import PENALTY
from pdpso.tuning.space import GAIN_NAMES, KAPPA_RANGE, NATURAL_NAMES, ZETA_RANGE


def cmd_tune(args: argparse.Namespace) -> int:
    import pdpso

    cfg = _tune_config(args)
    _drop_unused(cfg, "tune", args.strict)
    with _named_by_options(cfg["_options"]):
        exp = config.build_experiment(cfg)
        table = config.tuning_table(cfg, exp)
        pso = config.pso_config(cfg, exp)
    optimizer = _optimizer(args, cfg, pso)
    scenarios = _scenarios(args, exp)
    spec = _executor_spec(args)
    _check_checkpoint(args, _out(args, "tune"))
    run = dataclasses.replace(
        table.run, progress=not args.no_progress, checkpoint=args.checkpoint, resume=args.resume
    )
    criterion = cfg["_options"].get("tuning.criterion", "[tuning] criterion")
    names = {
        "resume": "--resume",
        "checkpoint": "--checkpoint",
        "executor": "--executor/--scheduler",
        "polish": "--polish",
        "criterion": criterion,
    }
    result = None
    try:
        with _interrupts_counted() as interrupts, _staged(args, "tune") as stage:
            try:
                with _named_by_options(names), _executor(spec) as executor:
                    result = pdpso.tune(
                        exp,
                        table.space,
                        table.cost,
                        optimizer,
                        scenarios=scenarios,
                        executor=executor,
                        polish=table.polish,
                        run=run,
                    )
                _write_tune(stage.folder, result, exp, args.no_figures)
                _unless_interrupted(interrupts)
            except KeyboardInterrupt as e:  # in the search, or after it: keep its best gains
                if not isinstance(e, TuningInterrupted) and result is None:
                    raise  # before the search, or in tune() outside it: nothing to keep
                stopped = e if isinstance(e, TuningInterrupted) else _stopped(result, run)
                if stopped.gains is not None:
                    _write_interrupted(stage.folder, stopped, exp.to_dict(), table, optimizer)
                if stopped is e:
                    raise
                raise stopped from e
    except TuningInterrupted as e:
        _interrupted(stage.kept, e)
        return EXIT_INTERRUPTED
    out, search = stage.out, result.search
    if result.diverged:
        print(
            f"pdpso: error: every gain set diverged ({search.n_evaluations} simulations; "
            f"e.g. {result.simulation.divergence_reason[0]}); no gains found; "
            f"details in {out}/",
            file=sys.stderr,
        )
        return 1
    gains = "  ".join(f"{k} = {np.array2string(v, precision=4)}" for k, v in result.gains.items())
    print(
        f"best {gains}  cost {result.cost:.6g} ({search.n_iterations} iterations, "
        f"stopped by {search.stop_reason}, {result.timings['search']:.1f} s); "
        f"results in {out}/"
    )
    print(_limits_row(result.limits))
    if result.polish is not None:
        print(_polish_row(result.polish))
    if result.robust is not None:
        print(_robust_row(result.robust))
    if not result.feasible:
        # a finding about the run, beside the limits row (not a warning about the options)
        print(
            f"infeasible: no gain set the search tried was feasible (cost >= {PENALTY:g}: the "
            "best leaves a limit, saturates too long or lacks the gain and phase margins); its "
            "files say feasible: false; try a larger swarm (--particles, --iterations)"
        )
        return EXIT_INFEASIBLE
    return 0


def _executor_spec(args: argparse.Namespace) -> str | int:
    """What --executor, --workers and --scheduler ask for, checked before any work: an
    executor's name or address, or a number of worker processes."""
    if args.scheduler is not None and args.executor is not None:
        raise ConfigError("--scheduler", "no --executor beside it", f"--executor {args.executor}")
    if args.workers is not None:
        if args.executor != "processes":
            raise ConfigError("--workers", "--executor processes beside it", "no worker processes")
        return integer("--workers", args.workers, 1)
    return args.scheduler or args.executor or "local"


@contextmanager
def _executor(spec: str | int) -> Iterator[Any]:
    """tune()'s executor for :func:`_executor_spec`'s answer: worker processes of a given count
    are this command's, released when it ends."""
    if isinstance(spec, str):
        yield spec
        return
    from pdpso.tuning.executors import ProcessExecutor

    with ProcessExecutor(workers=spec) as pool:
        yield pool


def _scenarios(args: argparse.Namespace, exp) -> Any:
    """tune()'s scenarios from --robust and --scenarios (None without --robust); --scenarios,
    --aggregate and --alpha without --robust are refused."""
    from pdpso.tuning.scenarios import Scenarios

    robust_only = {
        "--scenarios": args.scenarios,
        "--payload": args.payload,
        "--aggregate": args.aggregate,
        "--alpha": args.alpha,
    }
    if not args.robust:
        given = [name for name, value in robust_only.items() if value is not None]
        if given:
            raise ConfigError(given[0], "--robust beside it", "no --robust")
        return None
    with _named_by_options({"n": "--scenarios", "seed": "--seed", "payload": "--payload"}):
        seed = 0 if args.seed is None else args.seed
        payload = "rated" if args.payload is None else tuple(args.payload)
        n = 20 if args.scenarios is None else args.scenarios
        return Scenarios(exp, n=n, payload=payload, seed=seed)


def _robust_row(report) -> str:
    """One line: the robust and the nominal-tuned gains' mean and worst cost over the
    scenarios."""
    stats = report.summary()

    def show(x):
        return "inf" if x is None else f"{x:.4g}"

    return (
        f"over {len(report.scenarios)} scenarios (costs as the search priced them, penalties "
        f"included): robust-tuned mean {show(stats['robust']['mean'])}"
        f", worst {show(stats['robust']['worst'])}; nominal-tuned mean "
        f"{show(stats['nominal']['mean'])}, worst {show(stats['nominal']['worst'])}"
    )


def _optimizer(args: argparse.Namespace, cfg: dict[str, Any], pso: Any) -> Optimizer:
    """``tune``'s optimizer: the [pso] table's swarm, or --optimizer's with --evaluations and
    --restarts; a swarm option beside another optimiser is refused, naming it."""
    import pdpso

    method = args.optimizer or "pso"
    if method == "pso":
        for flag_name, value in (
            ("--evaluations", args.evaluations),
            ("--restarts", args.restarts),
        ):
            if value is not None:
                raise ConfigError(flag_name, "--optimizer cmaes or de", "--optimizer pso")
        return pso
    swarm = sorted(k for k in cfg.get("pso", {}) if k != "seed")  # --seed seeds any method
    if swarm:
        shown = cfg["_options"].get(f"pso.{swarm[0]}", f"[pso] {swarm[0]}")
        raise ConfigError(shown, "only with --optimizer pso", f"--optimizer {method}")
    settings: dict[str, Any] = {}
    if args.seed is not None:
        settings["seed"] = args.seed
    if args.evaluations is not None:
        settings["max_evaluations"] = args.evaluations
    with _named_by_options({"seed": "--seed", "max_evaluations": "--evaluations"}):
        if method == "cmaes":
            settings["restarts"] = 9 if args.restarts is None else args.restarts
            with _named_by_options({"restarts": "--restarts"}):
                return pdpso.CMAESConfig(**settings)
        if args.restarts is not None:
            raise ConfigError("--restarts", "--optimizer cmaes", f"--optimizer {method}")
        return pdpso.DEConfig(**settings)


def _polish_row(report: Any) -> str:
    """One line: the polish's costs before and after and the simulations each took."""
    kept = "kept" if report.accepted else "not better: the search's gains kept"
    return (
        f"polish ({report.method}): cost {report.cost_before:.6g} -> {report.cost_after:.6g} "
        f"({kept}; {report.simulations} simulations, the search {report.search_simulations})"
    )


def _write_tune(folder: Path, result: Any, exp: Any, no_figures: bool) -> None:
    """A finished tuning's files: result.npz, gains.json, joint_impedance.json, ros2_control.yaml
    (under sampled control), the figures and summary.json."""
    result.simulation.save(folder / "result.npz")
    files = {"result": "result.npz", "gains": "gains.json", "impedance": "joint_impedance.json"}
    if exp.rate is not None:  # a ros2_control loop runs at a rate
        files["ros2_control"] = "ros2_control.yaml"
    for kind, name in files.items():
        if kind != "result":
            result.save_gains(folder / name, kind=kind)
    summary = {
        "command": "tune",
        "arm": exp.arm.describe(),
        "experiment": exp.to_dict(),
        "controller": result.controller().to_dict(),
        "tuning": result.to_dict(),
        "files": files,
    }
    search = result.search
    if not no_figures:
        from pdpso import plots

        mark = "" if result.feasible else " (infeasible: no gain set kept the limits and margins)"
        cost = plots.cost_curve(search, title=f"{search.method} cost{mark}", penalty=PENALTY)
        plots.save_figure(cost, folder / "cost.png")
        overview = plots.plot_result(result.simulation, title=f"best gains{mark}")
        plots.save_figure(overview, folder / "overview.png")
        summary["files"]["figures"] = ["cost.png", "overview.png"]
    _write_summary(folder, summary)


def _stopped(result: Any, run: Any) -> TuningInterrupted:
    """What a Ctrl-C after :func:`pdpso.tune` returned stopped: its gains, still unsaved."""
    gains = {k: v.tolist() for k, v in result.gains.items()}
    return TuningInterrupted(gains, result.cost, result.search.n_iterations, run.checkpoint_path)


def _write_interrupted(
    folder: Path,
    e: TuningInterrupted,
    experiment: dict[str, Any],
    table: config.TuningTable,
    optimizer: Optimizer,
) -> None:
    """``interrupted.json``: the best gains so far, which ``pdpso simulate --from`` re-runs."""
    from pdpso.sim.controllers import ComputedTorque

    _write_json(
        folder / "interrupted.json",
        {
            "format": SUMMARY_FORMAT,
            "command": "tune",
            "interrupted": True,
            "experiment": experiment,
            "controller": ComputedTorque(**e.gains).to_dict(),  # so that --from re-runs them
            "tuning": {
                "gains": e.gains,
                "cost": e.cost if np.isfinite(e.cost) else None,
                "n_iterations": e.n_iterations,
                "settings": {
                    "space": table.space.to_dict(),
                    "cost": table.cost.to_dict(),
                    "optimizer": {"method": optimizer.method, "settings": optimizer.to_dict()},
                },
            },
        },
    )


def _interrupted(kept: Path | None, e: TuningInterrupted) -> None:
    """Ctrl-C stopped the run: one line with the best gains so far, where they are
    (``interrupted.json`` in the kept partial output) and the checkpoint to resume from."""
    done = f"pdpso: interrupted after {e.n_iterations} iterations"
    if e.gains is None:
        print(f"{done}, before any gains were found", file=sys.stderr)
        return
    shown = "  ".join(
        f"{k} = {np.array2string(np.asarray(v), precision=4)}" for k, v in e.gains.items()
    )
    # kept is None when a second Ctrl-C stopped the write
    written = "not written" if kept is None else f"written to {kept / 'interrupted.json'}"
    resume = "" if e.checkpoint is None else f"; continue with --resume {e.checkpoint}"
    print(f"{done}; best {shown}  cost {e.cost:.6g}; {written}{resume}", file=sys.stderr)


#: the options of ``pdpso tune`` that set a [tuning] field of the same name
TUNING_OPTIONS = (
    "sharing",
    "terms",
    "criterion",
    "effort_weight",
    "constraints",
    "max_saturation",
    "gain_margin",
    "phase_margin",
    "aggregate",
    "alpha",
)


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
        # a file's bounds that are not a table stay as they are, for tuning_table to name
        tuning["bounds"] = {**bounds, **given} if isinstance(bounds, dict) else bounds
        options.update({f"tuning.bounds.{key}": f"--bounds-{key}" for key in given})
    for key in TUNING_OPTIONS:
        if getattr(args, key) is not None:
            tuning[key] = getattr(args, key)
            options[f"tuning.{key}"] = "--" + key.replace("_", "-")
    if args.polish:
        tuning["polish"] = True
        options["tuning.polish"] = "--polish"
    return cfg
