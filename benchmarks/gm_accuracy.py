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

For each correlation time Tc and log length T (in Tc) it fits the overlapping Allan curve
with ``fit_curve(curve, gauss_markov=1)`` and reports the median |relative error| of sigma
and Tc, the share of seeds whose 95 % interval covers the truth (a GM not found counts as
a miss), and the share of seeds where the GM was kept.  The last column is a lower bound
for Tc: an ideal, noise-free, continuously observed GM (Ornstein-Uhlenbeck) process of
length T has Var(1/Tc_hat) >= 2 / (Tc T) (its Fisher information for 1/Tc is T Tc / 2),
so the relative sd of Tc_hat is at least sqrt(2 Tc / T) and its median |error| at least
0.674 sqrt(2 Tc / T) (21 % at 20 Tc, 9.5 % at 100 Tc); no estimator from the same log can
do better on average, an Allan-curve fit with white noise on top does worse.

Targets (issue 16): median error of sigma <= 10 % and of Tc <= 25 % once T >= 20 Tc,
coverage >= 90 %.  With ``--auto`` it also fits ``gauss_markov="auto"`` and reports the
share of seeds whose chosen bias model has a GM, is a random walk, or has a flicker floor.

Run:  python benchmarks/gm_accuracy.py [--seeds 20] [--tc 10,100,1000] [--lengths 5,20,100]
          [--jobs 1] [--records runs.jsonl]
A cell of 20 seeds takes minutes (the 100-Tc logs of Tc = 1000 s have 10 M samples);
``--records`` appends one JSON line per fit and ``--summarise FILE`` prints the table of
such a file without fitting.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from imu_model import theory as th  # noqa: E402
from imu_model.allan.estimators import allan_curves  # noqa: E402
from imu_model.identify.fit import fit_curve  # noqa: E402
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


