"""The bias model and its Gauss-Markov term from the Whittle likelihood of block means.

docs/theory.md §5.6.  The rate's means over blocks of length b (:class:`BlockMeans`, up to
16384 per axis) have, for Gaussian data, a periodogram I_j at the Fourier frequencies
nu_j = j / n (cycles per block, j >= 1: an offset only touches j = 0) whose ordinates are
close to independent exponential variates of mean E I_j, so

    -ln L = sum_j [ ln E I_j + I_j / E I_j ]         (Whittle 1953)

is the log likelihood up to a constant and O(1/n), nearly as efficient as the exact one.
E I_j is the *expected periodogram* of the finite series, leakage included, not the
spectrum (the debiased Whittle likelihood, Sykulski et al. 2019, Biometrika 106(2)): at the
lowest frequencies, where a GM's information about Tc lives, the spectrum would be biased.
E I_j is linear in the squared coefficients, and exact for each term of the model:

* white rate noise N:  N^2 / b;
* a first-order Gauss-Markov term (sigma, Tc), a = b / Tc: the block means of an
  Ornstein-Uhlenbeck process have the autocovariance sigma^2 2 (a - 1 + e^-a) / a^2 at
  lag 0 and sigma^2 (1 - e^-a)^2 / a^2 e^(-a (h - 1)) at lag h >= 1, and
  E I_j = sum_{|h| < n} (1 - |h|/n) acov(h) cos(2 pi j h / n), one FFT per Tc;
* rate random walk K and flicker B: the block means are a cumulated stationary series
  (increments an MA(1) with variance 2 K^2 b / 3 and lag-one covariance K^2 b / 6; for
  flicker, S = B^2 / (2 pi |f|) averaged over a block and aliased, sum_k sinc^2 / |nu + k|
  by the Hurwitz zeta, transformed to lags), whose expected periodogram has the closed
  form of :func:`_expected_cumulated`.

Only nu <= ``NU_MAX`` is used: the upper half of the band adds nothing about the bias and
holds what a sensor's output filter, quantization or white angle noise leaves in the
block means.  The coefficients at a given Tc solve the Whittle score equations by Fisher
scoring (reweighted non-negative least squares); Tc is profiled on a log grid and refined.

The bias model is chosen among white noise plus any of {B, GM, K} by the smallest
2 (-ln L) + penalty, the penalty of a term being the likelihood-ratio threshold the
whole-curve fit uses for it (``Z_KEEP``^2 for B and K), and for a GM, a random walk with
one more parameter (1/Tc) on its boundary, that plus ``RW_RISE``; a model with a GM must
also lead the best one with a flicker floor by ``FLICKER_MARGIN`` (the two are not
nested).  A GM whose Tc the likelihood does not bound from above (its Tc -> infinity
limit, a random walk with K^2 = 2 sigma^2 / Tc, within ``RW_RISE`` of it in 2 ln L) is
modelled as that random walk.  sigma and Tc get profile-likelihood 95 % intervals
(2 ln L within chi2_1(0.95) of its maximum, the other parameters refitted).

No estimator does better than the Cramer-Rao bound; for a noise-free, continuously observed
GM of length T it gives a relative sd of Tc of sqrt(2 Tc / T), and white noise on top makes
it wider (benchmarks/gm_accuracy.py prints both beside this estimator's errors).

Internal to :mod:`imu_model.identify` (used by :mod:`~imu_model.identify.fit`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import combinations

import numpy as np
import scipy.optimize
import scipy.special

from ..allan.blocks import MAX_BLOCKS, BlockMeans
from ..stats import chi2_quantile
from ..theory.discrete import DT_TC_RATIO
from .bias_model import RANDOM_WALK_WORDS
from .coefficients import Z_KEEP

__all__ = ["SpectralFit", "spectral_fit", "bias_label", "gm_cramer_rao", "MIN_BLOCKS", "NU_MAX"]

#: Fewest block means (over all segments) the likelihood is used with.
MIN_BLOCKS = 512

#: A segment shorter than this many block means is left out of the likelihood.
_MIN_SEGMENT = 64

#: Highest frequency used, cycles per block (see the module docstring).
NU_MAX = 0.25

#: 2 ln L a GM must beat its random-walk limit by for its Tc to count as bounded: the one-sided
#: 5 % test of a parameter on its boundary (1/Tc = 0), chi2_1(0.90) (Self & Liang 1987).
RW_RISE = float(chi2_quantile(0.90, 1))

#: Penalty in 2 ln L of each optional term of the bias model: Z_KEEP^2 (the whole-curve fit's
#: threshold) for B and K; a GM is a random walk plus one parameter, 1/Tc, tested on its
#: boundary, so it costs Z_KEEP^2 + RW_RISE: it replaces K (or B) only when it explains the
#: block means better by RW_RISE.
PENALTY = {
    "bias_instability": Z_KEEP**2,
    "bias_random_walk": Z_KEEP**2,
    "gauss_markov": Z_KEEP**2 + RW_RISE,
}

#: Lead in 2 (-ln L) + penalty a model with a GM needs over the best model with a flicker
#: floor (and no GM): the two are not nested, and a GM's free Tc lets it follow a stretch of
#: a flicker spectrum.  On flicker + random-walk sensors (the consumer-MEMS preset, 2 h,
#: 100 Hz, 12 seeds x 2 axes) a GM model led B + K by 0.9-3.3 after the penalties in 8 of 24
#: logs; the margin of one more parameter at z = 2 keeps them flicker.
FLICKER_MARGIN = Z_KEEP**2

#: Rise of 2 ln L that bounds a 95 % profile-likelihood interval.
CHI2_95 = float(chi2_quantile(0.95, 1))

#: Correlation times sought: from this many blocks to this multiple of the longest segment.
_TC_LOW_BLOCKS, _TC_HIGH_LENGTHS = 2.0, 10.0
#: A GM whose fitted Tc lies within this share of the shortest Tc sought sits on that bound.
_TC_AT_FLOOR = 0.01

#: Log-Tc grid of the profile, points per decade.
_TC_PER_DECADE = 8

#: A scaled coefficient below this is zero (its log is reported at this floor).
_C_FLOOR = 1e-30

#: Fisher-scoring passes at most, and the relative change of -ln L that ends them.
_SCORING_ITER, _SCORING_TOL = 200, 1e-11

_OPTIONAL = ("bias_instability", "gauss_markov", "bias_random_walk")
_SYMBOL = {"bias_instability": "B", "gauss_markov": "GM", "bias_random_walk": "K"}


@dataclass
class SpectralFit:
    """Result of :func:`spectral_fit`.

    Attributes
    ----------
    model : str
        One of ``imu_model.identify.bias_model.BIAS_MODELS``.
    terms : tuple of str
        The bias terms of the chosen model (``bias_instability``, ``gauss_markov``,
        ``bias_random_walk``), white noise always implied.
    values : dict
        Squared coefficients of the chosen model (``noise_density``, ``bias_instability``,
        ``bias_random_walk``: squared IEEE 952 coefficients; ``gm_sigma2`` and ``gm_tc``).
    sigma_ci, tc_ci : (float, float) or None
        95 % profile-likelihood intervals of the GM's sigma and Tc.
    gm_lower : (float, float) or None
        For a GM the data bound from below only (its Tc not bounded above: modelled as
        a random walk, ``gm_null``): the lower ends of the 95 % profile-likelihood
        intervals of its sigma and Tc; the upper ends are infinite.
    reason : str
        Why this model, in words.
    criteria : dict
        2 (-ln L) + penalty of every candidate model, by its label.
    gm_null : str or None
        Why a GM is not in the model (None when it is).
    blocks, block_s : int, float
        Block means used and their length, s.
    """

    model: str
    terms: tuple[str, ...]
    values: dict[str, float]
    reason: str
    criteria: dict[str, float]
    blocks: int
    block_s: float
    sigma_ci: tuple[float, float] | None = None
    tc_ci: tuple[float, float] | None = None
    gm_lower: tuple[float, float] | None = None
    gm_null: str | None = None
    #: Variance of each squared coefficient of ``values`` (N^2, B^2, K^2, gm_sigma2) from the
    #: Whittle information at the estimate, Tc held (for the intervals of held terms).
    variances: dict[str, float] = field(default_factory=dict)


class _Periodogram:
    """Periodogram of the block means of every usable segment, with the expected periodogram
    of each term (module docstring).  The block means are not differenced: the end effect
    of the differenced white noise, (Y_n - Y_0)^2 / n in every ordinate, would bury the
    lowest frequencies, where a GM lives."""

    def __init__(self, blocks: BlockMeans):
        b = blocks.block_s
        self.b = b
        self.tau0 = blocks.tau0
        self.segs = []  # (n, j kept)
        ii = []
        self.length = 0.0
        for s in blocks.segments:
            if s.size < _MIN_SEGMENT:
                continue
            n = s.size
            spec = np.abs(np.fft.rfft(s - s.mean())) ** 2 / n
            j = np.arange(1, n // 2 + (n % 2))  # no zero frequency, no Nyquist
            j = j[j / n <= NU_MAX]
            self.segs.append((n, j))
            ii.append(spec[j])
            self.length = max(self.length, n * b)
        self.i = np.concatenate(ii) if ii else np.zeros(0)
        self.base = {"noise_density": [], "bias_instability": [], "bias_random_walk": []}
        for n, j in self.segs:
            self.base["noise_density"].append(np.full(j.size, 1.0 / b))
            r = np.zeros(n)
            r[0], r[1] = 2.0 * b / 3.0, b / 6.0
            self.base["bias_random_walk"].append(_expected_cumulated(r, n, j))
            self.base["bias_instability"].append(_expected_cumulated(_flicker_acov(n), n, j))
        self.base = {k: np.concatenate(v) if v else np.zeros(0) for k, v in self.base.items()}
        self.mean_i = float(np.mean(self.i)) if self.i.size else 0.0
        self._gm_cache: dict[float, np.ndarray] = {}

    def gm(self, tc: float) -> np.ndarray:
        """Expected periodogram of the block means of a unit-variance GM."""
        got = self._gm_cache.get(tc)
        if got is not None:
            return got
        a = self.b / tc
        one_phi = -math.expm1(-a)
        # a - 1 + e^-a by its series where the difference loses digits
        am1 = a * a / 2.0 - a**3 / 6.0 + a**4 / 24.0 if a < 1e-3 else a + math.expm1(-a)
        out = []
        for n, j in self.segs:
            # autocovariance of the block means: g0 at lag 0, c phi^(h-1) beyond
            h = np.arange(n, dtype=float)
            acov = (one_phi / a) ** 2 * np.exp(-a * np.maximum(h - 1.0, 0.0))
            acov[0] = 2.0 * am1 / (a * a)
            out.append(_expected(acov, n, j))
        v = np.concatenate(out)
        if len(self._gm_cache) > 256:
            self._gm_cache.clear()
        self._gm_cache[tc] = v
        return v


def _expected(acov: np.ndarray, n: int, j: np.ndarray) -> np.ndarray:
    """E I_j = sum_{|h|<n} (1 - |h|/n) acov(h) cos(2 pi j h / n) of a series of length n."""
    a = acov * (1.0 - np.arange(n) / n)
    return 2.0 * np.fft.rfft(a).real[j] - a[0]


def _expected_cumulated(gd: np.ndarray, n: int, j: np.ndarray) -> np.ndarray:
    """E I_j of Y_k = Y_0 + sum_{i<=k} d_i (k < n) for stationary increments d with the
    autocovariance ``gd``: with z = exp(-2 pi i j / n) the DFT is sum_i d_i (z^i - 1)/(1 - z)
    (Y_0 drops out at j != 0), so n |1 - z|^2 E I_j = A - 2 Re B + C with
    A = sum_{i,l} g(i-l) z^(i-l), B = sum_i z^i sum_l g(i-l), C = sum_{i,l} g(i-l)."""
    m = n - 1
    g = gd[:m]
    h = np.arange(m)
    wa = (m - h) * g
    a = 2.0 * np.fft.fft(wa, n).real[j] - wa[0]
    c = 2.0 * wa.sum() - wa[0]
    p = np.cumsum(g)
    i = np.arange(1, m + 1)
    gi = np.zeros(n)
    gi[1:] = p[i - 1] + p[m - i] - g[0]
    bb = np.fft.fft(gi).real[j]
    z2 = 4.0 * np.sin(np.pi * j / n) ** 2
    return (a - 2.0 * bb + c) / (n * z2)


def _flicker_acov(n: int) -> np.ndarray:
    """Autocovariance of the differenced block means of flicker (B = 1), lags 0..n-1, from its
    spectrum D sin^2(pi nu) [zeta(3, nu) + zeta(3, 1 - nu)] / (2 pi^3) on a fine grid."""
    m = max(8 * n, 1 << 16)
    nu = np.arange(1, m // 2 + 1) / m
    s2 = np.sin(np.pi * nu) ** 2
    f = 4.0 * s2 * s2 * (scipy.special.zeta(3.0, nu) + scipy.special.zeta(3.0, 1.0 - nu))
    f /= 2.0 * np.pi**3
    full = np.concatenate([[0.0], f, f[-2 if m % 2 == 0 else -1 :: -1]])[:m]
    return np.fft.ifft(full).real[:n]


def _nll(f: np.ndarray, i: np.ndarray) -> float:
    return float(np.sum(np.log(f) + i / f))


class _Model:
    """Whittle likelihood of white noise plus a set of bias terms, GM Tc given or profiled."""

    def __init__(self, pg: _Periodogram, terms: tuple[str, ...]):
        self.pg = pg
        self.lin = ["noise_density"] + [t for t in terms if t != "gauss_markov"]
        self.has_gm = "gauss_markov" in terms
        names = self.lin + (["gm_sigma2"] if self.has_gm else [])
        self.names = names
        # each basis scaled to the data's mean periodogram, so the log coefficients start at O(1)
        self.scale = {}
        for t in self.lin:
            self.scale[t] = pg.mean_i / max(float(np.mean(pg.base[t])), 1e-300)

    def design(self, tc: float | None) -> np.ndarray:
        cols = [self.pg.base[t] * self.scale[t] for t in self.lin]
        if self.has_gm:
            g = self.pg.gm(tc)
            cols.append(g * (self.pg.mean_i / max(float(np.mean(g)), 1e-300)))
        return np.column_stack(cols)

    def fit_linear(self, tc: float | None, u0: np.ndarray | None = None, fixed=None):
        """Minimise -ln L over the (scaled) coefficients at a given Tc; ``fixed`` = (index,
        log coefficient) holds one.  Returns (-ln L, log coefficients; a zero at the floor).

        The model is linear in the coefficients, so the Whittle score equations
        sum_j X_ja (f_j - I_j) / f_j^2 = 0 are solved by Fisher scoring, i.e. iteratively
        reweighted non-negative least squares of I_j on X_j with weights 1 / f_j^2, each
        step halved until -ln L does not rise."""
        x = self.design(tc)
        i = self.pg.i
        k = x.shape[1]
        free = np.ones(k, dtype=bool)
        off = np.zeros(i.size)
        c_fix = 0.0
        if fixed is not None:
            free[fixed[0]] = False
            c_fix = math.exp(fixed[1])
            off = x[:, fixed[0]] * c_fix
        xf = x[:, free]
        if u0 is None:
            c = np.full(xf.shape[1], 1.0 / k)
        else:
            c = np.exp(np.asarray(u0, dtype=float)[free])
            c[c < _C_FLOOR] = 0.0
        f = off + xf @ c
        if not np.all(f > 0):
            c = np.full(xf.shape[1], 1.0 / k)
            f = off + xf @ c
        val = _nll(f, i)
        # (nothing free: -ln L of the fixed coefficient alone; scipy's nnls must not see a
        # design without columns, see identify.gls._whitened_nnls)
        for _ in range(_SCORING_ITER if xf.shape[1] else 0):
            w = 1.0 / f
            new, _ = scipy.optimize.nnls(xf * w[:, None], (i - off) * w, maxiter=50 * k)
            step = 1.0
            while True:
                cand = c + step * (new - c)
                fc = off + xf @ cand
                if np.all(fc > 0):
                    vc = _nll(fc, i)
                    if vc <= val + 1e-12 * abs(val):
                        break
                step *= 0.5
                if step < 1e-4:
                    cand, fc, vc = c, f, val
                    break
            done = abs(val - vc) <= _SCORING_TOL * max(abs(val), 1.0)
            c, f, val = cand, fc, vc
            if done:
                break
        u = np.empty(k)
        u[free] = np.log(np.maximum(c, _C_FLOOR))
        if fixed is not None:
            u[fixed[0]] = fixed[1]
        return float(val), u

    def unscale(self, u: np.ndarray, tc: float | None) -> dict[str, float]:
        c = np.exp(u)
        out = {t: float(c[k] * self.scale[t]) for k, t in enumerate(self.lin)}
        if self.has_gm:
            g = self.pg.gm(tc)
            out["gm_sigma2"] = float(c[-1] * self.pg.mean_i / max(float(np.mean(g)), 1e-300))
            out["gm_tc"] = float(tc)
        return out

    def tc_grid(self) -> np.ndarray:
        # nor below DT_TC_RATIO sample periods: a filter stepping at the sample period could
        # not carry such a state (the curve route's floor, identify.gls)
        lo = max(_TC_LOW_BLOCKS * self.pg.b, DT_TC_RATIO * self.pg.tau0)
        hi = _TC_HIGH_LENGTHS * self.pg.length
        n = max(int(math.ceil(_TC_PER_DECADE * math.log10(hi / lo))), 2) + 1
        return np.geomspace(lo, hi, n)

    def fit(self):
        """(-ln L, log coefficients, Tc) at the maximum likelihood."""
        if not self.has_gm:
            v, u = self.fit_linear(None)
            return v, u, None
        grid = self.tc_grid()
        vals, us = [], []
        u = None
        for tc in grid:
            v, u = self.fit_linear(float(tc), u)
            vals.append(v)
            us.append(u)
        self.profile = (np.log(grid), np.array(vals))
        k = int(np.argmin(vals))
        lo, hi = math.log(grid[max(k - 1, 0)]), math.log(grid[min(k + 1, grid.size - 1)])
        cache = {}

        def prof(lt):
            v, uu = self.fit_linear(math.exp(lt), us[k])
            cache[lt] = uu
            return v

        res = scipy.optimize.minimize_scalar(
            prof, bounds=(lo, hi), method="bounded", options={"xatol": 1e-4}
        )
        if res.fun <= vals[k]:
            return float(res.fun), cache[res.x], math.exp(res.x)
        return float(vals[k]), us[k], float(grid[k])


def bias_label(terms) -> str:
    """The bias model (one of ``BIAS_MODELS``) of a set of bias terms."""
    has_gm = "gauss_markov" in terms
    has_b = "bias_instability" in terms
    if has_gm:
        return "flicker+gauss-markov" if has_b else "gauss-markov"
    if has_b:
        return "flicker"
    return "random-walk" if "bias_random_walk" in terms else "white"


def _words(terms) -> str:
    return "N" + "".join(f" + {_SYMBOL[t]}" for t in _OPTIONAL if t in terms)


def _tc_interval(pg: _Periodogram, m: _Model, nll0: float, tc: float) -> tuple[float, float]:
    """Where the profile of -ln L over Tc rises by CHI2_95 / 2 (ends of the search if not)."""
    lt, vals = m.profile
    level = nll0 + CHI2_95 / 2.0
    l0 = math.log(tc)

    def f(x):
        return m.fit_linear(math.exp(x))[0] - level

    ends = []
    for side in (-1, 1):
        sel = (lt < l0) if side < 0 else (lt > l0)
        idx = np.flatnonzero(sel)
        order = idx[::-1] if side < 0 else idx
        end = lt[order[-1]] if order.size else l0
        prev = l0
        for j in order:
            if vals[j] > level:
                try:
                    end = scipy.optimize.brentq(f, min(prev, lt[j]), max(prev, lt[j]), xtol=1e-3)
                except ValueError:
                    end = lt[j]
                break
            prev = lt[j]
        ends.append(math.exp(end))
    return ends[0], ends[1]


def _sigma_interval(
    m: _Model, nll0: float, u0: np.ndarray, tc0: float, sides=(-1.0, 1.0)
) -> tuple[float, ...]:
    """Profile-likelihood interval of sigma: -ln L minimised over Tc and the other
    coefficients at each fixed sigma^2, where it rises by CHI2_95 / 2 (its lower end
    alone for ``sides=(-1.0,)``)."""
    level = nll0 + CHI2_95 / 2.0
    k = len(m.names) - 1
    g0 = m.pg.gm(tc0)
    s0 = m.pg.mean_i / max(float(np.mean(g0)), 1e-300)
    sig2_0 = math.exp(u0[k]) * s0

    def prof(log_s2):
        # at fixed sigma^2 the scaled GM coefficient depends on Tc through the basis scale
        def over_tc(lt):
            tc = math.exp(lt)
            g = m.pg.gm(tc)
            sc = m.pg.mean_i / max(float(np.mean(g)), 1e-300)
            return m.fit_linear(tc, u0, fixed=(k, log_s2 - math.log(sc)))[0]

        grid = np.log(tc0) + np.linspace(-2.5, 2.5, 11)
        vals = [over_tc(x) for x in grid]
        j = int(np.argmin(vals))
        r = scipy.optimize.minimize_scalar(
            over_tc,
            bounds=(grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]),
            method="bounded",
            options={"xatol": 1e-3},
        )
        return min(float(r.fun), vals[j]) - level

    ends = []
    ls0 = math.log(sig2_0)
    for side in sides:
        step, prev, end = 0.25, ls0, None
        for _ in range(24):
            cur = prev + side * step
            if prof(cur) > 0:
                try:
                    end = scipy.optimize.brentq(prof, min(prev, cur), max(prev, cur), xtol=2e-3)
                except ValueError:  # the profile is not below the level at prev after all
                    end = cur
                break
            prev = cur
        ends.append(math.exp(prev if end is None else end))
    return tuple(math.sqrt(e) for e in ends)


def spectral_fit(
    blocks: BlockMeans,
    *,
    candidates: tuple[str, ...] = _OPTIONAL,
    force_gm: bool = False,
    random_walk: bool = True,
) -> SpectralFit | None:
    """The bias model of one axis from its block means (module docstring).

    Parameters
    ----------
    blocks : BlockMeans
    candidates : tuple of str
        Optional bias terms considered (some of ``bias_instability``, ``gauss_markov``,
        ``bias_random_walk``).
    force_gm : bool
        Fit white noise plus one GM only (``fit_curve(..., gauss_markov=1)``), still
        subject to the random-walk rule when ``random_walk``.
    random_walk : bool
        Apply the random-walk rule (a GM whose Tc is not bounded becomes K).

    Returns None when there are too few block means (fewer than ``MIN_BLOCKS``).
    """
    if blocks.n_blocks < MIN_BLOCKS:
        return None
    pg = _Periodogram(blocks)
    if pg.i.size < MIN_BLOCKS // 8 or not pg.mean_i > 0:
        return None
    opts = [t for t in _OPTIONAL if t in candidates]
    if force_gm:
        sets = [("gauss_markov",)]
    else:
        sets = [c for r in range(len(opts) + 1) for c in combinations(opts, r)]
    fits = {}
    for s in sets:
        m = _Model(pg, s)
        v, u, tc = m.fit()
        fits[s] = (2.0 * v + sum(PENALTY[t] for t in s), v, u, tc, m)
    best = min(fits, key=lambda s: fits[s][0])
    gm_null = None
    gm_lower = None
    notes = []
    flicker = [s for s in fits if "bias_instability" in s and "gauss_markov" not in s]
    if "gauss_markov" in best and flicker and not force_gm:
        rival = min(flicker, key=lambda s: fits[s][0])
        lead = fits[rival][0] - fits[best][0]
        if lead < FLICKER_MARGIN:
            gm_null = (
                f"not supported by the data: the best model with a Gauss-Markov term"
                f" ({_words(best)}, Tc {fits[best][3]:.3g} s) leads the best with a flicker"
                f" floor ({_words(rival)}) by {lead:.2f} in 2 (-ln L) + penalty only; a GM"
                f" and a flicker floor are not nested, and a GM must lead by"
                f" {FLICKER_MARGIN:g}"
            )
            best = min((s for s in fits if "gauss_markov" not in s), key=lambda s: fits[s][0])
        else:
            notes.append(f"the best model with a flicker floor scores {lead:+.1f}")
    if "gauss_markov" in best and not force_gm:
        floor = float(fits[best][4].tc_grid()[0])
        if fits[best][3] <= floor * (1.0 + _TC_AT_FLOOR):
            # the likelihood wants a Tc at or below the shortest one sought: the bump is the
            # sensor's own filter or sampling (a few sample periods), not a bias the filter's
            # states could carry, and its Tc is not bounded from below
            gm_null = (
                f"not supported by the data: the best model with a Gauss-Markov term"
                f" ({_words(best)}) puts Tc at the shortest correlation time sought,"
                f" {floor:.3g} s, so the data do not bound it from below (a feature of a few"
                " sample periods, such as the sensor's own filter, not a bias)"
            )
            best = min((s for s in fits if "gauss_markov" not in s), key=lambda s: fits[s][0])
    crit, nll, u, tc, m = fits[best]
    if "gauss_markov" in best and random_walk:
        rw_set = tuple(t for t in _OPTIONAL if t in best and t != "gauss_markov") + (
            ("bias_random_walk",) if "bias_random_walk" not in best else ()
        )
        rw_set = tuple(t for t in _OPTIONAL if t in rw_set)
        if rw_set not in fits:
            mr = _Model(pg, rw_set)
            vr, ur, _ = mr.fit()
            fits[rw_set] = (2.0 * vr + sum(PENALTY[t] for t in rw_set), vr, ur, None, mr)
        rise = 2.0 * (fits[rw_set][1] - nll)
        if rise < RW_RISE:
            # what the data do say about such a GM: a floor under its sigma and Tc
            gm_lower = (
                _sigma_interval(m, nll, u, tc, sides=(-1.0,))[0],
                _tc_interval(pg, m, nll, tc)[0],
            )
            gm_null = (
                f"its correlation time is not bounded by the data: the likelihood puts Tc at"
                f" {tc:.3g} s, but a rate random walk (the Tc -> infinity limit of a"
                f" Gauss-Markov term) explains the block means as well (2 ln L rises by"
                f" {max(rise, 0.0):.2f}, a bounded Tc needs {RW_RISE:.2f}) over the"
                f" {pg.length:.3g} s log; such a GM is {RANDOM_WALK_WORDS}, so it is modelled"
                f" as bias_random_walk (the data bound it from below only: Tc >= {gm_lower[1]:.3g}"
                " s, 95 % profile likelihood)"
            )
            best = rw_set
            crit, nll, u, tc, m = fits[best]
        else:
            notes.append(f"its random-walk limit is worse by {rise:.1f} in 2 ln L")
    values = m.unscale(u, tc)
    variances = _variances(pg, m, values, tc)
    sigma_ci = tc_ci = None
    if "gauss_markov" in best:
        tc_ci = _tc_interval(pg, m, nll, tc)
        sigma_ci = _sigma_interval(m, nll, u, tc)
    elif gm_null is None and not force_gm and "gauss_markov" in opts:
        gm_sets = [s for s in fits if "gauss_markov" in s]
        alt = min(gm_sets, key=lambda s: fits[s][0])
        gm_null = (
            f"not supported by the data: the best model with a Gauss-Markov term"
            f" ({_words(alt)}, Tc {fits[alt][3]:.3g} s) scores {fits[alt][0]:.1f} against"
            f" {crit:.1f} ({_words(best)}) in 2 (-ln L) + penalty, a GM costing"
            f" {PENALTY['gauss_markov']:.2f} for its two parameters"
        )
    ranked = sorted(fits, key=lambda s: fits[s][0])
    others = ", ".join(f"{_words(s)} {fits[s][0] - crit:+.1f}" for s in ranked if s != best)
    reason = (
        f"Whittle likelihood of {pg.i.size} periodogram ordinates of {blocks.n_blocks} block"
        f" means ({pg.b:.3g} s each): {_words(best)} has the smallest 2 (-ln L) + penalty"
        f" (penalties: B and K {Z_KEEP**2:g}, GM {PENALTY['gauss_markov']:.2f})"
        + (f"; the others score {others}" if others else "")
        + (f"; {'; '.join(notes)}" if notes else "")
    )
    return SpectralFit(
        model=bias_label(best),
        terms=best,
        values=values,
        reason=reason,
        criteria={_words(s): round(fits[s][0] - crit, 3) for s in fits},
        blocks=blocks.n_blocks,
        block_s=pg.b,
        sigma_ci=sigma_ci,
        tc_ci=tc_ci,
        gm_lower=gm_lower,
        gm_null=gm_null,
        variances=variances,
    )


def _variances(pg: _Periodogram, m: _Model, values: dict, tc) -> dict[str, float]:
    """Diagonal of the inverse Whittle information sum_j X_ja X_jb / E I_j^2 of the squared
    coefficients at the estimate (Tc held)."""
    names = list(m.lin) + (["gm_sigma2"] if m.has_gm else [])
    cols = [pg.base[t] for t in m.lin] + ([pg.gm(tc)] if m.has_gm else [])
    x = np.column_stack(cols)
    f = x @ np.array([values[n] for n in names])
    xw = x / f[:, None]
    info = xw.T @ xw
    d = np.sqrt(np.clip(np.diag(info), 1e-300, None))
    try:
        cov = np.linalg.inv(info / np.outer(d, d)) / np.outer(d, d)
    except np.linalg.LinAlgError:
        return {}
    return {n: float(max(cov[i, i], 0.0)) for i, n in enumerate(names)}


def gm_cramer_rao_cov(
    n_samples: int, tau0: float, noise_density: float, sigma: float, tc: float
) -> np.ndarray:
    """Covariance of (ln N^2, ln sigma^2, ln Tc) at the Cramer-Rao bound of white noise N plus
    one GM, from the Whittle information sum_j (d ln E I_j)(d ln E I_j)' over the block means
    of a log of ``n_samples`` (the exact likelihood's to O(1/n))."""
    spb = max(1, math.ceil(n_samples / MAX_BLOCKS))
    pg = _Periodogram(
        BlockMeans(
            axis="gyro_x",
            tau0=tau0,
            samples_per_block=spb,
            segments=(np.zeros(n_samples // spb),),
        )
    )
    h = 1e-4
    cols = [
        noise_density**2 * pg.base["noise_density"],
        sigma**2 * pg.gm(tc),
        sigma**2 * (pg.gm(tc * math.exp(h)) - pg.gm(tc * math.exp(-h))) / (2 * h),
    ]
    jac = np.column_stack(cols) / (cols[0] + cols[1])[:, None]
    return np.linalg.inv(jac.T @ jac)


def gm_cramer_rao(
    n_samples: int, tau0: float, noise_density: float, sigma: float, tc: float
) -> tuple[float, float]:
    """Relative sd of sigma and of Tc at the Cramer-Rao bound (:func:`gm_cramer_rao_cov`)."""
    cov = gm_cramer_rao_cov(n_samples, tau0, noise_density, sigma, tc)
    return 0.5 * math.sqrt(cov[1, 1]), math.sqrt(cov[2, 2])
