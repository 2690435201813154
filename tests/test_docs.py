"""Every Python block of the user guide runs as written and prints what the guide says it prints.

A Python block may be followed directly by a ```text block: the output the guide states. The
test compares it with what the block printed, word by word, numbers to the precision the guide
shows them with (a printed 0.0316 matches 0.03161, not 0.0330). ``…`` in the stated output stands
for any one word or number (wall times, for instance).
"""

from __future__ import annotations

import math
import re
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
_TOKEN = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|nan|inf|…|[^\s\[\](),:=]+")
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|nan|inf")


def _half_unit(token: str) -> float:
    """Half a unit in the last printed digit of ``token`` (0.05 for "2.5", 5e-7 for "1.0e-5")."""
    mantissa, _, exponent = token.lower().lstrip("+-").partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 0.5 * 10.0 ** (int(exponent or 0) - decimals)


def _matches(stated: str, printed: str) -> str | None:
    """None if ``printed`` shows what ``stated`` says, else what differs."""
    want, got = _TOKEN.findall(stated), _TOKEN.findall(printed)
    if len(want) != len(got):
        return f"{len(got)} words printed, {len(want)} stated:\n{printed}"
    for w, g in zip(want, got, strict=True):
        if w == "…" or w == g:
            continue
        if _NUMBER.fullmatch(w) and _NUMBER.fullmatch(g):
            x, y = float(w), float(g)
            if (math.isnan(x) and math.isnan(y)) or x == y:
                continue
            if math.isfinite(x) and math.isfinite(y):
                if abs(x - y) <= 1.01 * _half_unit(w):
                    continue
        return f"stated {w!r}, printed {g!r}:\n{printed}"
    return None


def test_guide_has_examples():
    assert len(BLOCKS) >= 10
    assert sum(1 for _, stated in BLOCKS if stated) >= 8, "most examples state their output"


def test_matcher_can_fail():
    assert _matches("rms 0.0316", "rms 0.03161") is None
    assert _matches("rms 0.0316", "rms 0.0330") is not None
    assert _matches("took … s", "took 1.25 s") is None
    assert _matches("[1.5 2.5]", "[1.5 2.6]") is not None
    assert _matches("True", "False") is not None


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
