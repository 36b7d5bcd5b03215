"""Accuracy of the direct Gauss-Markov fit (issue 16 item 2): Monte Carlo over seeds.

The simulated sensor is one gyro axis at 100 Hz: white rate noise N = 0.25 deg/sqrt(h)
(7.27e-5 rad/s/sqrt(Hz)) plus one first-order Gauss-Markov bias (sigma, Tc), drawn
independently by :func:`imu_model.sim.generators.simulate_log` (exact AR(1) propagation of the
bias and of its integral over each sample period, stationary start).  sigma is set from the
visibility of the GM bump, the ratio of the GM's AVAR peak (0.381 sigma^2 at 1.893 Tc) to
the white noise's AVAR there, N^2 / (1.893 Tc):

    V = 0.381 sigma^2 1.893 Tc / N^2 = 0.721 sigma^2 Tc / N^2   (default V = 20)

i.e. sigma = 1.67 N (Tc = 10 s), 0.53 N (100 s), 0.17 N (1000 s): the bump stands
about a factor sqrt(V) = 4.5 above the white-noise ADEV.

For each correlation time Tc and log length T (in Tc) it identifies the GM as
``fit_curve(curve, gauss_markov=1, blocks=...)`` does, from the likelihood of the log's block
means (imu_model/identify/spectral.py; ``--curve-only``: the Allan-curve fit without them),
and reports the median |relative error| of sigma and Tc over all seeds (a GM not found, i.e.
modelled as the random walk it cannot be told from, counts as a 100 % error) and over the
seeds that found it, the share of seeds whose 95 % interval covers the truth (a GM whose Tc
the data bound from below only, modelled as a random walk, has the one-sided intervals
[lower end, infinity) of sigma and Tc that ``SpectralFit.gm_lower`` gives; any other GM not
found counts as a miss), and the share of seeds where the GM was kept.  The first
``--adev-seeds`` seeds of each cell also get the full fit (the curve fit of the other terms
beside the GM), whose model ADEV is compared with the truth's.

Two references stand beside the errors:

* CRB: the median |error| (0.674 x the relative sd) at the Cramer-Rao bound of *this*
  sensor, white noise included, from the Whittle information of its block means;
* ideal: the median |error| of an ideal estimator that sees the GM itself, noise-free,
  sampled at Tc/20 (the exact AR(1) maximum likelihood of Tc, and sigma^2 = q Tc_hat / 2
  with the true diffusion q = 2 sigma^2 / Tc).  Its Fisher information for theta = 1/Tc is
  T / (2 theta), so its relative sd of Tc is sqrt(2 Tc / T): median 21 % at 20 Tc, 9.5 % at
  100 Tc, and half that for sigma.  White noise on top hides the GM's spectrum above a few
  times 1/Tc, so the CRB of the real sensor is wider (32 % for Tc at 20 Tc).

Targets (issue 16): median error of sigma <= 10 % and of Tc <= 25 % once T >= 20 Tc,
coverage >= 90 %.  With ``--auto`` it also reports the share of seeds whose automatic bias
model (``gauss_markov="auto"``, the likelihood's choice) has a GM, is a random walk, or has
a flicker floor.

Run:  python benchmarks/gm_accuracy.py [--seeds 20] [--tc 10,100,1000] [--lengths 5,20,100]
          [--auto] [--adev-seeds 20] [--jobs 1] [--records runs.jsonl] [--first-seed 0]
Seeds run seed-major (every cell gets seed k before any gets k + 1), so a stopped run has
the same seeds in every cell; ``--records`` appends one JSON line per seed, ``--first-seed``
resumes, and ``--summarise FILE`` prints the table of such a file (the last record of each
seed counts) without fitting.  The 100-Tc logs of Tc = 1000 s have 10 M samples.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from imu_model import theory as th  # noqa: E402
from imu_model.allan.blocks import block_means  # noqa: E402
from imu_model.allan.estimators import allan_curves  # noqa: E402
from imu_model.identify.fit import fit_curve  # noqa: E402
from imu_model.identify.spectral import (  # noqa: E402
    FLICKER_MARGIN,
    gm_cramer_rao,
    gm_cramer_rao_cov,
    spectral_fit,
)
from imu_model.names import TERMS  # noqa: E402
from imu_model.sim.generators import NoiseTerms, simulate_log  # noqa: E402
from imu_model.theory.curves import gauss_markov_peak  # noqa: E402
from imu_model.units import DEG_PER_SQRT_H  # noqa: E402

RATE_HZ = 100.0
N_WHITE = 0.25 * DEG_PER_SQRT_H
#: tau of a GM's ADEV peak per Tc and the peak ADEV per sigma (docs/theory.md §3.1).
GM_PEAK_TAU, _PEAK_DEV = gauss_markov_peak("overlapping")
GM_PEAK_AVAR = _PEAK_DEV**2
SIGMA_LIMIT, TC_LIMIT, COVERAGE_MIN, TARGET_LENGTH = 0.10, 0.25, 0.90, 20.0
#: Median of |Z| for a standard normal Z: median |error| = this x relative sd.
MEDIAN_ABS_Z = 0.6745
VISIBILITY_DEFAULT = 20.0
#: The model's ADEV must stay within this factor of the truth over the fitted taus.
ADEV_LIMIT = 1.25


def gm_sigma(tc: float, visibility: float) -> float:
    """sigma whose AVAR peak is ``visibility`` times the white noise's AVAR at the peak's tau."""
    return N_WHITE * math.sqrt(visibility / (GM_PEAK_AVAR * GM_PEAK_TAU * tc))


def adev_worst(fit, truth: NoiseTerms) -> float:
    """Worst ratio (>= 1, either way) of the fitted model's ADEV to the true ADEV over the
    fitted taus (the exact finite-m theory of the overlapping statistic)."""
    tau0 = 1.0 / RATE_HZ
    m = np.rint(fit.tau / tau0).astype(np.int64)
    true = th.allan_variance(truth, "overlapping", tau0=tau0, m=m)
    r = np.sqrt(np.asarray(fit.model) / true)
    return float(max(r.max(), 1.0 / r.min()))


def ideal_ou(tc: float, length: float, sigma: float, seed: int) -> tuple[float, float]:
    """The ideal estimator: the exact AR(1) maximum likelihood of Tc from the noise-free GM
    alone, sampled at Tc/20 over the same length (its Tc error approaches the Cramer-Rao bound
    sqrt(2 Tc / T)), and sigma = sqrt(q Tc_hat / 2) with the true diffusion q = 2 sigma^2 / Tc."""
    rng = np.random.default_rng(10_000 + seed)
    dt = tc / 20.0
    n = int(round(length * tc / dt))
    phi = math.exp(-dt / tc)
    e = rng.normal(scale=sigma * math.sqrt(1.0 - phi * phi), size=n)
    x = np.empty(n)
    x[0] = rng.normal(scale=sigma)
    for k in range(1, n):
        x[k] = phi * x[k - 1] + e[k]
    ph = float(np.dot(x[:-1], x[1:]) / np.dot(x[:-1], x[:-1]))
    tc_hat = -dt / math.log(ph) if 0.0 < ph < 1.0 else math.inf
    q = 2.0 * sigma**2 / tc
    return math.sqrt(q * tc_hat / 2.0), tc_hat


def adev_bound(tc: float, length: float, visibility: float, tau_max: float) -> float:
    """The largest share of seeds whose model ADEV at ``tau_max`` (the longest fitted tau) is
    within x ADEV_LIMIT of the truth, at the Cramer-Rao bound: an efficient estimator's
    ln ADEV(tau_max) is normal with variance g' C g / 4 (the delta method, C the bound's
    covariance of (ln N^2, ln sigma^2, ln Tc), g the gradient of ln AVAR).  A bound on the
    ADEV column, which asks it of every fitted tau."""
    from statistics import NormalDist

    n = int(round(length * tc * RATE_HZ))
    tau0 = 1.0 / RATE_HZ
    sigma = gm_sigma(tc, visibility)
    cov = gm_cramer_rao_cov(n, tau0, N_WHITE, sigma, tc)
    m = np.array([int(round(tau_max / tau0))], dtype=np.int64)

    def ln_avar(p: np.ndarray) -> float:
        terms = NoiseTerms(
            noise_density=math.exp(p[0] / 2), gauss_markov=((math.exp(p[1] / 2), math.exp(p[2])),)
        )
        return math.log(float(th.allan_variance(terms, "overlapping", tau0=tau0, m=m)[0]))

    p0 = np.array([2 * math.log(N_WHITE), 2 * math.log(sigma), math.log(tc)])
    h = 1e-5
    g = np.array([(ln_avar(p0 + h * e) - ln_avar(p0 - h * e)) / (2 * h) for e in np.eye(3)])
    sd = 0.5 * math.sqrt(float(g @ cov @ g))
    return 2.0 * NormalDist().cdf(math.log(ADEV_LIMIT) / sd) - 1.0


def cramer_rao(tc: float, length: float, visibility: float) -> tuple[float, float]:
    """Relative sd of sigma and Tc at the Cramer-Rao bound of this sensor (white noise N plus
    the GM), from the Whittle information of its block means."""
    n = int(round(length * tc * RATE_HZ))
    return gm_cramer_rao(n, 1.0 / RATE_HZ, N_WHITE, gm_sigma(tc, visibility), tc)


def run_one(
    tc: float,
    length: float,
    seed: int,
    visibility: float,
    estimator: str,
    auto: bool = False,
    curve_only: bool = False,
    full: bool = True,
) -> dict:
    """One seed: sigma, Tc and intervals of ``fit_curve(curve, gauss_markov=1, blocks=...)``
    (the block-means likelihood; ``curve_only``: the Allan-curve fit without block means),
    the worst ADEV ratio of the full fit when ``full``, the automatic bias model when
    ``auto``, and the ideal estimator's sigma and Tc."""
    sigma = gm_sigma(tc, visibility)
    truth = NoiseTerms(noise_density=N_WHITE, gauss_markov=((sigma, tc),))
    log = simulate_log({"gyro_x": truth}, sample_rate_hz=RATE_HZ, duration_s=length * tc, rng=seed)
    if full or curve_only:
        curves = allan_curves(log, estimators=(estimator,))
        curve = curves.get("gyro_x", estimator)
        blocks = None if curve_only else curves.blocks.get("gyro_x")
    else:
        # the likelihood alone needs only the block means allan_curves would compute
        curve = None
        blocks = block_means(
            log.column("gyro_x"), log.contiguous_segments, tau0=log.tau0, axis="gyro_x"
        )
    rec: dict = {
        "tc": tc,
        "length": length,
        "seed": seed,
        "sigma_true": sigma,
        "visibility": visibility,
        "estimator_kind": "curve" if curve_only else "blocks",
    }
    rec["ideal_sigma"], rec["ideal_tc"] = ideal_ou(tc, length, sigma, seed)
    t0 = time.process_time()
    if blocks is not None:
        # exactly the GM fit_curve(..., gauss_markov=1, blocks=blocks) reports (its curve fit
        # of the other terms does not change it), at a fraction of the cost
        sf = spectral_fit(blocks, force_gm=True)
        rec["gm_seconds"] = round(time.process_time() - t0, 3)
        if "gm_tc" in sf.values:
            rec["sigma"], rec["sigma_ci"] = math.sqrt(sf.values["gm_sigma2"]), list(sf.sigma_ci)
            rec["tc_fit"], rec["tc_ci"] = sf.values["gm_tc"], list(sf.tc_ci)
        else:
            rec["gm_null"] = sf.gm_null
            if sf.gm_lower is not None:  # bounded from below only: one-sided intervals
                rec["sigma_ci"] = [sf.gm_lower[0], math.inf]
                rec["tc_ci"] = [sf.gm_lower[1], math.inf]
    if full or blocks is None:
        t0 = time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                fit = fit_curve(curve, gauss_markov=1, blocks=blocks)
            except Exception as exc:  # a benchmark records failures instead of stopping
                rec.update(error=f"{type(exc).__name__}: {exc}")
                return rec
        co = fit.coefficients
        rec["seconds"] = round(time.process_time() - t0, 2)
        rec["chi2_per_dof"] = round(fit.chi2 / fit.dof, 4)
        rec["tau_max"] = float(fit.tau.max())
        rec["terms"] = [t for t in TERMS if co.term(t) is not None]
        rec["adev_worst"] = adev_worst(fit, truth)
        if blocks is None:
            if co.gauss_markov:
                g = co.gauss_markov[0]
                rec["sigma"], rec["sigma_ci"] = g.sigma.value, list(g.sigma.ci95)
                rec["tc_fit"], rec["tc_ci"] = g.tc.value, list(g.tc.ci95)
            else:
                rec["gm_null"] = co.null_reasons.get("gauss_markov[0]", "")
    if auto:
        t1 = time.process_time()
        if blocks is not None:
            # the choice fit_curve(..., gauss_markov="auto", blocks=...) makes is the
            # likelihood's (identify/spectral.py); the curve fit beside it does not change it
            sa = spectral_fit(blocks)
            rec["auto_model"], rec["auto_reason"] = sa.model, sa.reason
            rec["auto_rule"] = "flicker-margin"
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    ca = fit_curve(curve, gauss_markov="auto").coefficients
                except Exception as exc:
                    rec["auto_error"] = f"{type(exc).__name__}: {exc}"
                    return rec
            rec["auto_model"] = ca.diagnostics["bias_model"]
            rec["auto_reason"] = ca.diagnostics["bias_model_reason"]
        rec["auto_seconds"] = round(time.process_time() - t1, 2)
    return rec


