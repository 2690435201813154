"""What the report's words mean, in numbers.

Each finding takes its tolerance as a keyword argument whose default is one of these, so a reader
can see what "matches", "on the bound", "of the order of" and the like stand for.
"""

GAIN_RTOL = 0.05  # a gain reproduces another within 5 % (relative difference)
RMS_RTOL = 0.10  # an RMS matches another when every link is within 10 % (relative) of it
ORDER_FACTOR = 10.0  # "of the order of": every link within this factor, either way
BOUND_RTOL = 1e-3  # "on a bound": within this fraction of the search range from it
KD_RATIO_RTOL = 0.10  # a Kd/√Kp ratio is near another within 10 % (relative)
TRANSIENT_SHARE = 0.9  # the initial error dominates an RMS when t <= 1 s holds >= 90 % of Σ e²
SETTLED_RATIO = 1e-3  # "essentially zero" after 1 s: RMS there below 0.1 % of the whole run's
SQRT_T_RTOL = 0.05  # "falls like 1/√T": RMS·√T varies by at most 5 % over the run lengths
INTEGRATION_ERROR = 1e-6  # [rad] an RMS left by an exact model on its reference, if below this
COST_RTOL = 1e-3  # two tuning costs match within 0.1 % (relative)
TRANSIENT_END = 1.0  # [s] where the summary's ``rms_after_1s`` starts
