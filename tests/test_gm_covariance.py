"""The Gauss-Markov covariance route: the vectorised plan against the pair-by-pair route.

``CurveCovariance`` evaluates the GM kernels of all its pairs of taus at once
(``theory/_gm_plan.py``); ``variance``, ``PairNodes.gm`` and ``_sum_cov`` still go pair by
pair.  Both must give the same numbers, and the same numbers as the route before the plan
(tests/reference/gm_covariance.json, written by tests' ``_covariances`` below with the
package at revision 3bf1adb).  Tolerances: the two routes add the same terms in another
order, so they agree to rounding, ~1e-15 of the matrix's scale sqrt(C_ii C_jj); elements
that are themselves a cancellation (the ramp's telescoped pieces) are judged on that scale.
"""

from __future__ import annotations

import json
import math
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from imu_model import theory as th
from imu_model.sim.generators import NoiseTerms
from imu_model.theory import _lattice, covariance

REFERENCE = Path(__file__).parent / "reference" / "gm_covariance.json"


def _exact_remainder(y: float, n: int) -> float:
    """E_n(y) = sum_{i >= n} (-y)^i / i! in exact rational arithmetic (y as the double it is)."""
    x = -Fraction(y)
    term = Fraction(1)
    for i in range(1, n + 1):
        term = term * x / i
    total, i = Fraction(0), n
    while True:
        total += term
        i += 1
        term = term * x / i
        if i > n + 10 and abs(term) < abs(total) * Fraction(1, 10**20):
            return float(total + term)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_expm_remainder_against_the_exact_series(n):
    # E_n(y) to 1e-13 relative for 0 < y <= 30 (series below 1, exp(-y) less the polynomial
    # above: its cancellation costs at most |y|^j/j! / |E_n| ulps, under 200 for n <= 5)
    y = np.concatenate((np.geomspace(1e-9, 30.0, 57), [0.999999, 1.0, 1.000001, 1.9, 2.0]))
    got = _lattice.expm_remainder(y, n)
    want = np.array([_exact_remainder(float(v), n) for v in y])
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=0)
    # the small-array form (one matrix of powers) and Horner (long arrays) agree
    long = np.tile(y[y < 1.0], 400)
    np.testing.assert_allclose(
        _lattice.expm_remainder(long, n)[: np.sum(y < 1.0)], got[y < 1.0], rtol=1e-15
    )


GEOMETRIES = {
    # short filters (lattice pairs), mixed (a dense short side against a long one), continuous
    "overlapping": np.array([1, 2, 5, 20, 60, 150, 400, 1200, 4000]),
    "modified": np.array([1, 3, 10, 40, 100, 300, 1000, 3000]),
    "standard": np.array([1, 4, 16, 64, 256, 1024]),
}


def _n_terms(est: str, m: np.ndarray, M: int) -> np.ndarray:
    if est == "overlapping":
        return M - 2 * m + 1
    if est == "modified":
        return M - 3 * m + 2
    return M // m - 1


@pytest.mark.parametrize("est", sorted(GEOMETRIES))
def test_plan_matches_the_pair_by_pair_kernels(est):
    m = GEOMETRIES[est]
    cc = th.CurveCovariance(estimator=est, tau0=0.01, m=m, n_terms=_n_terms(est, m, 40_000))
    lay = cc._gm_plan()
    slots = {}
    start = 0
    for i, j, _ in lay["pairs"]:
        size = cc._pair(i, j).nodes.size
        slots[(i, j)] = lay["slots"][start : start + size]
        start += size
    for tc in (0.02, 0.7, 15.0, 900.0):
        r = cc._gm_values(tc)
        for (i, j), sl in slots.items():
            pn = cc._pair(i, j)
            want = pn.gm(tc)  # the pair-by-pair route
            # r is a second (fourth) difference of the antiderivatives, and the routes add the
            # filter taps in another order; for a Tc far below a long filter's length the
            # taps cancel to 1e-5 of their terms (the far field of a 0.02 s GM against a
            # 30 s filter), so either route's rounding reaches ~3e-11 of the pair's scale
            # there and ~1e-15 elsewhere; the covariances below agree to 1e-12
            scale = np.max(np.abs(want))
            tol = 5e-11 if tc < 0.5 else 1e-12
            np.testing.assert_allclose(r[sl], want, rtol=0, atol=tol * scale, err_msg=(tc, i, j))


@pytest.mark.parametrize("est", sorted(GEOMETRIES))
def test_covariance_diagonal_and_ramp_match_the_pair_route(est):
    # covariance() goes through the plan (GM x GM, GM x power laws, the ramp's GM pieces at
    # once); variance() builds each diagonal pair on its own and the ramp through _sum_cov
    m = GEOMETRIES[est]
    n = _n_terms(est, m, 40_000)
    terms = NoiseTerms(
        quantization=1e-6,
        noise_density=1e-3,
        bias_instability=5e-5,
        bias_random_walk=2e-6,
        gauss_markov=((3e-4, 0.3), (1e-4, 60.0)),
        rate_ramp=5e-7,
    )
    cc = th.CurveCovariance(estimator=est, tau0=0.01, m=m, n_terms=n)
    cov = cc.covariance(terms)
    var = th.CurveCovariance(estimator=est, tau0=0.01, m=m, n_terms=n).variance(terms)
    np.testing.assert_allclose(np.diag(cov), var, rtol=1e-12)
    # the ramp's GM cross term, every pair, against the scalar pieces
    for tc in (0.3, 60.0):
        got = cc._mean_cov("GM", tc)
        d = np.sqrt(np.outer(np.diag(got), np.diag(got)))
        for i in range(m.size):
            for j in range(i, m.size):
                v = covariance._sum_cov(
                    est, int(m[i]), int(n[i]), int(m[j]), int(n[j]), "GM", 0.01, tc
                )
                want = v / (n[i] * n[j] * math.sqrt(cc.norm[i] * cc.norm[j]))
                assert abs(got[i, j] - want) <= 1e-12 * d[i, j], (tc, i, j)


def _covariances(reference: dict) -> dict[str, np.ndarray]:
    M, tau0, m = reference["M"], reference["tau0"], np.array(reference["m"])
    cases = {
        "gm_short": NoiseTerms(noise_density=1e-3, gauss_markov=((2e-4, 0.05),)),
        "gm_mix_ramp": NoiseTerms(
            noise_density=1e-3,
            bias_instability=1e-4,
            quantization=1e-6,
            gauss_markov=((3e-4, 20.0), (1e-4, 400.0)),
            rate_ramp=3e-7,
        ),
    }
    out = {}
    for est in ("overlapping", "modified", "standard"):
        cc = th.CurveCovariance(estimator=est, tau0=tau0, m=m, n_terms=_n_terms(est, m, M))
        for name, terms in cases.items():
            out[f"{est}/{name}"] = cc.covariance(terms)
    return out


def test_covariances_equal_the_route_before_the_plan():
    ref = json.loads(REFERENCE.read_text())
    got = _covariances(ref)
    assert sorted(got) == sorted(ref["cases"])
    for key, cov in got.items():
        want = np.array(ref["cases"][key])
        scale = np.sqrt(np.outer(np.diag(want), np.diag(want)))
        assert np.max(np.abs(cov - want) / scale) <= 1e-12, key
