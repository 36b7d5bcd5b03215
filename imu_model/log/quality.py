"""Data-quality detectors of a static log: a stuck axis, a saturated axis, a rate off nominal.

A static IMU log is noise around a constant; these are the ways a unit's data
stop being that, and each makes its Allan curves say nothing about the
sensor's noise.  Each detector returns typed findings (frozen dataclasses
with the numbers that decided them), never sentences; :meth:`text` words a
finding for people and :meth:`to_dict` / :func:`finding_from_dict` carry it
through JSON.

Stuck axis
    A run of exactly equal consecutive samples that independent samples of
    the axis's own value distribution would almost never produce.  With
    ``f_v`` the share of samples equal to ``v``, a given sample starts a run
    of at least ``L`` equal values with probability ``sum_v f_v^L`` (the
    ``L - 1`` samples that follow it take its value); over ``n`` samples the
    expected number of such runs is at most ``n sum_v f_v^L`` (Boole's
    inequality).  A run is stuck when that expectation is below
    :data:`STUCK_ALPHA` and the run lasts at least :data:`STUCK_MIN_RUN_S`.
    The distribution includes the stuck run itself, which only makes the
    test harder to fail; a slowly drifting bias changes the local value
    distribution little when the white noise spans several output steps
    (consumer MEMS: 5 to 15 steps per sample).
Saturated axis
    The output clipped at a rail: the extreme value (largest or smallest) is
    taken in at least :data:`SATURATION_MIN_RUNS` separate runs, by at least
    :data:`SATURATION_MIN_COUNT` samples, and more often than a smooth tail
    allows.  A noise distribution thins out towards its tails, so the count at
    the extreme value is, in expectation, at most that of the values just
    inward; clipping piles every sample beyond the rail onto one value.  With
    ``lambda`` the mean count of the :data:`SATURATION_NEIGHBOURS` next values
    inward, the extreme is saturated when a Poisson(``lambda``) count would
    reach its count with probability below :data:`SATURATION_ALPHA` (the
    counts of single extreme bins scatter as Poisson variables: 7 samples at
    the minimum of a 2 h consumer-MEMS axis next to 2, 5 and 12 is a natural
    tail).  A single run at an extreme is a stuck output, reported as such.
Rate off nominal
    The measured sample rate (from the time column when the log has one:
    samples per second over the contiguous segments) differs from a nominal
    rate by more than :data:`RATE_TOLERANCE` (the 1 % within which the log
    readers accept a given rate against the time column).

.. autosummary::
   find_stuck
   find_saturation
   measured_rate
   check_rate
   check_log
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from ..exceptions import ConfigError, InputError
from .imu_log import ImuLog
from .scan import AxisStats, scan_log

__all__ = [
    "STUCK_ALPHA",
    "STUCK_MIN_RUN_S",
    "SATURATION_MIN_COUNT",
    "SATURATION_MIN_RUNS",
    "SATURATION_NEIGHBOURS",
    "SATURATION_ALPHA",
    "RATE_TOLERANCE",
    "MAX_RUNS_LISTED",
    "StuckRun",
    "StuckAxis",
    "SaturatedAxis",
    "RateOffNominal",
    "QualityReport",
    "find_stuck",
    "find_saturation",
    "stuck_of_scan",
    "saturation_of_scan",
    "measured_rate",
    "check_rate",
    "check_log",
    "finding_from_dict",
]

#: Expected number of equally long runs of equal values in independent samples below which a run
#: is called stuck: one false alarm in a million axes.
STUCK_ALPHA = 1e-6

#: Shortest stuck run reported, s: shorter runs change no Allan variance beyond its scatter and
#: are left to the statistics (1 s is 100 samples at 100 Hz).
STUCK_MIN_RUN_S = 1.0

#: Fewest samples at an extreme value for a saturation: a noise tail's extreme is taken by one or
#: two samples.
SATURATION_MIN_COUNT = 5

#: Fewest separate runs at the extreme for a saturation (one run is a stuck output).
SATURATION_MIN_RUNS = 2

#: Values inward of the extreme whose mean count is the tail's local density.
SATURATION_NEIGHBOURS = 3

#: Probability below which the extreme's count is more than a smooth tail gives.
SATURATION_ALPHA = 1e-6

#: Largest relative difference between a measured and a nominal sample rate accepted as the same
#: rate (the log readers' tolerance of a given rate against the time column).
RATE_TOLERANCE = 0.01

#: Stuck runs listed in a finding (the count and total cover all of them).
MAX_RUNS_LISTED = 5


@dataclass(frozen=True, kw_only=True)
class StuckRun:
    """Samples ``start`` to ``stop - 1`` all equal ``value``."""

    start: int
    stop: int
    value: float

    @property
    def n_samples(self) -> int:
        return self.stop - self.start

    def to_dict(self) -> dict[str, Any]:
        return {"start": self.start, "stop": self.stop, "value": self.value}


@dataclass(frozen=True, kw_only=True)
class StuckAxis:
    """An axis with runs of equal samples its noise cannot explain (see the module docstring)."""

    kind: ClassVar[str] = "stuck"

    axis: str
    #: The longest runs, at most ``MAX_RUNS_LISTED``, in time order.
    runs: tuple[StuckRun, ...]
    #: Every stuck run found, and the samples they cover.
    n_runs: int
    stuck_samples: int
    n_samples: int
    sample_rate_hz: float
    #: Shortest run length (samples) that counted as stuck on this axis.
    min_run: int

    @property
    def fraction(self) -> float:
        """Share of the log's samples inside stuck runs."""
        return self.stuck_samples / self.n_samples

    @property
    def longest(self) -> StuckRun:
        return max(self.runs, key=lambda r: (r.n_samples, -r.start))

    @property
    def constant(self) -> bool:
        """The whole axis is one value."""
        return self.stuck_samples == self.n_samples

    def text(self) -> str:
        run = self.longest
        rate = self.sample_rate_hz
        if self.constant:
            return f"{self.axis} stuck: constant {run.value:.6g} over the whole log"
        runs = f"{self.n_runs} run{'s' if self.n_runs > 1 else ''}"
        more = f" ({runs}, {100 * self.fraction:.1f} % of the log)"
        return (
            f"{self.axis} stuck: {run.value:.6g} for {run.n_samples / rate:.4g} s from"
            f" t = {run.start / rate:.4g} s{more}"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "axis": self.axis,
            "runs": [r.to_dict() for r in self.runs],
            "n_runs": self.n_runs,
            "stuck_samples": self.stuck_samples,
            "n_samples": self.n_samples,
            "sample_rate_hz": self.sample_rate_hz,
            "min_run": self.min_run,
        }


