"""The batched attitude filter, compiled.

The Monte Carlo runs the equations of :meth:`imu_model.ahrs.filter.AttitudeFilter.step`
for every run in one compiled loop (numpy's per-call overhead on 9x9 matrices would
make a one-hour run of 50 filters take minutes); tests/test_ahrs.py checks that a run
through this kernel and through the filterpy filter agree to rounding.

No array is created inside the compiled functions: :func:`mc_run` allocates every
buffer with numpy and passes it down.  numba compiles each distinct constructor
call (``np.zeros((n, m))``, ``np.empty(4)``, ``np.full((1, 1), x)``, ...) as an
implementation of its own, 0.1-0.2 s of CPU each on a cold cache, for arrays of a
few numbers.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..units import G0


@njit(cache=True)
def _nb_qmul(p, q, out):  # pragma: no cover - compiled
    w = p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3]
    x = p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2]
    y = p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1]
    z = p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]
    out[0], out[1], out[2], out[3] = w, x, y, z


@njit(cache=True)
def _nb_qexp(v0, v1, v2, out):  # pragma: no cover - compiled
    a = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    k = 0.5 - a * a / 48.0 if a < 1e-4 else math.sin(0.5 * a) / a
    out[0], out[1], out[2], out[3] = math.cos(0.5 * a), k * v0, k * v1, k * v2


@njit(cache=True)
def _nb_normalize(q):  # pragma: no cover - compiled
    s = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for i in range(4):
        q[i] *= s


@njit(cache=True)
def _nb_dcm(q, C):  # pragma: no cover - compiled
    w, x, y, z = q[0], q[1], q[2], q[3]
    C[0, 0] = 1 - 2 * (y * y + z * z)
    C[0, 1] = 2 * (x * y - w * z)
    C[0, 2] = 2 * (x * z + w * y)
    C[1, 0] = 2 * (x * y + w * z)
    C[1, 1] = 1 - 2 * (x * x + z * z)
    C[1, 2] = 2 * (y * z - w * x)
    C[2, 0] = 2 * (x * z - w * y)
    C[2, 1] = 2 * (y * z + w * x)
    C[2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True)
def _nb_rotvec(qt, qe, out, c, d):  # pragma: no cover - compiled
    # dtheta with qt = exp(dtheta) * qe; c, d: 4-vector scratch
    c[0], c[1], c[2], c[3] = qe[0], -qe[1], -qe[2], -qe[3]
    _nb_qmul(qt, c, d)
    if d[0] < 0:
        for i in range(4):
            d[i] = -d[i]
    s = math.sqrt(d[1] * d[1] + d[2] * d[2] + d[3] * d[3])
    k = 2.0 if s < 1e-12 else 2.0 * math.atan2(s, d[0]) / s
    out[0], out[1], out[2] = k * d[1], k * d[2], k * d[3]


@njit(cache=True)
def _nb_wrap(a):  # pragma: no cover - compiled
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def _nb_update(P, H, R, z, dx, q, b, wk, qn, PHt, S, Si, K):  # pragma: no cover - compiled
    # Kalman update of the error state (prior mean 0) with m = len(z) <= 3
    # measurements, then injection into the nominal quaternion and biases.
    # P - K S K^T equals filterpy's Joseph form for the optimal gain.
    # Scratch: wk, qn (4), PHt, K (n x 3), S, Si (3 x 3); only their leading m
    # columns (m x m block) are used, and every entry read is written first.
    n = P.shape[0]
    m = z.shape[0]
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for k in range(n):
                acc += P[i, k] * H[j, k]
            PHt[i, j] = acc
    for i in range(m):
        for j in range(m):
            acc = R[i, j]
            for k in range(n):
                acc += H[i, k] * PHt[k, j]
            S[i, j] = acc
    if m == 1:
        Si[0, 0] = 1.0 / S[0, 0]
    else:
        a, bb, c, d, e, f, g, h, k9 = (
            S[0, 0],
            S[0, 1],
            S[0, 2],
            S[1, 0],
            S[1, 1],
            S[1, 2],
            S[2, 0],
            S[2, 1],
            S[2, 2],
        )
        det = a * (e * k9 - f * h) - bb * (d * k9 - f * g) + c * (d * h - e * g)
        Si[0, 0] = (e * k9 - f * h) / det
        Si[0, 1] = (c * h - bb * k9) / det
        Si[0, 2] = (bb * f - c * e) / det
        Si[1, 0] = (f * g - d * k9) / det
        Si[1, 1] = (a * k9 - c * g) / det
        Si[1, 2] = (c * d - a * f) / det
        Si[2, 0] = (d * h - e * g) / det
        Si[2, 1] = (bb * g - a * h) / det
        Si[2, 2] = (a * e - bb * d) / det
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc += PHt[i, k] * Si[k, j]
            K[i, j] = acc
    for i in range(n):
        acc = 0.0
        for j in range(m):
            acc += K[i, j] * z[j]
        dx[i] = acc
    for i in range(n):
        for j in range(i, n):
            acc = 0.0
            for k in range(m):
                acc += K[i, k] * PHt[j, k]
            v = P[i, j] - acc
            P[i, j] = v
            P[j, i] = v
    _nb_qexp(dx[0], dx[1], dx[2], wk)
    _nb_qmul(wk, q, qn)
    # element by element: a slice assignment makes numba compile its shape-mismatch error
    # message (string formatting machinery), seconds of first-run compilation for 4 numbers
    for i in range(4):
        q[i] = qn[i]
    _nb_normalize(q)
    for i in range(b.shape[0]):
        b[i] += dx[3 + i]


@njit(cache=True)
def _nb_nees(e, P, lo, hi, A, x):  # pragma: no cover - compiled
    # e[lo:hi]^T P[lo:hi, lo:hi]^-1 e[lo:hi] by Cholesky of the unit-diagonal
    # scaled matrix (bias and angle variances differ by many decades);
    # scratch A (>= m x m) and x (>= m), whose leading block is written first
    m = hi - lo
    for i in range(m):
        si = 1.0 / math.sqrt(P[lo + i, lo + i])
        x[i] = e[lo + i] * si
        for j in range(m):
            A[i, j] = P[lo + i, lo + j] * si / math.sqrt(P[lo + j, lo + j])
    for j in range(m):
        acc = A[j, j]
        for k in range(j):
            acc -= A[j, k] * A[j, k]
        A[j, j] = math.sqrt(acc)
        for i in range(j + 1, m):
            acc = A[i, j]
            for k in range(j):
                acc -= A[i, k] * A[j, k]
            A[i, j] = acc / A[j, j]
    out = 0.0
    for i in range(m):  # forward substitution L y = x; NEES = |y|^2
        acc = x[i]
        for k in range(i):
            acc -= A[i, k] * x[k]
        x[i] = acc / A[i, i]
        out += x[i] * x[i]
    return out


@njit(cache=True)
def _nb_heading_var(Ct, P):  # pragma: no cover - compiled
    d = Ct[0, 0] ** 2 + Ct[1, 0] ** 2
    h0 = -Ct[0, 0] * Ct[2, 0] / d
    h1 = -Ct[1, 0] * Ct[2, 0] / d
    h = (h0, h1, 1.0)
    acc = 0.0
    for i in range(3):
        for j in range(3):
            acc += h[i] * P[i, j] * h[j]
    return acc


@njit(cache=True, nogil=True)
def _mc_run(
    dangle,
    acc,
    head,
    use_head,
    q0,
    P0,
    a_tb,
    q_tt,
    q_tb,
    d_bb,
    q_bb,
    r_acc,
    r_head,
    q_true,
    bias_true,
    eval_idx,
    nees,
    head_err,
    head_var,
    tilt,
    P,
    b,
    dx,
    wk,
    qm,
    Cm,
    C,
    Ct,
    M,
    MPbb,
    H,
    Hh,
    z,
    zh,
    Racc,
    Rh,
    e,
    rv,
    PHt,
    S,
    Si,
    K,
    A,
    x,
):  # pragma: no cover - compiled
    """One run of AttitudeFilter.step over all steps, using the structure of Phi:
    [[I, M], [0, D]] with M = -C a_tb and D = diag(d_bb) (independent bias states).

    Writes NEES (full, attitude, bias), heading error and variance (column 0:
    the Euler heading; column 1: the rotation about the vertical), tilt
    error^2 and variance at ``eval_idx`` steps; ``P`` holds P0 on entry and
    the final covariance on exit.  Returns nothing; q0 is updated in place.
    The arguments after ``P`` are the work arrays of :func:`_work_arrays`."""
    steps = dangle.shape[0]
    nb = d_bb.shape[0]
    n = 3 + nb
    q = q0
    for i in range(3):
        Racc[i, i] = r_acc[i]
    Rh[0, 0] = r_head
    for i in range(P.shape[0]):
        for j in range(P.shape[1]):
            P[i, j] = P0[i, j]
    _nb_dcm(q_true[0], Ct)
    _nb_dcm(q, C)
    head_err[0, 0] = _nb_wrap(math.atan2(Ct[1, 0], Ct[0, 0]) - math.atan2(C[1, 0], C[0, 0]))
    head_var[0, 0] = _nb_heading_var(Ct, P)
    _nb_rotvec(q_true[0], q, rv, wk, qm)
    head_err[0, 1] = rv[2]
    head_var[0, 1] = P[2, 2]
    e_i = 0
    for k in range(1, steps + 1):
        # ---- predict: nominal attitude and biases, then P = Phi P Phi^T + Q
        da0 = dangle[k - 1, 0]
        da1 = dangle[k - 1, 1]
        da2 = dangle[k - 1, 2]
        for j in range(nb):
            da0 -= a_tb[0, j] * b[j]
            da1 -= a_tb[1, j] * b[j]
            da2 -= a_tb[2, j] * b[j]
        _nb_qexp(0.5 * da0, 0.5 * da1, 0.5 * da2, wk)
        _nb_qmul(q, wk, qm)
        _nb_dcm(qm, Cm)
        _nb_qexp(da0, da1, da2, wk)
        _nb_qmul(q, wk, qm)
        for i in range(4):  # not q[:] = qm (see _nb_update)
            q[i] = qm[i]
        _nb_normalize(q)
        for j in range(nb):
            b[j] *= d_bb[j]
        for i in range(3):
            for j in range(nb):
                M[i, j] = -(Cm[i, 0] * a_tb[0, j] + Cm[i, 1] * a_tb[1, j] + Cm[i, 2] * a_tb[2, j])
        # M Pbb (3 x nb)
        for i in range(3):
            for j in range(nb):
                acc_ = 0.0
                for s in range(nb):
                    acc_ += M[i, s] * P[3 + s, 3 + j]
                MPbb[i, j] = acc_
        # Ptt' = Ptt + M Pbt + Ptb M^T + M Pbb M^T + Cm diag(q_tt) Cm^T
        for i in range(3):
            for j in range(i, 3):
                v = P[i, j]
                for s in range(nb):
                    v += M[i, s] * P[3 + s, j] + P[i, 3 + s] * M[j, s] + MPbb[i, s] * M[j, s]
                for s in range(3):
                    v += Cm[i, s] * q_tt[s] * Cm[j, s]
                P[i, j] = v
                P[j, i] = v
        # Ptb' = (Ptb + M Pbb) D - Cm q_tb
        for i in range(3):
            for j in range(nb):
                v = (P[i, 3 + j] + MPbb[i, j]) * d_bb[j]
                v -= Cm[i, 0] * q_tb[0, j] + Cm[i, 1] * q_tb[1, j] + Cm[i, 2] * q_tb[2, j]
                P[i, 3 + j] = v
                P[3 + j, i] = v
        # Pbb' = D Pbb D + Qbb
        for i in range(nb):
            for j in range(nb):
                P[3 + i, 3 + j] *= d_bb[i] * d_bb[j]
            P[3 + i, 3 + i] += q_bb[i]
        # ---- gravity update: z = f_meas - C^T f_n, H = [C^T [f_n x], 0]
        _nb_dcm(q, C)
        for i in range(3):
            z[i] = acc[k - 1, i] - C[2, i] * G0
            # (C^T [f_n x])_ij = sum_l C_li [f_n x]_lj with [f_n x] = G0 [[0,-1,0],[1,0,0],[0,0,0]]
            H[i, 0] = C[1, i] * G0
            H[i, 1] = -C[0, i] * G0
            H[i, 2] = 0.0
        _nb_update(P, H, Racc, z, dx, q, b, wk, qm, PHt, S, Si, K)
        if use_head:
            _nb_dcm(q, C)
            dd = C[0, 0] ** 2 + C[1, 0] ** 2
            Hh[0, 0] = -C[0, 0] * C[2, 0] / dd
            Hh[0, 1] = -C[1, 0] * C[2, 0] / dd
            Hh[0, 2] = 1.0
            zh[0] = _nb_wrap(head[k - 1] - math.atan2(C[1, 0], C[0, 0]))
            _nb_update(P, Hh, Rh, zh, dx, q, b, wk, qm, PHt, S, Si, K)
        # ---- evaluation
        if e_i < eval_idx.shape[0] and k == eval_idx[e_i]:
            _nb_rotvec(q_true[k], q, rv, wk, qm)
            e[0], e[1], e[2] = rv[0], rv[1], rv[2]
            for j in range(nb):
                e[3 + j] = bias_true[k, j] - b[j]
            # np.int64(...): plain integer bounds, one compiled _nb_nees (literal 0 and 3
            # would make numba compile a specialization per literal, 3 in all)
            lo0, lo3 = np.int64(0), np.int64(3)
            nees[e_i, 0] = _nb_nees(e, P, lo0, n, A, x)
            nees[e_i, 1] = _nb_nees(e, P, lo0, lo3, A, x)
            nees[e_i, 2] = _nb_nees(e, P, lo3, n, A, x) if nb > 0 else 0.0
            _nb_dcm(q_true[k], Ct)
            _nb_dcm(q, C)
            head_err[e_i + 1, 0] = _nb_wrap(
                math.atan2(Ct[1, 0], Ct[0, 0]) - math.atan2(C[1, 0], C[0, 0])
            )
            head_var[e_i + 1, 0] = _nb_heading_var(Ct, P)
            head_err[e_i + 1, 1] = e[2]
            head_var[e_i + 1, 1] = P[2, 2]
            tilt[e_i, 0] = e[0] * e[0] + e[1] * e[1]
            tilt[e_i, 1] = P[0, 0] + P[1, 1]
            e_i += 1


def _work_arrays(n):
    """The work arrays of :func:`_mc_run` for n error states (3 attitude + n - 3 bias),
    in its argument order.

    Zeroed: the bias estimate b (the filter starts from zero bias), the bias
    columns of the Jacobians H and Hh (the loop writes their attitude columns
    only) and the off-diagonal of the accelerometer noise Racc; the others are
    written before they are read.
    """
    nb = n - 3
    return (
        np.zeros(nb),  # b
        np.zeros(n),  # dx
        np.empty(4),  # wk
        np.empty(4),  # qm
        np.empty((3, 3)),  # Cm
        np.empty((3, 3)),  # C
        np.empty((3, 3)),  # Ct
        np.empty((3, nb)),  # M
        np.empty((3, nb)),  # MPbb
        np.zeros((3, n)),  # H
        np.zeros((1, n)),  # Hh
        np.empty(3),  # z
        np.empty(1),  # zh
        np.zeros((3, 3)),  # Racc
        np.empty((1, 1)),  # Rh
        np.empty(n),  # e
        np.empty(3),  # rv
        np.empty((n, 3)),  # PHt
        np.empty((3, 3)),  # S
        np.empty((3, 3)),  # Si
        np.empty((n, 3)),  # K
        np.empty((n, n)),  # A
        np.empty(n),  # x
    )


def mc_run(*args):
    """:func:`_mc_run` on ``args`` (its arguments from ``dangle`` to ``P``), with its work
    arrays allocated here by numpy: one set per call, so that runs on other threads
    share none."""
    P = args[-1]
    _mc_run(*args, *_work_arrays(P.shape[0]))
