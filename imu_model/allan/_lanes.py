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

Used for 3m <= L/2 (m up to about N/48): the vector steps then do at least
15/16 useful work, and the padding of 3m rows keeps the copy within 1.5 times
the phase (a larger copy costs more in page faults than it saves).  Longer
averaging factors keep the scalar kernel.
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
    """Which averaging factors the lane kernel takes for a phase of ``n`` points."""
    lc = lane_length(n)
    # 3m <= L/2: the last lane keeps most of its terms (N - 3m + 1 - 7L >= 1 with room)
    # and the copy's padding of 3m rows stays within half a lane
    return (ms >= 1) & (6 * ms <= lc) & (lc >= 64)


@intrinsic
def _lanes_steps(typingctx, xt, m, t0, t1, state):
    """Steps t0 <= t < t1 of all 8 lanes; ``state`` holds (sum s^2, sum d2^2, s) per lane."""
    sig = types.void(xt, types.int64, types.int64, types.int64, state)

    def codegen(context, builder, signature, args):
        xt_v, m_v, t0_v, t1_v, st_v = args
        data = context.make_array(signature.args[0])(context, builder, xt_v).data
        st = context.make_array(signature.args[4])(context, builder, st_v).data
        i64 = ir.IntType(64)
        vec = ir.VectorType(ir.DoubleType(), LANES)

        def at(base, index):
            return builder.bitcast(builder.gep(base, [index], inbounds=True), vec.as_pointer())

        acc_m0 = builder.load(at(st, i64(0)), align=8)
        acc_o0 = builder.load(at(st, i64(LANES)), align=8)
        v0 = builder.load(at(st, i64(2 * LANES)), align=8)
        stride = builder.mul(m_v, i64(LANES))  # one lag m, in elements of xt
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
        i1 = builder.add(i0, stride)
        i2 = builder.add(i1, stride)
        i3 = builder.add(i2, stride)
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


