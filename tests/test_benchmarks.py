"""The benchmark scripts still run against the current API (their small settings; no timing is
checked here: the scripts print their own measurements, run them in full to measure)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import pdpso

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
#: each script with its smallest run; bench_optimisers needs the bench extra and minutes
SMALL_RUNS = {
    "bench_simulate.py": ["--loop-items", "1"],
    "bench_tune.py": ["--iterations", "3", "--loop-particles", "1", "--pyswarms-iterations", "1"],
    "bench_robots.py": ["--quick", "--robots", "ur5", "--repeat", "1"],
    "bench_scaleout.py": ["--quick"],
    "bench_margins.py": ["--quick"],
    "bench_real_arm.py": ["--quick"],
}


@pytest.mark.slow
@pytest.mark.parametrize("script", sorted(SMALL_RUNS))
def test_benchmark_runs(script: str):
    env = {**os.environ, "PYTHONPATH": str(Path(pdpso.__file__).parents[1])}
    out = subprocess.run(
        [sys.executable, script, *SMALL_RUNS[script]],
        cwd=BENCHMARKS,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip(), f"{script} printed nothing"


def test_every_benchmark_has_a_small_run_or_a_reason():
    scripts = {p.name for p in BENCHMARKS.glob("bench_*.py")}
    assert scripts - set(SMALL_RUNS) == {"bench_optimisers.py"}
