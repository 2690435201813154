"""Faults around checkpoints: resuming under another problem, damaged files, Ctrl-C.

A checkpoint records the whole problem it was written for, and a resume under another problem
is refused with the first field that differs. A damaged file gives a one-line ConfigError that
names the file. Ctrl-C during ``tune`` raises TuningInterrupted with the best gains so far.
"""

from __future__ import annotations

import importlib
import json
import random
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import pdpso
from pdpso import Cost, RunOptions, SearchSpace
from pdpso.exceptions import CheckpointError, ConfigError, SearchInterrupted, TuningInterrupted
from pdpso.optimizers import PSOConfig, minimize
from pdpso.optimizers.checkpoint import problem_fingerprint
from pdpso.tuning.space import GainLayout

tune_module = importlib.import_module("pdpso.tuning.tuner")  # `pdpso.tune` is the function
robust_module = importlib.import_module("pdpso.tuning.batch")
pso_module = importlib.import_module("pdpso.optimizers.driver")

STEP = pdpso.sim.Step([1.0, 1.0])
BOUNDS = {"kp": (1.0, 1000.0), "kd": (1.0, 100.0)}
# A constant inertia: a resumed run with more iterations then equals a straight run.
PSO = PSOConfig(n_particles=4, iterations=3, inertia=0.7, seed=0)


def tune(experiment, bounds=BOUNDS, *, pso=PSO, cost=None, sharing=None, terms="pd", **run):
    """:func:`pdpso.tune` on ``experiment`` over ``bounds`` with the swarm ``pso``, the cost and
    the run options (``RunOptions``' fields) given."""
    space = SearchSpace(bounds=bounds, sharing=sharing, terms=terms)
    return pdpso.tune(experiment, space, cost, pso, run=RunOptions(**run))


@pytest.fixture(scope="module")
def exp(arm: pdpso.Arm) -> pdpso.Experiment:
    return pdpso.Experiment(arm=arm, reference=STEP, t_final=0.2)