@intrinsic
def _overlapping_steps(typingctx, x, m, t1, acc):
    """acc[c] += d2_{4t+c}^2 for t < t1, c < 4: the scalar kernel's four accumulators."""
    sig = types.void(x, types.int64, types.int64, acc)

    def codegen(context, builder, signature, args):
        x_v, m_v, t1_v, acc_v = args
        data = context.make_array(signature.args[0])(context, builder, x_v).data
        out = context.make_array(signature.args[3])(context, builder, acc_v).data
        i64 = ir.IntType(64)
        vec = ir.VectorType(ir.DoubleType(), OVERLAP_LANES)

        def at(base, index):
            return builder.bitcast(builder.gep(base, [index], inbounds=True), vec.as_pointer())

        s0 = builder.load(at(out, i64(0)), align=8)
        two = ir.Constant(vec, [2.0] * OVERLAP_LANES)
        entry = builder.block
        loop = builder.append_basic_block("overlap.step")
        done = builder.append_basic_block("overlap.done")
        builder.cbranch(builder.icmp_signed("<", i64(0), t1_v), loop, done)

        builder.position_at_end(loop)
        t = builder.phi(i64)
        s = builder.phi(vec)
        i0 = builder.mul(t, i64(OVERLAP_LANES))
        i1 = builder.add(i0, m_v)
        i2 = builder.add(i1, m_v)
        x0 = builder.load(at(data, i0), align=8)
        x1 = builder.load(at(data, i1), align=8)
        x2 = builder.load(at(data, i2), align=8)
        d = builder.fadd(builder.fsub(x2, builder.fmul(two, x1)), x0)  # x2 - 2 x1 + x0
        s1 = builder.fadd(s, builder.fmul(d, d))
        t_next = builder.add(t, i64(1))
        t.add_incoming(i64(0), entry)
        t.add_incoming(t_next, loop)
        s.add_incoming(s0, entry)
        s.add_incoming(s1, loop)
        builder.cbranch(builder.icmp_signed("<", t_next, t1_v), loop, done)

        builder.position_at_end(done)
        final = builder.phi(vec)
        final.add_incoming(s0, entry)
        final.add_incoming(s1, loop)
        builder.store(final, at(out, i64(0)), align=8)
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, nogil=True)
def overlapping_sums_lanes(x, ms):
    """:func:`imu_model.allan._kernels.overlapping_sums`, the same doubles, in vector steps.

    The scalar kernel keeps four accumulators (sample i into accumulator i mod 4)
    to pipeline its additions; here they are the four lanes of one vector, so each
    step adds the same product to the same accumulator in the same order, and the
    tail and the final (s0 + s1) + (s2 + s3) are the scalar kernel's.
    """
    n = x.shape[0]
    out = np.zeros(ms.shape[0])
    acc = np.zeros(OVERLAP_LANES)
    for k in range(ms.shape[0]):
        m = ms[k]
        n_terms = n - 2 * m
        n4 = n_terms - n_terms % 4
        for c in range(OVERLAP_LANES):
            acc[c] = 0.0
        _overlapping_steps(x, m, n4 // 4, acc)
        s0 = acc[0]
        for i in range(n4, n_terms):
            a = _d2(x, i, m)
            s0 += a * a
        out[k] = (s0 + acc[1]) + (acc[2] + acc[3])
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
def lane_sums(w, xt, lc, ms, jl):
    """Modified and overlapping sums over the terms j in [0, jl[k]) of ``w``, for every ms[k].

    ``xt`` = the lane copy of ``w`` with lanes starting every ``lc`` (at least
    lc + 3 max(ms) rows), 7 lc < jl[k] <= 8 lc and 6 ms[k] <= lc.  Lane c covers
    j in [c lc, (c+1) lc) (the last lane: up to jl[k]), starting from the exact
    window sum s_{c lc}.  Every lane's last step also forms s for the next j,
    which nothing uses (for the last lane it reads the zero padding).

    The steps run block by block (:data:`BLOCK_ROWS`), every m through one block
    before the next: each lane still takes its steps in order on its own state,
    so the sums are the doubles of one m at a time.
    """
    k_n = ms.shape[0]
    mod = np.zeros(k_n)
    ovl = np.zeros(k_n)
    # one row of 24 (sum s^2, sum d2^2, s per lane) and the last lane's two sums per m;
    # flat arrays and slices only: a 2-D array would pull numba's shape-error machinery
    # into the compilation (seconds on a first run)
    state = np.zeros(24 * k_n)
    tails = np.zeros(2 * k_n)
    for k in range(k_n):
        for c in range(8):
            state[24 * k + 16 + c] = _window_sum(w, c * lc, ms[k])
    for b0 in range(0, lc, BLOCK_ROWS):
        b1 = min(b0 + BLOCK_ROWS, lc)
        for k in range(k_n):
            m = ms[k]
            st = state[24 * k : 24 * k + 24]
            last = jl[k] - 7 * lc  # steps of the last lane (1 ... lc)
            if b0 <= last <= b1:
                # the last lane's sums end here: keep them, the later steps only pad (at a
                # block edge both blocks keep them, with no step between: the same values)
                _lanes_steps(xt, m, b0, last, st)
                tails[2 * k] = st[7]
                tails[2 * k + 1] = st[15]
                _lanes_steps(xt, m, last, b1, st)
            else:
                _lanes_steps(xt, m, b0, b1, st)
    for k in range(k_n):
        st = state[24 * k : 24 * k + 24]
        st[7] = tails[2 * k]
        st[15] = tails[2 * k + 1]
        mod[k] = ((st[0] + st[1]) + (st[2] + st[3])) + ((st[4] + st[5]) + (st[6] + st[7]))
        ovl[k] = ((st[8] + st[9]) + (st[10] + st[11])) + ((st[12] + st[13]) + (st[14] + st[15]))
    return mod, ovl


def modified_sums_lanes(x: np.ndarray, xt: np.ndarray, ms: np.ndarray):
    """Modified and overlapping sums, as :func:`modified_sums`, for m with lanes_usable.

    ``xt`` = interleave(x, rows) with rows >= L + 3 max(ms); the lanes of
    :func:`lane_sums` over the modified terms, then the m - 1 overlapping terms
    past them, added in sequence (np.cumsum adds in order: the doubles of a loop).
    """
    n = x.shape[0]
    mod, ovl = lane_sums(x, xt, lane_length(n), ms, n - 3 * ms + 1)
    for k, m in enumerate(ms.tolist()):
        a, b = n - 3 * m + 1, n - 2 * m
        if b > a:
            d = x[a + 2 * m : b + 2 * m] - 2.0 * x[a + m : b + m] + x[a:b]
            ovl[k] = np.cumsum(np.concatenate(([ovl[k]], d * d)))[-1]
    return mod, ovl
