"""Bad input to the command line: exit status 2, one line naming the field, never a traceback.

Every case runs in-process through :func:`pdpso.cli.main`. A case that wrongly succeeded would
start a run, so every run is made tiny (t_final 0.1 s, 1 PSO iteration of 2 particles, no
figures) unless the case is about that very setting.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pdpso.cli import main

#: a file a case writes into tmp_path: text, or bytes for a file that is not UTF-8
Files = dict[str, str | bytes]


def _case(
    command: str,
    args: list[str],
    needle: str,
    files: Files | None = None,
    *,
    id: str,
    elsewhere: str | None = None,
) -> pytest.param:
    """One case; ``elsewhere`` names the fix outside the command line that it waits for (the
    case is then a strict xfail, so it fails as soon as the fix lands and the mark can go)."""
    marks = [] if elsewhere is None else [pytest.mark.xfail(strict=True, reason=elsewhere)]
    return pytest.param(command, files or {}, args, needle, id=id, marks=marks)


def toml(
    body: str, needle: str, *, id: str, command: str = "simulate", elsewhere: str | None = None
) -> pytest.param:
    """A case made of an experiment file with ``body``, passed by ``--config``."""
    files = {"bad.toml": body}
    return _case(command, ["--config", "{tmp}/bad.toml"], needle, files, id=id, elsewhere=elsewhere)


def tune_toml(body: str, needle: str, *, id: str) -> pytest.param:
    return toml(body, needle, id=id, command="tune")


def option(command: str, *args: str, needle: str, id: str) -> pytest.param:
    return _case(command, list(args), needle, id=id)


CASES = [
    # ---- wrong types
    tune_toml('[tuning]\neffort_weight = "abc"\n', "tuning.effort_weight", id="effort-str"),
    toml('[simulation]\nt_final = "long"\n', "simulation.t_final", id="t_final-str"),
    toml("[simulation]\nt_final = true\n", "simulation.t_final", id="t_final-bool"),
    toml('[controller]\nkp = "fast"\n', "controller.kp", id="kp-str"),
    toml("[controller]\nkd = { a = 1 }\n", "controller.kd", id="kd-table"),
    toml("[arm]\nurdf = 5\n", "arm.urdf", id="urdf-int"),
    toml("[arm]\nrobot = 3\n", "arm.robot", id="robot-int"),
    toml('[simulation]\nq0 = "up"\n', "simulation.q0", id="q0-str"),
    toml('[solver]\nsubsteps = 1.5\nintegrator = "rk4"\n', "solver.substeps", id="substeps"),
    tune_toml('[pso]\nseed = "x"\n', "pso.seed", id="seed-str"),
    tune_toml('[pso]\ninertia = ["a"]\n', "pso.inertia", id="inertia-str"),
    toml('[disturbance]\namplitude = "x"\n', "disturbance.amplitude", id="disturbance-str"),
    toml('[reference]\nkind = "quintic"\nduration = "x"\n', "reference.duration", id="duration"),
    toml(
        '[reference]\nkind = ["sine"]\n',
        "reference.kind",
        id="ref-kind-list",
    ),
    toml('[controller]\nlaw = ["lqr"]\n', "controller.law", id="ctrl-law-list"),
    toml(
        '[arm]\nlocked_joints = { joint1 = "x" }\n',
        "arm.locked_joints",
        id="lock-pos-str",
    ),
    toml(
        '[plant]\nrobot = "paper"\nvariants = [{ perturbed = { payload = "x" } }]\n',
        "plant.variants",
        id="payload-str",
    ),
    toml(
        '[plant]\nvariants = [{ perturbed = { mass_scale = "x" } }]\n',
        "plant.variants",
        id="mass-scale-str",
    ),
    toml('[friction]\nsmoothing = "x"\n', "friction.smoothing", id="smoothing-str"),
    toml(
        '[reference]\nkind = "waypoints"\ntimes = "x"\npositions = [[0, 0], [1, 1]]\n',
        "reference.times",
        id="times-str",
    ),
    # ---- wrong lengths
    toml('[reference]\nkind = "step"\nfinal = [1, 1, 1]\n', "reference.final", id="final-3"),
    toml("[simulation]\nq0 = [0, 0, 0]\n", "simulation.q0", id="q0-3"),
    toml(
        '[reference]\nkind = "sine"\namplitude = [1, 2, 3]\n',
        "reference.amplitude",
        id="amplitude-3",
    ),
    toml("[simulation]\ntorque_limit = [1, 2, 3]\n", "simulation.torque_limit", id="limit-3"),
    toml("[controller]\nkp = [1, 2, 3]\n", "controller.kp", id="kp-3"),
    toml(
        "[controller]\ntorque_limit = [1, 2, 3]\n",
        "controller.torque_limit",
        id="ctrl-limit-3",
    ),
    toml(
        '[reference]\nkind = "waypoints"\ntimes = [0, 1]\npositions = [[0, 0], [1]]\n',
        "reference.positions",
        id="waypoints-ragged",
    ),
    toml(
        '[reference]\nkind = "waypoints"\ntimes = [0, 1, 2]\npositions = [[0, 0], [1, 1]]\n',
        "reference",
        id="waypoints-count",
    ),
    toml("[arm]\nnq = 3\n", "arm.nq", id="nq-3"),
    toml('[plant]\nrobot = "ur5"\n', "plant", id="plant-joints"),
    tune_toml(
        '[tuning]\nsharing = "per_joint"\n'
        "bounds = { kp = [[1, 9], [1, 9], [1, 9]], kd = [1, 9] }\n",
        "tuning.bounds.kp",
        id="bounds-per-joint-3",
    ),
    tune_toml(
        '[tuning]\nterms = "pid"\nbounds = { kp = [1, 10], kd = [1, 10] }\n',
        "tuning.bounds",
        id="bounds-pid-no-ki",
    ),
    toml("[friction]\nviscous = [1, 2, 3]\n", "friction.viscous", id="viscous-3"),
    tune_toml(
        "[tuning]\nbounds = { kp = [1, 2, 3], kd = [1, 10] }\n", "tuning.bounds", id="bounds-3"
    ),
    tune_toml("[tuning]\nbounds = [1, 2]\n", "tuning.bounds", id="bounds-list"),
    tune_toml('[tuning]\nbounds = { kp = ["1", "pi"] }\n', "tuning.bounds", id="bounds-no-kd"),
    tune_toml(
        '[tuning]\nbounds = { kp = [1, 10], kd = [1, "x"] }\n', "tuning.bounds.kd", id="bounds-str"
    ),
    tune_toml(
        "[tuning]\nbounds = { kp = [10, 1], kd = [1, 10] }\n", "tuning.bounds.kp", id="bounds-lo>hi"
    ),
    tune_toml(
        "[tuning]\nbounds = { kp = [1, 10], kd = [1, 10], ki = [0, 1] }\n",
        "tuning.bounds",
        id="bounds-ki-pd",
    ),
    # ---- unknown tables and keys
    toml("[foo]\nx = 1\n", "[foo]", id="table-foo"),
    toml("t_final = 1\n", "[t_final]", id="top-level-key"),
    tune_toml('[tuning]\ngains = "shared"\n', "tuning.gains", id="tuning-gains"),
    toml("[simulation]\nspeed = 1\n", "simulation.speed", id="simulation-speed"),
    _case(
        "simulate",
        ["--config", "{tmp}/bad.toml", "--strict"],  # without --strict: a warning
        "reference.amplitude",
        {"bad.toml": '[reference]\nkind = "step"\namplitude = 1\n'},
        id="step-amp-strict",
    ),
    tune_toml("[pso]\nflock = 3\n", "pso.flock", id="pso-flock"),
    toml("[controller]\nmodel = 1\n", "controller.model", id="controller-model"),
    toml("simulation = 3\n", "simulation", id="table-not-table"),
    tune_toml(
        "[tuning]\nbounds = { kp = [1, 10], kd = [1, 10], kx = [1, 2] }\n", "bounds.kx", id="kx"
    ),
    toml("[disturbance]\nfoo = 1\n", "disturbance.foo", id="disturbance-foo"),
    # ---- out-of-range numbers
    toml("[simulation]\ndt = -1\n", "simulation.dt", id="dt-neg"),
    toml("[simulation]\nt_final = 0\n", "simulation.t_final", id="t_final-0"),
    toml("[solver]\nrtol = 0\n", "solver.rtol", id="rtol-0"),
    toml("[solver]\nmax_step = 0\n", "solver.max_step", id="max_step-0"),
    toml("[solver]\nbound = -1\n", "solver.bound", id="bound-neg"),
    toml("[sampling]\nrate = 30\n[simulation]\ndt = 1e-3\n", "sampling.rate", id="rate-30"),
    toml("[sampling]\ndelay = -1\n", "sampling.delay", id="delay-neg"),
    toml("[sampling]\nspeed = 1\n", "sampling.speed", id="sampling-unknown"),
    toml("[simulation]\ncontrol_rate = 500\n", "format", id="format-1"),
    toml('format = "pdpso.experiment/1"\n', "format", id="format-named"),
    tune_toml("[pso]\nn_particles = 0\n", "pso.n_particles", id="particles-0"),
    tune_toml("[pso]\niterations = 0\n", "pso.iterations", id="iterations-0"),
    tune_toml("[pso]\nc1 = -1\n", "pso.c1", id="c1-neg"),
    tune_toml("[tuning]\neffort_weight = -1\n", "tuning.effort_weight", id="effort-neg"),
    toml("[simulation]\ntorque_limit = 0\n", "simulation.torque_limit", id="limit-0"),
    toml("[controller]\ntorque_limit = -1\n", "controller.torque_limit", id="ctrl-limit-neg"),
    toml("[controller]\nkp = -1\n", "controller.kp", id="kp-neg"),
    toml(
        "[friction]\nsmoothing = -1\n",
        "friction.smoothing",
        id="smoothing-neg",
    ),
    toml(
        "[plant]\nvariants = [{ perturbed = { payload = -1 } }]\n",
        "plant.variants",
        id="payload-neg",
    ),
    toml("[simulation]\ndt = 0.3\nt_final = 0.1\n", "simulation.t_final", id="t_final-not-dt"),
    tune_toml("[pso]\nseed = 1.5\n", "pso.seed", id="seed-float"),
    tune_toml('[pso]\ntopology = "star"\n', "pso.topology", id="topology"),
    tune_toml('[pso]\nrecord_positions = "yes"\n', "pso.record_positions", id="record-str"),
    # ---- booleans as strings
    tune_toml('[tuning]\nearly_stopping = "false"\n', "tuning.early_stopping", id="bool-str"),
    tune_toml("[tuning]\nearly_stopping = 0\n", "tuning.early_stopping", id="bool-int"),
    # ---- bad enums
    toml('[solver]\nintegrator = "euler"\n', "solver.integrator", id="euler"),
    toml('[solver]\nerror_control = "speed"\n', "solver.error_control", id="speed"),
    tune_toml('[tuning]\ncriterion = "mse"\n', "tuning.criterion", id="mse"),
    tune_toml('[tuning]\nobjective = "rms"\n', "tuning.objective", id="tuning-objective"),
    tune_toml("[tuning]\ngain_margin = 0.5\n", "tuning.gain_margin", id="gain-margin"),
    tune_toml('[tuning]\nphase_margin = "180"\n', "tuning.phase_margin", id="phase-margin"),
    tune_toml('[tuning]\naggregate = "median"\n', "tuning.aggregate", id="aggregate"),
    tune_toml('[tuning]\nsharing = "both"\n', "tuning.sharing", id="sharing"),
    tune_toml('[tuning]\nterms = "p"\n', "tuning.terms", id="terms"),
    toml('[reference]\nkind = "square"\n', "reference.kind", id="square"),
    toml('[controller]\nlaw = "lqr"\n', "controller.law", id="lqr"),
    toml('[simulation]\ntorque_limit = "max"\n', "simulation.torque_limit", id="limit-str"),
    # ---- π strings
    toml('[reference]\nkind = "sine"\nomega = "pi/0"\n', "reference.omega", id="pi-over-0"),
    toml('[reference]\nkind = "sine"\nphase = ["tau"]\n', "reference.phase", id="tau"),
    # ---- unknown names in the file
    toml('[arm]\nrobot = "nosuchrobot"\n', "arm.robot", id="toml-robot"),
    toml('[plant]\nrobot = "nosuchrobot"\n', "plant.robot", id="toml-plant-robot"),
    toml('[arm]\nlocked_joints = ["nosuchjoint"]\n', "arm.locked_joints", id="toml-lock"),
    toml('[arm]\nurdf = "nosuch.urdf"\n', "arm.urdf", id="toml-urdf"),
    toml("[arm]\nlocked_joints = { nosuch = 1 }\n", "arm.locked_joints", id="toml-lock-table"),
    toml('[arm]\ntool_frame = "nosuch"\n', "arm.tool_frame", id="toml-frame"),
    toml('[arm]\nrobot = "paper"\nurdf = "x.urdf"\n', "arm.robot", id="toml-robot-and-urdf"),
    # ---- the file itself
    _case(
        "simulate",
        ["--config", "{tmp}/latin1.toml"],
        "latin1.toml",
        {"latin1.toml": b"[arm]\nrobot = 'caf\xe9'\n"},
        id="not-utf8",
    ),
    toml("[simulation\nt_final = 1\n", "not valid TOML", id="bad-syntax"),
    option("simulate", "--config", "{tmp}/missing.toml", needle="--config", id="missing"),
    option("simulate", "--config", "{tmp}", needle="--config", id="folder"),
    option("tune", "--config", "{tmp}/missing.toml", needle="--config", id="tune-missing"),
    # ---- --from
    option("simulate", "--from", "{tmp}/missing.json", needle="--from", id="from-missing"),
    option("simulate", "--from", "{tmp}", needle="--from", id="from-folder"),
    _case(
        "simulate",
        ["--from", "{tmp}/s.json"],
        "--from",
        {"s.json": '{"command": "simulate", "rms": [[0.1, 0.2]]}'},
        id="from-no-experiment",
    ),
    _case("simulate", ["--from", "{tmp}/s.json"], "--from", {"s.json": "[1, 2]"}, id="from-list"),
    _case("simulate", ["--from", "{tmp}/s.json"], "--from", {"s.json": "{oops"}, id="from-json"),
    _case(
        "simulate",
        ["--from", "{tmp}/s.json"],
        "simulation.dt",
        {"s.json": '{"format": "pdpso.summary/2", "experiment": {"simulation": {"dt": "x"}}}'},
        id="from-bad-field",
    ),
    _case(
        "simulate",
        ["--from", "{tmp}/s.json"],
        "controller.kp",
        {"s.json": '{"format": "pdpso.summary/2", "experiment": {}, "controller": {"kp": "x"}}'},
        id="from-bad-controller",
    ),
    _case(
        "simulate",
        ["--from", "{tmp}/s.json"],
        "simulation",
        {"s.json": '{"format": "pdpso.summary/2", "experiment": {"simulation": 3}}'},
        id="from-table-not-table",
    ),
    _case(
        "simulate",
        ["--from", "{tmp}/s.json"],
        "controller",
        {"s.json": '{"format": "pdpso.summary/2", "experiment": {}, "controller": [1]}'},
        id="from-controller-not-table",
    ),
    _case(
        "simulate",
        ["--from", "{tmp}/s.json", "--config", "{tmp}/c.toml"],
        "--from",
        {"s.json": '{"experiment": {}}', "c.toml": ""},
        id="from-and-config",
    ),
    _case(
        "simulate",
        ["--from", "{tmp}/s.json"],
        "--from",
        {"s.json": '{"format": "pdpso.summary/1", "experiment": {}}'},
        id="from-earlier-format",
    ),
    # ---- options
    option("tune", "--iterations", "0", needle="--iterations", id="opt-iterations-0"),
    option("tune", "--particles", "-1", needle="--particles", id="opt-particles-neg"),
    option("tune", "--c1", "-1", needle="--c1", id="opt-c1-neg"),
    option("tune", "--effort-weight", "-1", needle="--effort-weight", id="opt-effort-neg"),
    option("tune", "--bounds-kd", "5,1", needle="--bounds-kd", id="opt-bounds-kd"),
    option("tune", "--bounds-ki", "0,1", needle="--bounds-ki", id="opt-bounds-ki-pd"),
    option("tune", "--inertia", "1,2,3", needle="--inertia", id="opt-inertia-3"),
    option("simulate", "--kp", "abc", needle="--kp", id="opt-kp-str"),
    option("simulate", "--kd", "1,2,3", needle="--kd", id="opt-kd-3"),
    option("simulate", "--t-final", "-1", needle="--t-final", id="opt-t-final-neg"),
    option("simulate", "--dt", "0", needle="--dt", id="opt-dt-0"),
    option("simulate", "--dt", "abc", needle="--dt", id="opt-dt-str"),
    option("simulate", "--torque-limit", "x", needle="--torque-limit", id="opt-limit-str"),
    option("simulate", "--torque-limit", "-1", needle="--torque-limit", id="opt-limit-neg"),
    option("simulate", "--control-rate", "30", needle="--control-rate", id="opt-rate"),
    option("simulate", "--final", "1,1,1", needle="--final", id="opt-final-3"),
    option("simulate", "--q0", "0,0,0", needle="--q0", id="opt-q0-3"),
    option("simulate", "--disturbance", "1,2,3", needle="--disturbance", id="opt-dist-3"),
    option("simulate", "--robot", "nosuchrobot", needle="--robot", id="opt-robot"),
    option("simulate", "--urdf", "/nonexistent.urdf", needle="--urdf", id="opt-urdf"),
    option("simulate", "--lock", "nosuchjoint", needle="--lock", id="opt-lock"),
    _case("simulate", ["--out", "{tmp}/f"], "--out", {"f": "a file"}, id="opt-out-file"),
    _case("tune", ["--out", "{tmp}/f"], "--out", {"f": "a file"}, id="tune-out-file"),
    _case("reproduce", ["--out", "{tmp}/f"], "--out", {"f": "a file"}, id="reproduce-out-file"),
    option("simulate", "--kp", "1,2", "--robot", "ur5", needle="--kp", id="opt-kp-width"),
    option("simulate", "--reference", "sine", "--omega", "pi/0", needle="--omega", id="opt-pi0"),
    option("tune", "--bounds-kp", "1", needle="--bounds-kp", id="opt-bounds-one"),
    option("tune", "--criterion", "mse", needle="--criterion", id="opt-mse"),
    option("tune", "--gain-margin", "0.5", needle="--gain-margin", id="opt-gain-margin"),
    option("simulate", "--integrator", "euler", needle="--integrator", id="opt-euler"),
    option("reproduce", "--iterations", "0", needle="--iterations", id="reproduce-iterations-0"),
    option("reproduce", "--seed", "-1", needle="--seed", id="reproduce-seed-neg"),
    option("animate", "{tmp}/nothing", needle="nothing", id="animate-missing"),
]


def _fast(command: str, files: Files, args: list[str]) -> list[str]:
    """Options that keep an accidental success short, unless the case sets that field."""
    text = " ".join(args) + " ".join(str(body) for body in files.values())
    extra: list[str] = []
    if command in ("simulate", "tune"):
        extra.append("--no-figures")
        if "t_final" not in text and "--t-final" not in text:
            extra += ["--t-final", "0.1"]
    if command == "tune":
        extra.append("--no-progress")
        if "iterations" not in text:
            extra += ["--iterations", "1"]
        if "particles" not in text:
            extra += ["--particles", "2"]
    if command == "reproduce":
        extra += ["--quick", "--no-progress", "--no-animation"]
    if command != "animate" and "--out" not in args:
        extra += ["--out", "{tmp}/out"]
    return extra


@pytest.mark.parametrize(("command", "files", "args", "needle"), CASES)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, command, files, args, needle):
    for name, body in files.items():
        path = tmp_path / name
        if isinstance(body, bytes):
            path.write_bytes(body)
        else:
            path.write_text(body, encoding="utf-8")
    argv = [
        a.replace("{tmp}", str(tmp_path)) for a in [command, *args, *_fast(command, files, args)]
    ]
    status = main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    lines = err.splitlines()
    assert status == 2, (status, out, err)
    assert len(lines) == 1, err
    assert lines[0].startswith("pdpso: error:"), err
    assert needle in lines[0], err


def test_there_are_enough_cases():
    assert len(CASES) >= 40


# ---------------------------------------------------------------------- --from round trips
def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text(encoding="utf-8"))


def test_from_a_simulate_summary_reproduces_its_rms(tmp_path, capsys):
    first, again = tmp_path / "first", tmp_path / "again"
    common = ["--no-figures", "--t-final", "0.2"]
    argv = ["simulate", "--reference", "sine", "--kp", "100", "--kd", "20", "--q0", "0.3,0"]
    assert main([*argv, *common, "--out", str(first)]) == 0
    assert main(["simulate", "--from", str(first / "summary.json"), "--out", str(again)]) == 0
    a, b = _summary(first), _summary(again)
    assert b["rms"] == a["rms"]
    assert b["experiment"] == a["experiment"] and b["controller"] == a["controller"]
    assert a["controller"]["kp"] == [100.0]  # the options reached the first run


def test_from_a_tune_summary_reruns_the_tuned_gains(tmp_path, capsys):
    tuned, again = tmp_path / "tuned", tmp_path / "again"
    argv = ["tune", "--iterations", "1", "--particles", "2", "--seed", "1", "--t-final", "0.1"]
    assert main([*argv, "--no-progress", "--no-figures", "--out", str(tuned)]) == 0
    assert main(["simulate", "--from", str(tuned / "summary.json"), "--out", str(again)]) == 0
    t, s = _summary(tuned), _summary(again)
    assert s["rms"] == [t["tuning"]["rms"]]
    assert s["controller"]["kp"] == t["tuning"]["gains"]["kp"]


def test_warnings_are_one_line_each(tmp_path, capsys):
    """The KUKA iiwa URDF's massless base link with an inertia loads with a warning: on the
    command line it is one ``pdpso: warning:`` line naming the link, not Python's
    ``file:line: UserWarning`` and a line of source."""
    import warnings

    vendor = Path(__file__).parent / "data" / "vendor" / "kuka_iiwa.urdf"
    argv = ["simulate", "--urdf", str(vendor), "--t-final", "0.02", "--no-figures"]
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert main([*argv, "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err and all(line.startswith("pdpso: warning: ") for line in err), err
    assert any("link 'lbr_iiwa_link_0' <inertia>" in line for line in err), err
    assert not any("UserWarning" in line or "warnings.warn" in line for line in err), err


def test_ctrl_c_while_the_commands_load_is_the_interrupted_line(monkeypatch, capsys):
    """The console script imports the commands inside its own Ctrl-C handling: an interrupt
    while they load (the first fraction of a second) ends in one line and status 130."""
    import sys

    from pdpso.__main__ import run

    class Interrupting:
        def find_spec(self, name, path=None, target=None):
            if name == "pdpso.cli.main":
                raise KeyboardInterrupt
            return None

    monkeypatch.delitem(sys.modules, "pdpso.cli.main")
    monkeypatch.setattr(sys, "meta_path", [Interrupting(), *sys.meta_path])
    with pytest.raises(SystemExit) as info:
        run()
    assert info.value.code == 130
    assert capsys.readouterr().err == "pdpso: interrupted\n"
