"""One pass over a log's samples for every data check, chunk by chunk.

The data checks of a static log (:mod:`imu_model.log.sanity` units and
representability, :mod:`imu_model.log.drift` the start, :mod:`imu_model.log.quality`
stuck and saturated axes) need a handful of facts per axis: the extremes, the
mean, the spread of first differences, the means and spreads of blocks of
samples, the runs of equal consecutive samples, and how often the extremes are
taken.  :class:`AxisScan` gathers them from consecutive chunks of one axis
(its memory is the chunk's, plus the per-block statistics), so that a log held
out of core is checked over its whole length, and an in-memory log is checked
in one pass with a few vectorised operations instead of a sort per check.

Two facts are needed only when a rare pattern is present and are then found by a
second pass (:func:`scan_log` does it): the counts of the values next to an
extreme taken at least ``SATURATION_MIN_COUNT`` times (the saturation test), and
the count of every distinct value when a run of equal samples lasts at least the
stuck test's shortest run (the stuck test).  The second needs memory for the
distinct values of the axis (a quantized sensor has a few thousand).

.. autosummary::
   AxisScan
   AxisStats
   scan_log
   equal_runs
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["AxisScan", "AxisStats", "scan_log", "equal_runs", "SCAN_CHUNK"]

#: Rows per chunk of a scan, in memory and out of core: its temporaries (the differences,
#: the comparisons, the deviations of the blocks; 512 kB per axis) stay in the processor's
#: cache, where one pass of the whole column at once would fault in a fresh 80 MB for each
#: of them (1e7 samples: 0.5 s against 0.09 s), and both kinds of log get the same sums.
SCAN_CHUNK = 1 << 16


def equal_runs(y: np.ndarray, diff: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(start, length) of every run of at least two equal consecutive samples of ``y``.

    From the zeros of the first difference (for finite samples ``a - b == 0`` exactly
    when ``a == b``, gradual underflow included): a noisy axis has few, so this costs one
    difference and one comparison instead of listing every run.  ``diff``: ``np.diff(y)``
    when the caller has it.
    """
    y = np.asarray(y)
    if y.size < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    z = np.flatnonzero(y[1:] == y[:-1] if diff is None else diff == 0)
    if z.size == 0:
        return z, z
    brk = np.flatnonzero(np.diff(z) != 1)
    first = np.concatenate(([0], brk + 1))
    last = np.concatenate((brk, [z.size - 1]))
    return z[first], z[last] - z[first] + 2


