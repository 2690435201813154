"""How much memory a run may allocate, and the check that refuses a setting beyond it.

Every array a run allocates in proportion to a setting (the time grid, t_final / dt; the delay
buffer; the swarm, particles × dimensions; the recorded trajectories, batch × grid × joints)
is sized from the settings before it is allocated: a setting whose arrays would need more
than the cap is refused with a :class:`~pdpso.exceptions.MemoryCapError` naming the setting and
the memory it would need, instead of failing deep in numpy ("Maximum allowed size exceeded",
an ``_ArrayMemoryError``) or swapping for minutes.

The cap is :data:`SHARE` of the machine's physical memory or, when set, the environment
variable :data:`ENV` (``PDPSO_MAX_MEMORY``): a number of bytes or a number with a unit, such as
``"512MB"``, ``"8GB"`` or ``"1.5 GiB"``.
"""

from __future__ import annotations

import os
import re

from pdpso.exceptions import ConfigError, MemoryCapError

#: the environment variable that sets the cap
ENV = "PDPSO_MAX_MEMORY"
#: the share of the physical memory a run may use when :data:`ENV` is not set
SHARE = 0.5
#: bytes of one float64
FLOAT = 8
#: the cap when the physical memory cannot be read (no ``sysconf``)
FALLBACK = 4 * 2**30

_UNITS = {
    "": 1,
    "b": 1,
    "kb": 1e3,
    "mb": 1e6,
    "gb": 1e9,
    "tb": 1e12,
    "kib": 2**10,
    "mib": 2**20,
    "gib": 2**30,
    "tib": 2**40,
}
_AMOUNT = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-zA-Z]*)\s*$")


def cap() -> tuple[float, str]:
    """The most bytes a run may allocate, and where that figure comes from (for messages).

    Raises:
        ConfigError: :data:`ENV` is set but is not an amount of memory.
    """
    text = os.environ.get(ENV)
    if text is not None:
        return amount(text), f"set by {ENV}"
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # no sysconf, or no such name here
        return FALLBACK, f"pdpso's default; {ENV} sets it"
    return SHARE * total, f"{SHARE:.0%} of this machine's memory; {ENV} sets it"


def amount(text: str) -> float:
    """Bytes of ``"512MB"``, ``"8GB"``, ``"1.5 GiB"`` or ``"1000000"`` (> 0).

    Raises:
        ConfigError: not such an amount; named :data:`ENV`.
    """
    expected = "an amount of memory > 0, such as 8GB, 512MB or 1.5GiB"
    m = _AMOUNT.match(text)
    if m is None or m.group(2).lower() not in _UNITS:
        raise ConfigError(ENV, expected, text)
    value = float(m.group(1)) * _UNITS[m.group(2).lower()]
    if not value > 0:
        raise ConfigError(ENV, expected, text)
    return value


def size(n_bytes: float) -> str:
    """``n_bytes`` in words: ``"512 MB"``, ``"3.2 GB"``, ``"8e+12 TB"``."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{n_bytes:.0f} bytes"


def check(setting: str, value: object, n_bytes: float, arrays: str) -> None:
    """Refuse a setting whose arrays would need more than the :func:`cap`.

    Args:
        setting: the setting that sizes the arrays (``"dt"``, ``"n_particles"``), the name
            the error carries (and the command line renames to its option).
        value: its value, shown in the message.
        n_bytes: what the arrays would need [bytes] (a float: it may be beyond any int64).
        arrays: which arrays, in words, with their sizes (``"the time grid (5e+300 samples)"``).

    Raises:
        MemoryCapError: ``n_bytes`` is above the cap.
    """
    limit, source = cap()
    if not n_bytes <= limit:  # NaN or inf included
        raise MemoryCapError(
            setting,
            f"a value whose arrays fit in the memory cap of {size(limit)} ({source})",
            f"{value!r}: {arrays} would need {size(n_bytes)}",
        )
