"""Compiled pieces of the memory-bounded Allan engine (:mod:`imu_model.allan.bounded`).

Each works on a part of the phase (a window, a block of rows, a run of block
edges) and carries its state from one part to the next, so that the phase never
has to be in memory as a whole.  The arithmetic of every term is the in-memory
kernels' (:mod:`imu_model.allan._kernels`, :mod:`imu_model.allan._lanes`),
operation by operation; what differs is only where a moving sum is restarted
exactly and in which order partial sums are added (rounding, docs/theory.md §2.3).
"""

from __future__ import annotations

import numpy as np

from .._jit import njit
from ._kernels import _d2, _modified_run
from ._lanes import lane_sums

__all__ = [
    "phase_carry",
    "interleave_at",
    "chunk_lanes",
    "chunk_scalar",
    "edges_feed",
    "EDGE_STATE",
    "prefix_dd",
    "starts_dd",
    "rows_block",
]

#: Length of the state array of :func:`edges_feed`.
EDGE_STATE = 32


@njit(cache=True, nogil=True)
def phase_carry(y, mu, tau0, acc, x):
    """x_k = tau0 (acc + sum_{i<=k} (y_i - mu)), returns the new acc.

    :func:`imu_model.allan._kernels.phase_into` over several calls: the running
    sum is carried, so the doubles are those of one call over the whole record.
    """
    for k in range(y.shape[0]):
        acc += y[k] - mu
        x[k] = acc * tau0
    return acc


