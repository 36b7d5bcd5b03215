"""Which units stand out, and why.

A unit stands out for any of these, each an :class:`Outlier` with its reason:

``term``
    A term of an axis whose whole 95 % interval lies above the fleet's
    percentile of that term, widened by ``margin``: the fleet model would
    then understate that unit's noise by more than the validation's dead
    zone accepts (5 % of the deviation by default; every IEEE 952
    coefficient scales the Allan deviation linearly, so the same share
    applies to the coefficient).  Without the margin, the ``100 - p`` % of
    units at the top of any precisely measured term (N is measured to
    0.2 % from a 2 h log) would stand out by construction.  A term the fleet
    model does not clearly have (the interval of its percentile reaches zero:
    :attr:`~.percentile.PercentileEstimate.rarely_present`) is not such a
    reason: most units lack it, and the few that carry it are as many as the
    identification's false detections of an absent term (about 2 % of axes per
    term; a 1 h log's random walk passes for a rate ramp more often), so across
    6 axes and the rarely present terms several % of good units would stand
    out.  Such terms are listed apart (:func:`terms_the_fleet_lacks`).
``validation``
    The unit's log fails the validation against the given model.
``stuck``, ``saturated``
    A data-quality finding of :mod:`imu_model.log.quality` on an axis.
``rate``
    The unit's measured sample rate is off the fleet's nominal rate.

Units that could not be analysed are not outliers: they are listed apart,
with their error.

.. autosummary::
   Outlier
   find_outliers
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from ..defaults import VALIDATE_TOLERANCE
from ..log.quality import RateOffNominal, SaturatedAxis, StuckAxis
from ..names import AXES, TERM_SYMBOLS, TERMS
from ..units import customary
from .percentile import PercentileEstimate
from .unit import UnitResult

__all__ = [
    "OUTLIER_MARGIN",
    "OUTLIER_KINDS",
    "Outlier",
    "LackedTerm",
    "find_outliers",
    "terms_the_fleet_lacks",
]

#: Relative margin above the fleet's percentile before a term stands out: the validation's dead
#: zone on the deviation (differences a filter's model is allowed).
OUTLIER_MARGIN = VALIDATE_TOLERANCE

#: The reasons a unit stands out, in the order they are listed.
OUTLIER_KINDS = ("stuck", "saturated", "rate", "validation", "term")


@dataclass(frozen=True, kw_only=True)
class Outlier:
    """One reason a unit stands out (``axis`` None: the unit as a whole)."""

    unit: str
    kind: str
    axis: str | None
    text: str
    term: str | None = None
    #: For ``term``: how far the interval's lower end lies above the fleet's percentile (ratio).
    ratio: float | None = None


def _fmt(axis: str, term: str, v: float) -> str:
    label, factor = customary(axis, term)
    return f"{v * factor:.4g} {label}"


def find_outliers(
    results: Sequence[UnitResult],
    percentiles: Mapping[str, Mapping[str, PercentileEstimate]],
    *,
    percentile: float,
    margin: float = OUTLIER_MARGIN,
    rate_findings: Mapping[str, RateOffNominal] | None = None,
) -> tuple[Outlier, ...]:
    """Every reason every unit stands out, in unit order, then axis order, then OUTLIER_KINDS.

    ``rate_findings`` maps a unit to its rate finding against the fleet's
    nominal rate (the fleet decides the nominal rate, a unit cannot).
    """
    rate_findings = dict(rate_findings or {})
    out: list[Outlier] = []
    for r in results:
        if not r.ok and not r.axes:
            continue
        found: list[Outlier] = []
        off = rate_findings.get(r.unit)
        if off is not None:
            found.append(Outlier(unit=r.unit, kind="rate", axis=None, text=off.text()))
        for f in r.findings:
            if isinstance(f, StuckAxis):
                found.append(Outlier(unit=r.unit, kind="stuck", axis=f.axis, text=f.text()))
            elif isinstance(f, SaturatedAxis):
                found.append(Outlier(unit=r.unit, kind="saturated", axis=f.axis, text=f.text()))
        for axis, a in r.axes.items():
            if a.validation_passed is False:
                cause = f": {a.validation_cause}" if a.validation_cause else ""
                found.append(
                    Outlier(
                        unit=r.unit,
                        kind="validation",
                        axis=axis,
                        text=(
                            f"{axis} fails validation against {r.validation_model}"
                            f" (p = {a.validation_p_value:.3g}){cause}"
                        ),
                    )
                )
            if a.coefficients is None or axis not in percentiles or r.quality_excluded(axis):
                continue
            for t in TERMS:
                e = a.coefficients.term(t)
                est = percentiles[axis].get(t)
                if e is None or est is None or est.rarely_present:
                    continue  # see terms_the_fleet_lacks
                limit = est.value * (1.0 + margin)
                if e.ci95[0] > limit:
                    ratio = e.ci95[0] / est.value if est.value > 0 else None
                    above = f" (x{ratio:.3g})" if ratio is not None else ""
                    found.append(
                        Outlier(
                            unit=r.unit,
                            kind="term",
                            axis=axis,
                            term=t,
                            ratio=ratio,
                            text=(
                                f"{axis} {TERM_SYMBOLS[t]} ({t}) {_fmt(axis, t, e.value)}, 95 %"
                                f" interval [{_fmt(axis, t, e.ci95[0])},"
                                f" {_fmt(axis, t, e.ci95[1])}] lies above the fleet's"
                                f" {percentile:g}th percentile {_fmt(axis, t, est.value)}"
                                f"{above}"
                            ),
                        )
                    )

        def order(o: Outlier) -> tuple[int, int, int]:
            ax = -1 if o.axis is None else AXES.index(o.axis)
            term = -1 if o.term is None else TERMS.index(o.term)
            return (ax, OUTLIER_KINDS.index(o.kind), term)

        out.extend(sorted(found, key=order))
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class LackedTerm:
    """A term a unit's identification found and the fleet does not clearly have (the
    interval of its percentile reaches zero)."""

    unit: str
    axis: str
    term: str
    value: float
    ci95: tuple[float, float]
    #: Units of the fleet (entering the model) that have the term on this axis, and of how many.
    units_with: int
    units: int

    def text(self) -> str:
        a, t = self.axis, self.term
        lo, hi = self.ci95
        return (
            f"{a} {TERM_SYMBOLS[t]} ({t}) {_fmt(a, t, self.value)} [{_fmt(a, t, lo)},"
            f" {_fmt(a, t, hi)}]; rare in the fleet (found on {self.units_with} of"
            f" {self.units} units)"
        )


def terms_the_fleet_lacks(
    results: Sequence[UnitResult],
    percentiles: Mapping[str, Mapping[str, PercentileEstimate]],
) -> tuple[LackedTerm, ...]:
    """Every identified term that is rarely present in the fleet (the interval of its
    percentile reaches zero), in unit, axis and term order."""
    out = []
    for r in results:
        if not r.ok:
            continue
        for axis in sorted(r.axes, key=AXES.index):
            a = r.axes[axis]
            if a.coefficients is None or axis not in percentiles or r.quality_excluded(axis):
                continue
            for t in TERMS:
                e = a.coefficients.term(t)
                est = percentiles[axis].get(t)
                if e is not None and est is not None and est.rarely_present:
                    out.append(
                        LackedTerm(
                            unit=r.unit,
                            axis=axis,
                            term=t,
                            value=e.value,
                            ci95=e.ci95,
                            units_with=est.n - est.n_null,
                            units=est.n,
                        )
                    )
    return tuple(out)