@pytest.fixture(scope="module")
def written(exp: pdpso.Experiment, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished tuning run's checkpoint (3 iterations of the problem above)."""
    path = tmp_path_factory.mktemp("tuned") / "swarm.npz"
    tune(exp, BOUNDS, pso=PSO, checkpoint=path)
    return path


@pytest.fixture
def no_simulation(monkeypatch: pytest.MonkeyPatch) -> None:
    """A refused resume must not simulate anything first."""

    def refuse(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("simulated before the checkpoint was checked")

    monkeypatch.setattr(tune_module, "simulate", refuse)
    monkeypatch.setattr(robust_module, "simulate", refuse)  # the search's batches


def read(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    return arrays, json.loads(arrays.pop("meta").item())


def rewrite(path: Path, edit: Callable[[dict[str, np.ndarray], dict[str, Any]], None]) -> None:
    """Load a checkpoint, let ``edit`` change its arrays and metadata in place, save it."""
    arrays, meta = read(path)
    edit(arrays, meta)
    np.savez(path, **arrays, meta=np.array(json.dumps(meta)))


def assert_one_line_naming(err: pytest.ExceptionInfo[ConfigError], path: Path, *parts: str):
    message = str(err.value)
    assert isinstance(err.value, CheckpointError)
    assert err.value.name == "resume" and message.startswith("resume: ")
    assert str(path) in message and "\n" not in message
    for part in parts:
        assert part in message


# --- another problem ----------------------------------------------------------------------


def three_link(exp: pdpso.Experiment, tmp_path: Path) -> tuple[pdpso.Experiment, dict]:
    urdf = pdpso.model.write_planar_arm(tmp_path / "three.urdf", [1, 1, 1], [1, 1, 1])
    arm = pdpso.Arm.from_urdf(urdf)
    return pdpso.Experiment(arm=arm, reference=pdpso.sim.Step([1.0] * 3), t_final=0.2), {}


# id -> (what changes: (experiment, tmp_path) -> (experiment, keywords of the tune() above), the
# field, or the
# whole "field is A there, B here" when both values are short)
CHANGES: dict[str, tuple[Callable[..., tuple[pdpso.Experiment, dict]], str]] = {
    "3-link arm": (three_link, "experiment.arm.name"),
    "perturbed plant": (
        lambda e, _: (e.replace(plant=e.arm.perturbed(payload=0.5)), {}),
        "experiment.plant is None there, {",
    ),
    "t_final": (
        lambda e, _: (e.replace(t_final=0.3), {}),
        "experiment.simulation.t_final is 0.2 there, 0.3 here",
    ),
    "integrator": (
        lambda e, _: (e.replace(solver=e.solver.replace(integrator="rk4")), {}),
        "experiment.solver.integrator is None there, 'rk4' here",
    ),
    "reference": (
        lambda e, _: (e.replace(reference=pdpso.sim.Step([1.0, 0.5])), {}),
        "experiment.reference.final[1] is 1.0 there, 0.5 here",
    ),
    "criterion": (
        lambda e, _: (e, {"cost": Cost(criterion="iae")}),
        "cost.criterion is 'rms' there, 'iae' here",
    ),
    "effort weight": (
        lambda e, _: (e, {"cost": Cost(effort_weight=1e-3)}),
        "cost.effort_weight is 0.0 there, 0.001 here",
    ),
    "bounds": (
        lambda e, _: (e, {"bounds": {"kp": (1.0, 500.0), "kd": (1.0, 100.0)}}),
        "space.bounds.kp[1] is 1000.0 there, 500.0 here",
    ),
    "sharing": (
        lambda e, _: (e, {"sharing": "per_joint"}),
        "space.sharing is 'shared' there, 'per_joint' here",
    ),
    "terms": (
        lambda e, _: (e, {"terms": "pid", "bounds": {**BOUNDS, "ki": (0.0, 10.0)}}),
        "space.terms is 'pd' there, 'pid' here",
    ),
    "early stopping": (
        lambda e, _: (e, {"early_stopping": False}),
        "early_stopping is True there, False here",
    ),
    "PSO coefficient": (
        lambda e, _: (e, {"pso": replace(PSO, c1=2.0)}),
        "optimizer.settings.c1 is 1.5 there, 2.0 here",
    ),
    "PSO swarm size": (
        lambda e, _: (e, {"pso": replace(PSO, n_particles=5)}),
        "optimizer.settings.n_particles is 4 there, 5 here",
    ),
    "PSO topology": (
        lambda e, _: (e, {"pso": replace(PSO, topology="ring")}),
        "optimizer.settings.topology is 'global' there, 'ring' here",
    ),
}


@pytest.mark.parametrize("change", CHANGES, ids=list(CHANGES))
def test_resume_under_another_problem_is_refused_naming_the_field(
    change: str, exp: pdpso.Experiment, written: Path, tmp_path: Path, no_simulation: None
) -> None:
    build, expected = CHANGES[change]
    other, kwargs = build(exp, tmp_path)
    kwargs = {"bounds": BOUNDS, "pso": PSO, **kwargs}
    with pytest.raises(ConfigError) as err:
        tune(other, kwargs.pop("bounds"), resume=written, **kwargs)
    assert_one_line_naming(err, written, "was written for another problem: ", expected)
    assert err.value.field is not None and expected.startswith(err.value.field)


def test_field_values_are_reported_with_the_error(exp, written, no_simulation) -> None:
    with pytest.raises(CheckpointError) as err:
        tune(exp.replace(t_final=0.3), BOUNDS, pso=PSO, resume=written)
    assert (err.value.field, err.value.saved, err.value.given) == (
        "experiment.simulation.t_final",
        0.2,
        0.3,
    )


def without_timing(result: pdpso.TuningResult) -> dict[str, Any]:
    """A tuning summary without its wall times and the checkpoint paths it was run with."""
    summary = result.to_dict()
    summary["timings"] = summary["search"]["wall_time"] = None
    summary["config"]["run"].update(checkpoint=None, resume=None)
    return summary


def case1(arm: pdpso.Arm) -> pdpso.Experiment:
    """The paper's case 1 over 1 s: about half its simulations stop early."""
    sine = pdpso.sim.Sine(amplitude=[1, 1], omega=[1, 1], phase=[0, np.pi / 2])
    return pdpso.Experiment(arm=arm, reference=sine, t_final=1.0, q0=[0.5, 0], v0=[0.1, 0.1])


def test_same_problem_resumes_to_the_same_summary(arm, tmp_path: Path, monkeypatch) -> None:
    """Interrupted inside the 4th iteration, after its simulations were counted: the resumed
    run's summary, its count of early-stopped simulations included, is the uninterrupted one's."""
    pso = replace(PSO, iterations=6)
    straight = tune(case1(arm), BOUNDS, pso=pso)
    assert straight.early_stopped > 0
    path = tmp_path / "swarm.npz"
    swarm = importlib.import_module("pdpso.optimizers.pso").Swarm
    told = {"n": 0}
    real_tell = swarm.tell

    def tell(self: Any, x: np.ndarray, costs: np.ndarray) -> None:
        told["n"] += 1
        if told["n"] == 4:
            raise KeyboardInterrupt
        real_tell(self, x, costs)

    monkeypatch.setattr(swarm, "tell", tell)
    with pytest.raises(TuningInterrupted) as err:
        tune(case1(arm), BOUNDS, pso=pso, checkpoint=path)
    assert err.value.checkpoint == path and err.value.n_iterations == 3
    monkeypatch.undo()
    # The same problem rebuilt from scratch (a fresh arm, equal bounds as a list) is accepted.
    bounds = {"kd": [1.0, 100.0], "kp": [1.0, 1000.0]}
    resumed = tune(case1(pdpso.paper_arm()), bounds, pso=pso, resume=path)
    assert resumed.search.n_iterations == 6
    assert without_timing(resumed) == without_timing(straight)
    assert resumed.early_stopped == straight.early_stopped


def test_stopping_fields_may_change_on_resume(exp, written, tmp_path: Path) -> None:
    longer = replace(PSO, iterations=5, stall_iterations=50, ftol=1e-12, time_limit=60.0)
    resumed = tune(
        exp, BOUNDS, pso=longer, resume=written, checkpoint=tmp_path / "next.npz", progress=True
    )
    straight = tune(exp, BOUNDS, pso=replace(PSO, iterations=5))
    assert resumed.search.n_iterations == 5
    np.testing.assert_array_equal(resumed.search.history.best, straight.search.history.best)


def test_checkpoint_without_a_problem_is_refused_by_tune(exp, written, tmp_path, no_simulation):
    # A checkpoint written before checkpoints recorded their problem: it cannot be checked.
    old = tmp_path / "old.npz"
    old.write_bytes(written.read_bytes())

    def forget(arrays: dict, meta: dict) -> None:
        del meta["problem"], meta["problem_fingerprint"]

    rewrite(old, forget)
    with pytest.raises(ConfigError) as err:
        tune(exp, BOUNDS, pso=PSO, resume=old)
    assert_one_line_naming(err, old, "does not record the problem it was written for")


def test_fingerprint_is_recorded_and_tells_problems_apart(exp, written) -> None:
    _, meta = read(written)
    assert meta["problem_fingerprint"] == problem_fingerprint(meta["problem"])
    assert len(meta["problem_fingerprint"]) == 16
    again = tune(exp, BOUNDS, pso=replace(PSO, iterations=1))  # stopping fields differ
    assert again.config["problem_fingerprint"] == meta["problem_fingerprint"]
    shorter = tune(exp.replace(t_final=0.1), BOUNDS, pso=replace(PSO, iterations=1))
    assert shorter.config["problem_fingerprint"] != meta["problem_fingerprint"]


def test_callable_reference_is_compared_without_its_address(exp, tmp_path: Path) -> None:
    def ramp(t):
        q = np.asarray(t)[..., None] * np.ones(2)
        return q, np.ones_like(q), np.zeros_like(q)

    path = tmp_path / "swarm.npz"
    tune(exp.replace(reference=ramp), BOUNDS, pso=PSO, checkpoint=path)
    _, meta = read(path)
    assert " at 0x" not in json.dumps(meta["problem"])
    tune(exp.replace(reference=ramp), BOUNDS, pso=PSO, resume=path)


def sphere(x: np.ndarray) -> np.ndarray:
    return ((x - 0.3) ** 2).sum(axis=1)


def test_minimize_compares_its_problem_argument(tmp_path: Path) -> None:
    path = tmp_path / "run.npz"
    cfg = PSOConfig(n_particles=5, iterations=3, seed=1)
    problem = {"model": {"width": 2, "shift": [0.3, 0.3]}, "name": "sphere"}
    minimize(sphere, [(-1, 1)] * 2, cfg, checkpoint=path, problem=problem)
    minimize(sphere, [(-1, 1)] * 2, cfg, resume=path, problem=dict(problem))  # accepted
    other = {"model": {"width": 2, "shift": [0.3, 0.4]}, "name": "sphere"}
    with pytest.raises(CheckpointError, match=r"model\.shift\[1\] is 0\.3 there, 0\.4 here"):
        minimize(sphere, [(-1, 1)] * 2, cfg, resume=path, problem=other)
    with pytest.raises(CheckpointError, match=r"^resume: .* name is 'sphere' there, missing here"):
        minimize(sphere, [(-1, 1)] * 2, cfg, resume=path, problem={"model": problem["model"]})
    with pytest.raises(CheckpointError, match=r"seed is missing there, 3 here"):
        minimize(sphere, [(-1, 1)] * 2, cfg, resume=path, problem={**problem, "seed": 3})
    with pytest.raises(CheckpointError, match="pass that problem"):
        minimize(sphere, [(-1, 1)] * 2, cfg, resume=path)
    with pytest.raises(ConfigError, match=r"^problem: expected a JSON-ready mapping"):
        minimize(sphere, [(-1, 1)] * 2, cfg, problem={"f": sphere})
    with pytest.raises(ConfigError, match=r"^problem:"):
        minimize(sphere, [(-1, 1)] * 2, cfg, problem=["not", "a", "mapping"])  # type: ignore[arg-type]


class Calls:
    """A caller's own state for ``minimize(user_state=...)``: how often the objective ran."""

    def __init__(self) -> None:
        self.n = 0

    def counting(self, x: np.ndarray) -> np.ndarray:
        self.n += 1
        return sphere(x)

    def state(self) -> dict[str, Any]:
        return {"n": self.n}

    def restore(self, state: dict[str, Any]) -> None:
        if not isinstance(state["n"], int):
            raise ValueError(f"n is {state['n']!r}, expected an integer")
        self.n = state["n"]


def test_minimize_carries_the_user_state(tmp_path: Path) -> None:
    cfg, box, path = (
        PSOConfig(n_particles=5, iterations=6, seed=1),
        [(-1, 1)] * 2,
        tmp_path / "run.npz",
    )
    whole = Calls()
    minimize(whole.counting, box, cfg, user_state=whole)
    first = Calls()
    with pytest.raises(SearchInterrupted):
        minimize(first.counting, box, cfg, checkpoint=path, user_state=first, callback=stop_at(2))
    second = Calls()
    minimize(second.counting, box, cfg, resume=path, user_state=second)
    assert second.n == whole.n == 6 and first.n == 3
    rewrite(path, lambda arrays, meta: meta.update(user_state={"n": "three"}))
    with pytest.raises(CheckpointError, match=r"user state is not valid \(n is 'three'"):
        minimize(sphere, box, cfg, resume=path, user_state=Calls())
    minimize(sphere, box, cfg, checkpoint=path)  # records no user state
    with pytest.raises(CheckpointError, match=r"records no user state \('user_state'\)"):
        minimize(sphere, box, cfg, resume=path, user_state=Calls())
    with pytest.raises(ConfigError, match=r"^user_state: expected an object with state\(\)"):
        minimize(sphere, box, cfg, user_state={"n": 0})  # type: ignore[arg-type]


# --- damaged files ------------------------------------------------------------------------


CFG = PSOConfig(n_particles=5, iterations=4, seed=1, record_positions=True)
BOX = [(-5.0, 5.0), (-5.0, 5.0)]


def sphere_checkpoint(tmp_path: Path) -> Path:
    path = tmp_path / "run.npz"
    minimize(sphere, BOX, CFG, checkpoint=path)
    return path


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def overwrite(path: Path) -> None:
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    data[middle : middle + 64] = b"\xff" * 64
    path.write_bytes(bytes(data))


def single_array(path: Path) -> None:
    with path.open("wb") as fh:
        np.save(fh, np.zeros(3))


def edited(edit: Callable[[dict, dict], None]) -> Callable[[Path], None]:
    return lambda path: rewrite(path, edit)


def put(name: str, index: tuple, value: float) -> Callable[[dict, dict], None]:
    def edit(arrays: dict, meta: dict) -> None:
        arrays[name][index] = value

    return edit


def set_meta(key: str, value: Any) -> Callable[[dict, dict], None]:
    def edit(arrays: dict, meta: dict) -> None:
        meta[key] = value

    return edit


DAMAGES: dict[str, tuple[Callable[[Path], None], str]] = {
    "empty": (lambda p: p.write_bytes(b""), "is empty"),
    "truncated": (truncate, "is damaged or not an NPZ archive (BadZipFile"),
    "overwritten bytes": (overwrite, "is damaged or not an NPZ archive"),
    "a text file": (lambda p: p.write_text("positions = 1, 2\n"), "damaged or not an NPZ"),
    "a .npy file": (single_array, "holds a single array, not a checkpoint"),
    "no metadata": (lambda p: np.savez(p, **read(p)[0]), "it has no metadata ('meta')"),
    "no format": (edited(lambda a, m: m.clear()), "records no format"),
    "metadata not JSON": (
        lambda p: np.savez(p, **read(p)[0], meta=np.array("{not json")),
        "its metadata is not JSON",
    ),
    "wrong format version": (
        edited(set_meta("format", "pdpso.pso.checkpoint/1")),
        "was written in format 'pdpso.pso.checkpoint/1', by another pdpso; this one reads "
        "'pdpso.checkpoint/3'",
    ),
    "the format before the user state": (
        edited(set_meta("format", "pdpso.checkpoint/2")),
        "was written in format 'pdpso.checkpoint/2', by another pdpso",
    ),
    "position outside the bounds": (
        edited(put("positions", (2, 1), 7.5)),
        "is damaged: positions[2, 1] = 7.5 lies outside bounds[1] = [-5.0, 5.0]",
    ),
    "personal best outside the bounds": (
        edited(put("pbest_positions", (0, 0), -6.0)),
        "pbest_positions[0, 0] = -6.0 lies outside bounds[0]",
    ),
    "NaN velocity": (edited(put("velocities", (1, 0), np.nan)), "velocities holds NaN or inf"),
    "NaN cost": (edited(put("pbest_costs", (3,), np.nan)), "pbest_costs holds NaN or -inf"),
    "NaN history": (edited(put("history_mean", (0,), np.nan)), "history_mean holds NaN"),
    "edited best cost": (
        edited(put("pbest_costs", (0,), 1e-30)),
        "its history does not end at the best of its personal bests",
    ),
    "missing array": (edited(lambda a, m: a.pop("velocities")), "no 'velocities' array"),
    "wrong shape": (
        edited(lambda a, m: a.update(velocities=a["velocities"][:3])),
        "velocities is float64 (3, 2), expected float64 (5, 2)",
    ),
    "iteration count": (edited(set_meta("n_iterations", "4")), "n_iterations is '4'"),
    "generator state": (
        edited(lambda a, m: m["rng_state"].update(bit_generator="SeedSequence")),
        "its random generator state is not valid",
    ),
    "problem without its fingerprint": (
        edited(set_meta("problem", {"name": "sphere"})),
        "its problem does not match its fingerprint",
    ),
}


@pytest.mark.parametrize("damage", DAMAGES, ids=list(DAMAGES))
def test_damaged_checkpoint_is_a_one_line_error(damage: str, tmp_path: Path) -> None:
    path = sphere_checkpoint(tmp_path)
    spoil, expected = DAMAGES[damage]
    spoil(path)
    calls: list[int] = []

    def counted(x: np.ndarray) -> np.ndarray:
        calls.append(1)
        return sphere(x)

    with pytest.raises(ConfigError) as err:
        minimize(counted, BOX, CFG, resume=path)
    assert_one_line_naming(err, path, expected)
    assert not calls


def test_missing_file_and_folder(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as err:
        minimize(sphere, BOX, CFG, resume=tmp_path / "missing.npz")
    assert_one_line_naming(err, tmp_path / "missing.npz", "does not exist")
    with pytest.raises(ConfigError) as err:
        minimize(sphere, BOX, CFG, resume=tmp_path)
    assert_one_line_naming(err, tmp_path, "is a folder, not a checkpoint file")


def test_checkpoint_path_that_is_a_folder_is_refused_before_any_work(exp, tmp_path, no_simulation):
    with pytest.raises(ConfigError) as err:
        minimize(sphere, BOX, CFG, checkpoint=tmp_path)
    assert err.value.name == "checkpoint" and str(tmp_path) in str(err.value)
    with pytest.raises(ConfigError, match=r"^checkpoint: .*not a folder"):
        tune(exp, BOUNDS, pso=PSO, checkpoint=tmp_path)


def test_resume_from_a_missing_file_through_tune(exp, tmp_path, no_simulation) -> None:
    with pytest.raises(ConfigError) as err:
        tune(exp, BOUNDS, pso=PSO, resume=tmp_path / "nope.npz")
    assert_one_line_naming(err, tmp_path / "nope.npz", "does not exist")


def test_random_damage_is_refused_or_harmless(tmp_path: Path) -> None:
    """Overwriting random bytes: a CheckpointError, or (bytes the archive never reads) the
    same resumed run; never another exception."""
    path = sphere_checkpoint(tmp_path)
    good = path.read_bytes()
    expected = minimize(sphere, BOX, CFG, resume=path)
    rng = random.Random(7)
    refused = 0
    for _ in range(150):
        data = bytearray(good)
        at = rng.randrange(len(data))
        for k in range(rng.choice([1, 4, 16])):
            if at + k < len(data):
                data[at + k] = rng.randrange(256)
        path.write_bytes(bytes(data))
        try:
            got = minimize(sphere, BOX, CFG, resume=path)
        except CheckpointError as e:
            assert "\n" not in str(e) and str(path) in str(e)
            refused += 1
        else:
            np.testing.assert_array_equal(got.history.best, expected.history.best)
            np.testing.assert_array_equal(got.positions, expected.positions)
    assert refused > 100


# --- Ctrl-C -------------------------------------------------------------------------------


def stop_at(iteration: int) -> Callable[[pdpso.optimizers.IterationInfo], None]:
    def callback(info: pdpso.optimizers.IterationInfo) -> None:
        if info.iteration == iteration:
            raise KeyboardInterrupt

    return callback


def test_ctrl_c_carries_the_best_gains_so_far(exp) -> None:
    cfg = replace(PSO, iterations=6)
    seen: dict[int, tuple[np.ndarray, float]] = {}

    def record(info: pdpso.optimizers.IterationInfo) -> None:
        seen[info.iteration] = (info.best_position.copy(), info.best_cost)

    tune(exp, BOUNDS, pso=cfg, callback=record)
    with pytest.raises(TuningInterrupted) as err:
        tune(exp, BOUNDS, pso=cfg, callback=stop_at(3))
    position, cost = seen[3]
    layout = GainLayout(("kp", "kd"), 2, per_joint=False)
    expected = {k: v[0].tolist() for k, v in layout.split(position[None, :]).items()}
    assert err.value.gains == expected
    kp, kd = position
    assert err.value.gains == {"kp": [kp, kp], "kd": [kd, kd], "ki": [0.0, 0.0]}
    assert err.value.cost == cost and np.isfinite(cost)
    assert err.value.n_iterations == 4  # iterations 0 … 3
    assert err.value.checkpoint is None
    assert isinstance(err.value, KeyboardInterrupt)
    assert isinstance(err.value.__cause__, SearchInterrupted)


def test_ctrl_c_per_joint_gains(exp) -> None:
    bounds = {**BOUNDS, "ki": (0.0, 5.0)}
    with pytest.raises(TuningInterrupted) as err:
        tune(exp, bounds, sharing="per_joint", terms="pid", pso=PSO, callback=stop_at(0))
    gains = err.value.gains
    assert set(gains) == {"kp", "kd", "ki"} and all(len(v) == 2 for v in gains.values())
    assert 1.0 <= gains["kp"][1] <= 1000.0 and 0.0 <= gains["ki"][0] <= 5.0


def test_ctrl_c_before_the_first_iteration(exp, tmp_path, monkeypatch) -> None:
    def interrupted(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(robust_module, "simulate", interrupted)  # the search's batches
    path = tmp_path / "swarm.npz"
    with pytest.raises(TuningInterrupted) as err:
        tune(exp, BOUNDS, pso=PSO, checkpoint=path)
    assert err.value.gains is None and err.value.cost == np.inf
    assert err.value.n_iterations == 0 and err.value.checkpoint is None
    assert not path.exists()


def test_ctrl_c_during_the_final_simulation_keeps_the_search(exp, tmp_path, monkeypatch):
    straight = tune(exp, BOUNDS, pso=PSO)
    real = tune_module.simulate

    def fragile(*args: Any, **kwargs: Any) -> Any:
        if kwargs.get("record", True):  # only the final run records its trajectory
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(tune_module, "simulate", fragile)
    path = tmp_path / "swarm.npz"
    with pytest.raises(TuningInterrupted) as err:
        tune(exp, BOUNDS, pso=PSO, checkpoint=path)
    assert err.value.gains == {k: v.tolist() for k, v in straight.gains.items()}
    assert err.value.cost == straight.cost
    assert err.value.n_iterations == PSO.iterations and err.value.checkpoint == path


def test_minimize_hands_over_the_partial_result(tmp_path: Path) -> None:
    full = minimize(sphere, BOX, CFG)
    path = tmp_path / "run.npz"
    with pytest.raises(SearchInterrupted) as err:
        minimize(sphere, BOX, CFG, checkpoint=path, callback=stop_at(1))
    part = err.value.result
    assert part is not None and part.stop_reason == "interrupted" and part.n_iterations == 2
    np.testing.assert_array_equal(part.history.best, full.history.best[:2])
    np.testing.assert_array_equal(part.positions, full.positions[:2])
    assert err.value.checkpoint == path and path.exists()


def test_second_ctrl_c_during_the_exit_write_still_hands_over(tmp_path, monkeypatch) -> None:
    def interrupted_write(*args: Any, **kwargs: Any) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(
        importlib.import_module("pdpso.optimizers.checkpoint"), "atomic_write", interrupted_write
    )
    with pytest.raises(SearchInterrupted) as err:
        minimize(sphere, BOX, CFG, checkpoint=tmp_path / "run.npz", checkpoint_every=1)
    # The periodic write after iteration 0 was interrupted, then the exit write too.
    assert err.value.result is not None and err.value.result.n_iterations == 1
    assert err.value.checkpoint is None
