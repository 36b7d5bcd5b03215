"""The fleet's noise model: each term per axis at a percentile of the units.

For every axis and IEEE 952 term, the units' identified values are sorted
and the model takes the ``percentile``-th one: the smallest value that at
least that share of units do not exceed (the inverse of the empirical
distribution function, Hyndman & Fan 1996 definition 1).  A filter tuned
with the model then assumes, term by term, at least as much noise as that
share of the fleet has.  A term the identification left null (not
supported by the unit's data) counts as zero: when more than
``100 - percentile`` % of the units lack it, the fleet model lacks it too.

The interval of each percentile is the distribution-free one of order
statistics (David & Nagaraja, *Order Statistics*, 3rd ed. 2003, §7.1): the
ranks ``l < u`` with ``P(X_(l) <= x_p <= X_(u)) = B(u-1) - B(l-1) >= 95 %``,
``B`` the binomial(n, p) distribution function, each tail at most 2.5 %.
With few units the ranks are clipped to the smallest and largest value and
the coverage achieved is recorded (``fit.fleet`` of each axis).

Axes whose data failed a quality check (stuck, saturated) and units that
could not be analysed do not enter the percentiles.  The tau ranges and the
tau of the curve minimum the model's Gauss-Markov conversion needs are the
medians of the units'.

.. autosummary::
   PercentileEstimate
   percentile_of
   fleet_percentiles
   fleet_coefficients
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import InputError
from ..identify.coefficients import AxisCoefficients, Estimate, NoiseCoefficients
from ..names import AXES, TERMS, term_unit
from .unit import UnitResult

__all__ = [
    "DEFAULT_PERCENTILE",
    "CI_LEVEL",
    "PercentileEstimate",
    "check_percentile",
    "percentile_of",
    "fleet_percentiles",
    "fleet_coefficients",
    "contributing_units",
]

#: Share of units the fleet model covers by default, %.
DEFAULT_PERCENTILE = 95.0
#: Confidence level of a percentile's interval (each tail at most half the rest).
CI_LEVEL = 0.95


def check_percentile(percentile: float) -> float:
    p = float(percentile)
    if not (math.isfinite(p) and 0.0 < p < 100.0):
        raise InputError(
            f"percentile must be in (0, 100), e.g. 95; got {percentile!r}", param="percentile"
        )
    return p


@dataclass(frozen=True, kw_only=True)
class PercentileEstimate:
    """A term's percentile over the fleet, with its order-statistic interval."""

    value: float
    ci95: tuple[float, float]
    #: Units counted, and how many of them had the term null (counted as zero).
    n: int
    n_null: int
    #: 1-based ranks of the value and of the interval's ends, and the interval's coverage.
    rank: int
    ranks: tuple[int, int]
    coverage: float
    median: float

    @property
    def rarely_present(self) -> bool:
        """True when the fleet cannot be said to have the term: the lower end of its
        percentile's interval is a unit that lacks it (null counts as zero).

        A term absent from a sensor type is still found on a few units by the
        identification's false detections (a term is kept ``Z_KEEP`` standard errors
        above zero, one-sided about 2 % of absent terms per axis; a short log's random
        walk passes for a rate ramp more often).  When more than ``100 - p`` % of the units carry
        such detections the percentile itself is positive, but its interval still
        reaches zero, so a unit's detection is no evidence that it differs from the fleet.
        """
        return self.ci95[0] <= 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "value": self.value,
            "ci95": list(self.ci95),
            "units": self.n,
            "null_units": self.n_null,
            "rank": self.rank,
            "ci95_ranks": list(self.ranks),
            "ci95_coverage": self.coverage,
            "median": self.median,
        }


