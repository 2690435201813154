"""Tests of the robot-agnostic particle swarm optimiser ``pdpso.pso``."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pdpso.exceptions import ConfigError
from pdpso.optimizers import IterationInfo, PSOConfig, SearchResult, minimize

SHIFT = np.array([1.3, -2.1, 0.7, 2.2, -0.6, 3.1, -3.4, 0.4, -1.7, 2.6])


def sphere(x: np.ndarray) -> np.ndarray:
    return ((x - SHIFT[: x.shape[1]]) ** 2).sum(axis=1)


def rosenbrock(x: np.ndarray) -> np.ndarray:
    y = x - SHIFT[: x.shape[1]] + 1.0
    return (100.0 * (y[:, 1:] - y[:, :-1] ** 2) ** 2 + (1.0 - y[:, :-1]) ** 2).sum(axis=1)


def rastrigin(x: np.ndarray) -> np.ndarray:
    y = x - SHIFT[: x.shape[1]]
    return 10.0 * x.shape[1] + (y**2 - 10.0 * np.cos(2.0 * np.pi * y)).sum(axis=1)


def ackley(x: np.ndarray) -> np.ndarray:
    y = x - SHIFT[: x.shape[1]]
    return (
        -20.0 * np.exp(-0.2 * np.sqrt((y**2).mean(axis=1)))
        - np.exp(np.cos(2.0 * np.pi * y).mean(axis=1))
        + 20.0
        + np.e
    )


def box(d: int, lo: float = -5.0, hi: float = 5.0) -> list[tuple[float, float]]:
    return [(lo, hi)] * d


def assert_same_run(a: SearchResult, b: SearchResult) -> None:
    assert np.array_equal(a.position, b.position)
    assert a.cost == b.cost
    assert a.n_iterations == b.n_iterations
    assert a.n_evaluations == b.n_evaluations
    assert a.stop_reason == b.stop_reason
    for name in ("best", "mean", "median", "diversity"):
        assert np.array_equal(getattr(a.history, name), getattr(b.history, name)), name
    if a.positions is not None or b.positions is not None:
        assert np.array_equal(a.positions, b.positions)
        assert np.array_equal(a.costs, b.costs)


# --- known optima ----------------------------------------------------------------------------


def test_sphere_10d_reaches_shifted_optimum() -> None:
    result = minimize(sphere, box(10), PSOConfig(seed=0))
    assert result.cost < 1e-6
    assert np.max(np.abs(result.position - SHIFT)) < 1e-3
    assert result.stop_reason == "iterations"
    assert result.n_iterations == 300
    assert result.n_evaluations == 300 * 50


@pytest.mark.parametrize(
    ("d", "iterations", "tol"),
    [(2, 300, 1e-4), (3, 2000, 1e-3)],
)
def test_rosenbrock_reaches_shifted_optimum(d: int, iterations: int, tol: float) -> None:
    result = minimize(rosenbrock, box(d), PSOConfig(iterations=iterations, seed=1))
    assert np.max(np.abs(result.position - SHIFT[:d])) < tol


@pytest.mark.parametrize("d", [2, 3])
def test_rastrigin_finds_global_minimum(d: int) -> None:
    result = minimize(rastrigin, box(d), PSOConfig(seed=2))
    assert np.max(np.abs(result.position - SHIFT[:d])) < 1e-3
    assert result.cost < 1e-6


@pytest.mark.parametrize("d", [2, 5])
def test_ackley_finds_global_minimum(d: int) -> None:
    result = minimize(ackley, box(d), PSOConfig(seed=3))
    assert np.max(np.abs(result.position - SHIFT[:d])) < 1e-3
    assert result.cost < 1e-6


def test_history_is_consistent() -> None:
    result = minimize(sphere, box(3), PSOConfig(n_particles=10, iterations=40, seed=4))
    h = result.history
    assert len(h) == 40
    assert np.all(np.diff(h.best) <= 0)
    assert h.best[-1] == result.cost
    assert np.all(h.best <= h.median) and np.all(h.best <= h.mean)
    # Personal bests never get worse, so neither do their mean and median.
    assert np.all(np.diff(h.mean) <= 0) and np.all(np.diff(h.median) <= 0)
    # Diversity of a uniform swarm is ~1/sqrt(12) ≈ 0.29 and shrinks as the swarm converges.
    assert 0.15 < h.diversity[0] < 0.45
    assert h.diversity[-1] < h.diversity[0] / 5
    summary = json.loads(json.dumps(result.to_dict(), allow_nan=False))
    assert summary["n_iterations"] == 40 and len(summary["history"]["best"]) == 40


# --- determinism ---------------------------------------------------------------------------


def test_same_seed_same_result_different_seed_different() -> None:
    cfg = PSOConfig(n_particles=12, iterations=30, seed=7, record_positions=True)
    a = minimize(rastrigin, box(3), cfg)
    b = minimize(rastrigin, box(3), cfg)
    c = minimize(rastrigin, box(3), PSOConfig(n_particles=12, iterations=30, seed=8))
    assert_same_run(a, b)
    assert not np.array_equal(a.position, c.position)
    assert not np.array_equal(a.history.best, c.history.best)


def test_rng_argument_overrides_seed_and_global_rng_is_untouched() -> None:
    cfg = PSOConfig(n_particles=8, iterations=10, seed=0)
    before = np.random.get_state()[1].copy()  # noqa: NPY002 — checking the global RNG
    a = minimize(sphere, box(2), cfg, rng=np.random.default_rng(99))
    b = minimize(sphere, box(2), PSOConfig(n_particles=8, iterations=10, seed=99))
    c = minimize(sphere, box(2), cfg)
    assert_same_run(a, b)
    assert not np.array_equal(a.position, c.position)
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


# --- bounds, boundary handling, non-finite costs --------------------------------------------


def test_positions_never_leave_bounds_over_random_configs() -> None:
    meta = np.random.default_rng(2024)
    for trial in range(60):
        d = int(meta.integers(1, 6))
        lo = meta.uniform(-10.0, 10.0, d)
        hi = lo + meta.uniform(1e-3, 20.0, d)
        # An optimum outside the box and strong pulls drive particles into the walls.
        target = np.where(meta.random(d) < 0.5, lo - 5.0, hi + 5.0)
        cfg = PSOConfig(
            n_particles=int(meta.integers(2, 12)),
            iterations=int(meta.integers(2, 25)),
            c1=float(meta.uniform(0.0, 4.0)),
            c2=float(meta.uniform(0.0, 4.0)),
            inertia=(float(meta.uniform(0.0, 1.5)), float(meta.uniform(0.0, 1.5))),
            velocity_clamp=None if meta.random() < 0.4 else float(meta.uniform(0.05, 3.0)),
            topology=("global", "ring")[trial % 2],
            boundary=("reflect", "clip", "random")[trial % 3],
            init=("uniform", "lhs")[(trial // 3) % 2],
            seed=trial,
            record_positions=True,
        )

        def f(x: np.ndarray, target: np.ndarray = target) -> np.ndarray:
            return ((x - target) ** 2).sum(axis=1)

        result = minimize(f, np.stack([lo, hi], axis=1), cfg)
        assert result.positions is not None
        assert result.positions.shape == (result.n_iterations, cfg.n_particles, d)
        assert np.all(result.positions >= lo) and np.all(result.positions <= hi), cfg
        assert np.all(result.position >= lo) and np.all(result.position <= hi)


def test_velocity_clamp_limits_steps() -> None:
    bounds = np.array([[-1.0, 1.0], [0.0, 10.0]])
    cfg = PSOConfig(
        n_particles=10,
        iterations=30,
        velocity_clamp=0.1,
        boundary="clip",
        c1=3.0,
        c2=3.0,
        seed=1,
        record_positions=True,
    )
    result = minimize(lambda x: ((x - [0.9, 1.0]) ** 2).sum(axis=1), bounds, cfg)
    steps = np.abs(np.diff(result.positions, axis=0))
    limit = 0.1 * (bounds[:, 1] - bounds[:, 0])
    assert np.all(steps <= limit * (1 + 1e-12))
    assert np.max(steps / limit) > 0.99  # the clamp is actually reached
    unrecorded = minimize(lambda x: x.sum(axis=1), bounds, replace(cfg, record_positions=False))
    assert unrecorded.positions is None and unrecorded.costs is None


def free_flight(boundary: str) -> SearchResult:
    """Ten particles without attraction (w = 1) in the unit square for 80 iterations."""
    cfg = PSOConfig(
        n_particles=10,
        iterations=80,
        c1=0.0,
        c2=0.0,
        inertia=1.0,
        velocity_clamp=0.1,
        seed=0,
        boundary=boundary,
        record_positions=True,
    )
    return minimize(lambda x: np.zeros(len(x)), box(2, 0.0, 1.0), cfg)


def test_reflect_flips_velocity() -> None:
    # Free flight (no attraction, w = 1): after a bounce a particle crosses the box before the
    # next one. Without the flip it would bounce every step, so direction would alternate.
    result = free_flight("reflect")
    turns = np.diff(np.sign(np.diff(result.positions, axis=0)), axis=0) != 0
    assert turns.sum() > 10
    assert not np.any(turns[1:] & turns[:-1])


def test_mirror_keeps_velocity() -> None:
    # The same free flight with the default wall rule: a particle that left the box is mirrored
    # back but keeps flying outwards, so once at a wall it bounces on every step.
    assert PSOConfig().boundary == "mirror"
    result = free_flight("mirror")
    turns = np.diff(np.sign(np.diff(result.positions, axis=0)), axis=0) != 0
    assert np.any(turns[1:] & turns[:-1])
    assert np.all((result.positions >= 0) & (result.positions <= 1))
    # Its speed never changes: every step is as long as the first (a mirrored step is folded).
    first = np.abs(result.positions[1] - result.positions[0])
    inside = (result.positions[1:] > 0.1) & (result.positions[1:] < 0.9)
    steps = np.abs(np.diff(result.positions, axis=0))
    assert np.allclose(np.where(inside, steps, first), first)


def test_clip_stops_particles_on_the_wall() -> None:
    cfg = PSOConfig(
        n_particles=10,
        iterations=80,
        c1=0.0,
        c2=0.0,
        inertia=1.0,
        boundary="clip",
        seed=0,
        record_positions=True,
    )
    x = minimize(lambda x: np.zeros(len(x)), box(2, 0.0, 1.0), cfg).positions
    on_wall = (x == 0.0) | (x == 1.0)
    assert on_wall[-1].sum() > 10
    first = np.argmax(on_wall, axis=0)
    for i, j in zip(*np.nonzero(on_wall[-1]), strict=True):
        assert np.all(x[first[i, j] :, i, j] == x[-1, i, j])


def test_non_finite_costs_never_become_best() -> None:
    def f(x: np.ndarray) -> np.ndarray:
        # Unbounded below on x0 < 0 — but there the objective reports nan, -inf or inf.
        cost = (x[:, 0] - 1.0) ** 2 + x[:, 1] ** 2
        cost = np.where(x[:, 0] < 0.0, -1e300, cost)
        cost = np.where(x[:, 0] < -1.0, np.nan, cost)
        cost = np.where(x[:, 0] < -2.0, -np.inf, cost)
        cost = np.where(x[:, 0] < -3.0, np.inf, cost)
        return np.where(cost == -1e300, np.nan, cost)

    result = minimize(f, box(2), PSOConfig(n_particles=20, iterations=60, seed=5))
    assert result.is_finite()
    assert result.position[0] >= 0.0
    assert np.all(np.isfinite(result.history.best))
    assert abs(result.position[0] - 1.0) < 1e-3


def test_all_non_finite_gives_infinite_cost() -> None:
    result = minimize(
        lambda x: np.full(len(x), np.nan), box(2), PSOConfig(n_particles=5, iterations=5, seed=0)
    )
    assert result.cost == np.inf
    assert not result.is_finite()
    assert np.all(result.history.best == np.inf)
    assert json.loads(json.dumps(result.to_dict(), allow_nan=False))["cost"] is None


# --- stopping --------------------------------------------------------------------------------


def test_stall_stops_when_best_never_improves() -> None:
    cfg = PSOConfig(n_particles=6, iterations=100, stall_iterations=5, seed=0)
    result = minimize(lambda x: np.zeros(len(x)), box(2), cfg)
    assert result.stop_reason == "stall"
    assert result.n_iterations == 6  # the initial swarm, then 5 without improvement


def test_stall_ftol_makes_small_improvements_count_as_none() -> None:
    loose = PSOConfig(n_particles=10, iterations=200, stall_iterations=10, ftol=1e6, seed=0)
    strict = PSOConfig(n_particles=10, iterations=200, stall_iterations=10, ftol=0.0, seed=0)
    assert minimize(sphere, box(3), loose).n_iterations == 11
    result = minimize(sphere, box(3), strict)
    assert result.n_iterations > 11


def test_max_evaluations_is_never_exceeded() -> None:
    calls: list[int] = []

    def f(x: np.ndarray) -> np.ndarray:
        calls.append(len(x))
        return sphere(x)

    cfg = PSOConfig(n_particles=10, iterations=100, max_evaluations=95, seed=0)
    result = minimize(f, box(2), cfg)
    assert result.stop_reason == "max_evaluations"
    assert sum(calls) == result.n_evaluations == 90
    assert result.n_iterations == 9


def test_time_limit() -> None:
    def slow(x: np.ndarray) -> np.ndarray:
        time.sleep(0.01)
        return sphere(x)

    cfg = PSOConfig(n_particles=4, iterations=100_000, time_limit=0.15, seed=0)
    result = minimize(slow, box(2), cfg)
    assert result.stop_reason == "time_limit"
    assert result.wall_time >= 0.15
    assert result.n_iterations < 100  # each takes >= 10 ms: stopped near the limit


def test_callback_sees_every_iteration_and_can_stop() -> None:
    seen: list[IterationInfo] = []

    def callback(info: IterationInfo) -> bool:
        seen.append(info)
        with pytest.raises(ValueError):
            info.best_position[0] = 0.0  # read-only
        return info.iteration == 7

    result = minimize(sphere, box(2), PSOConfig(n_particles=5, seed=0), callback=callback)
    assert result.stop_reason == "callback"
    assert result.n_iterations == 8
    assert [i.iteration for i in seen] == list(range(8))
    assert [i.n_evaluations for i in seen] == [5 * (k + 1) for k in range(8)]
    assert np.array_equal([i.best_cost for i in seen], result.history.best)
    assert np.array_equal(seen[-1].best_position, result.position)


def test_objective_gets_read_only_positions() -> None:
    def f(x: np.ndarray) -> np.ndarray:
        with pytest.raises(ValueError):
            x[0, 0] = 1.0
        return sphere(x)

    minimize(f, box(2), PSOConfig(n_particles=3, iterations=3, seed=0))


def test_progress_bar_shows_best(capsys: pytest.CaptureFixture[str]) -> None:
    minimize(sphere, box(2), PSOConfig(n_particles=5, iterations=20, seed=0), progress=True)
    assert "best=" in capsys.readouterr().err


# --- checkpoint / resume ------------------------------------------------------------------


CKPT_CFG = PSOConfig(n_particles=8, iterations=30, seed=11, record_positions=True)


class Interrupt:
    """Callback raising KeyboardInterrupt after iteration ``at``."""

    def __init__(self, at: int) -> None:
        self.at = at

    def __call__(self, info: IterationInfo) -> None:
        if info.iteration == self.at:
            raise KeyboardInterrupt


def test_resume_after_interrupt_is_bit_exact(tmp_path: Path) -> None:
    path = tmp_path / "run.npz"
    plain = minimize(rastrigin, box(3), CKPT_CFG)
    with pytest.raises(KeyboardInterrupt):
        minimize(rastrigin, box(3), CKPT_CFG, checkpoint=path, callback=Interrupt(13))
    assert path.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]  # no temp file left
    calls: list[int] = []

    def counted(x: np.ndarray) -> np.ndarray:
        calls.append(1)
        return rastrigin(x)

    resumed = minimize(counted, box(3), CKPT_CFG, resume=path, checkpoint=path)
    assert_same_run(plain, resumed)
    # The checkpoint holds iteration 13 (the 14th swarm evaluation), not the periodic one at 10.
    assert len(calls) == 30 - 14
    # The final checkpoint holds the finished run: resuming it again changes nothing.
    again = minimize(rastrigin, box(3), CKPT_CFG, resume=path)
    assert_same_run(plain, again)


def test_interrupt_inside_objective_resumes_bit_exact(tmp_path: Path) -> None:
    # The interrupted iteration has already drawn random numbers; the checkpoint must not see them.
    path = tmp_path / "run.npz"
    calls = {"n": 0}

    def fragile(x: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] == 18:
            raise KeyboardInterrupt
        return rastrigin(x)

    plain = minimize(rastrigin, box(3), CKPT_CFG)
    with pytest.raises(KeyboardInterrupt):
        minimize(fragile, box(3), CKPT_CFG, checkpoint=path, checkpoint_every=5)
    calls["n"] = 100  # past the interrupt
    resumed = minimize(fragile, box(3), CKPT_CFG, resume=path)
    assert_same_run(plain, resumed)
    assert calls["n"] == 100 + 30 - 17  # resumed after the 17 completed evaluations


def test_periodic_checkpoint_resumes_bit_exact(tmp_path: Path) -> None:
    path = tmp_path / "run.npz"
    cfg = PSOConfig(n_particles=8, iterations=30, seed=3, topology="ring", boundary="random")
    plain = minimize(sphere, box(4, -1.0, 1.0), cfg)
    # Stop (not interrupt) at iteration 20: the every-10 checkpoint and the final one both exist.
    stopped = minimize(
        sphere, box(4, -1.0, 1.0), cfg, checkpoint=path, callback=lambda i: i.iteration == 19
    )
    assert stopped.stop_reason == "callback" and stopped.n_iterations == 20
    resumed = minimize(sphere, box(4, -1.0, 1.0), cfg, resume=path)
    assert_same_run(plain, resumed)


def test_resume_with_more_iterations_continues(tmp_path: Path) -> None:
    path = tmp_path / "run.npz"
    short_cfg = PSOConfig(n_particles=8, iterations=20, inertia=0.7, seed=5)
    short = minimize(sphere, box(3), short_cfg, checkpoint=path)
    longer = minimize(sphere, box(3), replace(short_cfg, iterations=35), resume=path)
    straight = minimize(sphere, box(3), replace(short_cfg, iterations=35))
    assert longer.n_iterations == 35
    assert np.array_equal(longer.history.best[:20], short.history.best)
    # With a constant inertia, continuing equals running 35 iterations straight away.
    assert_same_run(longer, straight)


def test_resume_rejects_mismatched_config_and_bounds(tmp_path: Path) -> None:
    path = tmp_path / "run.npz"
    minimize(sphere, box(2), PSOConfig(n_particles=6, iterations=5, seed=0), checkpoint=path)
    with pytest.raises(ConfigError, match=r"config\.c1"):
        minimize(
            sphere, box(2), PSOConfig(n_particles=6, iterations=5, c1=2.0, seed=0), resume=path
        )
    with pytest.raises(ConfigError, match=r"config\.n_particles"):
        minimize(sphere, box(2), PSOConfig(n_particles=7, iterations=5, seed=0), resume=path)
    with pytest.raises(ConfigError, match="bounds"):
        minimize(sphere, box(2, -4.0), PSOConfig(n_particles=6, iterations=5, seed=0), resume=path)
    with pytest.raises(ConfigError, match="resume"):
        minimize(sphere, box(2), PSOConfig(n_particles=6), resume=tmp_path / "missing.npz")


# --- early-stopping objective ------------------------------------------------------------


@pytest.mark.parametrize("give_up_with", ["partial", "threshold", "inf"])
def test_thresholds_give_the_same_run_and_stop_early(give_up_with: str) -> None:
    d = 6
    early_stops = {"n": 0}

    def partial_sum(x: np.ndarray, threshold: np.ndarray | None = None) -> np.ndarray:
        total = np.zeros(len(x))
        active = np.ones(len(x), dtype=bool)
        for j in range(d):  # term by term, the same float order as the full sum
            total[active] += (x[active, j] - SHIFT[j]) ** 2
            if threshold is not None:
                stopping = active & (total >= threshold)
                if j < d - 1:
                    early_stops["n"] += int(stopping.sum())
                active &= ~stopping
        if threshold is not None and give_up_with != "partial":
            # Any value >= the threshold is allowed; the threshold itself is the tightest.
            gave_up = total >= threshold
            total[gave_up] = threshold[gave_up] if give_up_with == "threshold" else np.inf
        return total

    cfg = PSOConfig(n_particles=20, iterations=80, seed=9, stall_iterations=15, ftol=1e-9)
    plain = minimize(partial_sum, box(d), cfg)
    early = minimize(partial_sum, box(d), cfg, thresholds=True)
    assert_same_run(plain, early)
    assert early_stops["n"] > 100


def test_thresholds_receive_personal_best_costs() -> None:
    received: list[np.ndarray] = []

    def f(x: np.ndarray, threshold: np.ndarray) -> np.ndarray:
        received.append(threshold.copy())
        return sphere(x)

    result = minimize(
        f,
        box(2),
        PSOConfig(n_particles=4, iterations=5, seed=0, record_positions=True),
        thresholds=True,
    )
    assert np.all(received[0] == np.inf)
    assert result.costs is not None
    assert np.array_equal(received[1], result.costs[0])
    assert np.array_equal(received[2], np.minimum(result.costs[0], result.costs[1]))


# --- topology and initialisation -------------------------------------------------------------


def test_ring_topology_converges_and_differs_from_global() -> None:
    ring = PSOConfig(topology="ring", neighbors=1, seed=6)
    result = minimize(sphere, box(5), ring)
    assert result.cost < 1e-6
    global_ = minimize(sphere, box(5), PSOConfig(seed=6))
    assert not np.array_equal(result.history.best, global_.history.best)


@pytest.mark.parametrize("k", [1, 2, 3])
def test_ring_neighbourhood_matches_loop(k: int) -> None:
    from pdpso.optimizers.pso import Swarm

    costs = np.random.default_rng(k).permutation(11).astype(float)
    cfg = PSOConfig(n_particles=11, topology="ring", neighbors=k)
    swarm = Swarm(cfg, np.zeros(2), np.ones(2), np.random.default_rng(0))
    swarm.pbest_costs = costs
    expected = [
        min(((i + s) % 11 for s in range(-k, k + 1)), key=lambda j: costs[j]) for i in range(11)
    ]
    assert np.array_equal(swarm._neighbourhood_best(), expected)


def test_lhs_puts_one_particle_per_stratum() -> None:
    bounds = np.array([[-1.0, 3.0], [10.0, 11.0], [-5.0, -4.0]])
    cfg = PSOConfig(n_particles=16, iterations=1, init="lhs", seed=0, record_positions=True)
    result = minimize(lambda x: x.sum(axis=1), bounds, cfg)
    x0 = result.positions[0]
    strata = np.floor((x0 - bounds[:, 0]) / (bounds[:, 1] - bounds[:, 0]) * 16).astype(int)
    for j in range(3):
        assert sorted(strata[:, j]) == list(range(16))
    uniform = minimize(lambda x: x.sum(axis=1), bounds, replace(cfg, init="uniform"))
    u_strata = np.floor((uniform.positions[0] - bounds[:, 0]) / (bounds[:, 1] - bounds[:, 0]) * 16)
    assert any(len(set(u_strata[:, j])) < 16 for j in range(3))  # uniform is not a hypercube


def test_lhs_init_converges() -> None:
    assert minimize(sphere, box(4), PSOConfig(init="lhs", seed=0)).cost < 1e-6


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("bounds", "name"),
    [
        ([(0.0, 1.0), (2.0, 1.0)], "bounds[1]"),
        ([(1.0, 1.0)], "bounds[0]"),
        ([], "bounds"),
        ([(0.0, np.inf)], "bounds[0]"),
        ([(np.nan, 1.0)], "bounds[0]"),
        ([(-1e308, 1e308)], "bounds[0]"),
        ([0.0, 1.0], "bounds"),
        (np.zeros((2, 3)), "bounds"),
        ([(0.0, 1.0), (0.0,)], "bounds"),
    ],
)
def test_bad_bounds(bounds: object, name: str) -> None:
    with pytest.raises(ConfigError) as excinfo:
        minimize(sphere, bounds, PSOConfig(n_particles=3, iterations=2))
    assert excinfo.value.name == name
    assert str(excinfo.value).startswith(name + ":")


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_particles": 1}, "n_particles"),
        ({"n_particles": 2.5}, "n_particles"),
        ({"iterations": 0}, "iterations"),
        ({"c1": -0.1}, "c1"),
        ({"c2": np.nan}, "c2"),
        ({"inertia": -1.0}, "inertia"),
        ({"inertia": (0.9, -0.4)}, "inertia[1]"),
        ({"inertia": (0.9, 0.4, 0.1)}, "inertia"),
        ({"velocity_clamp": 0.0}, "velocity_clamp"),
        ({"topology": "star"}, "topology"),
        ({"neighbors": 0}, "neighbors"),
        ({"boundary": "wrap"}, "boundary"),
        ({"init": "sobol"}, "init"),
        ({"seed": -1}, "seed"),
        ({"seed": True}, "seed"),
        ({"stall_iterations": 0}, "stall_iterations"),
        ({"ftol": -1e-3}, "ftol"),
        ({"max_evaluations": 10}, "max_evaluations"),
        ({"time_limit": 0.0}, "time_limit"),
        ({"record_positions": "yes"}, "record_positions"),
    ],
)
def test_bad_config(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(ConfigError) as excinfo:
        PSOConfig(**kwargs)
    assert excinfo.value.name == name
    assert isinstance(excinfo.value, ValueError)


def test_config_normalises_and_schedules_inertia() -> None:
    cfg = PSOConfig(inertia=[0.9, 0.4], iterations=11)
    assert cfg.inertia == (0.9, 0.4)
    assert cfg.inertia_at(1) == 0.9
    assert cfg.inertia_at(10) == pytest.approx(0.4)
    assert cfg.inertia_at(5) == pytest.approx(0.9 - 0.5 * 4 / 9)
    assert PSOConfig(inertia=0.7).inertia_at(100) == 0.7


@pytest.mark.parametrize(
    "objective",
    [
        lambda x: np.zeros((len(x), 1)),
        lambda x: np.zeros(len(x) + 1),
        lambda x: 0.0,
        lambda x: ["a"] * len(x),
    ],
)
def test_objective_with_wrong_return_is_rejected(objective: object) -> None:
    with pytest.raises(ConfigError) as excinfo:
        minimize(objective, box(2), PSOConfig(n_particles=4, iterations=2))
    assert excinfo.value.name == "return value of f"


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError, match=r"^f:"):
        minimize("sphere", box(2))
    with pytest.raises(ConfigError, match=r"^config:"):
        minimize(sphere, box(2), {"n_particles": 5})
    with pytest.raises(ConfigError, match=r"^checkpoint_every:"):
        minimize(sphere, box(2), checkpoint_every=0)
    with pytest.raises(ConfigError, match=r"^rng:"):
        minimize(sphere, box(2), rng=42)
    with pytest.raises(ConfigError, match=r"^checkpoint:"):
        minimize(sphere, box(2), checkpoint="/nonexistent-folder/run.npz")
