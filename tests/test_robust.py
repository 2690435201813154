"""Robust tuning: aggregates over scenarios, exact early stopping, executors that never change
the numbers, and robust gains that hold up on scenarios they were not tuned on."""

from __future__ import annotations

import numpy as np
import pytest

import pdpso
from pdpso import Cost, RunOptions, SearchSpace
from pdpso.exceptions import CheckpointError, ConfigError
from pdpso.paper import TUNING_BOUNDS, tuning_experiment
from pdpso.paper.cases import ROBUST_SCENARIOS
from pdpso.tuning.batch import Batch, chunked, evaluate
from pdpso.tuning.cost import AGGREGATES, Aggregate
from pdpso.tuning.executors import LocalExecutor, ProcessExecutor, get_executor
from pdpso.tuning.scenarios import Scenarios

SMALL = pdpso.PSOConfig(n_particles=6, iterations=4, seed=3)
SPACE = SearchSpace(bounds=TUNING_BOUNDS)
WORST = Cost(aggregate="worst")


@pytest.fixture(scope="module")
def exp():
    return tuning_experiment().replace(t_final=2.0)


@pytest.fixture(scope="module")
def scenarios(exp):
    return Scenarios(exp, n=4, **ROBUST_SCENARIOS, seed=1)


@pytest.fixture(scope="module")
def local(exp, scenarios):
    return pdpso.tune(exp, SPACE, WORST, SMALL, scenarios=scenarios)


# ------------------------------------------------------------------------------ aggregates
@pytest.mark.parametrize("kind", AGGREGATES)
def test_aggregate_lies_between_the_mean_and_the_worst(kind):
    costs = np.random.default_rng(0).uniform(0, 1, (50, 7))
    agg = Aggregate(kind, 0.7)(costs)
    assert np.all(agg <= costs.max(axis=1) + 1e-15)
    assert np.all(agg >= costs.mean(axis=1) - 1e-15)
    if kind == "worst":
        np.testing.assert_array_equal(agg, costs.max(axis=1))


def test_cvar_averages_the_worst_tail():
    costs = np.array([[1.0, 5.0, 2.0, 4.0, 3.0, 0.0, 0.5, 0.1, 0.2, 0.3]])
    assert Aggregate("cvar", 0.9).tail(10) == 1
    assert Aggregate("cvar", 0.8)(costs)[0] == pytest.approx(4.5)
    assert Aggregate("cvar", 0.0)(costs)[0] == pytest.approx(costs.mean())
    assert Aggregate("cvar", 0.9).tail(20) == 2  # not 3 from (1 - 0.9) * 20 rounding


def test_an_infinite_scenario_cost_makes_the_aggregate_infinite():
    costs = np.array([[1.0, np.inf, 2.0], [1.0, 2.0, 3.0]])
    for kind in AGGREGATES:
        agg = Aggregate(kind, 0.5)(costs)
        assert agg[0] == np.inf and np.isfinite(agg[1])


@pytest.mark.parametrize("kind", AGGREGATES)
def test_one_scenario_at_its_threshold_proves_the_aggregate(kind):
    """The early-stopping threshold is exact: any one scenario at it, the others at 0, reaches
    the target; just below it, with the others at 0, the aggregate does not."""
    agg = Aggregate(kind, 0.75)
    target = np.array([0.3])
    x = agg.scenario_threshold(target, 8)[0]
    for s in range(8):
        costs = np.zeros((1, 8))
        costs[0, s] = x
        assert agg(costs)[0] >= target[0] * (1 - 1e-15)
        costs[0, s] = x * (1 - 1e-6)
        assert agg(costs)[0] < target[0]


def test_aggregate_options_are_checked():
    with pytest.raises(ConfigError, match="aggregate"):
        Aggregate("median")
    with pytest.raises(ConfigError, match="alpha"):
        Aggregate("cvar", 1.0)


