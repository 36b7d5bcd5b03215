"""The per-axis test statistic, its null distribution from the simulations, and the p-value.

T is the mean squared excess of ln AVAR beyond a dead zone, in units of the
simulated scatter; its null distribution comes from the model's own runs (a
parametric bootstrap of their law, :func:`null_draws`), so the strong
correlation between neighbouring taus does not multiply alarms and the p-value
reaches the per-axis level at the default number of runs.
"""

from __future__ import annotations

import math

import numpy as np

from ..stats import (
    LOG_GAMMA_GAUSSIAN_SHAPE,
    log_gamma_cdf,
    log_gamma_ppf,
    log_gamma_shape,
    normal_cdf,
    normal_ppf,
)
from .report import TauBand

#: Draws of the parametric null of T per axis: the tail at the default per-axis level
#: (0.0017 for 6 axes) rests on ~67 draws (+-12 %), and p-values reach 2.5e-5.
NULL_DRAWS = 40_000
#: Pseudo simulation sets among them: each draws ``runs`` curves for its own centre and scale.
NULL_SETS = 40
#: The Gaussian scores of the quantile table reach this far (the draws never go beyond it:
#: P(|x| > 8.5) ~ 2e-17 per draw).
_SCORE_LIMIT = 8.5
_SCORE_POINTS = 1701


def beyond_dead_zone(x: np.ndarray, delta) -> np.ndarray:
    """``x`` shrunk towards 0 by ``delta`` (0 inside the dead zone), its sign kept."""
    return np.sign(x) * np.maximum(np.abs(x) - delta, 0.0)


def null_statistics(L: np.ndarray, delta, shift=0.0) -> np.ndarray:
    """T of each simulated run against the other runs (leave-one-out centre and scale); the
    dead zone is ``shift +- delta`` about the centre."""
    R = L.shape[0]
    c = L.mean(axis=0)
    ss = ((L - c) ** 2).sum(axis=0)
    d = L - c
    c_loo = c - d / (R - 1)  # mean of the other R - 1 runs
    # sum of squares of the others about their own mean
    ss_loo = ss - d**2 * R / (R - 1)
    s_loo = np.sqrt(np.maximum(ss_loo, 0.0) / (R - 2))
    z = beyond_dead_zone(L - c_loo - shift, delta) / np.where(s_loo > 0, s_loo, np.inf)
    return np.mean(z**2, axis=1)


def null_draws(L: np.ndarray, delta, shift, *, seed: int) -> np.ndarray:
    """NULL_DRAWS values of T under the model, from a law fitted to the simulated ``L`` (runs x J).

    ``runs`` simulated curves cannot resolve a tail of ``alpha_axis`` (0.0017 for 6 axes)
    by counting, so their law is fitted and T drawn from the fit (a parametric bootstrap).
    At each tau, ``L - c`` is taken as ``ln G - E[ln G]`` with G ~ Gamma(k, 1) and
    trigamma(k) = the simulated variance: the law of the log of a variance estimate,
    ``ln(chi2_nu / nu)`` with ``nu = 2k``, skewed towards low values where few EDF decide
    (NIST SP 1065 §5.2.3).  The runs are mapped to Gaussian scores through that law, their
    correlation couples the taus (a Gaussian copula), and draws are mapped back.  Each pseudo
    set of ``runs`` draws gives its own centre and scale and the further draws are judged
    against them as the log is against the real simulations (dead zone ``shift +- delta``),
    so the estimation error of ``c`` and ``s`` is in the null too: without it the tail was
    1.6-2x anti-conservative in the calibration of the README."""
    runs, J = L.shape
    c = L.mean(axis=0)
    s = L.std(axis=0, ddof=1)
    s = np.where(s > 0, s, np.finfo(float).tiny)
    k = np.array([log_gamma_shape(float(v) ** 2) for v in s])
    gauss = ~np.isfinite(k) | (k > LOG_GAMMA_GAUSSIAN_SHAPE)
    u = np.empty_like(L)
    for j in range(J):
        x = L[:, j] - c[j]
        u[:, j] = normal_cdf(x / s[j]) if gauss[j] else log_gamma_cdf(x, float(k[j]))
    x = normal_ppf(np.clip(u, 0.5 / runs, 1.0 - 0.5 / runs))
    corr = np.atleast_2d(np.corrcoef(x, rowvar=False)) if J > 1 else np.ones((1, 1))
    corr = np.where(np.isfinite(corr), corr, 0.0)
    np.fill_diagonal(corr, 1.0)
    w, vec = np.linalg.eigh(corr)
    a = vec * np.sqrt(np.clip(w, 0.0, None))
    per_set = NULL_DRAWS // NULL_SETS
    gen = np.random.default_rng(seed)
    g = gen.standard_normal((NULL_SETS * (runs + per_set), J)) @ a.T
    # the quantile function of each tau, tabulated on the Gaussian scores; one tau's draws
    # at a time as a contiguous row
    grid = np.linspace(-_SCORE_LIMIT, _SCORE_LIMIT, _SCORE_POINTS)
    pg = normal_cdf(grid)
    g_t = np.ascontiguousarray(g.T)
    for j in range(J):
        table = grid * s[j] if gauss[j] else log_gamma_ppf(pg, float(k[j]))
        g_t[j] = interp_uniform(g_t[j], grid, table)
    draws = np.ascontiguousarray(g_t.T).reshape(NULL_SETS, runs + per_set, J)
    c_set = draws[:, :runs].mean(axis=1, keepdims=True)
    s_set = draws[:, :runs].std(axis=1, ddof=1, keepdims=True)
    z = beyond_dead_zone(draws[:, runs:] - c_set - shift, delta) / np.where(
        s_set > 0, s_set, np.inf
    )
    return np.mean(z**2, axis=2).ravel()


