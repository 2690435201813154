"""How the report writes numbers: the formats shared by the page and its findings."""

from __future__ import annotations

import re
from collections.abc import Sequence

Values = Sequence[float]


def number(x: float | None, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits (``%g``), or a dash when there is none."""
    return "—" if x is None else f"{x:.{digits}g}"


def pair(values: Values, digits: int = 4) -> str:
    """Values per link joined as "link 1 / link 2"."""
    return " / ".join(number(v, digits) for v in values)


def vector(values: Values) -> str:
    return "[" + ", ".join(f"{v:g}" for v in values) + "]"


def percent(share: float) -> str:
    return f"{100 * share:.3g}%"


def sci(x: float) -> str:
    """A number as %g without the exponent's padding: 3e-05 -> 3e-5."""
    text = f"{x:g}"
    if "e" not in text:
        return text
    mantissa, exponent = text.split("e")
    return f"{mantissa}e{int(exponent)}"


def factors(r: Values) -> str:
    """Ratios per link as factors: "×20 / ×156"."""
    return " / ".join(f"×{number(x, 3)}" for x in r)


def case_label(name: str) -> str:
    """``"case1"`` -> ``"case 1"`` for prose."""
    return re.sub(r"(?<=\D)(?=\d)", " ", name, count=1)


def span(t_final: Values) -> str:
    """The range of run lengths: "T = 2–20 s"."""
    return f"T = {min(t_final):g}–{max(t_final):g} s"
