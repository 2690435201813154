"""The ``pdpso`` argument parser: every command's options and their value types."""

from __future__ import annotations

import argparse
from pathlib import Path

from pdpso.checks import number
from pdpso.cli import config
from pdpso.cli.commands import (
    EXIT_USAGE,
    cmd_animate,
    cmd_reproduce,
    cmd_robots,
    cmd_simulate,
    cmd_validate,
)
from pdpso.cli.tuning import cmd_tune
from pdpso.exceptions import PdpsoError
from pdpso.model.inertia import INERTIA_MODES
from pdpso.sim.limits import MAX_SATURATION


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_USAGE, f"pdpso: error: {message} (see `{self.prog} --help`)\n")


def _name(text: str) -> str:
    """A robot, joint or scheduler name: not empty (``--robot ""`` would stand for the default)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a name, got {text!r}")
    return text


def _path(text: str) -> Path:
    """A file or folder: not empty (``Path("")`` is the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a file or folder name, got {text!r}")
    return Path(text)


def _floats(text: str) -> list[float]:
    """'0.5,0' or '5*pi' -> list of floats (π strings allowed)."""
    try:
        return [number(part.strip(), "value") for part in text.split(",")]
    except PdpsoError as e:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from e


def _camera(text: str) -> str | list[float]:
    """A camera preset's name, or a direction 'x,y,z' as for :func:`_floats`."""
    return text if text.isidentifier() else _floats(text)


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
    """``--gain-margin``, ``--phase-margin``: a number, or none."""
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


def _lock(text: str) -> tuple[str, float]:
    """``--lock``: 'JOINT' (at 0) or 'JOINT=POSITION' (a number as for :func:`_floats`)."""
    name, sep, value = text.partition("=")
    try:
        if name.strip():
            return name.strip(), number(value.strip(), "value") if sep else 0.0
    except PdpsoError:
        pass
    raise argparse.ArgumentTypeError(f"expected JOINT or JOINT=POSITION, got {text!r}")


def _xacro_arg(text: str) -> tuple[str, str]:
    """``--xacro-arg``: 'NAME=VALUE' (VALUE as text, as xacro takes it)."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name.strip(), value


def _add_model_options(p: argparse.ArgumentParser, *, controller: bool) -> None:
    g = p.add_argument_group("experiment file")
    g.add_argument(
        "--config",
        type=_path,
        metavar="TOML",
        help="experiment file (see examples/); options given here override it",
    )
    if controller:
        g.add_argument(
            "--from",
            dest="from_summary",
            type=_path,
            metavar="SUMMARY",
            help="re-run the experiment and controller of a saved summary.json "
            "(options given here override it)",
        )
    g = p.add_argument_group("arm")
    g.add_argument("--robot", type=_name, help="arm by name (see `pdpso robots`; default: paper)")
    g.add_argument("--urdf", type=_path, help="arm from a URDF file")
    g.add_argument(
        "--package-dir",
        action="append",
        type=_name,
        dest="package_dirs",
        metavar="DIR",
        help="folder for package:// mesh URIs (repeatable)",
    )
    g.add_argument(
        "--lock",
        action="append",
        type=_lock,
        dest="locked_joints",
        metavar="JOINT[=POSITION]",
        help="joint to fix, at POSITION [rad or m] within its limits (default 0; repeatable)",
    )
    g.add_argument(
        "--xacro-arg",
        action="append",
        type=_xacro_arg,
        dest="xacro_args",
        metavar="NAME=VALUE",
        help="argument of a xacro --urdf file (repeatable; given, the file is expanded as xacro)",
    )
    # [arm] inertia; "--inertia" is the swarm's inertia weight
    g.add_argument(
        "--arm-inertia",
        choices=INERTIA_MODES,
        help="an inertia no body has: warn and load it (default), strict: refuse it, "
        "balance: load the nearest possible one",
    )
    g.add_argument(
        "--fixed-base",
        action="store_true",
        default=None,
        help="load a floating-base robot (legged, humanoid) bolted at its root link",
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
        dest="controller_law",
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
        choices=["zoh", "rk4", "adaptive", "vern7", "dopri5"],
        help="default zoh under sampled control (RK4 steps per control period), adaptive "
        "(= vern7, Verner 7(6)) under continuous control; dopri5 = Dormand-Prince 5(4)",
    )
    g.add_argument(
        "--steps-per-period",
        type=int,
        help="zoh: RK4 steps per control period (default: one per 2 ms, more for a stiff "
        "friction mode)",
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
    p.add_argument("--out", type=_path, help="results folder (default results/<command>)")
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
        "figures, animations, report.md) go only when this run has finished; other files are kept"
        + ("" if also is None else f"; also replace an existing {also}"),
    )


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
    p.add_argument("--out", type=_path, help="results folder (default results/paper)")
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
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (shown on a terminal once a run takes over 2 s)",
    )
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser(
        "tune",
        help="tune gains by PSO (or CMA-ES, DE)",
        description="Tune computed-torque gains by PSO (or CMA-ES, differential evolution) over "
        "batched closed-loop simulations; writes summary.json, gains.json, result.npz (the best "
        "gains' run) and figures.",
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
    g.add_argument(
        "--criterion",
        choices=["rms", "iae", "ise", "itae"],
        help="the tracking criterion, summed over joints (default rms)",
    )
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
        "--max-saturation",
        type=float,
        help=f"feasible saturated fraction of time (default {MAX_SATURATION:g})",
    )
    g.add_argument(
        "--gain-margin",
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
    g.add_argument(
        "--terms", choices=["pd", "pid"], help="the gains searched: PD or PID (default pd)"
    )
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
        type=_path,
        help="write the swarm state here regularly (a new file, or the --resume file)",
    )
    g.add_argument("--resume", type=_path, help="continue from a checkpoint file")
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
        "--payload",
        type=_floats,
        metavar="LO,HI",
        help="payload range at the tool frame [kg] (default: 0 to the robot's rated payload, "
        "none for an arm without one; --robust)",
    )
    g.add_argument(
        "--aggregate",
        choices=["mean", "worst", "cvar"],
        help="how the scenarios' costs combine (default mean; --robust)",
    )
    g.add_argument("--alpha", type=float, help="CVaR level (default 0.9; --aggregate cvar)")
    g.add_argument(
        "--executor",
        choices=["local", "processes"],
        help="where simulations run: this process (default) or worker processes",
    )
    g.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    g.add_argument(
        "--scheduler",
        type=_name,
        metavar="ADDRESS",
        help="a Dask scheduler to run on (tcp://host:8786)",
    )
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser(
        "animate",
        help="write a browser animation of a run",
        description="Write a self-contained HTML meshcat animation of a "
        "simulation result (a results folder or a result.npz).",
    )
    p.add_argument("result", type=_path, metavar="RESULTS_DIR|result.npz")
    p.add_argument("--html", type=_path, help="output file (default next to the result)")
    p.add_argument("--item", type=int, default=0, help="batch item to show (default 0)")
    p.add_argument("--fps", type=float, help="frames per second of the animation (default 30)")
    p.add_argument(
        "--camera",
        type=_camera,
        help="where the camera looks from: auto (default), front, back, right, left, top, iso, "
        "or a direction X,Y,Z from the centre of the motion",
    )
    p.add_argument(
        "--at", type=float, metavar="T", help="show the arm still at time T [s] (default: play)"
    )
    p.add_argument("--open", action="store_true", help="open it in the default browser")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --html file")
    p.add_argument(
        "--live",
        action="store_true",
        help="play it live in a local meshcat viewer instead (Ctrl-C to stop)",
    )
    p.add_argument(
        "--urdf",
        type=_path,
        help="the arm's URDF, if it moved since the run (default: as recorded)",
    )
    p.add_argument(
        "--package-dir",
        action="append",
        default=[],
        type=_path,
        dest="package_dirs",
        metavar="DIR",
        help="folder for package:// mesh URIs, searched before the recorded ones (repeatable)",
    )
    p.set_defaults(func=cmd_animate)

    p = sub.add_parser(
        "validate",
        help="replay a run in MuJoCo and compare",
        description="Replay a recorded sampled run's controller in MuJoCo (its own dynamics in "
        "the law, its RK4 integrating the plant) and print per joint the RMS errors, peak "
        "torques and largest |Δq|. Exit status 0 when every joint's RMS errors agree within "
        "--tolerance, 4 when not, 2 on an error. Needs pip install 'pdpso[mujoco]'.",
    )
    p.add_argument("result", type=_path, metavar="RESULTS_DIR|result.npz")
    p.add_argument("--engine", choices=("mujoco",), default="mujoco", help="the other simulator")
    p.add_argument("--item", type=int, default=0, help="batch item to replay (default 0)")
    p.add_argument(
        "--tolerance",
        type=float,
        help="largest |Δrms| per joint that passes [rad or m] (default: 1e-4 of the run's "
        "summed RMS error plus 1e-10, what pdpso's default integrators keep)",
    )
    p.add_argument(
        "--timestep",
        type=float,
        help="MuJoCo's RK4 step [s], dividing the run's dt (default: the largest <= 1e-4 s)",
    )
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser(
        "robots",
        help="list the arms pdpso can load by name",
        description="List the arms available to --robot.",
    )
    p.set_defaults(func=cmd_robots)
    return parser