def test_chunks_cover_every_item_once():
    for p, s, c in ((5, 3, 4), (7, 1, 3), (2, 5, 20), (50, 20, 4)):
        seen = []
        for chunk in chunked(p, s, c):
            seen += [(sc, i) for sc, rows in chunk for i in range(p)[rows]]
        assert sorted(seen) == [(sc, i) for sc in range(s) for i in range(p)]
        assert len(chunked(p, s, c)) == min(c, p * s)


# ------------------------------------------------------------------------------ the search
def test_worst_case_is_never_below_any_scenario(local, scenarios):
    report = local.robust
    assert report.costs.shape == (len(scenarios),)
    assert local.cost == report.costs.max()
    assert np.all(report.cost >= report.costs)
    # the best gains' cost, re-run to the end on every scenario, is the search's
    assert report.cost == local.cost
    assert report.summary()["nominal"]["worst"] == report.nominal_costs.max()


def test_robust_search_on_one_unperturbed_scenario_is_the_nominal_search(exp):
    same = Scenarios(exp, n=1, payload=None, mass_scale=None)
    nominal = pdpso.tune(exp, SPACE, optimizer=SMALL)
    robust_one = pdpso.tune(exp, SPACE, optimizer=SMALL, scenarios=same)
    assert robust_one.cost == nominal.cost
    np.testing.assert_array_equal(robust_one.gains["kd"], nominal.gains["kd"])
    np.testing.assert_array_equal(robust_one.robust.nominal_gains["kd"], nominal.gains["kd"])


@pytest.mark.parametrize("aggregate", ["mean", "cvar"])
def test_early_stopping_does_not_change_the_search(exp, scenarios, aggregate):
    cost = Cost(aggregate=aggregate, alpha=0.5)
    nominal = {"kp": 500.0, "kd": 40.0}
    with_stops = pdpso.tune(
        exp, SPACE, cost, SMALL, scenarios=scenarios, run=RunOptions(nominal_gains=nominal)
    )
    run = RunOptions(nominal_gains=nominal, early_stopping=False)
    without = pdpso.tune(exp, SPACE, cost, SMALL, scenarios=scenarios, run=run)
    assert with_stops.cost == without.cost
    np.testing.assert_array_equal(with_stops.search.history.best, without.search.history.best)
    assert without.early_stopped == 0


@pytest.mark.slow
def test_executors_give_bit_identical_results(exp, scenarios, local):
    from dask.distributed import Client, LocalCluster

    kw = dict(scenarios=scenarios, run=RunOptions(nominal_gains=local.robust.nominal_gains))
    with ProcessExecutor(workers=2) as pool:
        runs = {"processes": pdpso.tune(exp, SPACE, WORST, SMALL, executor=pool, **kw)}
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cluster:
        with Client(cluster) as client:
            runs["dask"] = pdpso.tune(exp, SPACE, WORST, SMALL, executor=client, **kw)
    for name, run in runs.items():
        assert run.cost == local.cost, name
        for k in ("kp", "kd"):
            np.testing.assert_array_equal(run.gains[k], local.gains[k], err_msg=name)
        np.testing.assert_array_equal(run.search.history.best, local.search.history.best)
        np.testing.assert_array_equal(run.search.history.mean, local.search.history.mean)
        np.testing.assert_array_equal(run.robust.costs, local.robust.costs)


@pytest.mark.slow
def test_robust_gains_beat_nominal_ones_on_held_out_scenarios():
    """Tuned on 8 scenarios, scored on 100 others: the robust gains' worst case is lower."""
    exp = tuning_experiment()
    training = Scenarios(exp, n=8, **ROBUST_SCENARIOS, seed=1)
    cfg = pdpso.PSOConfig(n_particles=10, iterations=10, seed=0)
    found = pdpso.tune(exp, SPACE, Cost(aggregate="cvar"), cfg, scenarios=training)
    held_out = Scenarios(exp, n=100, **ROBUST_SCENARIOS, seed=2)
    both = {k: np.stack([found.gains[k], found.robust.nominal_gains[k]]) for k in found.gains}
    batch = Batch(tuple(held_out.experiments()), Cost())
    costs, _ = evaluate(get_executor("local"), batch, both)
    assert np.all(np.isfinite(costs))
    assert costs[0].max() < costs[1].max()


