"""The optimisers behind one interface: known optima, seeds, bounds, non-finite costs, exact
early stopping, checkpoints and resumes for every method; DE against scipy draw for draw, CMA-ES
against the ``cmaes`` package's own loop; the PSO variants."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from cmaes import CMA
from scipy.optimize import differential_evolution

import pdpso
from pdpso.exceptions import CheckpointError, ConfigError, SearchInterrupted
from pdpso.optimizers import CMAESConfig, DEConfig, PSOConfig, minimize

SHIFT2 = np.array([1.234, -2.345])
SHIFT4 = np.array([0.5, -0.7, 1.1, 0.3])
BOX2 = [(-5.12, 5.12)] * 2
BOX4 = [(-5.0, 5.0)] * 4


def rastrigin(x: np.ndarray) -> np.ndarray:
    z = x - SHIFT2
    return 10.0 * z.shape[1] + (z**2 - 10.0 * np.cos(2.0 * np.pi * z)).sum(axis=1)


def rosenbrock(x: np.ndarray) -> np.ndarray:
    z = x - SHIFT4 + 1.0  # the minimum 0 at x = SHIFT4
    return (100.0 * (z[:, 1:] - z[:, :-1] ** 2) ** 2 + (1.0 - z[:, :-1]) ** 2).sum(axis=1)


def sphere(x: np.ndarray) -> np.ndarray:
    return ((x - 0.3) ** 2).sum(axis=1)


CONFIGS = {
    "pso": PSOConfig(n_particles=40, iterations=200, seed=0),
    "pso-paper": PSOConfig.paper(n_particles=40, iterations=200, seed=0),
    "pso-constriction": PSOConfig.constriction(n_particles=40, iterations=200, seed=0),
    "cmaes": CMAESConfig(restarts=5, max_evaluations=8000, seed=0),
    "de": DEConfig(max_evaluations=8000, seed=0),
}
# Rosenbrock 4-D's valley is PSO's weak spot (the guide's table); the others reach it closely.
ROSENBROCK_TOLERANCE = {"pso": 0.5, "pso-paper": 0.5, "pso-constriction": 0.5, "cmaes": 1e-10}
ROSENBROCK_TOLERANCE["de"] = 1e-6


@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_known_optima(name: str, seed: int) -> None:
    cfg = dataclasses.replace(CONFIGS[name], seed=seed)
    found = minimize(rastrigin, BOX2, cfg)
    assert found.cost < 1e-8
    assert np.allclose(found.position, SHIFT2, atol=1e-4)
    valley = minimize(rosenbrock, BOX4, cfg)
    assert valley.cost < ROSENBROCK_TOLERANCE[name]
    if name in ("cmaes", "de"):
        assert np.allclose(valley.position, SHIFT4, atol=1e-3)
    assert valley.method == cfg.method


@pytest.mark.parametrize("name", CONFIGS)
def test_same_seed_same_run_and_bounds_respected(name: str) -> None:
    cfg = dataclasses.replace(CONFIGS[name], record_positions=name != "cmaes")
    cfg = dataclasses.replace(cfg, **({"max_evaluations": 1500} if name in ("cmaes", "de") else {}))
    if name.startswith("pso"):
        cfg = dataclasses.replace(cfg, iterations=30)
    box = np.array([(-1.0, 0.0), (0.2, 0.25), (-3.0, 3.0)])
    seen: list[np.ndarray] = []

    def watched(x: np.ndarray) -> np.ndarray:
        seen.append(np.array(x))
        return sphere(x)

    a = minimize(watched, box, cfg)
    b = minimize(sphere, box, cfg)
    assert np.array_equal(a.position, b.position) and a.cost == b.cost
    assert np.array_equal(a.history.best, b.history.best)
    other = minimize(sphere, box, dataclasses.replace(cfg, seed=cfg.seed + 1))
    assert not np.array_equal(other.history.best, a.history.best)
    every = np.concatenate(seen)
    assert np.all((every >= box[:, 0]) & (every <= box[:, 1]))
    assert np.all(np.diff(a.history.best) <= 0)
    # the optimum (0.3 on each axis) lies outside the box on two axes: found on the walls
    assert np.allclose(a.position, [0.0, 0.25, 0.3], atol=0.05)


@pytest.mark.parametrize("name", ["pso", "cmaes", "de"])
def test_non_finite_costs_are_never_chosen(name: str) -> None:
    def holes(x: np.ndarray) -> np.ndarray:
        cost = sphere(x)
        # the lower half of the box is a hole: nan, -inf or inf, never a best
        bad = x[:, 0] < 0.5
        kind = np.arange(len(x)) % 3
        cost[bad & (kind == 0)] = np.nan
        cost[bad & (kind == 1)] = -np.inf
        cost[bad & (kind == 2)] = np.inf
        return cost

    cfg = dataclasses.replace(CONFIGS[name], seed=3)
    cfg = dataclasses.replace(cfg, **({"iterations": 40} if name == "pso" else {}))
    cfg = dataclasses.replace(cfg, **({"max_evaluations": 2000} if name != "pso" else {}))
    found = minimize(holes, [(0.0, 1.0)] * 2, cfg)
    assert math.isfinite(found.cost)
    assert found.position[0] >= 0.5
    assert found.cost == pytest.approx(sphere(found.position[None])[0])
    assert np.all(np.isfinite(found.history.best))


def test_all_infinite_is_a_result() -> None:
    for cfg in (CONFIGS["cmaes"], CONFIGS["de"]):
        cfg = dataclasses.replace(cfg, max_evaluations=200)
        found = minimize(lambda x: np.full(len(x), np.inf), BOX2, cfg)
        assert found.cost == math.inf and not found.is_finite()
        assert found.n_evaluations <= 200


def test_de_matches_scipy_draw_for_draw() -> None:
    # scipy's differential_evolution, vectorised (one call per generation): the same seed must
    # give the same population and costs, bit for bit.
    generations = 25
    for strategy in ("best1bin", "rand1bin"):
        ours = DEConfig(population_size=20, strategy=strategy, iterations=generations + 1, seed=7)
        mine = minimize(rosenbrock, BOX4, ours)
        reference = differential_evolution(
            lambda xt: rosenbrock(xt.T),
            BOX4,
            strategy=strategy,
            popsize=5,  # 5 × 4 dimensions = 20 members
            maxiter=generations,
            tol=0.0,
            polish=False,
            init="latinhypercube",
            updating="deferred",
            vectorized=True,
            rng=np.random.default_rng(7),
        )
        assert mine.cost == reference.fun
        assert np.array_equal(mine.position, reference.x)
        assert mine.n_evaluations == 20 * (generations + 1)


def test_cmaes_matches_the_packages_own_loop() -> None:
    # The same means, seeds and costs through cmaes' documented ask/tell loop, in the unit cube.
    cfg = CMAESConfig(population_size=8, iterations=30, seed=4)
    found = minimize(sphere, [(0.0, 2.0)] * 3, cfg)
    rng = np.random.default_rng(4)
    mean = rng.random(3)
    seed = int(rng.integers(2**31 - 1))
    cma = CMA(mean=mean, sigma=0.3, bounds=np.array([[0.0, 1.0]] * 3), seed=seed, population_size=8)
    best = math.inf
    for _ in range(30):
        asked = [cma.ask() for _ in range(8)]
        costs = [float(sphere(2.0 * u[None])[0]) for u in asked]
        best = min(best, *costs)
        cma.tell(list(zip(asked, costs, strict=True)))
    assert found.cost == pytest.approx(best, rel=1e-12, abs=1e-300)


def test_ipop_restarts_grow_the_population() -> None:
    sizes: list[int] = []

    def counted(x: np.ndarray) -> np.ndarray:
        sizes.append(len(x))
        return rastrigin(x)

    found = minimize(counted, BOX2, CMAESConfig(restarts=4, max_evaluations=6000, seed=1))
    grown = sorted(set(sizes))
    assert grown[0] == 6 and len(grown) >= 3  # 4 + ⌊3 ln 2⌋, then doubled at each restart
    assert all(b == 2 * a for a, b in itertools.pairwise(grown))
    assert found.n_evaluations == sum(sizes) <= 6000
    plain = minimize(rastrigin, BOX2, CMAESConfig(restarts=0, max_evaluations=6000, seed=1))
    assert plain.stop_reason == "converged" and plain.n_evaluations < 6000


@pytest.mark.parametrize("name", ["pso", "de"])
def test_early_stopping_is_exact(name: str) -> None:
    # An objective that returns a worthless value (the threshold itself, or inf) for every
    # candidate whose true cost is not below its threshold: the run must not change.
    cfg = dataclasses.replace(CONFIGS[name], seed=5, record_positions=False)
    cfg = dataclasses.replace(cfg, **({"iterations": 40} if name == "pso" else {}))
    cfg = dataclasses.replace(cfg, **({"max_evaluations": 2000} if name == "de" else {}))
    stopped = {"n": 0}

    def lazy(x: np.ndarray, limits: np.ndarray) -> np.ndarray:
        cost = rastrigin(x)
        loses = cost >= limits
        stopped["n"] += int(loses.sum())
        return np.where(loses, np.where(np.isfinite(limits), limits, np.inf), cost)

    full = minimize(rastrigin, BOX2, cfg)
    lazy_run = minimize(lazy, BOX2, cfg, thresholds=True)
    assert stopped["n"] > 100
    assert np.array_equal(full.position, lazy_run.position) and full.cost == lazy_run.cost
    assert np.array_equal(full.history.best, lazy_run.history.best)
    assert np.array_equal(full.history.mean, lazy_run.history.mean)


def test_cmaes_asks_for_every_cost() -> None:
    limits_seen: list[np.ndarray] = []

    def f(x: np.ndarray, limits: np.ndarray) -> np.ndarray:
        limits_seen.append(limits)
        return sphere(x)

    minimize(f, BOX2, CMAESConfig(iterations=5, seed=0), thresholds=True)
    assert all(np.all(np.isinf(lim)) for lim in limits_seen)


RESUMABLE = {
    "pso": PSOConfig(n_particles=12, iterations=30, seed=9),
    "pso-constriction": PSOConfig.constriction(n_particles=12, iterations=30, seed=9),
    "cmaes": CMAESConfig(restarts=3, iterations=60, seed=9),
    "de": DEConfig(population_size=12, iterations=30, seed=9),
}


@pytest.mark.parametrize("name", RESUMABLE)
def test_interrupt_and_resume_are_bit_exact(name: str, tmp_path) -> None:
    cfg = RESUMABLE[name]
    plain = minimize(rastrigin, BOX2, cfg)
    path = tmp_path / "run.npz"
    calls = {"n": 0}

    def fragile(x: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] == 17:  # inside an iteration, after the optimiser's draws
            raise KeyboardInterrupt
        return rastrigin(x)

    with pytest.raises(SearchInterrupted) as stop:
        minimize(fragile, BOX2, cfg, checkpoint=path, checkpoint_every=4)
    assert stop.value.result.n_iterations == 16 and stop.value.checkpoint == path
    resumed = minimize(rastrigin, BOX2, cfg, resume=path, checkpoint=path)
    assert np.array_equal(plain.position, resumed.position) and plain.cost == resumed.cost
    assert resumed.n_evaluations == plain.n_evaluations
    for series in ("best", "mean", "median", "diversity"):
        assert np.array_equal(getattr(plain.history, series), getattr(resumed.history, series))
    # a finished run continues under a larger budget, exactly as one longer run
    longer = dataclasses.replace(cfg, iterations=cfg.iterations + 10)
    continued = minimize(rastrigin, BOX2, longer, resume=path)
    assert continued.n_iterations == cfg.iterations + 10
    if name != "pso":  # PSO's inertia schedule is stretched over the new length
        assert continued.cost == minimize(rastrigin, BOX2, longer).cost


def test_resume_refuses_another_method_or_settings(tmp_path) -> None:
    path = tmp_path / "run.npz"
    minimize(rastrigin, BOX2, RESUMABLE["de"], checkpoint=path)
    with pytest.raises(CheckpointError, match="another method: method is 'de' there, 'cmaes'"):
        minimize(rastrigin, BOX2, RESUMABLE["cmaes"], resume=path)
    with pytest.raises(CheckpointError, match=r"config\.recombination"):
        minimize(rastrigin, BOX2, dataclasses.replace(RESUMABLE["de"], recombination=0.9),
                 resume=path)  # fmt: skip
    minimize(rastrigin, BOX2, RESUMABLE["cmaes"], checkpoint=path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["cma._mean"] = np.full_like(arrays["cma._mean"], np.nan)
    damaged = tmp_path / "damaged.npz"
    np.savez(damaged, **arrays)
    # a NaN mean is carried into the run unless checked; check it is refused or harmless
    try:
        minimize(rastrigin, BOX2, RESUMABLE["cmaes"], resume=damaged)
    except CheckpointError as e:
        assert "damaged.npz" in str(e)
    else:  # pragma: no cover - must not happen
        pytest.fail("a NaN CMA-ES mean was resumed")


def test_method_names_and_defaults() -> None:
    assert minimize(sphere, BOX2, method="de", progress=False).method == "de"
    default = minimize(sphere, BOX2)
    assert default.method == "cmaes" and default.cost < 1e-12
    with pytest.raises(ConfigError, match="method"):
        minimize(sphere, BOX2, method="nelder-mead")
    with pytest.raises(ConfigError, match="method"):
        minimize(sphere, BOX2, PSOConfig(), method="cmaes")
    with pytest.raises(ConfigError, match="config"):
        minimize(sphere, BOX2, {"n_particles": 5})


def test_settings_are_validated_and_named() -> None:
    with pytest.raises(ConfigError, match="c1 \\+ c2"):
        PSOConfig(variant="constriction")  # 1.5 + 0.75 < 4
    with pytest.raises(ConfigError, match="boundary"):
        PSOConfig(boundary="bounce")
    with pytest.raises(ConfigError, match="sigma"):
        CMAESConfig(sigma=0.0)
    with pytest.raises(ConfigError, match="record_positions"):
        CMAESConfig(restarts=2, record_positions=True)
    with pytest.raises(ConfigError, match="popsize_factor"):
        CMAESConfig(popsize_factor=0.5)
    with pytest.raises(ConfigError, match="population_size"):
        DEConfig(population_size=4)
    with pytest.raises(ConfigError, match="mutation"):
        DEConfig(mutation=(0.5, 2.5))
    with pytest.raises(ConfigError, match="recombination"):
        DEConfig(recombination=1.5)
    with pytest.raises(ConfigError, match="iterations"):
        DEConfig(max_evaluations=None)
    with pytest.raises(pdpso.exceptions.UnknownOptionError):
        CMAESConfig(popsize=10)


def test_pso_variants() -> None:
    paper = PSOConfig.paper()
    assert (paper.boundary, paper.c1, paper.c2, paper.inertia) == ("reflect", 1.5, 0.75, (0.9, 0.4))
    assert PSOConfig.paper(seed=3).seed == 3
    constricted = PSOConfig.constriction()
    assert constricted.chi == pytest.approx(0.72984, abs=1e-5)
    assert PSOConfig().chi == 1.0
    # the constricted update: v ← χ (v + c1 r1 (p − x) + c2 r2 (g − x)), checked on one step
    cfg = PSOConfig.constriction(n_particles=4, iterations=2, seed=0, record_positions=True)
    run = minimize(sphere, [(-10.0, 10.0)] * 2, cfg)
    rng = np.random.default_rng(0)
    x0 = -10.0 + 20.0 * rng.random((4, 2))
    v0 = rng.uniform(-2.0, 2.0, size=(4, 2))  # unclamped: 0.1 of the range
    r1, r2 = rng.random((4, 2)), rng.random((4, 2))
    g = x0[np.argmin(sphere(x0))]
    v1 = constricted.chi * (v0 + 2.05 * r2 * 0 + 2.05 * r2 * (g - x0))
    del r1  # pbest = x0 after the first iteration: the cognitive term is zero
    assert np.allclose(run.positions[1], np.clip(x0 + v1, -10.0, 10.0))
