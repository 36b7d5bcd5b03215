"""The covariance machinery behind the exact finite-m curves and the sampling statistics.

The generalized autocovariance Gamma_x of the angle (docs/theory.md §2.4), the
Allan filters as linear functionals of the angle, and the covariance of two such
functionals at a lag, evaluated exactly on the sample lattice or by the multipole
expansion of the continuous antiderivatives where the filters are long.

Internal to :mod:`imu_model.theory`: the names without an underscore serve
:mod:`~imu_model.theory.curves` and :mod:`~imu_model.theory.covariance`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .terms import POWER_LAW_KINDS, NoiseTerms

#: 1/k! for the Taylor series of the remainders (k < 64).
_INV_FACTORIAL = np.array([1.0 / math.factorial(k) for k in range(64)])
#: Relative truncation error of the remainder's series (below half an ulp).
_SERIES_TOL = 2.0**-56


@lru_cache(maxsize=64)
def _series_terms(n: int, ymax: float) -> int:
    """Terms of sum_i (-y)^i / (n + i)! for |y| <= ymax (< 2) below _SERIES_TOL relative to
    the first term 1/n! (the tail is smaller than its first term: ymax/(n + i) < 1)."""
    term, i = 1.0, 0
    while term > _SERIES_TOL or i == 0:
        i += 1
        term *= ymax / (n + i)
    return i + 1


#: Up to this many values the series' powers are one (values x terms) matrix, beyond it a loop
#: over the terms on whole arrays (the same products and sums in the same order).
_SERIES_MATRIX_MAX = 2048


def _remainder_series(y: np.ndarray, n: int, ymax: float) -> np.ndarray:
    """E_n(y) = (-y)^n sum_i (-y)^i / (n + i)! for |y| < ymax (<= 2).

    The term count depends on n and ymax only, and every value is computed by the same
    sequence of operations (powers by repeated products, terms added in order), so a
    value's result does not depend on the other values of the array: the vectorised and
    the pair-by-pair covariance routes evaluate the same arguments in different batches.
    """
    k = _series_terms(n, ymax)
    coef = _INV_FACTORIAL[n : n + k]
    z = -np.ravel(y)
    if z.size <= _SERIES_MATRIX_MAX:
        p = np.empty((z.size, k))
        p[:, 0] = 1.0
        p[:, 1:] = z[:, None]
        np.multiply.accumulate(p, axis=1, out=p)
        p *= coef
        total = np.add.accumulate(p, axis=1)[:, -1]
    else:
        power = np.ones(z.shape)
        total = power * coef[0]
        term = np.empty(z.shape)
        for c in coef[1:]:
            power *= z
            total += np.multiply(power, c, out=term)
    return (total * z**n).reshape(np.shape(y))


#: Below this |y| the remainder is summed as its own series; above it exp(-y) less the
#: polynomial loses at most |y|^j/j! / |E_n(y)| ulps: under 60 for n = 2, 3 above 1/2,
#: under 200 for n = 4, 5 above 1 (at most 3e-14 relative).
_SERIES_BELOW = {2: 0.5, 3: 0.5, 4: 1.0, 5: 1.0}


def expm_remainder(y, n: int) -> np.ndarray:
    """E_n(y) = exp(-y) - sum_{j<n} (-y)^j / j!  (Taylor remainder), accurate for small y too.

    E_1 = expm1(-y); for n >= 2 below :data:`_SERIES_BELOW` the series of the remainder
    itself (to full precision), above it exp(-y) less the polynomial.  Each value's result
    is independent of the others in ``y``.
    """
    y = np.asarray(y, dtype=np.float64)
    if n <= 0:
        return np.exp(-y)
    if n == 1:
        return np.expm1(-y)
    below = _SERIES_BELOW.get(n, 2.0)
    small = np.abs(y) < below
    if small.all():
        return _remainder_series(y, n, below)
    out = np.empty_like(y)
    if small.any():
        out[small] = _remainder_series(y[small], n, below)
    big = ~small
    yb = y[big]
    poly = np.zeros_like(yb)
    term = np.ones_like(yb)
    for j in range(n):
        poly += term
        term = term * (-yb) / (j + 1)
    out[big] = np.exp(-yb) - poly
    return out


def gamma_lattice(kind: str, k: np.ndarray, tau0: float, tc: float) -> np.ndarray:
    """Gamma_x at integer lags k (exact for tau0-averaged rate; Q is Kronecker)."""
    k = np.asarray(k, dtype=np.float64)
    t = np.abs(k) * tau0
    if kind == "Q":
        return (k == 0).astype(np.float64)
    if kind == "N":
        return -0.5 * t
    if kind == "K":
        return t**3 / 12.0
    if kind == "B":
        with np.errstate(divide="ignore", invalid="ignore"):
            v = t**2 * np.log(t) / (2.0 * math.pi)
        return np.where(t > 0, v, 0.0)
    if kind == "GM":
        return -(tc**2) * expm_remainder(t / tc, 3)
    raise AssertionError(kind)


def weighted_components(terms: NoiseTerms) -> list[tuple[str, float, float]]:
    comps = []
    for kind, name in zip(
        POWER_LAW_KINDS,
        ("quantization", "noise_density", "bias_instability", "bias_random_walk"),
        strict=True,
    ):
        v = getattr(terms, name)
        if v:
            comps.append((kind, v**2, 0.0))
    for sigma, tc in terms.gauss_markov:
        if sigma:
            comps.append(("GM", sigma**2, tc))
    return comps


@dataclass(frozen=True)
class Functional:
    """sum_p a_p * (box_{w1} * box_{w2} * ... applied at offset o_p) on the angle samples x.

    ``taps`` is ((a_p, o_p), ...) and ``boxes`` the widths (samples) of the moving
    sums convolved with it.  ``vanishing`` is how many moments of the taps are
    zero (2 for the second difference, 1 for a first difference).
    """

    taps: tuple[tuple[float, int], ...]
    boxes: tuple[int, ...]
    vanishing: int

    @property
    def length(self) -> int:
        return max(o for _, o in self.taps) + sum(w - 1 for w in self.boxes) + 1

    def value_at(self, v: np.ndarray) -> np.ndarray:
        """The dense weight at (integer) positions v, 0 outside the filter."""
        v = np.asarray(v, dtype=np.float64)
        out = np.zeros(v.shape)
        for a, o in self.taps:
            u = v - o
            if not self.boxes:
                out += a * (u == 0)
            elif len(self.boxes) == 1:
                out += a * ((u >= 0) & (u <= self.boxes[0] - 1))
            elif len(self.boxes) == 2:
                w1, w2 = self.boxes
                out += a * np.clip(
                    np.minimum(np.minimum(u + 1, w1), np.minimum(w2, w1 + w2 - 1 - u)), 0, None
                )
            else:
                raise AssertionError("at most two boxes")
        return out

    def dense(self) -> np.ndarray:
        c = np.zeros(max(o for _, o in self.taps) + 1)
        for a, o in self.taps:
            c[o] += a
        for w in self.boxes:
            c = np.convolve(c, np.ones(w))
        return c


def stat_functional(estimator: str, m: int) -> Functional:
    # docs/theory.md §2.1-2.3: AVAR filter x_{j+2m} - 2x_{j+m} + x_j; MVAR its m-sample moving sum.
    taps = ((1.0, 0), (-2.0, m), (1.0, 2 * m))
    return Functional(taps, (m,) if estimator == "modified" else (), 2)


def stat_norm(estimator: str, m: int, tau0: float) -> float:
    tau = m * tau0
    return 2.0 * m * m * tau * tau if estimator == "modified" else 2.0 * tau * tau


_HARMONIC = np.concatenate(([0.0], np.cumsum(1.0 / np.arange(1, 40))))


#: Terms of the multipole expansion for flicker and GM (|edge offset| <= |y|/3: 3^-22 ~ 3e-11).
_TAYLOR_TERMS = 22


_POWER = {"N": (-0.5, 1), "K": (1.0 / 12.0, 3)}  # Gamma_x = c |t|^q


def _antideriv(kind: str, j: int, t: np.ndarray, tau0: float, tc: float) -> np.ndarray:
    """j-th antiderivative (j < 0: |j|-th derivative) of the continuous Gamma_x of a unit
    component at t (s), with the parity of Gamma_x (even) carried along: A_j(-t) = (-1)^j A_j(t).

    Polynomials that the Allan filters annihilate are dropped; white angle (Q) is
    tau0 delta(t) in the continuous limit, so it exists only for j >= 1.
    """
    a = np.abs(t)
    sgn = 1.0 if j % 2 == 0 else np.sign(t)
    if kind in _POWER:
        c0, q0 = _POWER[kind]
        if j < -q0:
            return np.zeros_like(a)
        return sgn * (c0 * math.factorial(q0) / math.factorial(q0 + j)) * a ** (q0 + j)
    if kind == "Q":
        if j < 1:
            raise AssertionError("white angle has no continuous Gamma_x; it lives on the lattice")
        return sgn * (tau0 / (2.0 * math.factorial(j - 1))) * a ** (j - 1)
    if kind == "B":
        q, c = 2, 1.0 / (2.0 * math.pi)
        with np.errstate(divide="ignore", invalid="ignore"):
            if q + j >= 0:
                lg = np.log(np.where(a > 0, a, 1.0)) - (_HARMONIC[q + j] - _HARMONIC[q])
                v = (c * math.factorial(q) / math.factorial(q + j)) * a ** (q + j) * lg
                if q + j > 0:
                    v = np.where(a > 0, v, 0.0)
            else:
                p = -j
                v = (
                    c
                    * math.factorial(q)
                    * (-1.0) ** (p - q - 1)
                    * math.factorial(p - q - 1)
                    / a ** (p - q)
                )
        return sgn * v
    if kind == "GM":
        return sgn * (-(tc**2) * (-tc) ** j) * expm_remainder(a / tc, 3 + j)
    raise AssertionError(kind)


def _poly_degree(kind: str, nb: int) -> int:
    """Degree of the polynomial that A_nb of a power-law kind is on each side of 0."""
    return nb - 1 if kind == "Q" else _POWER[kind][1] + nb


class _Rep:
    """One functional as positions d (samples) and coefficients.

    ``dense``: every sample of the filter (exact lattice semantics, nb = 0);
    otherwise the edge representation, where each moving sum over w samples is a
    difference of the antiderivative at its two edges (continuous limit).
    """

    def __init__(self, f: Functional, *, left: bool, dense: bool):
        if dense:
            c = f.dense()
            keep = c != 0.0
            self.pos = np.arange(c.size, dtype=np.float64)[keep]
            self.coef = c[keep]
            self.nb = 0
            self.vanishing = f.vanishing
        else:
            edges = {0.0: 1.0}
            for w in f.boxes:
                new: dict[float, float] = {}
                for e, c0 in edges.items():
                    # The sum over samples 0..w-1 is the integral over [-1/2, w - 1/2] (midpoint
                    # rule): right operand F(s + w - 1/2) - F(s - 1/2), left operand
                    # F(s + 1/2) - F(s - w + 1/2), i.e. positions -1/2 (+) and w - 1/2 (-).
                    up, down = (e - 0.5, e + w - 0.5) if left else (e + w - 0.5, e - 0.5)
                    new[up] = new.get(up, 0.0) + c0
                    new[down] = new.get(down, 0.0) - c0
                edges = new
            pc: dict[float, float] = {}
            for a, o in f.taps:
                for e, c0 in edges.items():
                    pc[o + e] = pc.get(o + e, 0.0) + a * c0
            keys = sorted(k for k, v in pc.items() if v != 0.0)
            self.pos = np.array(keys, dtype=np.float64)
            self.coef = np.array([pc[k] for k in keys])
            self.nb = len(f.boxes)
            self.vanishing = f.vanishing + self.nb
        self.dense = dense
        self.center = 0.5 * (self.pos.min() + self.pos.max())
        self.delta = self.pos - self.center
        self.radius = float(np.max(np.abs(self.delta)))
        rad = self.radius if self.radius > 0 else 1.0
        powers = (self.delta / rad)[None, :] ** np.arange(self.vanishing + _TAYLOR_TERMS + 8)[
            :, None
        ]
        self.mom = powers @ self.coef
        self.mom[: self.vanishing] = 0.0
        self._exp_sums: dict[tuple[bool, float], float] = {}

    def exp_sum(self, from_max: bool, x: float) -> float:
        """:func:`_exp_sum` at the distances from the last (``from_max``) or the first
        position, cached per x (a GM's x = tau0/Tc recurs for every pair the filter is in)."""
        key = (from_max, x)
        v = self._exp_sums.get(key)
        if v is None:
            if len(self._exp_sums) > 256:
                self._exp_sums.clear()
            u = self.pos.max() - self.pos if from_max else self.pos - self.pos.min()
            v = self._exp_sums[key] = _exp_sum(self, u, x)
        return v


@lru_cache(maxsize=4096)
def _rep(f: Functional, left: bool, dense: bool) -> _Rep:
    return _Rep(f, left=left, dense=dense)


class Pair:
    """r(s) = Cov(f1 . x at a, f2 . x at a + s) for unit components.

    r(s) = tau0^-nb sum_j sum_l c1_j c2_l A_nb((s + d2_l - d1_j) tau0), nb the number
    of continuous boxes.  The side with the smaller radius is applied by its
    multipole expansion wherever its edges are far (3 radii) from the kink of A,
    directly elsewhere: this keeps full precision for filters of very different length.
    """

    def __init__(
        self,
        f1: Functional,
        f2: Functional,
        tau0: float,
        *,
        dense1: bool = False,
        dense2: bool = False,
    ):
        self.f1, self.f2 = f1, f2
        self.r1, self.r2 = _rep(f1, True, dense1), _rep(f2, False, dense2)
        self.tau0 = tau0
        self.nb = self.r1.nb + self.r2.nb
        self.vanishing = self.r1.vanishing + self.r2.vanishing
        self.lo = -float(self.r2.pos.max() - self.r1.pos.min())
        self.hi = -float(self.r2.pos.min() - self.r1.pos.max())
        self.width = max(self.hi - self.lo, 1.0)
        self._shifts = None

    @property
    def shifts(self) -> np.ndarray:
        """Distinct lags -s at which some argument of A vanishes (the kinks), sorted."""
        self._combine()
        return self._shifts

    @property
    def shift_coef(self) -> np.ndarray:
        self._combine()
        return self._shift_coef

    def _combine(self) -> None:
        if self._shifts is None:
            shifts = (self.r2.pos[None, :] - self.r1.pos[:, None]).ravel()
            coefs = (self.r1.coef[:, None] * self.r2.coef[None, :]).ravel()
            uniq, inv = np.unique(shifts, return_inverse=True)
            self._shifts = uniq
            self._shift_coef = np.bincount(inv, weights=coefs)

    def values(self, kind: str, s: np.ndarray, tc: float = 0.0, *, mask: bool = True) -> np.ndarray:
        """r(s) of a unit component; power laws are exactly zero outside the support
        when the filters annihilate them there (``mask``)."""
        s = np.asarray(s, dtype=np.float64)
        out = np.zeros(s.shape)
        if s.size == 0:
            return out
        if kind == "Q" and (self.r1.dense or self.r2.dense) and self.nb > 0:
            # one exact side against a continuous one: white angle is local, so evaluate
            # r(s) = sum_i c1_i c2(i - s) exactly at integer s (zero between the kinks)
            integer = s == np.round(s)
            if np.any(integer):
                si = s[integer]
                if self.r1.dense:
                    vals = self.f2.value_at(self.r1.pos[None, :] - si[:, None]) @ self.r1.coef
                else:
                    vals = self.f1.value_at(self.r2.pos[None, :] + si[:, None]) @ self.r2.coef
                out[integer] = vals
            return out
        if kind == "Q" and self.nb == 0:
            # Kronecker Gamma_x: only at integer lags s = -shift
            idx = np.clip(np.searchsorted(self.shifts, -s), 0, self.shifts.size - 1)
            hit = self.shifts[idx] == -s
            out[hit] = self.shift_coef[idx[hit]]
            return out
        inside = (s > self.lo) & (s < self.hi)
        if kind == "GM":
            if np.any(inside):
                out[inside] = self._split(kind, s[inside], tc)
            if np.any(~inside):
                out[~inside] = self._gm_tail(s[~inside], tc)
            return out
        if kind == "B":
            beyond = np.maximum(s - self.hi, self.lo - s)
            sel = beyond <= FLICKER_TAIL * self.width
        elif mask and self.vanishing >= _poly_degree(kind, self.nb) + 1:
            sel = inside
        else:
            sel = np.ones(s.shape, dtype=bool)
        if np.any(sel):
            out[sel] = self._split(kind, s[sel], tc)
        return out

    def _split(self, kind: str, s: np.ndarray, tc: float) -> np.ndarray:
        tau0, nb = self.tau0, self.nb
        if self.r1.radius <= self.r2.radius:
            inner, outer, si, so = self.r1, self.r2, -1.0, 1.0
        else:
            inner, outer, si, so = self.r2, self.r1, 1.0, -1.0
        y = s[None, :] + so * outer.pos[:, None] + si * inner.center  # (n_outer, n_s)
        h = np.zeros(y.shape)
        far = np.abs(y) > 3.0 * inner.radius if inner.radius > 0 else np.ones(y.shape, dtype=bool)
        if np.any(far) and kind == "GM":
            h[far] = _gm_multipole(inner, si, y[far] * tau0, tau0, tc, nb)
        elif np.any(far):
            yf = y[far] * tau0
            acc = np.zeros(yf.shape)
            pmax = inner.vanishing + _TAYLOR_TERMS
            if kind in _POWER or kind == "Q":
                pmax = min(pmax, _poly_degree(kind, nb) + 1)
            scale = inner.radius * tau0
            for p in range(inner.vanishing, pmax):
                mu = inner.mom[p]
                if mu != 0.0:
                    acc += ((si**p) * mu * scale**p / math.factorial(p)) * _antideriv(
                        kind, nb - p, yf, tau0, tc
                    )
            h[far] = acc
        near = ~far
        if np.any(near):
            args = (y[near][:, None] + si * inner.delta[None, :]) * tau0
            h[near] = _antideriv(kind, nb, args, tau0, tc) @ inner.coef
        return (outer.coef @ h) / tau0**nb

    def _gm_tail(self, s: np.ndarray, tc: float) -> np.ndarray:
        # Beyond the support only exp(-|t|/Tc) survives (the filters annihilate the
        # polynomial part of the remainder), and the exponential factorises over the sides:
        # right of it,
        #   sum c1 c2 e^{-(s + d2 - d1) x} = e^{-(s - hi) x} S(d2 - min d2) S(max d1 - d1).
        x = self.tau0 / tc
        scale = -(tc**2) * (-tc) ** self.nb / self.tau0**self.nb
        out = np.zeros(s.shape)
        right = s >= self.hi
        if np.any(right):
            g = self.r2.exp_sum(False, x) * self.r1.exp_sum(True, x)
            out[right] = scale * g * np.exp(-(s[right] - self.hi) * x)
        left = s <= self.lo
        if np.any(left):
            # |t| = -(s + d2 - d1) = (lo - s) + (max d2 - d2) + (d1 - min d1)
            g = self.r2.exp_sum(True, x) * self.r1.exp_sum(False, x)
            out[left] = scale * (-1.0) ** self.nb * g * np.exp(-(self.lo - s[left]) * x)
        return out


def _gm_multipole(inner: _Rep, si: float, yf: np.ndarray, tau0: float, tc: float, nb: int):
    """The far-field expansion of :meth:`Pair._split` for a unit GM, all orders at once.

    Order p contributes w_p A_{nb-p}(yf), w_p = si^p mu_p (radius tau0)^p / p!, and the GM
    antiderivative A_j(t) = sgn_j(t) (-Tc^2 (-Tc)^j) E_{3+j}(|t|/Tc) is the plain exponential
    exp(-|t|/Tc) times a constant wherever 3 + j <= 0: those orders add up to
    exp(-|t|/Tc) (C_even + sign(t) C_odd) (by the parity of j), and only the first few
    orders need a Taylor remainder of their own.
    """
    a = np.abs(yf) / tc
    sg = np.sign(yf)
    scale = inner.radius * tau0
    even = odd = 0.0
    acc = np.zeros(yf.shape)
    for p in range(inner.vanishing, inner.vanishing + _TAYLOR_TERMS):
        mu = inner.mom[p]
        if mu == 0.0:
            continue
        j = nb - p
        c = ((si**p) * mu * scale**p / math.factorial(p)) * (-(tc**2) * (-tc) ** j)
        if 3 + j > 0:
            acc += (c * sg if j % 2 else c) * expm_remainder(a, 3 + j)
        elif j % 2:
            odd += c
        else:
            even += c
    if even or odd:
        acc += np.exp(-a) * (even + odd * sg)
    return acc


def _exp_sum(rep: _Rep, u: np.ndarray, x: float) -> float:
    """sum_j c_j exp(-u_j x) for u_j >= 0, where the weights' first ``vanishing`` moments are zero:
    through the Taylor remainders when all u x are small (the sum is then a high difference)."""
    ux = u * x
    if float(ux.max()) < 2.0:
        return float(rep.coef @ expm_remainder(ux, rep.vanishing))
    return float(rep.coef @ np.exp(-ux))


def r_lattice(
    f1: Functional, f2: Functional, kinds, tau0: float, tc: float, k0: int, k1: int
) -> dict:
    """Exact r(k) on the lattice for integer k in [k0, k1], for each kind (docs/theory.md §2.4)."""
    c1, c2 = f1.dense(), f2.dense()
    # r(k) = sum_i sum_j c1_i c2_j Gamma(k + j - i) = sum_l cc(l) Gamma(k + l)
    # with cc(l) = sum_i c1_i c2_{i+l}
    cc = np.correlate(c2, c1, mode="full")
    lmin = -(len(c1) - 1)
    lags = np.arange(k0 + lmin, k1 + lmin + len(cc))
    return {
        kind: np.convolve(gamma_lattice(kind, lags, tau0, tc), cc[::-1], mode="valid")
        for kind in kinds
    }


_GL_X, _GL_W = np.polynomial.legendre.leggauss(6)


def gl_nodes(edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    edges = np.unique(edges)
    a, b = edges[:-1], edges[1:]
    half = (b - a)[:, None] / 2.0
    mid = (b + a)[:, None] / 2.0
    return (mid + half * _GL_X[None, :]).ravel(), (half * _GL_W[None, :]).ravel()


def geometric_edges(start: float, stop: float, first: float) -> np.ndarray:
    """Panel edges from start to stop (either direction), widths growing by 1.6 from ``first``."""
    d = 1.0 if stop > start else -1.0
    e = [start]
    step = max(first, 0.5)
    while (stop - e[-1]) * d > 0:
        e.append(e[-1] + d * step)
        step *= 1.6
    e[-1] = stop
    return np.array(e)


#: Lattice (exact) evaluation when both filters together are at most this long (samples).
LATTICE_MAX = 600


#: A filter at most this long is kept exact (dense) against a long one; its lags are summed
#: on the integers near the kinks (the continuous limit is off by O(1) for m ~ 1).
DENSE_MAX = 64


#: Lags summed exactly on each side of a kink (flicker's r is log-singular there, and the
#: midpoint rule's error near a log singularity decays only as 1/distance).
_KINK_MARGIN = 64


#: Flicker tail kept to this many support widths beyond the support (r^2 ~ lag^-4 there).
FLICKER_TAIL = 64


def _overlap_count(k: np.ndarray, n1: int, n2: int) -> np.ndarray:
    """Number of (a, b) with a < n1, b < n2, b - a = k (overlapping/modified estimators)."""
    return np.clip(np.minimum(n1, n2 - k) - np.maximum(0, -k), 0, None).astype(np.float64)


class PairNodes:
    """Quadrature of sum_k N(k) r_c(k) r_c'(k) for one pair of taus.

    ``values[kind]`` holds r at ``nodes`` for the power-law kinds and flicker; GM
    values are computed per Tc by :meth:`gm`.  ``spikes`` carry the white-angle
    (Kronecker) part of the AVAR filter where the lags are integrated, not summed.
    """

    def __init__(self, *, pair: Pair, nodes, weights, values, lattice=None, spikes=None):
        self.pair, self.nodes, self.weights, self.values = pair, nodes, weights, values
        self.lattice = lattice  # (k0, k1, n_compact) when the compact part is exact
        self.spikes = spikes  # (nodes, N(k), q values, {kind: values at the spike nodes})

    def gm(self, tc: float) -> np.ndarray:
        if self.lattice is None:
            return self.pair.values("GM", self.nodes, tc)
        k0, k1, nc = self.lattice
        vc = (
            r_lattice(self.pair.f1, self.pair.f2, ("GM",), self.pair.tau0, tc, k0, k1)["GM"]
            if nc
            else np.zeros(0)
        )
        return np.concatenate((vc, self.pair.values("GM", self.nodes[nc:], tc)))


def _windows(pair: Pair) -> list[tuple[int, int]]:
    """Integer ranges of lags around the kinks produced by the dense (short) side."""
    dense, other = (pair.r1, pair.r2) if pair.r1.dense else (pair.r2, pair.r1)
    span = (dense.pos.min(), dense.pos.max())
    wins = []
    for d in other.pos:
        if dense is pair.r1:  # kinks at s = d1 - d2
            a, b = span[0] - d, span[1] - d
        else:
            a, b = d - span[1], d - span[0]
        # flicker makes r log-singular at each kink: sum the lags exactly well beyond it
        wins.append((int(math.floor(a)) - _KINK_MARGIN, int(math.ceil(b)) + _KINK_MARGIN))
    wins.sort()
    merged = [list(wins[0])]
    for a, b in wins[1:]:
        if a <= merged[-1][1] + 1:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return [(a, b) for a, b in merged]


def pair_nodes(f1: Functional, f2: Functional, n1: int, n2: int, tau0: float) -> PairNodes:
    kmin, kmax = -n1 + 1, n2 - 1  # lags with a positive pair count
    kinks = np.array([0.0, n2 - n1, -n1, n2], dtype=np.float64)
    values: dict[str, list] = {k: [] for k in POWER_LAW_KINDS}
    spikes = None
    lattice = None
    if f1.length + f2.length <= LATTICE_MAX:
        pair = Pair(f1, f2, tau0, dense1=True, dense2=True)
        k0 = int(max(math.ceil(pair.lo) - _KINK_MARGIN, kmin))
        k1 = int(min(math.floor(pair.hi) + _KINK_MARGIN, kmax))
        kc = np.arange(k0, k1 + 1, dtype=np.float64) if k1 >= k0 else np.zeros(0)
        wc = _overlap_count(kc, n1, n2)
        if kc.size:
            lat = r_lattice(f1, f2, POWER_LAW_KINDS, tau0, 0.0, k0, k1)
            for kind in POWER_LAW_KINDS:
                values[kind].append(lat[kind])
        lattice = (k0, k1, kc.size)
        t_lo, t_hi = k0 - 0.5, k1 + 0.5
    elif min(f1.length, f2.length) <= DENSE_MAX:
        pair = Pair(f1, f2, tau0, dense1=f1.length <= f2.length, dense2=f2.length < f1.length)
        a_all, b_all = max(pair.lo - _KINK_MARGIN, kmin), min(pair.hi + _KINK_MARGIN, kmax)
        ints, gl_edges = [], []
        prev = a_all
        for a, b in _windows(pair):
            a, b = max(a, math.ceil(a_all)), min(b, math.floor(b_all))
            if b < a:
                continue
            if a - 0.5 > prev:
                gl_edges.append((prev, a - 0.5))
            ints.append(np.arange(a, b + 1, dtype=np.float64))
            prev = b + 0.5
        if b_all > prev:
            gl_edges.append((prev, b_all))
        ki = np.concatenate(ints) if ints else np.zeros(0)
        nodes_g, w_g = [], []
        for a, b in gl_edges:
            # geometric panels from both ends: r is log-singular at the kinks (flicker)
            mid = 0.5 * (a + b)
            e = np.concatenate((geometric_edges(a, mid, 4.0), geometric_edges(b, mid, 4.0)))
            e = np.concatenate((e, kinks[(kinks > a) & (kinks < b)]))
            x, w = gl_nodes(e)
            nodes_g.append(x)
            w_g.append(w)
        kg = np.concatenate(nodes_g) if nodes_g else np.zeros(0)
        wg = np.concatenate(w_g) if w_g else np.zeros(0)
        kc = np.concatenate((ki, kg))
        wc = np.concatenate((np.ones(ki.size), wg)) * _overlap_count(kc, n1, n2)
        for kind in POWER_LAW_KINDS:
            values[kind].append(pair.values(kind, kc))
        t_lo = (ki.min() - 0.5) if ki.size and ki.min() - 0.5 <= a_all else a_all
        t_hi = (ki.max() + 0.5) if ki.size and ki.max() + 0.5 >= b_all else b_all
    else:
        pair = Pair(f1, f2, tau0)
        a, b = max(pair.lo, kmin), min(pair.hi, kmax)
        inner = np.concatenate(([a, b], -pair.shifts, kinks))
        kc, wq = gl_nodes(inner[(inner >= a) & (inner <= b)])
        wc = wq * _overlap_count(kc, n1, n2)
        for kind in POWER_LAW_KINDS:
            values[kind].append(
                np.zeros(kc.shape) if (kind == "Q" and pair.nb == 0) else pair.values(kind, kc)
            )
        t_lo, t_hi = a, b
        if pair.nb == 0:
            ks = -pair.shifts
            ok = (ks >= kmin) & (ks <= kmax)
            ks = ks[ok]
            spikes = (
                ks,
                _overlap_count(ks, n1, n2),
                pair.shift_coef[ok],
                {kind: pair.values(kind, ks) for kind in ("N", "B", "K")},
            )
    # Tails (only flicker and GM are non-zero there): geometric panels out to the end
    # of the pair-count range, broken at the count's kinks.
    tails = []
    for start, stop in ((t_hi, kmax + 0.5), (t_lo, kmin - 0.5)):
        if (stop - start) * (1.0 if stop > start else -1.0) <= 0:
            continue
        e = geometric_edges(start, stop, pair.width / 4.0)
        lo_e, hi_e = min(start, stop), max(start, stop)
        e = np.concatenate((e, kinks[(kinks > lo_e) & (kinks < hi_e)]))
        tails.append(gl_nodes(e))
    if tails:
        kt = np.concatenate([t[0] for t in tails])
        wt = np.concatenate([t[1] for t in tails]) * _overlap_count(kt, n1, n2)
    else:
        kt, wt = np.zeros(0), np.zeros(0)
    for kind in POWER_LAW_KINDS:
        values[kind].append(pair.values(kind, kt) if kind == "B" else np.zeros(kt.shape))
    vals = {k: np.concatenate(v) for k, v in values.items()}
    return PairNodes(
        pair=pair,
        nodes=np.concatenate((kc, kt)),
        weights=np.concatenate((wc, wt)),
        values=vals,
        lattice=lattice,
        spikes=spikes,
    )


def mvar_lattice_single(kind: str, m: int, tau0: float, tc: float) -> float:
    """MVAR (unit weight) of one component at averaging factor m, exact (lattice) or
    continuous-limit for very large m where the lattice sum is O(m) anyway."""
    f = stat_functional("modified", m)
    if f.length <= 200_000:
        # r(0) = sum_l cc(l) Gamma(l) with cc the autocorrelation of c = box_m * A
        # = triangle_m * (1, -4, 6, -4, 1 at lags 0, +-m, +-2m): O(m) terms.
        tri_l = np.arange(-(m - 1), m)
        tri = (m - np.abs(tri_l)).astype(np.float64)
        total = 0.0
        for d, a in zip((-2, -1, 0, 1, 2), (1.0, -4.0, 6.0, -4.0, 1.0), strict=True):
            total += a * float(tri @ gamma_lattice(kind, tri_l + d * m, tau0, tc))
        return total / stat_norm("modified", m, tau0)
    return float(Pair(f, f, tau0).values(kind, np.zeros(1), tc)[0]) / stat_norm("modified", m, tau0)
