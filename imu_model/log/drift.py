"""Does the start of a static log differ from the rest?  Warm-up drift and early motion.

A log recorded at rest starts, often, with the sensor still warming up (its
bias drifts and settles) or with the unit being put down (seconds of motion).
Both make the first minutes unlike the rest, and both bias every Allan
statistic computed over them.  Two tests on blocks of samples, each against
the scatter of the settled second half of the same log:

* :func:`suggest_warmup` on block means (a drift that dies out), the test of
  the capture's warm-up suggestion, and :func:`early_drift`, the same test with
  a threshold that also covers the uncertainty of the settled spread (for a
  warning about any log);
* :func:`disturbed_start` on block standard deviations (motion: the spread of
  the samples jumps for seconds).

:func:`start_drift` runs both on every axis of a log and returns one
:class:`StartDrift` finding with the time to skip, or None.

.. autosummary::
   suggest_warmup
   early_drift
   disturbed_start
   start_drift
   StartDrift
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from ..exceptions import InputError
from .imu_log import ImuLog

__all__ = [
    "MIN_WARMUP_SPAN_S",
    "suggest_warmup",
    "window_differences",
    "early_drift",
    "disturbed_start",
    "start_drift",
    "drift_block",
    "motion_block",
    "StartDrift",
]

#: Consecutive windows over the threshold that make a drift (suggest_warmup): the run
#: absorbs the scatter of the estimated settled spread.
_RUN = 3
#: Chance of any false drift alarm over the early windows if the settled spread were exact
#: (split between the two tails, then over the windows: a union bound).
_WARMUP_FALSE_ALARM = 0.01
#: MAD -> standard deviation of a Gaussian: 1 / Phi^-1(3/4).
_MAD_TO_SIGMA = 1.4826
#: Shortest record for which a warm-up suggestion is made: 20 blocks of 30 s (the block-mean test
#: needs 4 windows of 5 blocks).
MIN_WARMUP_SPAN_S = 600.0
#: Block length of the block-mean test: 60 s, or 1/20 of a record shorter than 20 min.
_MEAN_BLOCK_S = 60.0
#: Block length of the motion test: short enough to see seconds of handling.
_STD_BLOCK_S = 10.0
#: A block is disturbed only when its standard deviation is also this many times the settled
#: median: handling moves the sensor by far more than its noise, while slow noise (flicker, random
#: walk) changes a 10 s standard deviation little.
_STD_MIN_RATIO = 1.5
#: Disturbed blocks count as "the start" only within this share of the record.
_START_SHARE = 0.25


def suggest_warmup(
    block_means: np.ndarray, block_s: float, *, window: int = 5
) -> tuple[float | None, str]:
    """Minutes to trim from the start of a static log, judged from early drift.

    Parameters
    ----------
    block_means : ndarray, shape (n_blocks,)
        Means of consecutive blocks of ``block_s`` seconds (NaN for empty blocks).
    block_s : float
        Block length in s.
    window : int
        Blocks per window (w below).

    Returns
    -------
    minutes : float or None
        Suggested trim, None when the record is too short (< 4 w blocks).
    reason : str
        How it was decided.

    Notes
    -----
    A warm-up shows as a trend of the block means that dies out (docs/theory.md
    §7.6: thermal transients produce +1/2, +1 slopes and bumps).  The
    statistic is the difference of the means of two adjacent windows of w
    blocks, ``D_i = mean(m[i:i+w]) - mean(m[i+w:i+2w])``.  Its spread once
    the sensor is settled is measured on the second half of the record as
    ``s_D = 1.4826 MAD(D)`` (robust, and valid for any stationary noise,
    random walk included).  The warm-up ends after the last run of at
    least 3 consecutive windows in the first half with ``|D_i| > z s_D``,
    z being the two-sided normal quantile of ``0.01 / n_windows`` (union
    bound: at most 1 % chance of any false alarm if s_D were exact; the run
    requirement absorbs the scatter of the s_D estimate).

    Seeded simulations of 200 blocks: false alarms 0.3 % on white block
    means, 1-4 % on random walk plus white; a transient
    ``50 sigma exp(-t / 10 blocks)`` is found to end at 24 blocks (median;
    5-95 %: 20-30),
    where about 5 sigma of it remain: the suggestion is where the drift
    stops being distinguishable at the window scale, not where it is gone.
    """
    from statistics import NormalDist

    m = np.asarray(block_means, dtype=np.float64)
    m = m[np.isfinite(m)]
    n = m.size
    w = int(window)
    if n < 4 * w:
        return None, f"too few blocks ({n}) to judge the drift"
    i, d = window_differences(m, w)
    late = d[i >= n // 2]
    s_d = _MAD_TO_SIGMA * float(np.median(np.abs(late - np.median(late))))
    early = i < n // 2
    n_windows = int(np.count_nonzero(early))
    z = NormalDist().inv_cdf(1.0 - _WARMUP_FALSE_ALARM / 2.0 / max(n_windows, 1))
    if not s_d > 0:
        return 0.0, "no block-to-block scatter: constant signal"
    end = _last_run_end(i, early & (np.abs(d) > z * s_d), w)
    if end is None:
        return 0.0, "no early drift beyond the settled scatter"
    minutes = end * block_s / 60.0
    return minutes, f"drift beyond {z:.1f} sigma of the settled scatter until {minutes:.1f} min"


def window_differences(m: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
    """(i, D_i): the difference of the means of blocks ``i..i+w-1`` and ``i+w..i+2w-1``.

    ``D_i / sqrt(2)`` is the overlapping Allan deviation's term at ``tau = w`` blocks
    (NIST SP 1065 eq. 11), so for a process with stationary increments (white
    noise, flicker, random walk) ``E[D_i^2]`` does not depend on ``i``: a start
    whose ``D_i`` stand out is unlike the rest.
    """
    cs = np.concatenate(([0.0], np.cumsum(m - np.mean(m))))
    i = np.arange(0, m.size - 2 * w + 1)
    return i, ((cs[i + w] - cs[i]) - (cs[i + 2 * w] - cs[i + w])) / w


def _last_run_end(i: np.ndarray, exceed: np.ndarray, w: int) -> int | None:
    """Block where the last run of >= _RUN exceeding windows ends (None without one)."""
    edges = np.diff(np.concatenate(([0], exceed.astype(np.int8), [0])))
    starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    runs = [(a, b) for a, b in zip(starts, stops, strict=True) if b - a >= _RUN]
    if not runs:
        return None
    return int(i[runs[-1][1] - 1]) + w  # the trend lies between the two windows


def early_drift(block_means: np.ndarray, block_s: float, *, window: int = 5) -> tuple[float, str]:
    """Seconds of drift at the start of a log: :func:`suggest_warmup`'s test, for a warning.

    The same window differences ``D_i`` and the same rule (a run of at least 3
    early windows beyond ``z`` settled spreads, ``z`` from the union bound), but
    the settled spread is the RMS of the ``D_i`` of the second half, and the
    threshold carries that estimate's own uncertainty: with ``nu`` independent
    window pairs behind it (``n_late / 2w``), the threshold is multiplied by
    ``sqrt(nu / chi2_nu(0.01))``, its 99 % upper bound.  A warning about a
    record must not fire on ordinary flicker and random walk, which a short
    second half estimates poorly (with the bare estimate, 18 of 20 seeded
    30-minute logs of the demo's consumer MEMS raised an alarm).
    Returns (seconds, reason); 0 seconds when there is no drift or too few blocks.
    """
    from ..stats import chi2_quantile

    m = np.asarray(block_means, dtype=np.float64)
    m = m[np.isfinite(m)]
    n, w = m.size, int(window)
    if n < 8 * w:
        return 0.0, f"too few blocks ({n}) to judge a drift"
    i, d = window_differences(m, w)
    late = d[i >= n // 2]
    rms = float(np.sqrt(np.mean(late**2)))
    if not rms > 0:
        return 0.0, "no block-to-block scatter: constant signal"
    nu = max((n - n // 2) // (2 * w), 1)
    factor = math.sqrt(nu / float(chi2_quantile(_WARMUP_FALSE_ALARM, nu)))
    early = i < n // 2
    z = NormalDist().inv_cdf(1.0 - _WARMUP_FALSE_ALARM / 2.0 / max(int(early.sum()), 1))
    end = _last_run_end(i, early & (np.abs(d) > z * factor * rms), w)
    if end is None:
        return 0.0, "no early drift beyond the settled scatter"
    seconds = end * block_s
    return seconds, (
        f"block means of {block_s:g} s drift beyond {z * factor:.1f} settled spreads until"
        f" {_duration_text(seconds)}"
    )


def disturbed_start(
    y: np.ndarray, sample_rate_hz: float, *, block_s: float = _STD_BLOCK_S
) -> tuple[float, str]:
    """Seconds of motion at the start of one axis, judged from block standard deviations.

    The standard deviation of each block of ``block_s`` seconds is compared
    with the settled second half of the record: a block is disturbed when it
    exceeds the settled median by ``z`` robust standard deviations (``z`` the
    one-sided normal quantile of ``0.01 / n_blocks``, a union bound) and by a
    factor of at least 1.5.  Returns the end of the last disturbed block
    within the first quarter of the record (0 when there is none) and the
    reason.
    """
    y = np.asarray(y, dtype=np.float64)
    per = motion_block(sample_rate_hz, block_s)
    nb = y.size // per if per >= 2 else 0
    sd = y[: nb * per].reshape(nb, per).std(axis=1) if nb >= 8 else np.zeros(nb)
    return _disturbed(sd, per, sample_rate_hz, block_s)


def motion_block(sample_rate_hz: float, block_s: float = _STD_BLOCK_S) -> int:
    """Samples per block of the motion test (:func:`disturbed_start`)."""
    return int(round(block_s * sample_rate_hz))


def _disturbed(
    sd: np.ndarray, per: int, sample_rate_hz: float, block_s: float = _STD_BLOCK_S
) -> tuple[float, str]:
    """:func:`disturbed_start` from the standard deviations ``sd`` of its blocks of ``per``."""
    nb = sd.size
    if nb < 8:
        return 0.0, f"too few {block_s:g} s blocks ({nb}) to judge motion"
    late = sd[nb // 2 :]
    med = float(np.median(late))
    spread = _MAD_TO_SIGMA * float(np.median(np.abs(late - med)))
    z = NormalDist().inv_cdf(1.0 - _WARMUP_FALSE_ALARM / nb)
    limit = max(med + z * spread, _STD_MIN_RATIO * med)
    start = int(math.ceil(_START_SHARE * nb))
    bad = np.flatnonzero(sd[:start] > limit) if med > 0 else np.flatnonzero(sd[:start] > 0)
    if bad.size == 0:
        return 0.0, "no early motion beyond the settled spread"
    end_s = (int(bad[-1]) + 1) * per / sample_rate_hz
    worst = float(sd[bad].max() / med) if med > 0 else math.inf
    return end_s, (
        f"sample spread up to {worst:.3g}x the settled one in {bad.size} of the first"
        f" {start} blocks of {block_s:g} s, until {end_s:.4g} s"
    )


@dataclass(frozen=True, kw_only=True)
class StartDrift:
    """The start of a log differs from the rest: skip ``skip_s`` seconds (see the module)."""

    #: Seconds to skip: the latest end of drift or motion over the axes, rounded up.
    skip_s: float
    #: Per axis with a finding: (seconds, reason).
    axes: dict[str, tuple[float, str]]
    duration_s: float

    def text(self, *, already_skipped_s: float = 0.0) -> str:
        """The warning; ``already_skipped_s``: the log began that late in its file."""
        worst = max(self.axes, key=lambda a: self.axes[a][0])
        total = self.skip_s + already_skipped_s
        skip = _duration_text(self.skip_s)
        hint = _duration_text(total)
        where = (
            f"the {skip} after the skipped {_duration_text(already_skipped_s)}"
            if already_skipped_s > 0
            else f"the first {skip} of the log"
        )
        return (
            f"{where} differ from the rest ({worst}: {self.axes[worst][1]}"
            + (
                f"; also {', '.join(a for a in self.axes if a != worst)}"
                if len(self.axes) > 1
                else ""
            )
            + "): a warm-up, or the unit moved at the start; they bias the Allan curves: skip"
            f" them (skip_s={total:g}; on the command line --skip {hint.replace(' ', '')})"
        )


def _duration_text(seconds: float) -> str:
    if seconds >= 120.0:
        return f"{seconds / 60.0:g} min"
    return f"{seconds:g} s"


def _round_up(seconds: float) -> float:
    # to whole minutes beyond 2 min, else to 10 s: a skip a person types
    step = 60.0 if seconds > 120.0 else 10.0
    return math.ceil(seconds / step - 1e-9) * step


def drift_block(log: ImuLog) -> int:
    """Samples per block of the block-mean test of :func:`start_drift`: 60 s, or shorter so
    that the second half holds 10 independent window pairs."""
    block_s = min(_MEAN_BLOCK_S, max(log.duration_s / (2 * 2 * 5 * 10), 1.0))
    return max(1, int(round(block_s * log.sample_rate_hz)))


def start_drift(log: ImuLog, stats=None) -> StartDrift | None:
    """Warm-up drift (block means) and early motion (block spreads) of every axis of ``log``.

    Logs shorter than :data:`MIN_WARMUP_SPAN_S` are not judged (None).  The
    block-mean test uses 60 s blocks (1/20 of the record below 20 min), as the
    capture's warm-up suggestion does.  ``stats``: the axes' scan
    (:func:`imu_model.log.scan.scan_log` with blocks of :func:`drift_block` and
    :func:`motion_block` samples), which holds the block means and spreads.
    """
    span = log.duration_s
    if span < MIN_WARMUP_SPAN_S or log.n_samples < 2:
        return None
    rate = log.sample_rate_hz
    per = drift_block(log)
    nb = log.n_samples // per
    found: dict[str, tuple[float, str]] = {}
    for axis in log.axes:
        if stats is not None:
            st = stats[axis]
            if st.mean_block != per or st.std_block != motion_block(rate):
                raise InputError(
                    "stats were scanned with other blocks than start_drift's", param="stats"
                )
            drift_s, why = early_drift(st.block_means, per / rate)
            motion_s, motion_why = _disturbed(st.block_stds, st.std_block, rate)
        else:
            y = log.column(axis)
            means = y[: nb * per].reshape(nb, per).mean(axis=1)
            drift_s, why = early_drift(means, per / rate)
            motion_s, motion_why = disturbed_start(y, rate)
        if drift_s <= 0 and motion_s <= 0:
            continue
        found[axis] = (drift_s, why) if drift_s >= motion_s else (motion_s, motion_why)
    if not found:
        return None
    skip = _round_up(max(v[0] for v in found.values()))
    return StartDrift(skip_s=skip, axes=found, duration_s=span)
