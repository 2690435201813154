"""The paper: Table 1's gains, its two tracking cases and their experiments (:mod:`.cases`), the
reproduction that runs them (:func:`reproduce`) and the report written from its summary."""

from pdpso.paper.cases import (
    CASES,
    GAIN_SETS,
    PAPER_PSO,
    PAPER_RMS,
    PAPER_ZN,
    REF1_RMS,
    TUNING_BOUNDS,
    Case,
    gain_set,
    tuning_experiment,
)
from pdpso.paper.reproduce import publish, reproduce, write_report

__all__ = [
    "CASES",
    "GAIN_SETS",
    "PAPER_PSO",
    "PAPER_RMS",
    "PAPER_ZN",
    "REF1_RMS",
    "TUNING_BOUNDS",
    "Case",
    "gain_set",
    "publish",
    "reproduce",
    "tuning_experiment",
    "write_report",
]