def run_one(
    tc: float,
    length: float,
    seed: int,
    visibility: float,
    estimator: str,
    auto: bool = False,
    curve_only: bool = False,
) -> dict:
    sigma = gm_sigma(tc, visibility)
    truth = NoiseTerms(noise_density=N_WHITE, gauss_markov=((sigma, tc),))
    log = simulate_log({"gyro_x": truth}, sample_rate_hz=RATE_HZ, duration_s=length * tc, rng=seed)
    curves = allan_curves(log, estimators=(estimator,))
    curve = curves.get("gyro_x", estimator)
    blocks = None if curve_only else curves.blocks.get("gyro_x")
    t0 = time.perf_counter()
    rec: dict = {
        "tc": tc,
        "length": length,
        "seed": seed,
        "sigma_true": sigma,
        "visibility": visibility,
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            fit = fit_curve(curve, gauss_markov=1, blocks=blocks)
        except Exception as exc:  # a benchmark records failures instead of stopping
            rec.update(error=f"{type(exc).__name__}: {exc}", seconds=time.perf_counter() - t0)
            return rec
    co = fit.coefficients
    rec["seconds"] = round(time.perf_counter() - t0, 2)
    rec["chi2_per_dof"] = round(fit.chi2 / fit.dof, 4)
    rec["tau_max"] = float(fit.tau.max())
    rec["terms"] = [t for t in TERMS if co.term(t) is not None]
    rec["adev_worst"] = adev_worst(fit, truth)
    if co.gauss_markov:
        g = co.gauss_markov[0]
        rec["sigma"], rec["sigma_ci"] = g.sigma.value, list(g.sigma.ci95)
        rec["tc_fit"], rec["tc_ci"] = g.tc.value, list(g.tc.ci95)
    else:
        rec["gm_null"] = co.null_reasons.get("gauss_markov[0]", "")
    if auto:
        t1 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                fa = fit_curve(curve, gauss_markov="auto", blocks=blocks)
                ca = fa.coefficients
            except Exception as exc:
                rec["auto_error"] = f"{type(exc).__name__}: {exc}"
                return rec
        rec["auto_model"] = ca.diagnostics["bias_model"]
        rec["auto_reason"] = ca.diagnostics["bias_model_reason"]
        rec["auto_seconds"] = round(time.perf_counter() - t1, 2)
        rec["auto_adev_worst"] = adev_worst(fa, truth)
        if ca.gauss_markov:
            g = ca.gauss_markov[0]
            rec["auto_sigma"], rec["auto_sigma_ci"] = g.sigma.value, list(g.sigma.ci95)
            rec["auto_tc"], rec["auto_tc_ci"] = g.tc.value, list(g.tc.ci95)
    return rec


def summarise(records: list[dict]) -> list[dict]:
    cells: dict = {}
    for r in records:
        cells.setdefault((r["tc"], r["length"]), []).append(r)
    rows = []
    for (tc, length), rs in sorted(cells.items()):
        found = [r for r in rs if "sigma" in r]

        def err(key, true, rs=rs):
            # a miss is a 100 % error
            e = [abs(r[key] / true(r) - 1.0) if key in r else 1.0 for r in rs]
            return float(np.median(e))

        def cover(key, true, rs=rs):
            return float(np.mean([key in r and r[key][0] <= true(r) <= r[key][1] for r in rs]))

        rows.append(
            {
                "tc": tc,
                "length": length,
                "n": len(rs),
                "errors": sum("error" in r for r in rs),
                "found": len(found) / len(rs),
                "sigma_err": err("sigma", lambda r: r["sigma_true"]),
                "sigma_cover": cover("sigma_ci", lambda r: r["sigma_true"]),
                "tc_err": err("tc_fit", lambda r: r["tc"]),
                "tc_cover": cover("tc_ci", lambda r: r["tc"]),
                "tc_bound": 0.674 * math.sqrt(2.0 / length),
                "seconds": float(np.median([r.get("seconds", np.nan) for r in rs])),
                "adev_ok": float(np.mean([r.get("adev_worst", np.inf) <= ADEV_LIMIT for r in rs])),
                "auto_adev_ok": float(
                    np.mean(
                        [
                            r.get("auto_adev_worst", np.inf) <= ADEV_LIMIT
                            for r in rs
                            if "auto_model" in r
                        ]
                        or [np.nan]
                    )
                ),
                "auto_n": sum("auto_model" in r for r in rs),
                "auto_gm": float(
                    np.mean(
                        ["gauss-markov" in r.get("auto_model", "") for r in rs if "auto_model" in r]
                        or [np.nan]
                    )
                ),
                "auto_rw": float(
                    np.mean(
                        [r.get("auto_model") == "random-walk" for r in rs if "auto_model" in r]
                        or [np.nan]
                    )
                ),
                "auto_flicker": float(
                    np.mean(
                        [
                            r.get("auto_model", "").startswith("flicker")
                            for r in rs
                            if "auto_model" in r
                        ]
                        or [np.nan]
                    )
                ),
            }
        )
    return rows


def print_table(rows: list[dict]) -> list[str]:
    print(f"\nDirect GM fit (fit_curve(..., gauss_markov=1)), white + one GM at {RATE_HZ:g} Hz")
    print(
        "median |rel. error| / 95 % CI coverage (a GM not found is a miss); Tc bound ="
        " ideal-estimator median error; ADEV ok = share of seeds whose fitted ADEV is within"
        f" x{ADEV_LIMIT:g} of the truth at every fitted tau; auto = bias model chosen by"
        " gauss_markov='auto'\n"
    )
    head = (
        f"{'Tc s':>6s} {'T/Tc':>5s} {'n':>4s} {'found':>6s} | {'sigma err':>9s} {'cover':>6s}"
        f" | {'Tc err':>7s} {'cover':>6s} {'bound':>6s} | {'ADEV ok':>7s} | {'s/fit':>6s}"
        f" | {'auto: GM':>8s} {'RW':>4s} {'B':>4s} {'ADEV ok':>7s}"
    )
    print(head)
    print("-" * len(head))
    fails = []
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
            if r["adev_ok"] < COVERAGE_MIN:
                bad.append("ADEV")
            if bad:
                flag = "  <-- " + ", ".join(bad)
                fails.append(f"Tc = {r['tc']:g} s, T = {r['length']:g} Tc: {', '.join(bad)}")
        auto = (
            f" | {100 * r['auto_gm']:7.0f}% {100 * r['auto_rw']:3.0f}%"
            f" {100 * r['auto_flicker']:3.0f}% {100 * r['auto_adev_ok']:6.0f}%"
            if r["auto_n"]
            else " |"
        )
        print(
            f"{r['tc']:6g} {r['length']:5g} {r['n']:4d} {100 * r['found']:5.0f}%"
            f" | {100 * r['sigma_err']:8.1f}% {100 * r['sigma_cover']:5.0f}%"
            f" | {100 * r['tc_err']:6.1f}% {100 * r['tc_cover']:5.0f}% {100 * r['tc_bound']:5.1f}%"
            f" | {100 * r['adev_ok']:6.0f}% | {r['seconds']:6.1f}" + auto + flag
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
    todo = [
        (tc, length, seed, a.visibility, a.estimator, a.auto)
        for tc in tcs
        for length in lengths
        if length * tc * RATE_HZ <= a.max_samples
        for seed in range(a.first_seed, a.first_seed + a.seeds)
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