def percentile_of(values: Sequence[float], percentile: float) -> PercentileEstimate:
    """The ``percentile``-th value of ``values`` (inverse empirical CDF) and its interval."""
    from scipy.stats import binom

    p = check_percentile(percentile) / 100.0
    v = np.sort(np.asarray(values, dtype=np.float64))
    n = int(v.size)
    if n == 0:
        raise InputError("values must not be empty", param="values")
    # ceil(p n) without the float error of p n landing just above an integer
    rank = min(max(math.ceil(round(p * n, 9)), 1), n)
    cdf = binom.cdf(np.arange(n + 1), n, p)
    tail = (1.0 - CI_LEVEL) / 2.0
    low = np.flatnonzero(cdf <= tail)
    lo_rank = int(low[-1]) + 1 if low.size else 1
    hi_rank = min(int(np.flatnonzero(cdf >= 1.0 - tail)[0]) + 1, n)
    lo_rank = min(lo_rank, rank)
    hi_rank = max(hi_rank, rank)
    # X_(l) <= x_p <= X_(u) exactly when l <= K <= u - 1, K ~ binomial(n, p) the count below x_p
    coverage = float(cdf[hi_rank - 1] - cdf[lo_rank - 1])
    return PercentileEstimate(
        value=float(v[rank - 1]),
        ci95=(float(v[lo_rank - 1]), float(v[hi_rank - 1])),
        n=n,
        n_null=int(np.count_nonzero(v == 0.0)),
        rank=rank,
        ranks=(lo_rank, hi_rank),
        coverage=coverage,
        median=float(np.median(v)),
    )


def contributing_units(results: Sequence[UnitResult], axis: str) -> list[AxisCoefficients]:
    """The coefficients of ``axis`` of every unit that enters the fleet model."""
    out = []
    for r in results:
        a = r.axes.get(axis)
        if (
            r.ok
            and a is not None
            and a.status == "ok"
            and a.coefficients is not None
            and not r.quality_excluded(axis)
        ):
            out.append(a.coefficients)
    return out


def fleet_percentiles(
    results: Sequence[UnitResult], percentile: float
) -> dict[str, dict[str, PercentileEstimate]]:
    """``{axis: {term: PercentileEstimate}}`` over the units that enter the fleet model."""
    check_percentile(percentile)
    axes = [a for a in AXES if any(a in r.axes for r in results)]
    out: dict[str, dict[str, PercentileEstimate]] = {}
    for axis in axes:
        coefs = contributing_units(results, axis)
        if not coefs:
            continue
        out[axis] = {}
        for t in TERMS:
            vals = [0.0 if (e := c.term(t)) is None else e.value for c in coefs]
            out[axis][t] = percentile_of(vals, percentile)
    return out


def _median_range(ranges: list[tuple[float, float]]) -> tuple[float, float] | None:
    if not ranges:
        return None
    lo = float(np.median([r[0] for r in ranges]))
    hi = float(np.median([r[1] for r in ranges]))
    return (lo, hi) if hi > lo else None


def fleet_coefficients(
    results: Sequence[UnitResult],
    percentiles: Mapping[str, Mapping[str, PercentileEstimate]],
    *,
    percentile: float,
    sample_rate_hz: float,
    estimator: str,
) -> NoiseCoefficients:
    """The fleet's coefficients: each term at its percentile, with the interval of that
    percentile, the units' median tau ranges and the median tau of the curve minimum."""
    axes: dict[str, AxisCoefficients] = {}
    for axis, terms in percentiles.items():
        coefs = contributing_units(results, axis)
        kw: dict[str, Any] = {}
        reasons: dict[str, str] = {}
        for t, est in terms.items():
            if est.value <= 0.0:
                reasons[t] = (
                    f"null in {est.n_null} of {est.n} units, so the fleet's {percentile:g}th"
                    " percentile is zero"
                )
                continue
            ranges = [e.tau_range for c in coefs if (e := c.term(t)) is not None and e.tau_range]
            kw[t] = Estimate(
                value=est.value,
                ci95=est.ci95,
                unit=term_unit(axis, t),
                tau_range=_median_range(ranges),
            )
        minima = [c.tau_of_minimum for c in coefs if c.tau_of_minimum is not None]
        axes[axis] = AxisCoefficients(
            axis=axis,
            null_reasons=reasons,
            tau_of_minimum=float(np.median(minima)) if minima else None,
            diagnostics={"fleet": {t: est.to_dict() for t, est in terms.items()}},
            **kw,
        )
    return NoiseCoefficients(
        sample_rate_hz=float(sample_rate_hz),
        estimator=estimator,
        axes=axes,
        method="fleet",
        info={
            "method_detail": (
                f"fleet model: each term per axis at the {percentile:g}th percentile of the units'"
                " identified values (inverse empirical distribution; a null term counts as zero),"
                " interval: the distribution-free order-statistic interval of that percentile"
            ),
            "fleet": {"percentile": percentile, "units": len(results)},
        },
    )
