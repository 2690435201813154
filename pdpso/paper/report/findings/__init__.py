"""The report's findings: each a small pure function that takes the run's numbers and returns the
sentence they support, so no finding is a fixed sentence the numbers cannot change.

The modules follow the report: :mod:`~.gains` (Table 1), :mod:`~.rms` (the RMS figures),
:mod:`~.optimum` (the pure-RMS optimum), :mod:`~.zn` (Ziegler–Nichols). They share
:mod:`~.compare` (link-by-link comparisons) and :mod:`~.tolerances`, the constants that say what
"matches", "on the bound", "of the order of" and the like mean in numbers.
"""

from pdpso.paper.report.findings.compare import bound_side, ratios, relation
from pdpso.paper.report.findings.gains import gains_finding, swarm_end_sentence
from pdpso.paper.report.findings.optimum import (
    bound_finding,
    kd_ratio_finding,
    scan_finding,
    scan_is_decreasing,
)
from pdpso.paper.report.findings.rms import (
    decay_sentence,
    disturbance_residual_finding,
    from_reference_sentence,
    identical_rms_finding,
    initial_error_share,
    is_settled,
    length_scaling_sentence,
    paper_rms_finding,
    run_length_finding,
    start_sentence,
    transient_finding,
)
from pdpso.paper.report.findings.robust import robustness_finding
from pdpso.paper.report.findings.tolerances import (
    BOUND_RTOL,
    COST_RTOL,
    GAIN_RTOL,
    INTEGRATION_ERROR,
    KD_RATIO_RTOL,
    ORDER_FACTOR,
    RMS_RTOL,
    SETTLED_RATIO,
    SQRT_T_RTOL,
    TRANSIENT_END,
    TRANSIENT_SHARE,
)
from pdpso.paper.report.findings.zn import (
    ref1_finding,
    zn_demo_sentence,
    zn_loop_finding,
)

__all__ = [
    "BOUND_RTOL",
    "COST_RTOL",
    "GAIN_RTOL",
    "INTEGRATION_ERROR",
    "KD_RATIO_RTOL",
    "ORDER_FACTOR",
    "RMS_RTOL",
    "SETTLED_RATIO",
    "SQRT_T_RTOL",
    "TRANSIENT_END",
    "TRANSIENT_SHARE",
    "bound_finding",
    "bound_side",
    "decay_sentence",
    "disturbance_residual_finding",
    "from_reference_sentence",
    "gains_finding",
    "identical_rms_finding",
    "initial_error_share",
    "is_settled",
    "kd_ratio_finding",
    "length_scaling_sentence",
    "paper_rms_finding",
    "ratios",
    "ref1_finding",
    "relation",
    "robustness_finding",
    "run_length_finding",
    "scan_finding",
    "scan_is_decreasing",
    "start_sentence",
    "swarm_end_sentence",
    "transient_finding",
    "zn_demo_sentence",
    "zn_loop_finding",
]
