"""Compiled O(N)-per-tau sums of the Allan estimators (numba).

Each kernel takes the phase (integrated rate) ``x`` of one contiguous
segment, N points with x_0 = 0 and the mean removed (docs/theory.md §2.3), and
an array of averaging factors ``ms``, and returns the *sum of squares* for
each m.  The caller divides by the term count and the normalisation, and can
therefore pool segments (docs/theory.md §7.7).

Why a compiled kernel: numpy needs three temporaries of N floats per tau,
so it is memory bound at roughly 10x the cost of one fused pass
(benchmarks/bench_allan.py).  Sums use several independent accumulators so
the additions pipeline, and for the modified variance the moving sum of
second differences is restarted exactly at a few chunk boundaries, which
both breaks the dependency chain and bounds the rounding drift of the
recursion (it is never longer than N/4 steps).

Each public kernel is a Python function that makes its result and work arrays
with numpy and hands them to its compiled loop (``_<name>``): numba compiles
every array constructor a compiled function calls as code of its own (about
0.1 s each on a first run after an install), and numpy's are already built.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit

__all__ = [
    "phase_into",
    "overlapping_sums",
    "modified_sums",
    "standard_sums",
    "block_lag1_moments",
]


@njit(cache=True, nogil=True)
def phase_into(y, mu, tau0, x):
    """x_0 = 0, x_{k+1} = tau0 sum_{i<=k} (y_i - mu): ``np.cumsum(y - mu) * tau0`` in one pass.

    numpy's cumsum adds in sequence, so these are the same doubles as the three
    numpy passes (and no temporary of N floats).
    """
    acc = 0.0
    x[0] = 0.0
    for k in range(y.shape[0]):
        acc += y[k] - mu
        x[k + 1] = acc * tau0


@njit(cache=True, inline="always")
def _d2(x, i, m):
    # second difference of the phase at lag m: tau * (ybar_{i+m} - ybar_i)
    return x[i + 2 * m] - 2.0 * x[i + m] + x[i]


@njit(cache=True, nogil=True)
def _overlapping_sums(x, ms, out):  # the loop of overlapping_sums
    n = x.shape[0]
    for k in range(ms.shape[0]):
        m = ms[k]
        n_terms = n - 2 * m
        # views at the three offsets, indexed by the loop counter alone (see modified_sums)
        p = x[0:]
        q = x[m:]
        r = x[2 * m :]
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        s3 = 0.0
        n4 = n_terms - n_terms % 4
        for i in range(0, n4, 4):
            a = r[i] - 2.0 * q[i] + p[i]
            b = r[i + 1] - 2.0 * q[i + 1] + p[i + 1]
            c = r[i + 2] - 2.0 * q[i + 2] + p[i + 2]
            d = r[i + 3] - 2.0 * q[i + 3] + p[i + 3]
            s0 += a * a
            s1 += b * b
            s2 += c * c
            s3 += d * d
        for i in range(n4, n_terms):
            a = _d2(x, i, m)
            s0 += a * a
        out[k] = (s0 + s1) + (s2 + s3)


def overlapping_sums(x, ms):
    """sum_{i=0}^{N-2m-1} (x_{i+2m} - 2 x_{i+m} + x_i)^2 for each m (docs/theory.md §2.1)."""
    out = np.zeros(ms.shape[0])
    _overlapping_sums(x, ms, out)
    return out


@njit(cache=True, nogil=True)
def _window_sum(x, j, m):
    # s_j = sum_{i=j}^{j+m-1} d2_i, computed exactly (O(m))
    w = 0.0
    for i in range(j, j + m):
        w += _d2(x, i, m)
    return w


@njit(cache=True, nogil=True)
def _modified_run(x, m, j0, j1):
    # (sum s_j^2, sum d2_j^2) over j in [j0, j1), by s_{j+1} = s_j + d2_{j+m} - d2_j
    v = _window_sum(x, j0, m)
    acc_m = 0.0
    acc_o = 0.0
    for j in range(j0, j1 - 1):
        dj = _d2(x, j, m)
        acc_m += v * v
        acc_o += dj * dj
        v = v + (_d2(x, j + m, m) - dj)
    dj = _d2(x, j1 - 1, m)
    return acc_m + v * v, acc_o + dj * dj


@njit(cache=True, nogil=True)
def _modified_sums(x, ms, mod, ovl):  # the loop of modified_sums
    n = x.shape[0]
    # np.int64(0), not the literal 0: a literal argument makes numba compile the helpers
    # once more, specialised for it (a second of a first run)
    zero = np.int64(0)
    for k in range(ms.shape[0]):
        m = ms[k]
        n_terms = n - 3 * m + 1
        if n_terms < 16 * m:
            tm, to = _modified_run(x, m, zero, n_terms)
        else:
            length = n_terms // 4
            b1 = length
            b2 = 2 * length
            b3 = 3 * length
            v0 = _window_sum(x, zero, m)
            v1 = _window_sum(x, b1, m)
            v2 = _window_sum(x, b2, m)
            v3 = _window_sum(x, b3, m)
            # Views at the offsets 0, m, 2m, 3m of each chunk, indexed by the loop
            # counter alone: LLVM then needs no per-access offset arithmetic or
            # negative-index check and shares the loads of x_{t+m}, x_{t+2m} between
            # d2_t and d2_{t+m} (bit-identical sums, 1.5x faster, bench_allan.py).
            p0, q0, r0, s0 = x[0:], x[m:], x[2 * m :], x[3 * m :]
            p1, q1, r1, s1 = x[b1:], x[b1 + m :], x[b1 + 2 * m :], x[b1 + 3 * m :]
            p2, q2, r2, s2 = x[b2:], x[b2 + m :], x[b2 + 2 * m :], x[b2 + 3 * m :]
            p3, q3, r3, s3 = x[b3:], x[b3 + m :], x[b3 + 2 * m :], x[b3 + 3 * m :]
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            a3 = 0.0
            o0 = 0.0
            o1 = 0.0
            o2 = 0.0
            o3 = 0.0
            for t in range(length - 1):
                xa, xb = q0[t], r0[t]
                d0 = xb - 2.0 * xa + p0[t]
                e0 = s0[t] - 2.0 * xb + xa  # d2_{t+m}
                xa, xb = q1[t], r1[t]
                d1 = xb - 2.0 * xa + p1[t]
                e1 = s1[t] - 2.0 * xb + xa
                xa, xb = q2[t], r2[t]
                d2 = xb - 2.0 * xa + p2[t]
                e2 = s2[t] - 2.0 * xb + xa
                xa, xb = q3[t], r3[t]
                d3 = xb - 2.0 * xa + p3[t]
                e3 = s3[t] - 2.0 * xb + xa
                a0 += v0 * v0
                a1 += v1 * v1
                a2 += v2 * v2
                a3 += v3 * v3
                o0 += d0 * d0
                o1 += d1 * d1
                o2 += d2 * d2
                o3 += d3 * d3
                v0 = v0 + (e0 - d0)
                v1 = v1 + (e1 - d1)
                v2 = v2 + (e2 - d2)
                v3 = v3 + (e3 - d3)
            t = length - 1
            d0 = _d2(x, t, m)
            d1 = _d2(x, b1 + t, m)
            d2 = _d2(x, b2 + t, m)
            d3 = _d2(x, b3 + t, m)
            tm = (a0 + v0 * v0 + a1 + v1 * v1) + (a2 + v2 * v2 + a3 + v3 * v3)
            to = (o0 + d0 * d0 + o1 + d1 * d1) + (o2 + d2 * d2 + o3 + d3 * d3)
            if 4 * length < n_terms:
                rm, ro = _modified_run(x, m, 4 * length, n_terms)
                tm += rm
                to += ro
        # the overlapping sum runs m - 1 terms further than the modified one
        for i in range(n_terms, n - 2 * m):
            d = _d2(x, i, m)
            to += d * d
        mod[k] = tm
        ovl[k] = to


def modified_sums(x, ms):
    """Modified and overlapping sums in one pass: returns (mod, ovl), each of shape (len(ms),).

    mod[k] = sum_{j=0}^{N-3m} s_j^2 with s_j = sum_{i=j}^{j+m-1} d2_i (docs/theory.md §2.2-2.3),
    ovl[k] = sum_{i=0}^{N-2m-1} d2_i^2 (the overlapping sum, which needs the same d2_i),
    where d2_i = x_{i+2m} - 2 x_{i+m} + x_i.

    The recursion s_{j+1} = s_j + d2_{j+m} - d2_j is equivalent to the third
    difference of the double cumulative sum but keeps the magnitudes of s
    (a double cumulative sum loses ~N^1.5 eps relative, docs/theory.md §2.3).
    When the exact restarts are cheap (N - 3m + 1 >= 16 m: at most a fifth more
    work, for four independent chains) the j range is cut
    into four chunks that start from an exact O(m) sum and run interleaved.
    """
    mod = np.zeros(ms.shape[0])
    ovl = np.zeros(ms.shape[0])
    _modified_sums(x, ms, mod, ovl)
    return mod, ovl


@njit(cache=True, nogil=True)
def _standard_sums(x, ms, out):  # the loop of standard_sums
    n = x.shape[0]
    for k in range(ms.shape[0]):
        m = ms[k]
        n_terms = (n - 1) // m - 1
        s = 0.0
        for t in range(n_terms):
            d = _d2(x, t * m, m)
            s += d * d
        out[k] = s


def standard_sums(x, ms):
    """Non-overlapping sums: sum_k (x_{(k+2)m} - 2 x_{(k+1)m} + x_{km})^2 for each m.

    k runs over 0 .. floor((N-1)/m) - 2.
    """
    out = np.zeros(ms.shape[0])
    _standard_sums(x, ms, out)
    return out


#: Points of ``c`` that every averaging factor of :func:`block_lag1_moments` reads before the
#: next part (512 KB): the strided reads of all m then come from the core's cache, and the
#: record streams from memory once instead of once per m.
MOMENT_PART = 65536

#: Values :func:`block_lag1_moments` gives per averaging factor.
MOMENTS = 18


@njit(cache=True, nogil=True)
def _block_lag1_moments(c, ms, out, st):  # the loop of block_lag1_moments
    k_n = ms.shape[0]
    for i in range(k_n):
        m = ms[i]
        b0 = c[m] - c[0]
        b1 = c[2 * m] - c[m]
        b2 = c[3 * m] - c[2 * m]
        z0 = b1 - b0
        z1 = b2 - b1
        w0 = z1 - z0
        q = 13 * i
        st[q] = c[m] + c[2 * m]
        st[q + 1] = b0 * b0 + b1 * b1 + b2 * b2
        st[q + 2] = b0 * b1 + b1 * b2
        st[q + 3] = z0 * z0 + z1 * z1
        st[q + 4] = z0 * z1
        st[q + 5] = w0 * w0
        st[q + 6] = 0.0
        st[q + 7] = b2
        st[q + 8] = z1
        st[q + 9] = w0
        st[q + 10] = c[3 * m]
        st[q + 11] = b1  # b_{k-2}, z_{k-2}: the second-to-last values at the end
        st[q + 12] = z0
        o = MOMENTS * i
        out[o + 9] = b0
        out[o + 10] = b1
        out[o + 13] = z0
        out[o + 14] = z1
    size = c.shape[0]
    for lo in range(0, size, MOMENT_PART):
        hi = lo + MOMENT_PART
        if hi > size:
            hi = size
        for i in range(k_n):
            m = ms[i]
            # the edges c_{(k+1) m}, k = 3 ... n - 1, that lie in [lo, hi): count of them
            first = (lo + m - 1) // m * m
            if first < 4 * m:
                first = 4 * m
            stop = (size - 1) // m * m + 1
            if stop > hi:
                stop = hi
            count = (stop - first + m - 1) // m
            if count <= 0:
                continue
            q = 13 * i
            inner = st[q]
            bb = st[q + 1]
            blag = st[q + 2]
            zz = st[q + 3]
            zlag = st[q + 4]
            ww = st[q + 5]
            wlag = st[q + 6]
            bp = st[q + 7]
            zp = st[q + 8]
            wp = st[q + 9]
            e0 = st[q + 10]
            bq = st[q + 11]
            zq = st[q + 12]
            j = first
            for _ in range(count):
                e1 = c[j]
                j += m
                inner += e0
                b = e1 - e0
                e0 = e1
                z = b - bp
                w = z - zp
                bb += b * b
                blag += bp * b
                zz += z * z
                zlag += zp * z
                ww += w * w
                wlag += wp * w
                bq = bp
                zq = zp
                bp = b
                zp = z
                wp = w
            st[q] = inner
            st[q + 1] = bb
            st[q + 2] = blag
            st[q + 3] = zz
            st[q + 4] = zlag
            st[q + 5] = ww
            st[q + 6] = wlag
            st[q + 7] = bp
            st[q + 8] = zp
            st[q + 9] = wp
            st[q + 10] = e0
            st[q + 11] = bq
            st[q + 12] = zq
    for i in range(k_n):
        m = ms[i]
        n = (size - 1) // m
        q = 13 * i
        o = MOMENTS * i
        out[o] = n
        out[o + 1] = c[n * m]
        for v in range(7):  # inner and the six sums
            out[o + 2 + v] = st[q + v]
        out[o + 11] = st[q + 11]
        out[o + 12] = st[q + 7]
        out[o + 15] = st[q + 12]
        out[o + 16] = st[q + 8]
        out[o + 17] = c[0]


def block_lag1_moments(c, ms):
    """The sums the lag-1 noise identification needs, for block sums of m samples, in one pass.

    ``c`` is a cumulative sum (any c_0) and, for each m = ms[i], the block sums are
    ``b_k = c_{(k+1)m} - c_{km}``, k < n = (len(c) - 1) // m (n >= 4), with their
    first and second differences ``z_k = b_{k+1} - b_k`` and ``w_k = z_{k+1} - z_k``.
    Returns MOMENTS values per m, ``out[MOMENTS i : MOMENTS (i + 1)]``: n, c_{nm},
    sum_{j=1}^{n-1} c_{jm}, then for b, z and w each ``sum v_k^2`` and
    ``sum v_k v_{k+1}``, then b_0, b_1, b_{n-2}, b_{n-1}, z_0, z_1, z_{n-3}, z_{n-2},
    and c_0.  The differences are the doubles numpy's subtract gives; the sums run
    in sequence (no temporaries, no strided copies).

    Every m walks ``c`` one part (:data:`MOMENT_PART` points) at a time, carrying
    its sums from part to part: the same operations in the same order as one m
    at a time, so the same doubles.
    """
    k_n = ms.shape[0]
    out = np.empty(MOMENTS * k_n)
    # per m the loop state: inner, bb, blag, zz, zlag, ww, wlag, bp, zp, wp, e0, bq, zq
    st = np.empty(13 * k_n)
    _block_lag1_moments(c, ms, out, st)
    return out