_LABELS = {"N": "white", "N + B": "flicker", "N + K": "random-walk", "N + B + K": "flicker"}


def auto_model(r: dict) -> str:
    """The automatic bias model of a record.  Records made before the flicker margin of
    identify/spectral.py (no ``auto_rule``) get it applied to the candidate scores their reason
    lists: a GM model leading the best flicker model by less than FLICKER_MARGIN gives way to
    the best model without a GM (the same deterministic rule, at the 0.1 resolution of the
    printed scores)."""
    model = r["auto_model"]
    if r.get("auto_rule") == "flicker-margin" or "gauss-markov" not in model:
        return model
    reason = r.get("auto_reason", "")
    if "the others score" not in reason:
        return model
    tail = reason.split("the others score", 1)[1].split(";", 1)[0]
    scores = {n.strip(): float(v) for n, v in re.findall(r"(N(?: \+ [A-Z]+)*) ([+-][0-9.]+)", tail)}
    flick = [v for n, v in scores.items() if "B" in n and "GM" not in n]
    if flick and min(flick) < FLICKER_MARGIN:
        plain = {n: v for n, v in scores.items() if "GM" not in n}
        return _LABELS[min(plain, key=plain.get)]
    return model


def summarise(records: list[dict]) -> list[dict]:
    # a resumed run may repeat a seed: the last record of each (Tc, length, seed) counts
    last = {(r["tc"], r["length"], r["seed"]): r for r in records}
    cells: dict = {}
    for r in last.values():
        cells.setdefault((r["tc"], r["length"]), []).append(r)
    rows = []
    for (tc, length), rs in sorted(cells.items()):
        found = [r for r in rs if "sigma" in r]

        def err(key, true, rs=rs):
            # a miss (no GM: modelled as a random walk, or an error) is a 100 % error
            e = [abs(r[key] / true(r) - 1.0) if key in r else 1.0 for r in rs]
            return float(np.median(e))

        def err_found(key, true, rs=found):
            return float(np.median([abs(r[key] / true(r) - 1.0) for r in rs])) if rs else np.nan

        def cover(key, true, rs=rs):
            if not rs:
                return np.nan
            return float(np.mean([key in r and r[key][0] <= true(r) <= r[key][1] for r in rs]))

        def share(pred, rs=rs):
            got = [pred(auto_model(r)) for r in rs if "auto_model" in r]
            return float(np.mean(got)) if got else np.nan

        vis = rs[0].get("visibility", 20.0)
        crb_s, crb_t = cramer_rao(tc, length, vis)
        full = [r for r in rs if "adev_worst" in r]
        rows.append(
            {
                "tc": tc,
                "length": length,
                "n": len(rs),
                "errors": sum("error" in r for r in rs),
                "found": len(found) / len(rs),
                "sigma_err": err("sigma", lambda r: r["sigma_true"]),
                "sigma_err_found": err_found("sigma", lambda r: r["sigma_true"]),
                "sigma_cover": cover("sigma_ci", lambda r: r["sigma_true"]),
                "sigma_cover_found": cover("sigma_ci", lambda r: r["sigma_true"], found),
                "tc_cover_found": cover("tc_ci", lambda r: r["tc"], found),
                "tc_err": err("tc_fit", lambda r: r["tc"]),
                "tc_err_found": err_found("tc_fit", lambda r: r["tc"]),
                "tc_cover": cover("tc_ci", lambda r: r["tc"]),
                "crb_sigma": MEDIAN_ABS_Z * crb_s,
                "crb_tc": MEDIAN_ABS_Z * crb_t,
                "ideal_sigma": err("ideal_sigma", lambda r: r["sigma_true"]),
                "ideal_tc": err("ideal_tc", lambda r: r["tc"]),
                "ou_bound": MEDIAN_ABS_Z * math.sqrt(2.0 / length),
                "gm_seconds": float(np.median([r.get("gm_seconds", np.nan) for r in rs])),
                "n_full": len(full),
                "adev_ok": float(np.mean([r["adev_worst"] <= ADEV_LIMIT for r in full]))
                if full
                else np.nan,
                "adev_bound": adev_bound(
                    tc, length, vis, float(np.median([r["tau_max"] for r in full]))
                )
                if full
                else np.nan,
                "auto_n": sum("auto_model" in r for r in rs),
                "auto_gm": share(lambda m: "gauss-markov" in m),
                "auto_rw": share(lambda m: m == "random-walk"),
                "auto_flicker": share(lambda m: m.startswith("flicker")),
            }
        )
    return rows