@dataclass(frozen=True, kw_only=True)
class SaturatedAxis:
    """An axis clipped at ``value`` on one ``side`` (``"high"`` or ``"low"``)."""

    kind: ClassVar[str] = "saturated"

    axis: str
    side: str
    value: float
    n_at_limit: int
    n_runs: int
    longest_run: int
    #: Mean count of the SATURATION_NEIGHBOURS values inward, and the Poisson probability of a
    #: count at least ``n_at_limit`` at that density.
    neighbour_mean: float
    p_value: float
    n_samples: int

    @property
    def fraction(self) -> float:
        return self.n_at_limit / self.n_samples

    def text(self) -> str:
        return (
            f"{self.axis} saturated ({self.side}): {self.n_at_limit} samples"
            f" ({100 * self.fraction:.2g} %) at {self.value:.6g} in {self.n_runs} runs"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "axis": self.axis,
            "side": self.side,
            "value": self.value,
            "n_at_limit": self.n_at_limit,
            "n_runs": self.n_runs,
            "longest_run": self.longest_run,
            "neighbour_mean": self.neighbour_mean,
            "p_value": self.p_value,
            "n_samples": self.n_samples,
        }


@dataclass(frozen=True, kw_only=True)
class RateOffNominal:
    """The measured sample rate differs from the nominal one by more than ``tolerance``."""

    kind: ClassVar[str] = "rate"

    measured_hz: float
    nominal_hz: float
    #: Where the measured rate came from (``"time column"``, or the reader's rate source).
    source: str
    tolerance: float
    axis: None = None

    @property
    def relative_error(self) -> float:
        return self.measured_hz / self.nominal_hz - 1.0

    def text(self) -> str:
        return (
            f"sample rate {self.measured_hz:.6g} Hz ({self.source}) is"
            f" {100 * self.relative_error:+.2f} % off the nominal {self.nominal_hz:.6g} Hz"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "measured_hz": self.measured_hz,
            "nominal_hz": self.nominal_hz,
            "source": self.source,
            "tolerance": self.tolerance,
        }


