"""Stage 1, Allan analysis: ImuLog -> AllanCurves.

Takes: an :class:`~imu_model.log.ImuLog`.  Gives: :class:`AllanCurves`, per axis
and estimator (overlapping, modified, standard Allan variance) the deviations at
a tau grid with their term counts, noise exponent, equivalent degrees of freedom
(Greenhall & Riley 2003) and chi-square intervals (NIST SP 1065 eq. 45).
"""

from .._lazy import lazy_exports

_EXPORTS = {
    "AllanCurve": ".curves",
    "AllanCurves": ".curves",
    "BlockMeans": ".blocks",
    "block_means": ".blocks",
    "TimeBase": ".curves",
    "ANALYSIS_SCHEMA": ".curves",
    "ONE_SIGMA_CI": ".edf",
    "greenhall_edf": ".edf",
    "chi2_bounds": ".edf",
    "DEFAULT_TAUS": ".estimators",
    "STOP_RATIO": ".grid",
    "averaging_factors": ".grid",
    "m_limit": ".grid",
    "phase": ".estimators",
    "allan_variances": ".estimators",
    "allan_curves": ".estimators",
    "NoiseId": ".noise_id",
    "identify_noise": ".noise_id",
    "noise_alphas": ".noise_id",
    "b1_theory": ".noise_id",
}

__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