def print_table(rows: list[dict]) -> list[str]:
    print(
        f"\nGM fit (fit_curve(..., gauss_markov=1) with the block means), white + one GM at"
        f" {RATE_HZ:g} Hz, visibility {VISIBILITY_DEFAULT:g}"
    )
    print(
        "median |rel. error| over all seeds (a GM not found, i.e. modelled as a random walk,"
        " counts 100 %) and over the seeds that found it (|found); cover = 95 % interval"
        " covers the truth (a GM bounded from below only: its one-sided interval; another"
        " GM not found is a miss; |fnd: among the seeds that found it);"
        " CRB = median |error| at the Cramer-Rao bound of this sensor"
        " (white noise included); ideal = the AR(1) MLE of the noise-free GM (its bound is"
        " 0.674 sqrt(2 Tc/T)); ADEV ok = share of the fully fitted seeds (nA) whose model ADEV"
        f" is within x{ADEV_LIMIT:g} of the truth at every fitted tau; bnd = the largest such"
        " share at the longest fitted tau alone, at the Cramer-Rao bound; auto = share of seeds"
        " whose automatic bias model has a GM / is a random walk / has a flicker floor\n"
    )
    head = (
        f"{'Tc s':>6s} {'T/Tc':>5s} {'n':>4s} {'found':>5s} | {'sig err':>7s} {'|found':>6s}"
        f" {'cover':>5s} {'|fnd':>4s} {'CRB':>5s} {'ideal':>5s} | {'Tc err':>6s} {'|found':>6s}"
        f" {'cover':>5s} {'|fnd':>4s}"
        f" {'CRB':>5s} {'ideal':>5s} | {'nA':>3s} {'ADEV':>4s} {'bnd':>4s} |"
        f" {'GM':>4s} {'RW':>4s} {'B':>4s}"
    )
    print(head)
    print("-" * len(head))
    fails = []

    def pc(v, w=5):
        return f"{100 * v:{w}.0f}%" if np.isfinite(v) else " " * w + "-"

    def pe(v, w=5):
        return f"{100 * v:{w}.1f}%" if np.isfinite(v) else " " * w + "-"

    for r in rows:
        flag = ""
        if r["length"] >= TARGET_LENGTH:
            bad = []
            if r["sigma_err"] > SIGMA_LIMIT:
                bad.append("sigma err")
            if r["tc_err"] > TC_LIMIT:
                bad.append("Tc err")
            if r["sigma_cover"] < COVERAGE_MIN or r["tc_cover"] < COVERAGE_MIN:
                bad.append("coverage")
            if np.isfinite(r["adev_ok"]) and r["adev_ok"] < COVERAGE_MIN:
                bad.append("ADEV")
            if bad:
                flag = "  <-- " + ", ".join(bad)
                fails.append(f"Tc = {r['tc']:g} s, T = {r['length']:g} Tc: {', '.join(bad)}")
        print(
            f"{r['tc']:6g} {r['length']:5g} {r['n']:4d} {pc(r['found'], 4)} |"
            f" {pe(r['sigma_err'], 6)} {pe(r['sigma_err_found'])} {pc(r['sigma_cover'], 4)}"
            f" {pc(r['sigma_cover_found'], 3)} {pe(r['crb_sigma'], 4)} {pe(r['ideal_sigma'], 4)} |"
            f" {pe(r['tc_err'])} {pe(r['tc_err_found'])} {pc(r['tc_cover'], 4)}"
            f" {pc(r['tc_cover_found'], 3)}"
            f" {pe(r['crb_tc'], 4)} {pe(r['ideal_tc'], 4)} |"
            f" {r['n_full']:3d} {pc(r['adev_ok'], 3)} {pc(r['adev_bound'], 3)} |"
            f" {pc(r['auto_gm'], 3)} {pc(r['auto_rw'], 3)} {pc(r['auto_flicker'], 3)}" + flag
        )
    return fails