Finding = StuckAxis | SaturatedAxis | RateOffNominal


def finding_from_dict(d: Mapping[str, Any]) -> Finding:
    """The finding a ``to_dict`` wrote."""
    try:
        kind = d["kind"]
        if kind == "stuck":
            return StuckAxis(
                axis=str(d["axis"]),
                runs=tuple(
                    StuckRun(start=int(r["start"]), stop=int(r["stop"]), value=float(r["value"]))
                    for r in d["runs"]
                ),
                n_runs=int(d["n_runs"]),
                stuck_samples=int(d["stuck_samples"]),
                n_samples=int(d["n_samples"]),
                sample_rate_hz=float(d["sample_rate_hz"]),
                min_run=int(d["min_run"]),
            )
        if kind == "saturated":
            return SaturatedAxis(
                axis=str(d["axis"]),
                side=str(d["side"]),
                value=float(d["value"]),
                n_at_limit=int(d["n_at_limit"]),
                n_runs=int(d["n_runs"]),
                longest_run=int(d["longest_run"]),
                neighbour_mean=float(d["neighbour_mean"]),
                p_value=float(d["p_value"]),
                n_samples=int(d["n_samples"]),
            )
        if kind == "rate":
            return RateOffNominal(
                measured_hz=float(d["measured_hz"]),
                nominal_hz=float(d["nominal_hz"]),
                source=str(d["source"]),
                tolerance=float(d["tolerance"]),
            )
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"malformed quality finding {dict(d)!r} ({exc})") from None
    raise ConfigError(f"unknown quality finding kind {d.get('kind')!r}")


def _column(y: Any, name: str) -> np.ndarray:
    a = np.asarray(y, dtype=np.float64)
    if a.ndim != 1 or a.size < 2:
        raise InputError(
            f"{name} must be a one-dimensional array of at least 2 samples", param=name
        )
    return a


def find_stuck(
    y: Any,
    *,
    axis: str,
    sample_rate_hz: float,
    alpha: float = STUCK_ALPHA,
    min_run_s: float = STUCK_MIN_RUN_S,
) -> StuckAxis | None:
    """The stuck runs of one axis (see the module docstring), or None.

    Parameters
    ----------
    y : array, shape (n,)
        The axis's samples.
    axis : str
        Its name (recorded in the finding).
    sample_rate_hz : float
        For the durations.
    alpha : float
        Expected number of so long runs in independent samples below which a run is stuck.
    min_run_s : float
        Shortest run reported, s.
    """
    y = _column(y, "y")
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise InputError(
            f"sample_rate_hz must be positive; got {sample_rate_hz!r}", param="sample_rate_hz"
        )
    if not (0 < alpha < 1):
        raise InputError(f"alpha must be in (0, 1); got {alpha!r}", param="alpha")
    if not (math.isfinite(min_run_s) and min_run_s >= 0):
        raise InputError(f"min_run_s must be >= 0; got {min_run_s!r}", param="min_run_s")
    floor = max(2, math.ceil(min_run_s * sample_rate_hz))
    # the scan of the data checks, for the runs only (no blocks, no saturation pass)
    (st,) = scan_log(
        y[:, None], run_floor=floor, mean_block=y.size + 1, std_block=0,
        saturation_min_count=y.size + 1, neighbours=1,
    )  # fmt: skip
    return stuck_of_scan(
        st, axis=axis, sample_rate_hz=sample_rate_hz, alpha=alpha, min_run_s=min_run_s
    )


