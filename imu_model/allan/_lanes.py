"""The modified (and overlapping) Allan sums in 8 vector lanes: the same recursion, 3x faster.

:func:`imu_model.allan._kernels.modified_sums` runs the moving sum of second
differences ``s_{j+1} = s_j + d2_{j+m} - d2_j`` (docs/theory.md §2.3) in four
scalar chains; it is bound by the scalar floating-point throughput (about six
cycles per sample and tau), and numba leaves it scalar because every chain is
a loop-carried recursion.  Here the j range is cut into 8 lanes at fixed
starts ``c L`` (L = ceil(N / 8), the same for every m), each restarted from an
exact O(m) window sum, and the phase is copied once, lane-interleaved
(``xt[8 t + c] = x[c L + t]``), so that one step of all eight lanes is one
contiguous vector load per offset (0, m, 2m, 3m) and one vector operation per
arithmetic step.  The step is written as LLVM vector code (an ``intrinsic``)
because numba does not vectorize a recursion; each lane does exactly the
scalar arithmetic, in the same order, with no reassociation and no fused
multiply-add, so the result does not depend on the CPU's vector width.

The sums differ from the four-chain kernel's only by where the recursion is
restarted and in which order the partial sums are added: rounding, ~1e-16
relative (each lane's recursion is at most N/8 steps, half the old N/4).

Every m up to N/3 runs in the lanes once a lane has 64 steps (N >= 505).  For
3m <= L/2 (m up to about N/48) the copy carries a padding of 3m rows and every
load is a lane's own row; longer m read the neighbouring lanes of the same copy
(:func:`lane_sums`), so the copy stays within 1.5 times the phase, and as m
grows the lanes past the last term drop out (at most 5/8 of the vector work is
lost at m = N/4, where the scalar kernel's memory streams cost as much).

As in :mod:`imu_model.allan._kernels`, the public kernels make their arrays with
numpy and call their compiled loops (``_<name>``), which construct none.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from .._jit import njit
from ._kernels import _d2, _window_sum

__all__ = [
    "LANES",
    "lane_length",
    "lanes_usable",
    "lane_rows",
    "interleave",
    "modified_sums_lanes",
    "lane_sums",
    "overlapping_sums_lanes",
]

#: Vector lanes (LLVM legalizes <8 x double> to whatever the CPU has: 1 zmm, 2 ymm, 4 xmm).
LANES = 8


def lane_length(n: int) -> int:
    """L, the j range of one lane, for a phase of ``n`` points."""
    return -(-n // LANES)


def lanes_usable(n: int, ms: np.ndarray) -> np.ndarray:
    """Which averaging factors (of those with a modified term) the lane kernel takes."""
    return (ms >= 1) & (lane_length(n) >= 64)


def lane_rows(n: int, ms: np.ndarray) -> int:
    """Rows of the lane copy :func:`modified_sums_lanes` needs for these averaging factors.

    One past the lane length, plus a padding of 3m rows for the m up to L/6 (their
    loads stay in their own lane; the padding stays within half a lane).
    """
    lc = lane_length(n)
    padded = ms[6 * ms <= lc]
    return lc + 1 + (3 * int(padded.max()) if padded.size else 0)


@intrinsic
def _lanes_steps(typingctx, xt, o1, o2, o3, t0, t1, state):
    """Steps t0 <= t < t1 of all 8 lanes; ``state`` holds (sum s^2, sum d2^2, s) per lane.

    Step t reads the 8 lanes' x_j, x_{j+m}, x_{j+2m}, x_{j+3m} as the vectors at
    ``xt[8 t]``, ``xt[8 t + o1]``, ``xt[8 t + o2]`` and ``xt[8 t + o3]``.
    """
    i64t = types.int64
    sig = types.void(xt, i64t, i64t, i64t, i64t, i64t, state)

    def codegen(context, builder, signature, args):
        xt_v, o1_v, o2_v, o3_v, t0_v, t1_v, st_v = args
        data = context.make_array(signature.args[0])(context, builder, xt_v).data
        st = context.make_array(signature.args[6])(context, builder, st_v).data
        i64 = ir.IntType(64)
        vec = ir.VectorType(ir.DoubleType(), LANES)

        def at(base, index):
            return builder.bitcast(builder.gep(base, [index], inbounds=True), vec.as_pointer())

        acc_m0 = builder.load(at(st, i64(0)), align=8)
        acc_o0 = builder.load(at(st, i64(LANES)), align=8)
        v0 = builder.load(at(st, i64(2 * LANES)), align=8)
        two = ir.Constant(vec, [2.0] * LANES)
        entry = builder.block
        loop = builder.append_basic_block("lanes.step")
        done = builder.append_basic_block("lanes.done")
        builder.cbranch(builder.icmp_signed("<", t0_v, t1_v), loop, done)

        builder.position_at_end(loop)
        t = builder.phi(i64)
        acc_m = builder.phi(vec)
        acc_o = builder.phi(vec)
        v = builder.phi(vec)
        i0 = builder.mul(t, i64(LANES))
        i1 = builder.add(i0, o1_v)
        i2 = builder.add(i0, o2_v)
        i3 = builder.add(i0, o3_v)
        x0 = builder.load(at(data, i0), align=8)
        x1 = builder.load(at(data, i1), align=8)
        x2 = builder.load(at(data, i2), align=8)
        x3 = builder.load(at(data, i3), align=8)
        # the scalar kernel's expressions, operation by operation:
        # d = x2 - 2 x1 + x0 (d2_j), e = x3 - 2 x2 + x1 (d2_{j+m})
        d = builder.fadd(builder.fsub(x2, builder.fmul(two, x1)), x0)
        e = builder.fadd(builder.fsub(x3, builder.fmul(two, x2)), x1)
        acc_m1 = builder.fadd(acc_m, builder.fmul(v, v))
        acc_o1 = builder.fadd(acc_o, builder.fmul(d, d))
        v1 = builder.fadd(v, builder.fsub(e, d))
        t_next = builder.add(t, i64(1))
        for phi, first, nxt in (
            (t, t0_v, t_next),
            (acc_m, acc_m0, acc_m1),
            (acc_o, acc_o0, acc_o1),
        ):
            phi.add_incoming(first, entry)
            phi.add_incoming(nxt, loop)
        v.add_incoming(v0, entry)
        v.add_incoming(v1, loop)
        builder.cbranch(builder.icmp_signed("<", t_next, t1_v), loop, done)

        builder.position_at_end(done)
        finals = []
        for offset, first, nxt in (
            (0, acc_m0, acc_m1),
            (LANES, acc_o0, acc_o1),
            (2 * LANES, v0, v1),
        ):
            out = builder.phi(vec)  # every phi first, then the stores
            out.add_incoming(first, entry)
            out.add_incoming(nxt, loop)
            finals.append((offset, out))
        for offset, out in finals:
            builder.store(out, at(st, i64(offset)), align=8)
        return context.get_dummy_value()

    return sig, codegen


def interleave(x: np.ndarray, rows: int) -> np.ndarray:
    """The lane-interleaved copy ``xt[8 t + c] = x[c L + t]`` (zero past the end of x).

    Aligned to 64 bytes: every vector load of a step is then one cache line
    (numpy's 16-byte alignment splits each 64-byte load across two).
    """
    buf = np.empty(rows * LANES + LANES)
    skip = (-buf.ctypes.data % 64) // 8
    xt = buf[skip : skip + rows * LANES]
    _interleave_into(x, xt)
    return xt


#: Lanes of the overlapping sum: its four accumulators (i mod 4), as one vector.
OVERLAP_LANES = 4
#: Averaging factors summed in one pass of the record: each step loads x_{4t} once for all
#: of them, and the record streams through the cache once per group instead of once per
#: factor (a 2 h log at 100 Hz, 27 factors: 1.9x faster than one at a time).
OVERLAP_GROUP = 4


@intrinsic
def _overlapping_steps(typingctx, x, ms, t0, t1, acc):
    """acc[4 g + c] += d2_{4t+c}(m_g)^2 for t in [t0, t1), c < 4, each m_g of ``ms`` (1 or 2).

    The scalar kernel's four accumulators (i mod 4) as the four lanes of one vector
    per averaging factor.  Two factors share a step: both read x_{4t} once and the
    record streams through the cache once for the two; each factor's lanes still take
    its own terms in order, so the sums are those of one factor at a time.
    """
    sig = types.void(x, ms, types.int64, types.int64, acc)

    def codegen(context, builder, signature, args):
        x_v, ms_v, t0_v, t1_v, acc_v = args
        data = context.make_array(signature.args[0])(context, builder, x_v).data
        n_ms = signature.args[1].count
        out = context.make_array(signature.args[4])(context, builder, acc_v).data
        i64 = ir.IntType(64)
        vec = ir.VectorType(ir.DoubleType(), OVERLAP_LANES)

        def at(base, index):
            return builder.bitcast(builder.gep(base, [index], inbounds=True), vec.as_pointer())

        ms_l = [builder.extract_value(ms_v, g) for g in range(n_ms)]
        s_in = [builder.load(at(out, i64(OVERLAP_LANES * g)), align=8) for g in range(n_ms)]
        two = ir.Constant(vec, [2.0] * OVERLAP_LANES)
        entry = builder.block
        loop = builder.append_basic_block("overlap.step")
        done = builder.append_basic_block("overlap.done")
        builder.cbranch(builder.icmp_signed("<", t0_v, t1_v), loop, done)

        builder.position_at_end(loop)
        t = builder.phi(i64)
        s = [builder.phi(vec) for _ in range(n_ms)]
        i0 = builder.mul(t, i64(OVERLAP_LANES))
        x0 = builder.load(at(data, i0), align=8)
        s_next = []
        for g in range(n_ms):
            i1 = builder.add(i0, ms_l[g])
            i2 = builder.add(i1, ms_l[g])
            x1 = builder.load(at(data, i1), align=8)
            x2 = builder.load(at(data, i2), align=8)
            d = builder.fadd(builder.fsub(x2, builder.fmul(two, x1)), x0)  # x2 - 2 x1 + x0
            s_next.append(builder.fadd(s[g], builder.fmul(d, d)))
        t_next = builder.add(t, i64(1))
        t.add_incoming(t0_v, entry)
        t.add_incoming(t_next, loop)
        for g in range(n_ms):
            s[g].add_incoming(s_in[g], entry)
            s[g].add_incoming(s_next[g], loop)
        builder.cbranch(builder.icmp_signed("<", t_next, t1_v), loop, done)

        builder.position_at_end(done)
        finals = []
        for g in range(n_ms):
            final = builder.phi(vec)  # every phi first, then the stores
            final.add_incoming(s_in[g], entry)
            final.add_incoming(s_next[g], loop)
            finals.append(final)
        for g in range(n_ms):
            builder.store(finals[g], at(out, i64(OVERLAP_LANES * g)), align=8)
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, nogil=True)
def _overlapping_sums_lanes(x, ms, out, acc):  # the loop of overlapping_sums_lanes
    # the factors OVERLAP_GROUP at a time: the steps all of them have in one pass of the
    # record (_overlapping_steps), then each alone for the steps only it has, and its tail
    n = x.shape[0]
    k_n = ms.shape[0]
    k = 0
    while k < k_n:
        g_n = min(OVERLAP_GROUP, k_n - k)
        for c in range(OVERLAP_LANES * g_n):
            acc[c] = 0.0
        common = (n - 2 * ms[k]) // 4
        for g in range(1, g_n):
            common = min(common, (n - 2 * ms[k + g]) // 4)
        # (a tuple's length is a compile-time type: one intrinsic variant per group size;
        # a group size without its branch runs each factor alone, the same sums)
        if g_n == 4:
            _overlapping_steps(x, (ms[k], ms[k + 1], ms[k + 2], ms[k + 3]), 0, common, acc)
        elif g_n == 3:
            _overlapping_steps(x, (ms[k], ms[k + 1], ms[k + 2]), 0, common, acc)
        elif g_n == 2:
            _overlapping_steps(x, (ms[k], ms[k + 1]), 0, common, acc)
        else:
            common = 0
        for g in range(g_n):
            m = ms[k + g]
            n_terms = n - 2 * m
            o = OVERLAP_LANES * g
            _overlapping_steps(x, (m,), common, n_terms // 4, acc[o:])
            s0 = acc[o]
            for i in range(n_terms - n_terms % 4, n_terms):
                a = _d2(x, i, m)
                s0 += a * a
            out[k + g] = (s0 + acc[o + 1]) + (acc[o + 2] + acc[o + 3])
        k += g_n


def overlapping_sums_lanes(x, ms):
    """:func:`imu_model.allan._kernels.overlapping_sums`, the same doubles, in vector steps.

    The scalar kernel keeps four accumulators (sample i into accumulator i mod 4)
    to pipeline its additions; here they are the four lanes of one vector, so each
    step adds the same product to the same accumulator in the same order, and the
    tail and the final (s0 + s1) + (s2 + s3) are the scalar kernel's.
    """
    out = np.zeros(ms.shape[0])
    acc = np.zeros(OVERLAP_GROUP * OVERLAP_LANES)
    _overlapping_sums_lanes(x, ms, out, acc)
    return out


@njit(cache=True, nogil=True)
def _interleave_into(x, xt):
    n = x.shape[0]
    lc = -(-n // LANES)
    for t in range(xt.shape[0] // LANES):  # row by row: xt is written in order, once
        for c in range(LANES):
            i = c * lc + t
            xt[LANES * t + c] = x[i] if i < n else 0.0


#: Rows of the lane copy (8 doubles each, 512 KB) that every averaging factor of one call
#: steps through before the next block: the steps of small m then read the block from the
#: core's cache instead of streaming the whole copy from memory once per m.
BLOCK_ROWS = 8192


@njit(cache=True, nogil=True)
def _lane_sums(w, xt, lc, ms, jl, jo, mod, ovl, state, tails, part, lags):  # the loop of lane_sums
    k_n = ms.shape[0]
    rows = xt.shape[0] // LANES
    for k in range(k_n):
        m = ms[k]
        cp = (jl[k] - 1) // lc
        part[2 * k] = cp
        part[2 * k + 1] = jl[k] - cp * lc  # steps of the partial lane (1 ... lc)
        padded = rows >= lc + 3 * m
        for c in range(cp + 1):
            state[24 * k + 16 + c] = _window_sum(w, c * lc, m)
        for g in range(3):
            km = (g + 1) * m
            if padded:  # within the padding: the lane's own rows
                lags[9 * k + 3 * g] = LANES * km
                lags[9 * k + 3 * g + 1] = LANES * km
                lags[9 * k + 3 * g + 2] = lc
            else:
                q = km // lc
                r = km - q * lc
                lags[9 * k + 3 * g] = LANES * r + q
                lags[9 * k + 3 * g + 1] = LANES * (r - lc) + q + 1
                lags[9 * k + 3 * g + 2] = lc - r
    for b0 in range(0, lc, BLOCK_ROWS):
        b1 = b0 + BLOCK_ROWS
        if b1 > lc:
            b1 = lc
        for k in range(k_n):
            st = state[24 * k : 24 * k + 24]
            cp = part[2 * k]
            last = part[2 * k + 1]
            lg = lags[9 * k : 9 * k + 9]
            t = b0
            if t == last:  # the partial lane ended at the previous block's edge
                tails[2 * k] = st[cp]
                tails[2 * k + 1] = st[8 + cp]
            while t < b1:
                stop = b1
                if t < last < stop:
                    stop = last
                for g in range(3):
                    if t < lg[3 * g + 2] < stop:
                        stop = lg[3 * g + 2]
                o1 = lg[0] if t < lg[2] else lg[1]
                o2 = lg[3] if t < lg[5] else lg[4]
                o3 = lg[6] if t < lg[8] else lg[7]
                _lanes_steps(xt, o1, o2, o3, t, stop, st)
                t = stop
                if t == last:  # the partial lane's sums end here; later steps only pad
                    tails[2 * k] = st[cp]
                    tails[2 * k + 1] = st[8 + cp]
    for k in range(k_n):
        st = state[24 * k : 24 * k + 24]
        cp = part[2 * k]
        st[cp] = tails[2 * k]
        st[8 + cp] = tails[2 * k + 1]
        for c in range(cp + 1, LANES):
            st[c] = 0.0
            st[8 + c] = 0.0
        mod[k] = ((st[0] + st[1]) + (st[2] + st[3])) + ((st[4] + st[5]) + (st[6] + st[7]))
        to = ((st[8] + st[9]) + (st[10] + st[11])) + ((st[12] + st[13]) + (st[14] + st[15]))
        m = ms[k]
        for i in range(jl[k], jo[k]):
            d = _d2(w, i, m)
            to += d * d
        ovl[k] = to


def lane_sums(w, xt, lc, ms, jl, jo):
    """Modified sums over the terms j in [0, jl[k]) of ``w``, overlapping ones over [0, jo[k]).

    (jo[k] >= jl[k]: the overlapping terms past jl[k] are added in sequence after the lanes.)

    ``xt`` = the lane copy of ``w`` with lanes starting every ``lc`` (at least lc + 1
    rows), 1 <= jl[k] <= 8 lc.  Lane c covers j in [c lc, (c+1) lc), starting from
    the exact window sum s_{c lc}; lane cp = (jl - 1) // lc ends at jl, lanes above
    it have no term (they step on other data, and are dropped).

    Where the copy has the rows (lc + 3m: its padding, for m up to lc / 6) step t
    reads x_{j + k m} at row t + k m of its own lane.  For longer m, with
    k m = q lc + r, x_{j + k m} is lane c + q at row t + r, or lane c + q + 1 at row
    t + r - lc once that passes the copy's length: one vector load at the offset
    8 r + q, or 8 (r - lc) + q + 1, the same for all eight lanes.  (Only lanes with
    no term would read past the eighth lane.)  Every lane's last step also forms s
    for the next j, which nothing uses.

    The steps run block by block (:data:`BLOCK_ROWS`), every m through one block
    before the next: each lane still takes its steps in order on its own state,
    so the sums are the doubles of one m at a time.
    """
    k_n = ms.shape[0]
    mod = np.zeros(k_n)
    ovl = np.zeros(k_n)
    # per m: one row of 24 (sum s^2, sum d2^2, s per lane), the partial lane's two sums,
    # its index and steps, and for each lag k m its two offsets and the step that switches;
    # flat arrays and slices only: a 2-D array would pull numba's shape-error machinery
    # into the compilation (seconds on a first run)
    state = np.zeros(24 * k_n)
    tails = np.zeros(2 * k_n)
    part = np.empty(2 * k_n, dtype=np.int64)
    lags = np.empty(9 * k_n, dtype=np.int64)
    _lane_sums(w, xt, lc, ms, jl, jo, mod, ovl, state, tails, part, lags)
    return mod, ovl


def modified_sums_lanes(x: np.ndarray, xt: np.ndarray, ms: np.ndarray):
    """Modified and overlapping sums, as :func:`modified_sums`, for m with lanes_usable.

    ``xt`` = interleave(x, lane_rows(n, ms)) (or longer): :func:`lane_sums` over
    the modified terms, the overlapping sum running m - 1 terms further.
    """
    n = x.shape[0]
    return lane_sums(x, xt, lane_length(n), ms, n - 3 * ms + 1, n - 2 * ms)