def _run(args) -> dict:
    return run_one(*args)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--tc", default="10,100,1000", help="correlation times, s")
    p.add_argument("--lengths", default="5,20,100", help="log lengths in Tc")
    p.add_argument(
        "--visibility",
        type=float,
        default=20.0,
        help="GM AVAR peak / white AVAR there (default 20)",
    )
    p.add_argument("--estimator", default="overlapping", choices=("overlapping", "modified"))
    p.add_argument("--max-samples", type=float, default=1e7, help="skip cells with longer logs")
    p.add_argument(
        "--auto",
        action="store_true",
        help="also fit gauss_markov='auto' and report the bias model chosen",
    )
    p.add_argument(
        "--adev-seeds",
        type=int,
        default=20,
        help="seeds per cell that also get the full fit (the ADEV check; it costs most)",
    )
    p.add_argument(
        "--curve-only",
        action="store_true",
        help="the Allan-curve fit alone (no block means), the estimator before the likelihood",
    )
    p.add_argument(
        "--jobs", type=int, default=1, help="worker processes (the machine is shared: default 1)"
    )
    p.add_argument("--records", metavar="FILE", help="append one JSON line per fit")
    p.add_argument("--summarise", metavar="FILE", help="print the table of a records file and exit")
    a = p.parse_args(argv)
    if a.summarise:
        recs = [
            json.loads(line) for line in Path(a.summarise).read_text().splitlines() if line.strip()
        ]
        return 1 if print_table(summarise(recs)) else 0
    tcs = [float(t) for t in a.tc.split(",")]
    lengths = [float(x) for x in a.lengths.split(",")]
    # seed-major: a run stopped early has the same seeds in every cell
    todo = [
        (
            tc,
            length,
            seed,
            a.visibility,
            a.estimator,
            a.auto,
            a.curve_only,
            seed < a.first_seed + a.adev_seeds,
        )
        for seed in range(a.first_seed, a.first_seed + a.seeds)
        for tc in tcs
        for length in lengths
        if length * tc * RATE_HZ <= a.max_samples
    ]
    t0 = time.perf_counter()
    out = open(a.records, "a") if a.records else None  # noqa: SIM115 (closed below)
    records = []
    try:
        if a.jobs > 1:
            with ProcessPoolExecutor(max_workers=a.jobs) as ex:
                it = ex.map(_run, todo)
                for i, r in enumerate(it):
                    records.append(r)
                    if out:
                        out.write(json.dumps(r) + "\n")
                        out.flush()
                    print(
                        f"{i + 1}/{len(todo)} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr
                    )
        else:
            for i, job in enumerate(todo):
                r = run_one(*job)
                records.append(r)
                if out:
                    out.write(json.dumps(r) + "\n")
                    out.flush()
                print(f"{i + 1}/{len(todo)} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    finally:
        if out:
            out.close()
    fails = print_table(summarise(records))
    print(f"wall time {time.perf_counter() - t0:.0f} s with {a.jobs} job(s)")
    if fails:
        print("NOT MET:\n  " + "\n  ".join(fails))
    return 1 if fails else 0


if __name__ == "__main__":
    raise SystemExit(main())
