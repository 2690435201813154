"""Every Python block of the user guide runs as written and prints what the guide says it prints.

A Python block may be followed directly by a ```text block: the output the guide states. The
test compares it with what the block printed, word by word:

- a number written with a decimal point or an exponent matches a printed number within one
  unit of its last stated digit (9.0216e-07 matches 9.0215e-07, 9.02163e-07 and 9.0217e-07, not
  9.0213e-07), and never more finely than ``REL`` of its value: a float's repr (17 digits)
  differs in its 16th digit between CPUs, SIMD paths and BLAS kernels, and is compared to about
  10 significant digits;
- an integer (no point, no exponent: a count, a shape, an index) and every other word must match
  exactly. A count that depends on floating-point rounding through a search (CMA-ES's or DE's
  evaluations, the iteration a search stopped at) is not stated: the guide writes ``…`` for it;
- ``…`` stands for any one word or number (wall times, such counts).

``test_guide_on_a_second_numerical_path`` runs the blocks again with numba's JIT off and numpy's
newer SIMD paths disabled, so that a stated digit that depends on them fails here, not on a
user's machine.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guide.md"
TEXT = GUIDE.read_text()
BLOCKS = [
    (code, stated)
    for code, stated in re.findall(
        r"```python\n(.*?)```\n(?:\n?```text\n(.*?)```)?", TEXT, flags=re.S
    )
]
#: the finest relative difference a stated float is compared to
REL = 1e-10
_TOKEN = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|nan|inf|…|[^\s\[\](),:=]+")
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|nan|inf")
_INTEGER = re.compile(r"[-+]?\d+")


def _unit(token: str) -> float:
    """One unit in the last written digit of ``token`` (0.1 for "2.5", 1e-6 for "1.0e-5")."""
    mantissa, _, exponent = token.lower().lstrip("+-").partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 10.0 ** (int(exponent or 0) - decimals)


def _same_number(stated: str, printed: str) -> bool:
    """Whether ``printed`` shows the number ``stated`` at the precision it is stated with."""
    x, y = float(stated), float(printed)
    if (math.isnan(x) and math.isnan(y)) or x == y:
        return True
    if _INTEGER.fullmatch(stated) or not (math.isfinite(x) and math.isfinite(y)):
        return False
    # the factor absorbs the rounding of the subtraction (0.3 - 0.2 > 0.1)
    return abs(x - y) <= max(_unit(stated), REL * abs(x)) * (1 + 1e-9)


def _matches(stated: str, printed: str) -> str | None:
    """None if ``printed`` shows what ``stated`` says, else what differs."""
    want, got = _TOKEN.findall(stated), _TOKEN.findall(printed)
    if len(want) != len(got):
        return f"{len(got)} words printed, {len(want)} stated:\n{printed}"
    for w, g in zip(want, got, strict=True):
        if w == "…" or w == g:
            continue
        if _NUMBER.fullmatch(w) and _NUMBER.fullmatch(g) and _same_number(w, g):
            continue
        return f"stated {w!r}, printed {g!r}:\n{printed}"
    return None


def test_guide_has_examples():
    assert len(BLOCKS) >= 10
    assert sum(1 for _, stated in BLOCKS if stated) >= 8, "most examples state their output"


def test_matcher_compares_at_the_stated_precision():
    assert _matches("cost 9.0216e-07", "cost 9.02163e-07") is None
    assert _matches("cost 9.0216e-07", "cost 9.0215e-07") is None  # one unit of the last digit
    assert _matches("cost 9.0216e-07", "cost 9.0217e-07") is None
    assert _matches("cost 9.0216e-07", "cost 9.0218e-07") is not None  # two units
    assert _matches("cost 9.0216e-07", "cost 9.0316e-07") is not None  # a wrong digit
    assert _matches("rms 0.0316", "rms 0.03161") is None
    assert _matches("rms 0.0316", "rms 0.0330") is not None
    assert _matches("[1.5 2.5]", "[1.5 2.6]") is None
    assert _matches("[1.5 2.5]", "[1.5 2.7]") is not None
    assert _matches("[60. 25.  8.]", "[60. 25.  9.5]") is not None
    assert _matches("0.1", "0.2") is None and _matches("0.3", "0.2") is None  # rounding absorbed


def test_matcher_ignores_a_floats_16th_digit_but_not_its_8th():
    assert _matches("118.34336408879611", "118.34336408879606") is None  # BLAS kernels differ
    assert _matches("0.00024481746746191584", "0.00024481746746192034") is None
    assert _matches("1.5560517476050254e-05", "1.5560517476050295e-05") is None
    assert _matches("118.34336408879611", "118.34337408879611") is not None
    assert _matches("1.5560517476050254e-05", "1.5560527476050254e-05") is not None


def test_matcher_takes_integers_and_words_exactly():
    assert _matches("True 15000", "True 15000") is None
    assert _matches("True 15000", "True 14999") is not None  # a count is exact, or not stated
    assert _matches("(3001, 2)", "(3000, 2)") is not None
    assert _matches("True", "False") is not None
    assert _matches("[inf inf]", "[inf 1e308]") is not None
    assert _matches("nan", "nan") is None and _matches("nan", "0.0") is not None
    assert _matches("1 2", "1 2 3") is not None  # a missing or extra word


def test_an_ellipsis_stands_for_one_word():
    assert _matches("took … s", "took 1.25 s") is None
    assert _matches("cmaes True …", "cmaes True 14819") is None
    assert _matches("cmaes True …", "cmaes True 14819 more") is not None


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_guide_block_runs_and_prints_what_it_states(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, stated = BLOCKS[index]
    exec(compile(code, f"{GUIDE.name}[block {index}]", "exec"), {"__name__": "__guide__"})
    printed = capsys.readouterr().out.strip()
    assert printed, "each example prints what it computed"
    if stated:
        problem = _matches(stated, printed)
        assert problem is None, problem


def _newer_simd_features() -> list[str]:
    """The SIMD feature groups numpy dispatches to at run time that this CPU has (AVX2, AVX512,
    ...): disabling them puts numpy on its baseline paths."""
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # numpy < 2
        from numpy.core import _multiarray_umath as umath
    return [f for f in umath.__cpu_dispatch__ if umath.__cpu_features__.get(f)]


@pytest.mark.slow
def test_guide_on_a_second_numerical_path():
    """The guide's blocks in a subprocess with numba's JIT off and numpy on its baseline SIMD
    paths: its stated output may not depend on the last digit of either (the OpenBLAS kernel,
    which the machine's environment chooses, is left as it is)."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    features = _newer_simd_features()
    if features:
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(features)
    test = f"{Path(__file__).resolve()}::test_guide_block_runs_and_prints_what_it_states"
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", test]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=900)
    settings = f"NUMBA_DISABLE_JIT=1 NPY_DISABLE_CPU_FEATURES={features}"
    assert done.returncode == 0, f"with {settings}:\n{done.stdout[-6000:]}{done.stderr[-2000:]}"
