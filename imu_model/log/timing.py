"""Timestamp checks for logs with a time column (docs/theory.md §7.7).

The Allan estimators assume uniform sampling.  A time column lets us check
that assumption before any statistic is computed:

* **backward step** ``t[i] - t[i-1] < 0`` (non-monotonic time: a clock reset,
  concatenated files);
* **duplicated sample** ``t[i] - t[i-1] == 0`` (a record written twice);
* **gap** ``t[i] - t[i-1] > gap_factor * median step`` (dropped samples;
  the default factor 1.5 flags a single missing sample, whose step is 2x).

These functions are pure: arrays in, frozen reports out, no I/O and no
knowledge of files.  The readers in :mod:`imu_model.io` turn sample indices
into file line numbers and decide whether to refuse the log or to split it
(:func:`split_plan`): duplicates are dropped and every gap or backward step
starts a new contiguous segment, so that the Allan sums and term counts can
be computed per segment and pooled, which keeps the estimate unbiased
(docs/theory.md §7.7; long gaps are never interpolated).

.. autosummary::
   check_timestamps
   split_plan
   TimingReport
   SplitPlan
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._arrays import FloatArray, readonly
from ..exceptions import InputError

__all__ = ["GAP_FACTOR", "TimingReport", "SplitPlan", "check_timestamps", "split_plan"]

#: A step longer than this many median steps is a gap: a single missing sample makes a step of
#: 2 median steps, while timestamp jitter below half a step is not one (docs/theory.md §7.7).
GAP_FACTOR = 1.5

IntArray = NDArray[np.int64]


@dataclass(frozen=True, kw_only=True, eq=False)
class TimingReport:
    """What :func:`check_timestamps` found in a time column.

    Every index is that of the *later* sample of the offending step, i.e.
    ``i`` for the step ``t[i] - t[i-1]`` (so ``i >= 1``).

    Attributes
    ----------
    n_samples : int
        Length of the time column.
    median_step_s : float
        Median of all steps ``t[i] - t[i-1]``, s (NaN for fewer than 2 samples).
    gap_factor : float
        A step larger than ``gap_factor * median_step_s`` is a gap.
    backward, duplicates, gaps : ndarray of int64
        Sample indices of backward steps (< 0), duplicated samples (== 0) and
        gaps, each in increasing order.
    backward_steps_s, gap_steps_s : ndarray of float64
        The steps at ``backward`` and ``gaps``, s.
    """

    n_samples: int
    median_step_s: float
    gap_factor: float
    backward: IntArray
    duplicates: IntArray
    gaps: IntArray
    backward_steps_s: FloatArray
    gap_steps_s: FloatArray

    @property
    def ok(self) -> bool:
        """True when the time column is uniform (no backward step, duplicate or gap)."""
        return self.backward.size == 0 and self.duplicates.size == 0 and self.gaps.size == 0

    def occurrences(self, limit: int | None = None) -> list[tuple[int, str, float]]:
        """All problems as ``(index, kind, step_s)`` in index order, at most ``limit``.

        ``kind`` is ``"backward"``, ``"duplicate"`` or ``"gap"``.
        """
        items = [
            (int(i), "backward", float(s))
            for i, s in zip(self.backward, self.backward_steps_s, strict=True)
        ]
        items += [(int(i), "duplicate", 0.0) for i in self.duplicates]
        items += [
            (int(i), "gap", float(s)) for i, s in zip(self.gaps, self.gap_steps_s, strict=True)
        ]
        items.sort()
        return items if limit is None else items[:limit]


@dataclass(frozen=True, kw_only=True, eq=False)
class SplitPlan:
    """How to repair a log whose time column has problems.

    Attributes
    ----------
    keep : ndarray of bool, shape (n_samples,)
        Rows to keep (duplicated samples are dropped).
    segments : tuple of (start, stop)
        Contiguous segments as half-open ranges of the *kept* rows; a gap or a
        backward step starts a new segment.
    n_dropped : int
        Rows dropped (``n_samples - keep.sum()``).
    """

    keep: NDArray[np.bool_]
    segments: tuple[tuple[int, int], ...]
    n_dropped: int


def check_timestamps(
    time: ArrayLike,
    *,
    gap_factor: float = GAP_FACTOR,
    chunk: int | None = None,
    release: Callable[[np.ndarray], None] | None = None,
) -> TimingReport:
    """Find backward steps, duplicated samples and gaps in a time column.

    Parameters
    ----------
    time : array_like, shape (n_samples,)
        Sample times, s, finite.
    gap_factor : float
        A step longer than ``gap_factor`` times the median step is a gap;
        must be > 1.
    chunk : int, optional
        Read ``time`` this many samples at a time (a memory map of a log larger than
        memory): the memory is then that of a chunk and of the problems found, not
        17 bytes per sample; the report is the same, bit for bit (:func:`_streamed`).
    release : callable, optional
        With ``chunk``: called on each part of ``time`` once read (to give back the pages
        of a memory map, which would otherwise stay resident).

    Returns
    -------
    TimingReport

    Raises
    ------
    InputError
        If ``time`` is not a finite 1-D array, ``gap_factor <= 1``, or the
        median step is not positive (then no sample period can be derived:
        most steps are duplicates or go backwards).
    """
    t = np.asarray(time, dtype=np.float64)
    if t.ndim != 1:
        raise InputError(f"time must be a 1-D array; got shape {t.shape}")
    gap_factor = float(gap_factor)
    if not gap_factor > 1.0:
        raise InputError(f"gap_factor must be > 1; got {gap_factor!r}")
    empty_i = readonly(np.zeros(0, dtype=np.int64))
    empty_f = readonly(np.zeros(0, dtype=np.float64))
    if t.size < 2:
        return TimingReport(
            n_samples=int(t.size),
            median_step_s=float("nan"),
            gap_factor=gap_factor,
            backward=empty_i,
            duplicates=empty_i,
            gaps=empty_i,
            backward_steps_s=empty_f,
            gap_steps_s=empty_f,
        )
    if chunk is not None:
        return _streamed(time, gap_factor, max(int(chunk), 2), release)
    step = np.diff(t)
    if not np.isfinite(step).all():
        bad = int(np.flatnonzero(~np.isfinite(step))[0])
        raise InputError(
            f"time must be finite; time[{bad}:{bad + 2}] = {t[bad : bad + 2].tolist()}"
        )
    # Indices k of step[k] = t[k+1] - t[k]; reported as the later sample k + 1.
    backward = np.flatnonzero(step < 0.0)
    duplicates = np.flatnonzero(step == 0.0)
    # Median in place (np.median would copy the steps: 138 MB for a 24 h log at 200 Hz).
    m = step.size
    step.partition([(m - 1) // 2, m // 2])
    med = float(0.5 * (step[(m - 1) // 2] + step[m // 2]))
    del step
    if not med > 0.0:
        raise InputError(
            f"the median time step is {med!r} s: most timestamps repeat or go backwards, "
            "so no sample period can be derived from the time column"
        )
    gaps = np.flatnonzero(np.diff(t) > gap_factor * med)
    return TimingReport(
        n_samples=int(t.size),
        median_step_s=med,
        gap_factor=gap_factor,
        backward=readonly(backward + 1),
        duplicates=readonly(duplicates + 1),
        gaps=readonly(gaps + 1),
        backward_steps_s=readonly(t[backward + 1] - t[backward]),
        gap_steps_s=readonly(t[gaps + 1] - t[gaps]),
    )


def _chunk_steps(time, chunk: int, release=None):
    """(k0, steps t[k0+1 ..] - t[k0 ..]) of consecutive chunks, each overlapping the previous
    by one sample: the same floats as one ``np.diff`` of the whole column."""
    n = int(time.shape[0])
    for a in range(0, n - 1, chunk):
        b = min(a + chunk + 1, n)
        part = time[a:b]
        step = np.diff(np.asarray(part, dtype=np.float64))
        if release is not None:
            release(part)
        yield a, step


#: Steps sampled (evenly spaced) to bracket the median before the exact pass.
_MEDIAN_SAMPLE = 1 << 16

#: Half-width of the bracket around the median, in quantile: the rank of a sample quantile
#: of s steps scatters by sqrt(0.25 / s) = 0.002 for s = 2^16; 5 of those either side.
_MEDIAN_BRACKET = 0.01


def _streamed(time, gap_factor: float, chunk: int, release=None) -> TimingReport:
    """:func:`check_timestamps` in two passes over chunks of the column.

    Pass 1: the finite check, the backward steps and duplicates (few), and an evenly spaced
    sample of the steps whose quantiles 0.5 -+ ``_MEDIAN_BRACKET`` bracket the median.
    Pass 2: the steps below, at and above the bracket counted, those inside kept (about
    2 % of them), so that the median of all steps is found exactly by its rank; and the
    candidate gaps (steps beyond ``gap_factor`` times the bracket's low end), filtered by the
    median.  A bracket that misses the median (a column built to defeat the sample) is
    widened to the whole range of the steps.
    """
    n = int(time.shape[0])
    m = n - 1
    backward, duplicates, sample = [], [], []
    stride = max(1, m // _MEDIAN_SAMPLE)
    lo_all, hi_all = np.inf, -np.inf
    for k0, step in _chunk_steps(time, chunk, release):
        bad = np.flatnonzero(~np.isfinite(step))
        if bad.size:
            i = k0 + int(bad[0])
            raise InputError(
                f"time must be finite; time[{i}:{i + 2}] = {np.asarray(time[i : i + 2]).tolist()}"
            )
        backward.append(k0 + np.flatnonzero(step < 0.0))
        duplicates.append(k0 + np.flatnonzero(step == 0.0))
        first = (-k0) % stride
        sample.append(step[first::stride].copy())  # a copy: a view would keep the chunk
        lo_all, hi_all = min(lo_all, float(step.min())), max(hi_all, float(step.max()))
    back = np.concatenate(backward)
    dups = np.concatenate(duplicates)
    smp = np.sort(np.concatenate(sample))
    r1, r2 = (m - 1) // 2, m // 2
    q = (np.array([0.5 - _MEDIAN_BRACKET, 0.5 + _MEDIAN_BRACKET]) * (smp.size - 1)).round()
    bounds = [(float(smp[int(q[0])]), float(smp[int(q[1])])), (lo_all, hi_all)]
    for lo, hi in bounds:
        below = at_lo = at_hi = 0
        inside, cand = [], []
        for k0, step in _chunk_steps(time, chunk, release):
            below += int(np.count_nonzero(step < lo))
            at_lo += int(np.count_nonzero(step == lo))
            at_hi += int(np.count_nonzero(step == hi)) if hi != lo else 0
            inside.append(step[(step > lo) & (step < hi)])
            if lo > 0:  # a step beyond gap_factor * median is beyond gap_factor * lo
                c = np.flatnonzero(step > gap_factor * lo)
                cand.append((k0 + c, step[c]))
        mid = np.concatenate(inside)
        order = [(lo, at_lo), (None, mid.size), (hi, at_hi)]

        def at_rank(r: int, order=order, below=below, mid=mid):
            r -= below
            if r < 0:
                return None
            for value, count in order:
                if r < count:
                    return value if value is not None else float(np.partition(mid, r)[r])
                r -= count
            return None

        v1, v2 = at_rank(r1), at_rank(r2)
        if v1 is not None and v2 is not None:
            break
    med = float(0.5 * (v1 + v2))
    if not med > 0.0:
        raise InputError(
            f"the median time step is {med!r} s: most timestamps repeat or go backwards, "
            "so no sample period can be derived from the time column"
        )
    if not lo > 0:  # no candidates kept: one more pass, with the median
        cand = []
        for k0, step in _chunk_steps(time, chunk, release):
            c = np.flatnonzero(step > gap_factor * med)
            cand.append((k0 + c, step[c]))
    idx = np.concatenate([c[0] for c in cand] or [np.zeros(0, np.int64)])
    steps = np.concatenate([c[1] for c in cand] or [np.zeros(0)])
    is_gap = steps > gap_factor * med
    gaps, gap_steps = idx[is_gap], steps[is_gap]
    t = time
    return TimingReport(
        n_samples=n,
        median_step_s=med,
        gap_factor=gap_factor,
        backward=readonly(back + 1),
        duplicates=readonly(dups + 1),
        gaps=readonly(gaps + 1),
        backward_steps_s=readonly(
            np.asarray(t[back + 1], dtype=np.float64) - np.asarray(t[back], dtype=np.float64)
        ),
        gap_steps_s=readonly(gap_steps),
    )


def split_plan(report: TimingReport) -> SplitPlan:
    """Rows to keep and contiguous segments for a log with timestamp problems.

    Duplicated samples (step 0) are dropped; each gap and each backward step
    starts a new segment.  Statistics are then computed per segment and the
    sums and term counts pooled (docs/theory.md §7.7).

    Parameters
    ----------
    report : TimingReport
        From :func:`check_timestamps`.

    Returns
    -------
    SplitPlan
        ``segments`` is empty when the log needs no split (one segment).
    """
    n = report.n_samples
    keep = np.ones(n, dtype=bool)
    keep[report.duplicates] = False
    breaks = np.union1d(report.gaps, report.backward)
    if breaks.size == 0:
        segments: tuple[tuple[int, int], ...] = ()
    else:
        # Position of each break among the kept rows: the rows before it less the duplicates
        # before it (from the sorted duplicates, not a cumulative sum of 8 bytes per row).
        starts = breaks - np.searchsorted(report.duplicates, breaks, side="left")
        edges = np.concatenate(([0], starts, [n - report.duplicates.size]))
        segments = tuple(
            (int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a
        )
    return SplitPlan(keep=readonly(keep), segments=segments, n_dropped=int(n - keep.sum()))
