"""The bias model from the likelihood of block means (imu_model.allan.blocks,
imu_model.identify.spectral; docs/theory.md §5.6).

Analytic checks of the expected periodograms against brute-force sums, seeded Monte Carlo
of the periodogram's mean, and seeded Monte Carlo of the estimator against the Cramer-Rao
bound of the simulated sensor (white noise plus one GM) and of its interval coverage.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from imu_model.allan.blocks import MAX_BLOCKS, BlockMeans, block_means
from imu_model.allan.curves import AllanCurves
from imu_model.allan.estimators import allan_curves
from imu_model.identify import spectral as sp
from imu_model.identify.bias_model import RANDOM_WALK_WORDS
from imu_model.identify.fit import fit_curve
from imu_model.sim.generators import NoiseTerms, simulate_log

#: Median of |Z| of a standard normal: median |error| = this x the relative sd.
MEDIAN_ABS_Z = 0.6745

N_WHITE = 1e-3


def _gm_truth(tc: float, visibility: float = 20.0) -> NoiseTerms:
    # sigma whose AVAR peak (0.381 sigma^2 at 1.893 Tc) is `visibility` x the white AVAR there
    sigma = N_WHITE * math.sqrt(visibility / (0.721 * tc))
    return NoiseTerms(noise_density=N_WHITE, gauss_markov=((sigma, tc),))


def _blocks(terms: NoiseTerms, rate: float, duration: float, seed: int) -> BlockMeans:
    log = simulate_log({"gyro_x": terms}, sample_rate_hz=rate, duration_s=duration, rng=seed)
    return block_means(log.column("gyro_x"), log.contiguous_segments, tau0=log.tau0, axis="gyro_x")


def _pg(n: int, b: float = 1.0) -> sp._Periodogram:
    return sp._Periodogram(
        BlockMeans(axis="gyro_x", tau0=b, samples_per_block=1, segments=(np.zeros(n),))
    )


def _brute(cov: np.ndarray, j: np.ndarray) -> np.ndarray:
    """E |sum_k Y_k z^k|^2 / n for the covariance matrix ``cov`` of Y (O(n^2) per frequency)."""
    n = cov.shape[0]
    k = np.arange(n)
    out = []
    for jj in j:
        z = np.exp(-2j * np.pi * jj * k / n)
        out.append(float(np.real(z @ cov @ np.conj(z))) / n)
    return np.array(out)


def test_expected_periodogram_of_the_gm_is_the_brute_force_sum():
    n, b, tc = 96, 1.0, 7.0
    pg = _pg(n, b)
    _, j = pg.segs[0]
    a = b / tc
    lag = np.abs(np.subtract.outer(np.arange(n), np.arange(n)))
    # block means of a unit OU: 2 (a - 1 + e^-a) / a^2 at lag 0, (1 - e^-a)^2 / a^2 e^-a(h-1)
    cov = ((1 - math.exp(-a)) / a) ** 2 * np.exp(-a * (lag - 1.0))
    np.fill_diagonal(cov, 2 * (a - 1 + math.exp(-a)) / a**2)
    np.testing.assert_allclose(pg.gm(tc), _brute(cov, j), rtol=1e-10)


def test_expected_periodogram_of_a_cumulated_series_is_the_brute_force_sum():
    # a random walk's block means: Y_k = sum_{i<=k} d_i, d an MA(1) (2b/3, b/6)
    n, b = 80, 2.0
    pg = _pg(n, b)
    _, j = pg.segs[0]
    g = np.zeros(n - 1)
    g[0], g[1] = 2 * b / 3, b / 6
    lag = np.abs(np.subtract.outer(np.arange(n - 1), np.arange(n - 1)))
    cd = g[np.minimum(lag, n - 2)] * (lag <= 1)
    c = np.zeros((n, n))  # Y_0 = 0: Y_k = sum_{i=1..k} d_i
    lower = np.tril(np.ones((n - 1, n - 1)))
    c[1:, 1:] = lower @ cd @ lower.T
    np.testing.assert_allclose(pg.base["bias_random_walk"], _brute(c, j), rtol=1e-9)


def test_mean_periodogram_matches_its_expectation():
    # 40 seeds of N + GM block means (direct AR(1) draw of the OU at 20 steps per block): the
    # mean periodogram in four bands against the expected one, within 4 standard errors
    rng = np.random.default_rng(5)
    n_blocks, sub, tc, b, n_white = 2048, 20, 30.0, 1.0, 0.3
    dt = b / sub
    phi = math.exp(-dt / tc)
    acc = 0.0
    seeds = 40
    for _ in range(seeds):
        e = rng.normal(scale=math.sqrt(1 - phi * phi), size=n_blocks * sub)
        x = np.empty_like(e)
        x[0] = rng.normal()
        for k in range(1, x.size):
            x[k] = phi * x[k - 1] + e[k]
        y = x.reshape(n_blocks, sub).mean(axis=1) + rng.normal(scale=n_white, size=n_blocks)
        pg = sp._Periodogram(
            BlockMeans(axis="gyro_x", tau0=dt, samples_per_block=sub, segments=(y,))
        )
        acc = acc + pg.i
    ratio = acc / seeds / (pg.gm(tc) + n_white**2 * b * pg.base["noise_density"])
    for lo, hi in ((0, 8), (8, 64), (64, 256), (256, ratio.size)):
        se = 1.0 / math.sqrt(seeds * (hi - lo))
        assert abs(ratio[lo:hi].mean() - 1.0) < 4 * se, (lo, hi, ratio[lo:hi].mean())


def _errors(tc: float, length: float, seeds, rate: float = 10.0):
    errs_s, errs_t, cover_s, cover_t, found = [], [], [], [], 0
    truth = _gm_truth(tc)
    sigma = truth.gauss_markov[0][0]
    for seed in seeds:
        f = sp.spectral_fit(_blocks(truth, rate, length * tc, seed), force_gm=True)
        if "gm_tc" not in f.values:
            errs_s.append(1.0)
            errs_t.append(1.0)
            # a GM bounded from below only: its one-sided intervals [lower, infinity)
            low = f.gm_lower if f.gm_lower is not None else (math.inf, math.inf)
            cover_s.append(low[0] <= sigma)
            cover_t.append(low[1] <= tc)
            continue
        found += 1
        s, t = math.sqrt(f.values["gm_sigma2"]), f.values["gm_tc"]
        errs_s.append(abs(s / sigma - 1))
        errs_t.append(abs(t / tc - 1))
        cover_s.append(f.sigma_ci[0] <= sigma <= f.sigma_ci[1])
        cover_t.append(f.tc_ci[0] <= tc <= f.tc_ci[1])
    return (
        float(np.median(errs_s)),
        float(np.median(errs_t)),
        float(np.mean(cover_s)),
        float(np.mean(cover_t)),
        found,
    )


def _crb(tc: float, length: float, rate: float = 10.0) -> tuple[float, float]:
    """Relative sd of sigma and Tc at the Cramer-Rao bound (Whittle information)."""
    truth = _gm_truth(tc)
    n = int(round(length * tc * rate))
    return sp.gm_cramer_rao(n, 1 / rate, N_WHITE, truth.gauss_markov[0][0], tc)


def test_cramer_rao_bound_of_a_noise_free_gm_is_the_ou_information():
    # with negligible white noise and blocks of Tc/70 the bound on Tc is within 4 % of
    # sqrt(2 Tc / T), the Fisher information of a continuously observed OU process for 1/Tc
    # being T Tc / 2 (coarser blocks lose more: 12 % at Tc/20, 54 % at Tc/5)
    _, sd_tc = sp.gm_cramer_rao(100_000, 0.1, 1e-9, 1.0, 50.0)  # 200 Tc, blocks of 0.7 s
    assert sd_tc == pytest.approx(math.sqrt(2 / 200), rel=0.06)
    assert sd_tc > math.sqrt(2 / 200)


def test_gm_at_100_tc_is_near_the_cramer_rao_bound():
    # 12 seeds, 100 Tc (Tc = 5 s, 10 Hz): median |error| of sigma and Tc within 1.6 x the
    # bound's median (the median of 12 |errors| scatters by ~30 %; the Allan-curve fit was
    # 2-3 x the bound) and every seed finds the GM
    es, et, _, _, found = _errors(5.0, 100.0, range(12))
    crb_s, crb_t = _crb(5.0, 100.0)
    assert found == 12
    assert es < 1.6 * MEDIAN_ABS_Z * crb_s, (es, crb_s)
    assert et < 1.6 * MEDIAN_ABS_Z * crb_t, (et, crb_t)


@pytest.mark.slow
def test_gm_interval_coverage_and_accuracy_at_100_tc():
    # 60 seeds at 100 Tc: the 95 % profile intervals cover the truth in >= 85 % of them (a
    # true 95 % falls below 85 % of 60 with probability 2e-3), the median errors are within
    # 1.3 x the bound's (the median of 60 |errors| scatters by ~13 %)
    es, et, cs, ct, found = _errors(5.0, 100.0, range(100, 160))
    crb_s, crb_t = _crb(5.0, 100.0)
    assert found == 60 and cs >= 0.85 and ct >= 0.85, (found, cs, ct)
    assert es < 1.3 * MEDIAN_ABS_Z * crb_s and et < 1.3 * MEDIAN_ABS_Z * crb_t, (es, et)


def test_bias_model_choice_gm_random_walk_flicker():
    # one seed each, 10 Hz: a 200-Tc GM, a random walk, a flicker floor, white noise
    gm = sp.spectral_fit(_blocks(_gm_truth(5.0), 10.0, 1000.0, 3))
    assert gm.model == "gauss-markov" and "N + GM has the smallest" in gm.reason
    rw = sp.spectral_fit(
        _blocks(NoiseTerms(noise_density=N_WHITE, bias_random_walk=2e-5), 10.0, 2000.0, 4)
    )
    assert rw.model == "random-walk" and rw.gm_null.startswith("not supported by the data")
    fl = sp.spectral_fit(
        _blocks(NoiseTerms(noise_density=N_WHITE, bias_instability=3e-4), 10.0, 2000.0, 5)
    )
    assert fl.model == "flicker"
    wh = sp.spectral_fit(_blocks(NoiseTerms(noise_density=N_WHITE), 10.0, 2000.0, 6))
    assert wh.model == "white"


def test_gm_beyond_the_log_is_a_random_walk():
    # Tc = 1e5 s on a 2000 s log: asked for a GM, the likelihood cannot bound Tc
    k, tc = 2e-5, 1e5
    terms = NoiseTerms(noise_density=N_WHITE, gauss_markov=((k * math.sqrt(tc / 2), tc),))
    f = sp.spectral_fit(_blocks(terms, 10.0, 2000.0, 7), force_gm=True)
    assert f.terms == ("bias_random_walk",) and RANDOM_WALK_WORDS in f.gm_null
    assert math.sqrt(f.values["bias_random_walk"]) == pytest.approx(k, rel=0.3)
    # what the data do say: sigma and Tc bounded from below only, both floors under the
    # truth and said in the reason
    sigma_lo, tc_lo = f.gm_lower
    assert 0 < sigma_lo < k * math.sqrt(tc / 2) and 0 < tc_lo < tc
    assert tc_lo < 2000.0  # a floor the log supports, not the end of the search
    assert f"Tc >= {tc_lo:.3g} s" in f.gm_null and f.sigma_ci is None and f.tc_ci is None


def test_fit_records_the_floors_of_a_gm_modelled_as_a_random_walk():
    # the same log through fit_curve(..., gauss_markov=1): the floors are typed facts of the
    # fit (coefficients.yaml diagnostics), not only words of its reason
    k, tc = 2e-5, 1e5
    terms = NoiseTerms(noise_density=N_WHITE, gauss_markov=((k * math.sqrt(tc / 2), tc),))
    log = simulate_log({"gyro_x": terms}, sample_rate_hz=10.0, duration_s=2000.0, rng=7)
    curves = allan_curves(log, estimators=("overlapping",))
    bm = curves.blocks["gyro_x"]
    co = fit_curve(curves.get("gyro_x", "overlapping"), gauss_markov=1, blocks=bm).coefficients
    spec = sp.spectral_fit(bm, force_gm=True)
    floor = co.diagnostics["bias_likelihood"]["gm_floor"]
    assert floor["sigma"] == pytest.approx(spec.gm_lower[0], rel=1e-3)
    assert floor["tc_s"] == pytest.approx(spec.gm_lower[1], rel=1e-3)
    assert not co.gauss_markov and co.bias_random_walk is not None


@pytest.mark.slow
def test_gm_interval_coverage_at_20_tc_counts_the_one_sided_bounds():
    # 60 seeds at 20 Tc, where a fifth of the logs do not bound Tc from above (modelled as a
    # random walk, with the lower ends of sigma and Tc): the intervals, one-sided where Tc
    # is unbounded, cover the truth in >= 85 % of the seeds (a true 95 % falls below 85 %
    # of 60 with probability 2e-3)
    _, _, cs, ct, found = _errors(5.0, 20.0, range(300, 360))
    assert found < 60  # the case is exercised
    assert cs >= 0.85 and ct >= 0.85, (found, cs, ct)


def test_fit_curve_with_block_means_holds_the_likelihood_gm(tmp_path):
    truth = _gm_truth(5.0)
    log = simulate_log({"gyro_x": truth}, sample_rate_hz=10.0, duration_s=1000.0, rng=11)
    curves = allan_curves(log, estimators=("overlapping",))
    bm = curves.blocks["gyro_x"]
    assert bm.samples_per_block == 1 and bm.n_blocks == 10_000
    fit = fit_curve(curves.get("gyro_x", "overlapping"), gauss_markov="auto", blocks=bm)
    co = fit.coefficients
    spec = sp.spectral_fit(bm)
    (g,) = co.gauss_markov
    assert g.sigma.value == pytest.approx(math.sqrt(spec.values["gm_sigma2"]), rel=1e-12)
    assert g.tc.value == spec.values["gm_tc"] and g.tc.ci95 == spec.tc_ci
    assert co.diagnostics["bias_model"] == "gauss-markov"
    assert co.diagnostics["bias_likelihood"]["blocks"] == 10_000
    assert co.noise_density.value == pytest.approx(N_WHITE, rel=0.03)
    # the block means travel in analysis.json
    back = AllanCurves.from_dict(curves.to_dict())
    np.testing.assert_array_equal(back.blocks["gyro_x"].segments[0], bm.segments[0])


def test_block_means_in_and_out_of_core_agree(tmp_path):
    n = 3 * MAX_BLOCKS + 5  # 4 samples per block, a partial block dropped
    log = simulate_log({"gyro_x": NoiseTerms(noise_density=N_WHITE)}, sample_rate_hz=100.0,
                       n_samples=n, rng=2)  # fmt: skip
    a = allan_curves(log, estimators=("overlapping",)).blocks["gyro_x"]
    b = allan_curves(
        log, estimators=("overlapping",), out_of_core=True, scratch_dir=tmp_path
    ).blocks["gyro_x"]
    assert a.samples_per_block == 4 and a.n_blocks == n // 4
    y = log.column("gyro_x")
    np.testing.assert_allclose(a.segments[0], y[: 4 * (n // 4)].reshape(-1, 4).mean(axis=1))
    np.testing.assert_allclose(b.segments[0], a.segments[0], rtol=0, atol=1e-18)


def test_random_walk_the_curve_cannot_confirm_is_held_from_the_likelihood():
    # a 5-Tc GM log (Tc = 200 s, 10 Hz, seed 2): the likelihood cannot bound Tc and chooses
    # a random walk; the curve, which stops at T/5 = Tc, alone drops K (z < 2), so K is held
    # at the likelihood's value with its interval from the Whittle information
    n_white, tc = 1e-3, 200.0
    sigma = n_white * math.sqrt(20 / (0.721 * tc))
    terms = NoiseTerms(noise_density=n_white, gauss_markov=((sigma, tc),))
    log = simulate_log({"gyro_x": terms}, sample_rate_hz=10.0, duration_s=5 * tc, rng=2)
    curves = allan_curves(log, estimators=("overlapping",))
    curve, bm = curves.get("gyro_x", "overlapping"), curves.blocks["gyro_x"]
    assert fit_curve(curve, gauss_markov=0).coefficients.bias_random_walk is None
    spec = sp.spectral_fit(bm)
    assert spec.terms == ("bias_random_walk",)
    co = fit_curve(curve, gauss_markov="auto", blocks=bm).coefficients
    k = co.bias_random_walk
    assert k.value == pytest.approx(math.sqrt(spec.values["bias_random_walk"]), rel=1e-12)
    assert k.ci95[0] < k.value < k.ci95[1]
    assert co.diagnostics["bias_model"] == "random-walk"
    # the random walk the GM looks like over the log: K^2 = 2 sigma^2 / Tc within 2x
    assert k.value == pytest.approx(sigma * math.sqrt(2 / tc), rel=1.0)


def test_a_numerical_failure_of_the_likelihood_falls_back_to_the_curve(monkeypatch):
    import imu_model.identify.fit as fit_mod
    from imu_model.exceptions import DataQualityWarning

    def boom(*args, **kwargs):
        raise FloatingPointError("overflow in the test")

    log = simulate_log({"gyro_x": _gm_truth(5.0)}, sample_rate_hz=10.0, duration_s=1000.0, rng=3)
    curves = allan_curves(log, estimators=("overlapping",))
    monkeypatch.setattr(fit_mod, "spectral_fit", boom)
    with pytest.warns(DataQualityWarning, match="likelihood of the block means failed"):
        co = fit_curve(
            curves.get("gyro_x", "overlapping"), gauss_markov="auto", blocks=curves.blocks["gyro_x"]
        ).coefficients
    assert "bias_likelihood" not in co.diagnostics
    # exactly the curve route's result
    plain = fit_curve(curves.get("gyro_x", "overlapping"), gauss_markov="auto").coefficients
    assert co.diagnostics["bias_model"] == plain.diagnostics["bias_model"]
    assert co.noise_density.value == plain.noise_density.value


def test_gm_at_the_shortest_correlation_time_sought_is_not_a_bias():
    # Tc of 2 sample periods (a sensor's own filter): the likelihood would put Tc on the
    # floor of the search, DT_TC_RATIO = 5 periods, which bounds nothing; 20 periods is a GM
    from imu_model.theory.discrete import DT_TC_RATIO

    fast = sp.spectral_fit(_blocks(_gm_truth(0.02), 100.0, 60.0, 8))
    assert "gauss_markov" not in fast.terms
    assert "shortest correlation time sought" in fast.gm_null
    assert f"{DT_TC_RATIO * 0.01:.3g} s" in fast.gm_null
    slow = sp.spectral_fit(_blocks(_gm_truth(0.2), 100.0, 60.0, 8))
    assert slow.model == "gauss-markov"
    assert slow.values["gm_tc"] == pytest.approx(0.2, rel=0.3)


def test_a_design_without_columns_never_reaches_scipy_nnls():
    # scipy 1.17's nnls frees its work memory twice on a design without columns and aborts the
    # process: both engines answer that case themselves (the likelihood-ratio test of a
    # one-term curve fit; the profile of a one-term block-means model).  A child process, so
    # that an abort fails this test instead of ending the run.
    import subprocess
    import sys

    code = """
import numpy as np
from imu_model import NoiseTerms, simulate_log
from imu_model.allan.blocks import block_means
from imu_model.identify import gls, spectral
y = np.array([4.0, 1.0, 2.0])
th, chi2 = gls._whitened_nnls(np.zeros((3, 0)), y, np.diag([2.0, 1.0, 1.0]))
assert th.shape == (0,) and chi2 == (4.0 / 2.0) ** 2 + 1.0 + 2.0**2, chi2  # |L^-1 y|^2
log = simulate_log({"gyro_x": NoiseTerms(noise_density=1e-3)}, sample_rate_hz=100.0,
                   n_samples=60_000, rng=1)
pg = spectral._Periodogram(block_means(log.samples[:, 0], [(0, 60_000)], tau0=0.01, axis="x"))
nll, u = spectral._Model(pg, ()).fit_linear(None, fixed=(0, 0.25))
assert np.isfinite(nll) and u.tolist() == [0.25], u
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