@njit(cache=True, nogil=True)
def interleave_at(w, lc, xt):
    """``xt[8 t + c] = w[c lc + t]`` (zero past the end of w): lanes starting every ``lc``."""
    n = w.shape[0]
    for t in range(xt.shape[0] // 8):
        for c in range(8):
            i = c * lc + t
            xt[8 * t + c] = w[i] if i < n else 0.0


def chunk_lanes(w, xt, lc, ms, jl):
    """Modified and overlapping sums over the terms j in [0, jl) of the window ``w``.

    :func:`imu_model.allan._lanes.lane_sums` (the in-memory lanes), with the lane
    length ``lc`` and the term count ``jl`` given (7 lc < jl <= 8 lc, 6 m <= lc)
    instead of derived from the window's length: every chunk of a long record is
    cut into the same kind of lanes.  ``xt = interleave_at(w, lc, ...)`` with at
    least lc + 3 max(ms) rows.
    """
    terms = np.full(ms.shape[0], jl, dtype=np.int64)
    return lane_sums(w, xt, lc, ms, terms, terms)


@njit(cache=True, nogil=True)
def chunk_scalar(w, m, j0, j1, i1):
    """(modified sum over j in [j0, j1), overlapping sum over i in [j0, i1)), i1 >= j1.

    One exact restart at j0 (:func:`imu_model.allan._kernels._modified_run`), then the
    overlapping terms past the modified ones.
    """
    tm = 0.0
    to = 0.0
    if j1 > j0:
        tm, to = _modified_run(w, m, j0, j1)
        start = j1
    else:
        start = j0
    for i in range(start, i1):
        d = _d2(w, i, m)
        to += d * d
    return tm, to


@njit(cache=True, nogil=True)
def edges_feed(e, st):
    """Feed block edges ``e`` (c_{k m}, in order) into the state ``st`` (EDGE_STATE floats).

    Gathers, in the order and with the operations of
    :func:`imu_model.allan._kernels.block_lag1_moments` and
    :func:`imu_model.allan._kernels.standard_sums`, the lag-1 moments of the block
    sums and the non-overlapping Allan sum.  Layout: 0 edges seen, 1-4 the first
    four edges, 5-6 the last two edges, 7 the standard sum, 8-24 the lag-1 loop
    state (inner, bb, blag, zz, zlag, ww, wlag, bp, zp, wp, e0, bq, zq, b0, b1, z0, z1).
    """
    count = int(st[0])
    for i in range(e.shape[0]):
        v = e[i]
        if count >= 2:
            d = v - 2.0 * st[6] + st[5]
            st[7] += d * d
        st[5] = st[6]
        st[6] = v
        if count < 4:
            st[1 + count] = v
            if count == 3:
                c0, c1, c2, c3 = st[1], st[2], st[3], st[4]
                b0 = c1 - c0
                b1 = c2 - c1
                b2 = c3 - c2
                z0 = b1 - b0
                z1 = b2 - b1
                w0 = z1 - z0
                st[8] = c1 + c2
                st[9] = b0 * b0 + b1 * b1 + b2 * b2
                st[10] = b0 * b1 + b1 * b2
                st[11] = z0 * z0 + z1 * z1
                st[12] = z0 * z1
                st[13] = w0 * w0
                st[14] = 0.0
                st[15] = b2
                st[16] = z1
                st[17] = w0
                st[18] = c3
                st[19] = b1
                st[20] = z0
                st[21] = b0
                st[22] = b1
                st[23] = z0
                st[24] = z1
        else:
            e0 = st[18]
            st[8] += e0
            b = v - e0
            st[18] = v
            bp = st[15]
            zp = st[16]
            wp = st[17]
            z = b - bp
            w = z - zp
            st[9] += b * b
            st[10] += bp * b
            st[11] += z * z
            st[12] += zp * z
            st[13] += w * w
            st[14] += wp * w
            st[19] = bp
            st[20] = zp
            st[15] = b
            st[16] = z
            st[17] = w
        count += 1
    st[0] = count


def edge_moments(st: np.ndarray) -> np.ndarray:
    """The 18 values of :func:`block_lag1_moments` from a fed state (at least 4 edges)."""
    n = int(st[0]) - 1
    return np.array(
        [
            n,
            st[18],
            st[8],
            st[9],
            st[10],
            st[11],
            st[12],
            st[13],
            st[14],
            st[21],
            st[22],
            st[19],
            st[15],
            st[23],
            st[24],
            st[20],
            st[16],
            st[1],
        ]
    )


@njit(cache=True, inline="always")
def _two_sum(a, b):
    # Knuth's TwoSum: s + e == a + b exactly
    s = a + b
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    return s, e


@njit(cache=True, nogil=True)
def prefix_dd(w, shift, base, targets, ti, acc, out_hi, out_lo):
    """Prefix sums P(g) = sum_{i<g} (x_i - shift) at the sorted global indices ``targets``.

    ``w`` holds x_base ... (the phase); ``acc`` = [hi, lo] is the running sum in
    double-double (a TwoSum accumulator: its error is about eps^2 per term, so
    differences of far-apart prefix sums keep full precision).  Records every
    target in [base, base + len(w)); returns the next target index.
    """
    hi = acc[0]
    lo = acc[1]
    nt = targets.shape[0]
    for t in range(w.shape[0]):
        g = base + t
        while ti < nt and targets[ti] == g:
            out_hi[ti] = hi
            out_lo[ti] = lo
            ti += 1
        s, e = _two_sum(hi, w[t] - shift)
        hi = s
        lo += e
    acc[0] = hi
    acc[1] = lo
    return ti


@njit(cache=True, nogil=True)
def starts_dd(p_hi, p_lo, n_rows):
    """Exact window sums v_{q m} = W_{q+2} - 2 W_{q+1} + W_q of the second differences.

    ``p_hi + p_lo`` are the prefix sums P(k m), k = 0 ... n_rows + 2, of the phase;
    W_q = P((q+1) m) - P(q m) is the sum of m phase points, and
    sum_{i=qm}^{qm+m-1} (x_{i+2m} - 2 x_{i+m} + x_i) = W_{q+2} - 2 W_{q+1} + W_q.
    Everything in double-double, rounded once at the end.
    """
    out = np.empty(n_rows)
    for q in range(n_rows):
        # W_{q+k} as (hi, lo) for k = 0, 1, 2
        wh0, wl0 = _two_sum(p_hi[q + 1], -p_hi[q])
        wl0 += p_lo[q + 1] - p_lo[q]
        wh1, wl1 = _two_sum(p_hi[q + 2], -p_hi[q + 1])
        wl1 += p_lo[q + 2] - p_lo[q + 1]
        wh2, wl2 = _two_sum(p_hi[q + 3], -p_hi[q + 2])
        wl2 += p_lo[q + 3] - p_lo[q + 2]
        sh, sl = _two_sum(wh2, -2.0 * wh1)
        sl += wl2 - 2.0 * wl1
        sh, e = _two_sum(sh, wh0)
        sl += e + wl0
        out[q] = sh + sl
    return out


@njit(cache=True, nogil=True)
def rows_block(b, width, r0, m, n, v, accm, acco, q0, q1):
    """One block of columns of the row layout: every chain q over j = q m + r0 + t, t < width.

    ``b[q, t] = x_{q m + r0 + t}`` (mean removed).  Chain q carries v[q] = s_j (the
    moving sum of m second differences, restarted exactly at j = q m), and adds
    s_j^2 to accm[q] for the modified terms (j <= n - 3m) and d2_j^2 to acco[q]
    for the overlapping ones (j <= n - 2m - 1), with the in-memory kernel's
    operations.  Rows hold m consecutive j, so v is restarted every m steps.  Chains
    q0 <= q < q1 only (they read rows q0 ... q1 + 2).
    """
    for q in range(q0, q1):
        j = q * m + r0
        t_v = min(max(n - 3 * m - j, 0), width)  # steps that also advance s
        t_m = min(max(n - 3 * m + 1 - j, 0), width)
        t_o = min(max(n - 2 * m - j, 0), width)
        p = b[q]
        pq = b[q + 1]
        pr = b[q + 2]
        ps = b[q + 3]
        s = v[q]
        am = accm[q]
        ao = acco[q]
        for t in range(t_v):
            xa = pq[t]
            xb = pr[t]
            d = xb - 2.0 * xa + p[t]
            e = ps[t] - 2.0 * xb + xa
            am += s * s
            ao += d * d
            s = s + (e - d)
        for t in range(t_v, t_m):
            d = pr[t] - 2.0 * pq[t] + p[t]
            am += s * s
            ao += d * d
        for t in range(t_m, t_o):
            d = pr[t] - 2.0 * pq[t] + p[t]
            ao += d * d
        v[q] = s
        accm[q] = am
        acco[q] = ao
