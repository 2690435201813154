"""A KeyboardInterrupt at any statement of a run leaves a checkpoint that resumes bit for bit.

A trace function counts the line events of the driver, the optimisers, the checkpoint writer and
the atomic file writer, and raises KeyboardInterrupt at the k-th one: at every statement of the
last iteration (its save over the previous checkpoint included) and of the run's end, and at
random points of chained runs whose resumes are interrupted too. Each time the run goes on from
whatever checkpoint is on disk (from the start when there is none) and must end exactly where an
uninterrupted run ends; the partial result the interrupt hands over must be a prefix of that
run, and no temporary file may be left beside the checkpoint.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import os
import random
import sys
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import pytest

from pdpso.exceptions import SearchInterrupted
from pdpso.optimizers import CMAESConfig, DEConfig, Optimizer, PSOConfig, SearchResult, minimize

TRACED = {
    inspect.getfile(importlib.import_module(f"pdpso.{name}"))
    for name in (
        "optimizers.driver",
        "optimizers.base",
        "optimizers.pso",
        "optimizers.cmaes",
        "optimizers.de",
        "optimizers.checkpoint",
        "files",
    )
}
BOX = [(-1.0, 1.0)] * 2
EVERY = 2  # checkpoint_every: the run's end writes its 3rd iteration over the 2nd's file
CONFIGS = {
    "pso": PSOConfig(n_particles=4, iterations=3, seed=3, record_positions=True),
    "cmaes": CMAESConfig(population_size=4, iterations=3, seed=3, record_positions=True),
    "de": DEConfig(population_size=5, iterations=3, seed=3, record_positions=True),
}


def sphere(x: np.ndarray) -> np.ndarray:
    return ((x - 0.3) ** 2).sum(axis=1)


@pytest.fixture(autouse=True)
def no_fsync(monkeypatch: pytest.MonkeyPatch) -> None:
    """Hundreds of checkpoint writes: skip the flush to disk, which atomicity does not need."""
    monkeypatch.setattr(os, "fsync", lambda fd: None)


class LineEvents:
    """A trace function over :data:`TRACED` that counts line events and raises
    KeyboardInterrupt at the ``at``-th (never when None); CPython then turns tracing off.

    Attributes:
        seen: line events so far.
        ends: the event count at the end of each iteration (when the driver's
            ``after_iteration``, which saves and calls the callback, returns).
        places: with ``record``, each event's statement in its context: the (file, line) of
            every traced frame on the stack (a loop's later rounds repeat their first's).
    """

    def __init__(self, at: int | None = None, *, record: bool = False) -> None:
        self.at, self.seen, self.ends = at, 0, []
        self.record, self.places = record, []

    def __call__(self, frame: FrameType, event: str, arg: Any) -> Any:
        return self.line if frame.f_code.co_filename in TRACED else None

    def line(self, frame: FrameType, event: str, arg: Any) -> Any:
        if event == "line":
            self.seen += 1
            if self.seen == self.at:
                raise KeyboardInterrupt
            if self.record:
                self.places.append(stack(frame))
        elif event == "return" and frame.f_code.co_name == "after_iteration":
            self.ends.append(self.seen)
        return self.line


def stack(frame: FrameType | None) -> tuple[tuple[str, int], ...]:
    place = []
    while frame is not None:
        if frame.f_code.co_filename in TRACED:
            place.append((frame.f_code.co_filename, frame.f_lineno))
        frame = frame.f_back
    return tuple(place)


def traced_run(events: LineEvents, cfg: Optimizer, path: Path) -> SearchResult | None:
    """One run (resumed from ``path`` when it exists) under ``events``; its result, or None if
    the interrupt came. A partial result handed over must be the start of the full run."""
    before = sys.gettrace()  # a coverage tool's tracer, if any
    resume = path if path.exists() else None
    sys.settrace(events)
    try:
        return minimize(sphere, BOX, cfg, checkpoint=path, checkpoint_every=EVERY, resume=resume)
    except SearchInterrupted as e:
        if e.result is not None:
            assert_prefix(e.result, reference(cfg.method))
        return None
    except KeyboardInterrupt:  # before the loop or after the last save: nothing to hand over
        return None
    finally:
        sys.settrace(before)


def assert_prefix(part: SearchResult, full: SearchResult) -> None:
    n = part.n_iterations
    assert len(part.history) == n and part.positions.shape[0] == n
    assert part.n_evaluations == n * len(full.positions[0])
    for name in ("best", "mean", "median", "diversity"):
        np.testing.assert_array_equal(getattr(part.history, name), getattr(full.history, name)[:n])
    np.testing.assert_array_equal(part.positions, full.positions[:n])
    assert part.cost == full.history.best[n - 1]


def assert_same(got: SearchResult, expected: SearchResult) -> None:
    """Bit for bit, but the wall time."""
    assert got.cost == expected.cost and got.stop_reason == expected.stop_reason
    assert (got.n_iterations, got.n_evaluations) == (expected.n_iterations, expected.n_evaluations)
    np.testing.assert_array_equal(got.position, expected.position)
    np.testing.assert_array_equal(got.positions, expected.positions)
    np.testing.assert_array_equal(got.costs, expected.costs)
    for name in ("best", "mean", "median", "diversity"):
        np.testing.assert_array_equal(getattr(got.history, name), getattr(expected.history, name))


def finish(cfg: Optimizer, path: Path) -> SearchResult:
    """Go on from the checkpoint on disk (or from the start) without interrupts."""
    return minimize(sphere, BOX, cfg, resume=path if path.exists() else None)


def no_temporary_files(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


@functools.cache
def reference(method: str) -> SearchResult:
    """The uninterrupted run, without checkpoints."""
    return minimize(sphere, BOX, CONFIGS[method])


@pytest.mark.slow  # about 200 interrupted runs and resumes per method
@pytest.mark.parametrize("name", CONFIGS)
def test_interrupt_at_every_statement_of_the_last_iteration(name, tmp_path) -> None:
    """Every statement from the end of the 2nd iteration to the end of the run, in each context
    it runs in (a loop's later rounds left out): the loop, the 3rd iteration's asking,
    evaluating, telling and commit, the final save over the 2nd iteration's file, the result."""
    cfg, expected = CONFIGS[name], reference(name)
    path = tmp_path / "run.npz"
    counted = LineEvents(record=True)
    assert traced_run(counted, cfg, path) is not None and len(counted.ends) == 3
    first = {}  # statement in context -> its first event (counted from 1) in the window
    for k in range(counted.ends[1] + 1, counted.seen + 1):
        first.setdefault(counted.places[k - 1], k)
    assert len(first) > 100
    for k in first.values():
        path.unlink(missing_ok=True)
        assert traced_run(LineEvents(k), cfg, path) is None, f"event {k} of {counted.seen}"
        assert no_temporary_files(tmp_path), f"event {k}"
        assert_same(finish(cfg, path), expected)


@pytest.mark.parametrize("name", CONFIGS)
def test_interrupts_at_random_points_resumes_included(name, tmp_path) -> None:
    """Chains of runs, each resume interrupted again at a random event, until one finishes."""
    cfg, expected = CONFIGS[name], reference(name)
    draw = random.Random(name)
    counted = LineEvents()
    assert traced_run(counted, cfg, tmp_path / "counted.npz") is not None
    for chain in range(12):
        path = tmp_path / f"chain{chain}.npz"
        for _ in range(100):
            done = traced_run(LineEvents(draw.randint(1, 2 * counted.seen)), cfg, path)
            if done is not None:
                break
        assert done is not None
        assert_same(done, expected)
    assert no_temporary_files(tmp_path)


@pytest.mark.parametrize("where", ["writing", "renaming"])
def test_an_interrupted_write_keeps_the_previous_file(where, tmp_path, monkeypatch) -> None:
    """Every write after the first is interrupted (the one on the way out too, a second
    Ctrl-C): the first file stays, byte for byte, and resumes to the uninterrupted run."""
    cfg, expected = CONFIGS["pso"], reference("pso")
    path = tmp_path / "run.npz"
    writes = {"n": 0}
    real_savez, real_replace = np.savez, os.replace

    def savez(fh: Any, **arrays: Any) -> None:
        writes["n"] += 1
        if writes["n"] > 1 and where == "writing":
            fh.write(b"PK\x03\x04 half an archive")
            raise KeyboardInterrupt
        real_savez(fh, **arrays)

    def replace(source: Any, target: Any) -> None:
        if writes["n"] > 1 and where == "renaming":
            raise KeyboardInterrupt
        real_replace(source, target)

    monkeypatch.setattr(np, "savez", savez)
    monkeypatch.setattr(os, "replace", replace)
    first: list[bytes] = []

    def keep_first(info: Any) -> None:
        if not first:
            first.append(path.read_bytes())

    with pytest.raises(SearchInterrupted) as err:
        minimize(sphere, BOX, cfg, checkpoint=path, checkpoint_every=1, callback=keep_first)
    assert writes["n"] == 3  # the 1st iteration's, the 2nd's, the 2nd's again on the way out
    assert err.value.checkpoint is None and err.value.result.n_iterations == 2
    assert path.read_bytes() == first[0] and no_temporary_files(tmp_path)
    monkeypatch.undo()
    resumed = minimize(sphere, BOX, cfg, resume=path)
    assert_same(resumed, expected)
