"""The statistics every stage shares: chi-square intervals, normal and log-gamma laws.

An estimate ``s^2`` of a variance ``sigma^2`` with ``nu`` equivalent degrees of
freedom is taken as ``nu s^2 / sigma^2 ~ chi2_nu`` (NIST SP 1065 eq. 45,
docs/theory.md §4.1).  Its interval at confidence ``level`` is
``[nu s^2 / chi2_{nu, 1 - p/2}, nu s^2 / chi2_{nu, p/2}]`` with ``p = 1 - level``;
the interval of the deviation is its square root.  Allan deviations
(:mod:`imu_model.allan`), identified coefficients (:mod:`imu_model.identify`,
with Satterthwaite's EDF ``2 theta^2 / Var(theta)``) and Monte Carlo RMS values
(:mod:`imu_model.ahrs`) all use these functions.

The quantiles come from ``scipy.special`` (``chi2.ppf(p, nu) = 2
gammaincinv(nu/2, p)``, the same numbers as ``scipy.stats.chi2.ppf``), which
keeps ``scipy.stats`` out of every command's start-up.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.special
from numpy.typing import ArrayLike

from .defaults import ONE_SIGMA_CI

__all__ = [
    "ONE_SIGMA_CI",
    "CI95",
    "Z95",
    "TAIL95",
    "chi2_quantile",
    "chi2_quantiles",
    "chi2_sf",
    "chi2_isf",
    "normal_isf",
    "normal_sf",
    "variance_interval",
    "deviation_interval",
    "satterthwaite_edf",
]

#: The confidence of every coefficient interval (the ``ci95`` fields, docs/formats.md §4).
CI95 = 0.95
#: The tails of the 95 % interval, 2.5 % each (written out: (1 - 0.95)/2 is
#: 0.025000000000000022 in binary).
TAIL95 = 0.025
#: The two-sided 95 % quantile of the standard normal, 1.959964.
Z95 = float(scipy.special.ndtri(1.0 - TAIL95))


def chi2_quantile(p: ArrayLike, edf: ArrayLike) -> np.ndarray:
    """The ``p`` quantile of chi-square with ``edf`` degrees of freedom (``scipy.stats.chi2.ppf``).

    ``chi2.ppf(p, nu) = 2 gammaincinv(nu / 2, p)``.
    """
    return 2.0 * scipy.special.gammaincinv(np.asarray(edf, dtype=np.float64) / 2.0, p)


def chi2_sf(x: ArrayLike, edf: ArrayLike) -> np.ndarray:
    """Upper tail probability of chi-square(``edf``) beyond ``x`` (``scipy.stats.chi2.sf``)."""
    return scipy.special.chdtrc(edf, x)


def chi2_isf(p: ArrayLike, edf: ArrayLike) -> np.ndarray:
    """The value chi-square(``edf``) exceeds with probability ``p`` (``scipy.stats.chi2.isf``)."""
    return scipy.special.chdtri(edf, p)


def normal_isf(p: ArrayLike) -> np.ndarray:
    """The value a standard normal exceeds with probability ``p`` (``scipy.stats.norm.isf``)."""
    return -scipy.special.ndtri(p)


def normal_sf(x: ArrayLike) -> np.ndarray:
    """Upper tail probability of the standard normal beyond ``x`` (``scipy.stats.norm.sf``)."""
    return scipy.special.ndtr(-np.asarray(x, dtype=np.float64))


def sidak_level(alpha: float, share: float) -> float:
    """The level of each of ``1 / share`` independent tests that together keep the false-alarm
    rate ``alpha``: ``1 - (1 - alpha)^share`` (Sidak 1967), computed as
    ``-expm1(share log1p(-alpha))``, which keeps its digits at any small ``alpha``."""
    return -math.expm1(float(share) * math.log1p(-float(alpha)))


def chi2_quantiles(edf: ArrayLike, level: float = CI95) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) quantiles of chi-square(``edf``) around a two-sided ``level``."""
    tail = TAIL95 if level == CI95 else (1.0 - float(level)) / 2.0
    return chi2_quantile(tail, edf), chi2_quantile(1.0 - tail, edf)


def variance_interval(value: ArrayLike, edf: ArrayLike, level: float = CI95):
    """Interval of a variance-like estimate with ``edf`` degrees of freedom.

    ``[edf value / chi2_hi, edf value / chi2_lo]`` (NIST SP 1065 eq. 45); unbounded
    (``inf``) where a quantile underflows to 0, at an EDF near 0.
    """
    q_lo, q_hi = chi2_quantiles(edf, level)
    with np.errstate(divide="ignore"):
        return edf * value / q_hi, edf * value / q_lo


def deviation_interval(dev: ArrayLike, edf: ArrayLike, level: float = CI95):
    """Interval of a deviation: the root of its variance's interval (``edf`` degrees of freedom)."""
    q_lo, q_hi = chi2_quantiles(edf, level)
    return dev * np.sqrt(edf / q_hi), dev * np.sqrt(edf / q_lo)


def satterthwaite_edf(value: float, variance: float) -> float:
    """Equivalent degrees of freedom of a positive estimate with that variance (Satterthwaite).

    ``2 value^2 / variance``.
    """
    return 2.0 * value * value / variance


#: Above this shape the log-gamma law is Gaussian to its skewness (-1/sqrt(k)) of 0.1 %.
LOG_GAMMA_GAUSSIAN_SHAPE = 1e6


def log_gamma_shape(variance: float) -> float:
    """Shape ``k`` of the log-gamma law ``ln G`` (G ~ Gamma(k, 1)) of the given variance.

    ``Var(ln G) = trigamma(k)``; the law of the log of a variance estimate with
    ``nu`` EDF, ``ln(chi2_nu / nu)``, is that of ``ln G`` with ``k = nu / 2`` less a
    constant.  Solved by Newton from ``trigamma(k) ~ 1/k + 1/(2 k^2)``; ``inf`` for
    a variance of 0, ``1/variance`` where the law is Gaussian
    (:data:`LOG_GAMMA_GAUSSIAN_SHAPE`).
    """
    v = float(variance)
    if v <= 1.0 / LOG_GAMMA_GAUSSIAN_SHAPE:
        return 1.0 / v if v > 0 else float("inf")
    k = 0.5 + 1.0 / v
    for _ in range(100):
        step = (float(scipy.special.polygamma(1, k)) - v) / float(scipy.special.polygamma(2, k))
        new = k - step if k - step > 0 else k / 2.0
        if abs(new - k) <= 1e-12 * k:
            return new
        k = new
    return k


def log_gamma_cdf(x: ArrayLike, shape: float) -> np.ndarray:
    """CDF of the centred log-gamma law ``ln G - E[ln G]`` (G ~ Gamma(shape, 1)) at ``x``."""
    off = float(scipy.special.digamma(shape))
    return scipy.special.gammainc(shape, np.exp(np.clip(np.asarray(x) + off, -700.0, 700.0)))


def log_gamma_ppf(p: ArrayLike, shape: float) -> np.ndarray:
    """Quantile of the centred log-gamma law (the inverse of :func:`log_gamma_cdf`)."""
    return np.log(scipy.special.gammaincinv(shape, p)) - float(scipy.special.digamma(shape))


def normal_cdf(x: ArrayLike) -> np.ndarray:
    """Standard normal CDF (``scipy.stats.norm.cdf``)."""
    return scipy.special.ndtr(x)


def normal_ppf(p: ArrayLike) -> np.ndarray:
    """Standard normal quantile (``scipy.stats.norm.ppf``)."""
    return scipy.special.ndtri(p)