def stuck_of_scan(
    st: AxisStats,
    *,
    axis: str,
    sample_rate_hz: float,
    alpha: float = STUCK_ALPHA,
    min_run_s: float = STUCK_MIN_RUN_S,
) -> StuckAxis | None:
    """:func:`find_stuck` from a scan of the axis (:func:`imu_model.log.scan.scan_log`, run
    with ``run_floor`` at most the shortest run reported here)."""
    if max(2, math.ceil(min_run_s * sample_rate_hz)) < st.run_floor:
        raise InputError(
            f"min_run_s must be at least the scan's shortest run ({st.run_floor} samples)",
            param="min_run_s",
        )
    n, starts, lengths = st.n, st.run_starts, st.run_lengths
    floor = max(2, math.ceil(min_run_s * sample_rate_hz))
    long_enough = lengths >= floor
    if not long_enough.any():
        return None
    counts = st.value_counts
    if counts.size == 1:
        # one value throughout: no noise at all, whatever its distribution would allow
        run = StuckRun(start=0, stop=n, value=float(st.run_values[0]))
        return StuckAxis(
            axis=axis,
            runs=(run,),
            n_runs=1,
            stuck_samples=n,
            n_samples=n,
            sample_rate_hz=float(sample_rate_hz),
            min_run=n,
        )
    log_f = np.log(counts / n)

    def improbable(length: int) -> bool:
        # log(n * sum_v f_v^L) < log(alpha), summed stably in logs
        terms = length * log_f
        top = terms.max()
        return math.log(n) + top + math.log(np.exp(terms - top).sum()) < math.log(alpha)

    # sum_v f_v^L decreases with L: the shortest improbable length decides every run
    candidates = np.unique(lengths[long_enough])
    verdicts = [improbable(int(L)) for L in candidates]
    if not any(verdicts):
        return None
    min_run = int(candidates[verdicts.index(True)])
    stuck = lengths >= min_run
    idx = np.flatnonzero(stuck)
    # the longest runs, listed in time order
    longest = np.array(
        sorted(idx[np.argsort(-lengths[idx], kind="stable")[:MAX_RUNS_LISTED]]), dtype=np.int64
    )
    vals = st.run_values[longest]
    runs = tuple(
        StuckRun(start=int(starts[i]), stop=int(starts[i] + lengths[i]), value=float(v))
        for i, v in zip(longest, vals, strict=True)
    )
    return StuckAxis(
        axis=axis,
        runs=runs,
        n_runs=int(idx.size),
        stuck_samples=int(lengths[idx].sum()),
        n_samples=n,
        sample_rate_hz=float(sample_rate_hz),
        min_run=min_run,
    )


def find_saturation(
    y: Any,
    *,
    axis: str,
    min_count: int = SATURATION_MIN_COUNT,
    min_runs: int = SATURATION_MIN_RUNS,
    alpha: float = SATURATION_ALPHA,
    neighbours: int = SATURATION_NEIGHBOURS,
) -> tuple[SaturatedAxis, ...]:
    """Saturations of one axis at its largest and smallest value (see the module docstring)."""
    y = _column(y, "y")
    if min_count < 1 or min_runs < 1 or neighbours < 1:
        raise InputError(
            f"min_count, min_runs and neighbours must be >= 1; got {min_count!r}, {min_runs!r},"
            f" {neighbours!r}",
            param="min_count",
        )
    if not (0 < alpha < 1):
        raise InputError(f"alpha must be in (0, 1); got {alpha!r}", param="alpha")
    # the scan of the data checks, for the extremes only (no blocks, no runs kept)
    (st,) = scan_log(
        y[:, None], run_floor=y.size + 1, mean_block=y.size + 1, std_block=0,
        saturation_min_count=min_count, neighbours=neighbours,
    )  # fmt: skip
    return saturation_of_scan(st, axis=axis, min_count=min_count, min_runs=min_runs, alpha=alpha)