def interp_uniform(x: np.ndarray, grid: np.ndarray, table: np.ndarray) -> np.ndarray:
    """``np.interp(x, grid, table)`` for an evenly spaced ``grid``, the same doubles, 3x faster.

    The interval is found by arithmetic instead of a search, then moved to the one the
    search finds (``grid[j] <= x < grid[j + 1]``), and the value is numpy's formula with
    its special cases: an exact node gives its table value, beyond the ends the end
    values, and a NaN from an infinite table entry is retried from the other node.
    """
    n = grid.shape[0]
    step = (grid[-1] - grid[0]) / (n - 1)
    j = np.floor((x - grid[0]) / step).astype(np.intp)
    np.clip(j, 0, n - 2, out=j)
    j -= grid[j] > x
    j += grid[j + 1] <= x
    np.clip(j, 0, n - 2, out=j)
    lo, hi = table[j], table[j + 1]
    with np.errstate(invalid="ignore"):
        slope = (hi - lo) / (grid[j + 1] - grid[j])
        out = slope * (x - grid[j]) + lo
        nan = np.isnan(out)
        if nan.any():
            alt = slope[nan] * (x[nan] - grid[j[nan] + 1]) + hi[nan]
            out[nan] = np.where(np.isnan(alt) & (lo[nan] == hi[nan]), lo[nan], alt)
    out = np.where(x == grid[j], lo, out)
    out = np.where(x >= grid[-1], table[-1], out)
    return np.where(x <= grid[0], table[0], out)


def p_value_of(
    T: float, T_draws: np.ndarray, T_null: np.ndarray, alpha_axis: float
) -> tuple[float, float, float, float, float]:
    """(p, p empirical, critical value, a, b).

    ``p = (1 + #{T* >= T}) / (K + 1)`` over the K null draws; the critical value is the draw
    above which p < ``alpha_axis``, so that ``T > critical`` exactly when ``p < alpha_axis``;
    the empirical p counts the simulated runs' own leave-one-out T; a and b give the draws'
    mean and variance as a scaled chi-square ``a chi2_b`` (a summary)."""
    R = T_null.shape[0]
    p_emp = (1.0 + float(np.sum(T_null >= T))) / (R + 1.0)
    K = T_draws.shape[0]
    t = np.sort(T_draws)
    p = (1.0 + float(K - np.searchsorted(t, T, side="left"))) / (K + 1.0)
    # fail <=> 1 + #{T* >= T} < alpha (K + 1) <=> at most m draws at or above T <=> T > t[K-m-1]
    m = math.ceil(alpha_axis * (K + 1.0) - 1.0) - 1
    crit = float(t[K - m - 1]) if 0 <= m < K else math.inf
    mean = float(np.mean(t))
    var = float(np.var(t, ddof=1))
    a, b = (
        (var / (2.0 * mean), 2.0 * mean**2 / var) if mean > 0 and var > 0 else (math.nan, math.nan)
    )
    return p, p_emp, crit, a, b


def outside_bands(
    tau: np.ndarray, L: np.ndarray, lo: np.ndarray, hi: np.ndarray, z: np.ndarray
) -> tuple[TauBand, ...]:
    """The runs of consecutive taus where ``L`` is above ``hi`` or below ``lo``."""
    out = []
    side = np.where(hi < L, 1, np.where(lo > L, -1, 0))
    i = 0
    while i < side.shape[0]:
        if side[i] == 0:
            i += 1
            continue
        j = i
        while j + 1 < side.shape[0] and side[j + 1] == side[i]:
            j += 1
        out.append(
            TauBand(
                tau_start=float(tau[i]),
                tau_end=float(tau[j]),
                direction="above" if side[i] > 0 else "below",
                worst_z=float(np.max(np.abs(z[i : j + 1]))),
            )
        )
        i = j + 1
    return tuple(out)
