"""The grid of short-history settings that the calibrations search (stages 3, 4 and 8).

An agent seen ``n`` < 8 frames gets, in :class:`predictor.inference.Forecaster`, a per-agent
velocity drift with std = base [m/s] + factor x its last observed speed [m/s] and a recentring
of its cloud toward the constant-velocity path with weight w in [0, 1].
"""

DRIFT_BASES = (0.0, 0.05, 0.1, 0.2, 0.3)  #: [m/s] drift bases tried
DRIFT_PER_SPEED = (0.0, 0.05, 0.1, 0.2)  #: [1] drift factors on the last observed speed tried
ANCHOR_WEIGHTS = (0.0, 0.25, 0.5, 0.75, 1.0)  #: recentring weights toward constant velocity tried