class _Blocks:
    """A statistic of consecutive blocks of ``per`` samples, fed chunk by chunk."""

    def __init__(self, per: int, n_blocks: int, stat: Callable[[np.ndarray], np.ndarray]):
        self.per, self.n_blocks, self.stat = per, n_blocks, stat
        self.values = np.empty(max(n_blocks, 0))
        self.done = 0
        self.carry = np.zeros(0)

    def add(self, y: np.ndarray) -> None:
        if self.done >= self.n_blocks:
            return
        if self.carry.size:
            y = np.concatenate((self.carry, y))
        k = min(y.size // self.per, self.n_blocks - self.done)
        if k:
            # a row's mean and spread depend on that row alone: the same numbers as one
            # reshape of the whole axis
            self.values[self.done : self.done + k] = self.stat(
                y[: k * self.per].reshape(k, self.per)
            )
            self.done += k
        self.carry = np.array(y[k * self.per :]) if self.done < self.n_blocks else np.zeros(0)


def _block_mean(b: np.ndarray) -> np.ndarray:
    return b.mean(axis=1)


def _block_std(b: np.ndarray) -> np.ndarray:
    return b.std(axis=1)


@dataclass
class AxisStats:
    """What a scan of one axis found (see the module docstring)."""

    n: int
    min: float
    max: float
    mean: float
    #: Standard deviation of the first differences (0 below 3 samples).
    diff_std: float
    #: Runs of at least ``run_floor`` equal samples: start, length, value.
    run_starts: np.ndarray
    run_lengths: np.ndarray
    run_values: np.ndarray
    run_floor: int
    #: Samples at the largest and at the smallest value.
    n_at_max: int
    n_at_min: int
    #: Block means of ``mean_block`` samples and block spreads of ``std_block`` samples.
    mean_block: int
    block_means: np.ndarray
    std_block: int
    block_stds: np.ndarray
    #: Filled by the second pass when needed (scan_log): value -> count near each extreme,
    #: the runs at each extreme (count, longest), and the counts of every distinct value.
    top: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    extreme_runs: dict[str, tuple[int, int]] = field(default_factory=dict)
    value_counts: np.ndarray | None = None


class AxisScan:
    """The first pass of :func:`scan_log` over one axis, chunk by chunk (``add``)."""

    def __init__(self, n: int, *, run_floor: int, mean_block: int, std_block: int) -> None:
        self.n, self.run_floor = int(n), max(int(run_floor), 2)
        self.seen = 0
        self.lo, self.hi = math.inf, -math.inf
        self.n_lo = self.n_hi = 0
        self.total = 0.0
        self.d_sum = self.d_sq = 0.0
        self.last: float | None = None
        self.first: float | None = None
        # the run of equal samples the previous chunk ended in: (start, length, value)
        self.open_run: tuple[int, int, float] | None = None
        self.runs: list[tuple[int, int, float]] = []
        self.mean_block, self.std_block = int(mean_block), int(std_block)
        self.means = _Blocks(self.mean_block, self.n // max(self.mean_block, 1), _block_mean)
        nb = self.n // self.std_block if self.std_block >= 2 else 0
        self.stds = _Blocks(max(self.std_block, 1), nb, _block_std)

    def add(self, y: np.ndarray) -> None:
        y = np.asarray(y, dtype=np.float64)
        if y.size == 0:
            return
        # values beyond what float64 can square are a finding of check_representable, which
        # reads the extremes of this scan: its sums may overflow meanwhile
        with np.errstate(over="ignore", invalid="ignore"):
            self._add(y)

    def _add(self, y: np.ndarray) -> None:
        lo, hi = float(y.min()), float(y.max())
        if lo < self.lo:
            self.lo, self.n_lo = lo, 0
        if lo == self.lo:
            self.n_lo += int(np.count_nonzero(y == lo))
        if hi > self.hi:
            self.hi, self.n_hi = hi, 0
        if hi == self.hi:
            self.n_hi += int(np.count_nonzero(y == hi))
        self.total += float(np.sum(y))
        if self.last is not None:
            # the difference across the chunk boundary
            d0 = float(y[0]) - self.last
            self.d_sum += d0
            self.d_sq += d0 * d0
        d = None
        if y.size > 1:
            d = np.diff(y)
            self.d_sum += float(np.sum(d))
            self.d_sq += float(d @ d)
        # finite samples: a zero difference is an equal pair (a column with infinities is
        # refused by check_representable)
        self._runs(y, d if np.isfinite(self.d_sq) else None)
        self.means.add(y)
        self.stds.add(y)
        if self.first is None:
            self.first = float(y[0])
        self.last = float(y[-1])
        self.seen += y.size

    def _runs(self, y: np.ndarray, d: np.ndarray | None) -> None:
        off = self.seen
        starts, lengths = equal_runs(y, d)
        op = self.open_run
        if op is not None:
            if float(y[0]) == op[2]:
                # the run the previous chunk ended in goes on into this one
                head = 1
                if starts.size and starts[0] == 0:
                    head = int(lengths[0])
                    starts, lengths = starts[1:], lengths[1:]
                op = (op[0], op[1] + head, op[2])
                if head == y.size:
                    self.open_run = op
                    return
            self._close(op)
        # the run this chunk ends in stays open for the next chunk
        if starts.size and starts[-1] + lengths[-1] == y.size:
            self.open_run = (off + int(starts[-1]), int(lengths[-1]), float(y[-1]))
            starts, lengths = starts[:-1], lengths[:-1]
        else:
            self.open_run = (off + y.size - 1, 1, float(y[-1]))
        keep = lengths >= self.run_floor
        for s, length in zip(starts[keep], lengths[keep], strict=True):
            self.runs.append((off + int(s), int(length), float(y[s])))

    def _close(self, run: tuple[int, int, float]) -> None:
        if run[1] >= self.run_floor:
            self.runs.append(run)

    def finish(self) -> AxisStats:
        if self.open_run is not None:
            self._close(self.open_run)
            self.open_run = None
        n = self.seen
        m = n - 1
        mean_d = self.d_sum / m if m >= 2 else 0.0
        # a product, not ** 2: a float ** that overflows raises, a product gives inf
        dvar = self.d_sq / m - mean_d * mean_d if m >= 2 else 0.0
        runs = sorted(self.runs)
        return AxisStats(
            n=n,
            min=self.lo,
            max=self.hi,
            mean=self.total / n if n else math.nan,
            diff_std=math.sqrt(max(dvar, 0.0)),
            run_starts=np.array([r[0] for r in runs], dtype=np.int64),
            run_lengths=np.array([r[1] for r in runs], dtype=np.int64),
            run_values=np.array([r[2] for r in runs], dtype=np.float64),
            run_floor=self.run_floor,
            n_at_max=self.n_hi,
            n_at_min=self.n_lo,
            mean_block=self.mean_block,
            block_means=self.means.values[: self.means.done],
            std_block=self.std_block,
            block_stds=self.stds.values[: self.stds.done],
        )


def _chunks(samples, j: int, n: int, chunk: int | None, release=None) -> Iterable[np.ndarray]:
    """Column ``j`` of ``samples`` in chunks (contiguous copies; the whole column for None)."""
    if chunk is None:
        yield np.ascontiguousarray(samples[:, j], dtype=np.float64)
        return
    for a in range(0, n, chunk):
        view = samples[a : min(a + chunk, n), j]
        y = np.array(view, dtype=np.float64)
        if release is not None:
            release(view)
        yield y


def _top_distinct(parts: Iterable[np.ndarray], side: str, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest (``side="high"``) or smallest distinct values and their counts,
    merged over chunks: a value among the k extreme distinct values of the whole axis is
    among the k extreme distinct values of every chunk that holds it, so the merge is exact."""
    vals = np.zeros(0)
    cnts = np.zeros(0, np.int64)
    for y in parts:
        v, c = np.unique(y, return_counts=True)
        sl = slice(-k, None) if side == "high" else slice(0, k)
        allv = np.concatenate((vals, v[sl]))
        allc = np.concatenate((cnts, c[sl]))
        u, inv = np.unique(allv, return_inverse=True)
        s = np.bincount(inv, weights=allc).astype(np.int64)
        vals, cnts = u[sl], s[sl]
    return vals, cnts


def _value_counts(parts: Iterable[np.ndarray]) -> np.ndarray:
    """The count of every distinct value over the chunks (memory: the distinct values)."""
    vals, cnts = [], []
    for y in parts:
        v, c = np.unique(y, return_counts=True)
        vals.append(v)
        cnts.append(c)
    _, inv = np.unique(np.concatenate(vals), return_inverse=True)
    return np.bincount(inv, weights=np.concatenate(cnts)).astype(np.int64)


def _mask_runs(parts: Iterable[np.ndarray], value: float) -> tuple[int, int]:
    """(number of runs, longest run) of samples equal to ``value``, over the chunks."""
    count = longest = current = 0
    for y in parts:
        at = (y == value).astype(np.int8)
        if not at.any():
            current = 0
            continue
        edges = np.diff(np.concatenate(([0], at, [0])))
        starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        lengths = stops - starts
        if current and starts[0] == 0:
            lengths[0] += current  # the run goes on from the previous chunk
            count -= 1
        count += starts.size
        longest = max(longest, int(lengths.max()))
        current = int(lengths[-1]) if stops[-1] == y.size else 0
    return count, longest


def scan_log(
    samples,
    *,
    run_floor: int,
    mean_block: int,
    std_block: int,
    saturation_min_count: int,
    neighbours: int,
    chunk: int | None = SCAN_CHUNK,
    release: Callable[[np.ndarray], None] | None = None,
) -> list[AxisStats]:
    """Scan every column of ``samples`` (an (n, axes) array or memory map).

    ``chunk`` rows at a time (default :data:`SCAN_CHUNK`; None: each column at once, which
    faults in a column's worth of memory per temporary); ``release(rows)`` is called on each
    chunk of rows once read (to give back the pages of a memory map).  Then the second pass
    where needed (the module docstring): the counts near an extreme taken
    ``saturation_min_count`` times or more, and every value's count when a run of
    ``run_floor`` equal samples exists.
    """
    n, k = samples.shape
    kw = {"run_floor": run_floor, "mean_block": mean_block, "std_block": std_block}
    scans = [AxisScan(n, **kw) for _ in range(k)]
    if chunk is None:
        for j in range(k):
            for y in _chunks(samples, j, n, None):
                scans[j].add(y)
    else:
        for a in range(0, n, chunk):
            rows = samples[a : min(a + chunk, n)]
            block = np.array(rows, dtype=np.float64)
            if release is not None:
                release(rows)
            for j in range(k):
                scans[j].add(block[:, j])
    out = [sc.finish() for sc in scans]

    def parts(j: int) -> Iterable[np.ndarray]:
        return _chunks(samples, j, n, chunk, release)

    for j, st in enumerate(out):
        if st.max > st.min:
            for side, count, value in (("high", st.n_at_max, st.max), ("low", st.n_at_min, st.min)):
                if count >= saturation_min_count:
                    st.top[side] = _top_distinct(parts(j), side, neighbours + 1)
                    st.extreme_runs[side] = _mask_runs(parts(j), value)
        if st.run_lengths.size:
            st.value_counts = np.array([n]) if st.max == st.min else _value_counts(parts(j))
    return out
