"""Defaults the command line shows before any work: one home, the standard library only.

The stages import their defaults from here, and so do the command parsers, which
must not import numpy, scipy, numba or YAML to print ``--help`` or refuse a bad
option (``imu-model --help`` is a fraction of a second).
"""

from __future__ import annotations

import math

__all__ = [
    "ONE_SIGMA_CI",
    "DEFAULT_TAUS",
    "MAX_RATE_HZ",
    "MIN_RATE_HZ",
    "VALIDATE_RUNS",
    "VALIDATE_ALPHA",
    "VALIDATE_TOLERANCE",
    "VALIDATE_TAUS",
    "VALIDATE_MIN_RUNS",
    "VALIDATE_SEED",
    "GM_COUNTS",
    "BIAS_MODEL_CHOICES",
    "GM_AUTO_WORST_RATIO",
    "EXPORT_FORMATS",
    "PRESET_NAMES",
]

#: erf(1/sqrt 2) = 0.6827: the probability within one sigma of a Gaussian (the default
#: confidence of the Allan intervals).
ONE_SIGMA_CI = math.erf(1.0 / math.sqrt(2.0))

#: The tau grid of an analysis: about 10 averaging times per decade (NIST SP 1065 §5.2.4's
#: octave grid would leave the slope regions a handful of points).
DEFAULT_TAUS = "10-per-decade"

#: Simulated logs of a validation: enough for a null distribution of the statistic.
VALIDATE_RUNS = 100
#: False-alarm rate of a validation per log (split over the axes).
VALIDATE_ALPHA = 0.01
#: Highest sample rate accepted anywhere: beyond any IMU, and far from where
#: 1/rate^2 underflows or rate^2 overflows float64.
MAX_RATE_HZ = 1e7
#: Lowest: one sample in 1000 s is no IMU log any more, and far from where 1/rate^2 (an Allan
#: variance's tau^2) overflows float64 (a rate of 1e-300 Hz gave a duration of 2e303 s).
MIN_RATE_HZ = 1e-3
#: Relative change of the Allan variance a validation tolerates before it counts.
VALIDATE_TOLERANCE = 0.05
#: The comparison tau grid of a validation.
VALIDATE_TAUS = "5-per-decade"
#: Fewest simulated logs a validation accepts.
VALIDATE_MIN_RUNS = 20
#: The seed of a validation: the same log and model always give the same verdict.
VALIDATE_SEED = 0

#: Accepted ``gm_count`` values: ``"auto"`` or a number of Gauss-Markov states per axis.
GM_COUNTS: tuple[str | int, ...] = ("auto", 1, 2, 3)
#: Accepted ``bias_model`` values of ``generate``: the data's choice, a flicker floor B, or one
#: first-order Gauss-Markov bias per axis.
BIAS_MODEL_CHOICES: tuple[str, ...] = ("auto", "flicker", "gauss-markov")
#: ``gm_count="auto"`` keeps the single-GM rule while the model's Allan curve stays within
#: this factor of the fitted one (see imu_model.model.flicker for the reason).
GM_AUTO_WORST_RATIO = 1.25

#: The export formats.
EXPORT_FORMATS: tuple[str, ...] = ("kalibr", "openvins", "vins", "matlab", "json")

#: The documented simulated sensors (imu_model.sim.presets holds them).
PRESET_NAMES: tuple[str, ...] = ("consumer-mems",)