class _Cut(LocalExecutor):
    """This process, posing as ``workers`` workers: the batch is cut into that many chunks."""

    def __init__(self, workers: int) -> None:
        self._workers = workers

    @property
    def workers(self) -> int:
        return self._workers


def test_costs_do_not_depend_on_the_chunking(exp, scenarios):
    """Chunks that cut scenarios into particle slices give the very same costs and stops."""
    batch = Batch(tuple(scenarios.experiments()), Cost())
    rng = np.random.default_rng(4)
    gains = {"kp": rng.uniform(1, 1000, (7, 2)), "kd": rng.uniform(1, 100, (7, 2))}
    gains["ki"] = np.zeros((7, 2))
    thresholds = np.full(7, 0.35)  # a scenario run stops once its own cost reaches 0.35
    whole, stopped = evaluate(get_executor("local"), batch, gains, thresholds)
    assert 0 < stopped < whole.size
    for workers in (2, 3, 5):
        cut, cut_stopped = evaluate(_Cut(workers), batch, gains, thresholds)
        np.testing.assert_array_equal(cut, whole)
        assert cut_stopped == stopped


# ------------------------------------------------------------------------------ bad input
def test_scenarios_of_another_experiment_are_refused(exp, scenarios):
    with pytest.raises(ConfigError, match="scenarios"):
        pdpso.tune(exp.replace(t_final=1.0), SPACE, optimizer=SMALL, scenarios=scenarios)
    with pytest.raises(ConfigError, match="scenarios"):
        pdpso.tune(exp, SPACE, optimizer=SMALL, scenarios=[exp])


def test_bad_nominal_gains_and_aggregates_are_refused(exp, scenarios):
    with pytest.raises(ConfigError, match="nominal_gains"):
        RunOptions(nominal_gains={"kp": 1.0})
    with pytest.raises(ConfigError, match="nominal_gains"):
        RunOptions(nominal_gains={"kp": np.nan, "kd": 1.0})
    wide = RunOptions(nominal_gains={"kp": [1.0, 2.0, 3.0], "kd": 1.0})  # the arm has 2 joints
    with pytest.raises(ConfigError, match="nominal_gains"):
        pdpso.tune(exp, SPACE, optimizer=SMALL, scenarios=scenarios, run=wide)
    with pytest.raises(ConfigError, match="aggregate"):
        Cost(aggregate="max")
    with pytest.raises(ConfigError, match="executor"):
        pdpso.tune(exp, SPACE, optimizer=SMALL, executor="threads")


def test_a_checkpoint_resumes_only_the_same_scenarios(exp, scenarios, tmp_path):
    path = tmp_path / "robust.ckpt"
    nominal = {"kp": 500.0, "kd": 40.0}
    run = RunOptions(checkpoint=path, checkpoint_every=1, nominal_gains=nominal)
    first = pdpso.tune(exp, SPACE, WORST, SMALL, scenarios=scenarios, run=run)
    more = pdpso.PSOConfig(n_particles=6, iterations=6, seed=3)
    again = RunOptions(resume=path, nominal_gains=nominal)
    resumed = pdpso.tune(exp, SPACE, WORST, more, scenarios=scenarios, run=again)
    assert resumed.search.n_iterations == 6 and resumed.cost <= first.cost
    other = Scenarios(exp, n=4, **ROBUST_SCENARIOS, seed=9)
    with pytest.raises(CheckpointError, match="scenarios"):
        pdpso.tune(exp, SPACE, WORST, more, scenarios=other, run=again)
    with pytest.raises(CheckpointError):
        pdpso.tune(exp, SPACE, WORST, more, run=RunOptions(resume=path))