def saturation_of_scan(
    st: AxisStats,
    *,
    axis: str,
    min_count: int = SATURATION_MIN_COUNT,
    min_runs: int = SATURATION_MIN_RUNS,
    alpha: float = SATURATION_ALPHA,
) -> tuple[SaturatedAxis, ...]:
    """:func:`find_saturation` from a scan of the axis (:func:`imu_model.log.scan.scan_log`, run
    with ``saturation_min_count`` at most ``min_count``)."""
    if not st.max > st.min:
        return ()  # a constant axis is stuck, not saturated
    found = []
    for side, n_at in (("high", st.n_at_max), ("low", st.n_at_min)):
        if n_at < min_count:
            continue
        from scipy.special import gammainc  # only for an extreme taken min_count times

        values, counts = st.top[side]  # the extreme distinct values, sorted, with counts
        value = float(values[-1] if side == "high" else values[0])
        inward = counts[:-1] if side == "high" else counts[1:]
        lam = float(np.mean(inward))
        # P(Poisson(lam) >= n) is the regularized lower incomplete gamma function P(n, lam)
        p = float(gammainc(n_at, lam))
        if p >= alpha:
            continue
        n_runs, longest = st.extreme_runs[side]
        if n_runs < min_runs:
            continue
        found.append(
            SaturatedAxis(
                axis=axis,
                side=side,
                value=value,
                n_at_limit=int(n_at),
                n_runs=int(n_runs),
                longest_run=int(longest),
                neighbour_mean=lam,
                p_value=p,
                n_samples=int(st.n),
            )
        )
    return tuple(found)


def measured_rate(log: ImuLog) -> tuple[float, str]:
    """(sample rate in Hz, where it came from): from the time column over the contiguous
    segments when the log has one, else the log's own rate and its source."""
    if log.time is not None:
        steps = span = 0.0
        for a, b in log.contiguous_segments:
            if b - a >= 2:
                steps += b - a - 1
                span += float(log.time[b - 1] - log.time[a])
        if steps > 0 and span > 0:
            return steps / span, "time column"
    return log.sample_rate_hz, log.rate_source


def check_rate(
    measured_hz: float,
    nominal_hz: float,
    *,
    tolerance: float = RATE_TOLERANCE,
    source: str = "measured",
) -> RateOffNominal | None:
    """A finding when ``measured_hz`` is more than ``tolerance`` (relative) off ``nominal_hz``."""
    for name, v in (("measured_hz", measured_hz), ("nominal_hz", nominal_hz)):
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"{name} must be a positive rate; got {v!r}", param=name)
    if not (math.isfinite(tolerance) and tolerance >= 0):
        raise InputError(f"tolerance must be >= 0; got {tolerance!r}", param="tolerance")
    if abs(measured_hz / nominal_hz - 1.0) <= tolerance:
        return None
    return RateOffNominal(
        measured_hz=float(measured_hz),
        nominal_hz=float(nominal_hz),
        source=source,
        tolerance=float(tolerance),
    )


@dataclass(frozen=True, kw_only=True)
class QualityReport:
    """Every finding of :func:`check_log`, and the measured rate."""

    findings: tuple[Finding, ...]
    measured_rate_hz: float
    rate_source: str
    axes: tuple[str, ...] = field(default=())

    def of_axis(self, axis: str) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.axis == axis)

    @property
    def stuck_axes(self) -> tuple[str, ...]:
        return tuple(f.axis for f in self.findings if isinstance(f, StuckAxis))

    @property
    def saturated_axes(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(f.axis for f in self.findings if isinstance(f, SaturatedAxis)))


def check_log(
    log: ImuLog,
    *,
    nominal_rate_hz: float | None = None,
    rate_tolerance: float = RATE_TOLERANCE,
    stuck_alpha: float = STUCK_ALPHA,
    stuck_min_run_s: float = STUCK_MIN_RUN_S,
) -> QualityReport:
    """Every detector on every axis of ``log``; the rate check only with ``nominal_rate_hz``."""
    findings: list[Finding] = []
    rate, source = measured_rate(log)
    for axis in log.axes:
        y = log.column(axis)
        stuck = find_stuck(
            y,
            axis=axis,
            sample_rate_hz=log.sample_rate_hz,
            alpha=stuck_alpha,
            min_run_s=stuck_min_run_s,
        )
        if stuck is not None:
            findings.append(stuck)
        findings.extend(find_saturation(y, axis=axis))
    if nominal_rate_hz is not None:
        off = check_rate(rate, nominal_rate_hz, tolerance=rate_tolerance, source=source)
        if off is not None:
            findings.append(off)
    return QualityReport(
        findings=tuple(findings), measured_rate_hz=rate, rate_source=source, axes=log.axes
    )
