"""Benchmark of ``imu-model fleet``: a simulated fleet on a LocalCluster of 1 and of 2 workers.

The fleet: ``--units`` static logs (default 200) of ``--hours`` (default 2) at
``--rate`` Hz (default 100), 6 axes, each unit with its own truth drawn around
the ``consumer-mems`` preset (log-normal spread per axis and term:
``SPREAD``), drawn by the independent per-term generator of
:mod:`imu_model.sim.generators` (Kasdin flicker, random walk, white noise,
16-bit output steps).  ``--defective`` of them (default 10) carry one defect
each, in turn: white noise x1.5 on one axis, a random walk x3 on one axis, an
axis stuck at its last value from a random time between 20 % and 80 % of the
log to its end.

Printed: per worker count, the units per minute of the batch (from the
cluster's start to the last unit), the time to assemble the fleet's files, the
peak memory of each worker process; then the speed-up, whether the two runs
wrote identical files, the defective units found (and for the right reason)
and the good units flagged, with the reasons and whether each is flagged
rightly: a good unit (no planted defect) whose TRUE coefficient lies above the
fleet's percentile of the true coefficients by more than the stand-out margin
does stand out (a lot with a spread has such units by construction), any
other flag is false.  ``--reuse`` keeps the output folders of an earlier run,
so every unit is reused and only the fleet is assembled and judged again (its
times are then not a benchmark).

    nice -n 10 .venv/bin/python benchmarks/bench_fleet.py                    # the full size
    nice -n 10 .venv/bin/python benchmarks/bench_fleet.py --units 40 --hours 1

The simulated logs are kept in ``--dir`` (default ``bench-fleet/`` here) and
reused by a later run with the same size and seed.
"""

from __future__ import annotations

import argparse
import filecmp
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

#: Relative spread (log-normal sigma) of each unit's truth around the preset, per term: a
#: production lot of one part, whose white noise varies least.
SPREAD = {"noise_density": 0.03, "bias_instability": 0.10, "bias_random_walk": 0.10}
#: The defects, in the order they are given to the defective units.
DEFECTS = ("white x1.5", "random walk x3", "stuck axis")
#: What the fleet must name for each defect to count as found for the right reason.
RIGHT_REASON = {"white x1.5": "noise_density", "random walk x3": "bias_random_walk"}
CREATED = "2026-01-01T00:00:00+00:00"


def _plan(units: int, defective: int, seed: int) -> list[dict]:
    from imu_model.names import AXES

    rng = np.random.default_rng(seed)
    bad = set(rng.choice(units, size=defective, replace=False).tolist())
    plan = []
    k = 0
    for i in range(units):
        entry = {"unit": f"U{i:04d}", "seed": int(rng.integers(2**31)), "defect": None}
        entry["scale"] = {
            a: {t: float(np.exp(s * rng.standard_normal())) for t, s in SPREAD.items()}
            for a in AXES
        }
        if i in bad:
            entry["defect"] = DEFECTS[k % len(DEFECTS)]
            entry["axis"] = AXES[int(rng.integers(len(AXES)))]
            entry["stuck_from"] = float(rng.uniform(0.2, 0.8))
            k += 1
        plan.append(entry)
    return plan


def _make_unit(entry: dict, path: str, hours: float, rate: float) -> str:
    """Simulate one unit and write it (runs on a worker: nothing large goes back)."""
    import dataclasses

    from imu_model.io.logs import write_log
    from imu_model.log.imu_log import ImuLog
    from imu_model.sim.generators import simulate_log
    from imu_model.sim.presets import get_preset

    terms = {}
    for axis, t in get_preset("consumer-mems").axes.items():
        f = entry["scale"][axis]
        kw = {name: getattr(t, name) * f[name] for name in SPREAD}
        if entry["defect"] == "white x1.5" and axis == entry["axis"]:
            kw["noise_density"] *= 1.5
        if entry["defect"] == "random walk x3" and axis == entry["axis"]:
            kw["bias_random_walk"] *= 3.0
        terms[axis] = dataclasses.replace(t, **kw)
    log = simulate_log(
        terms, sample_rate_hz=rate, duration_s=hours * 3600.0, rng=entry["seed"], with_time=True
    )
    if entry["defect"] == "stuck axis":
        s = np.array(log.samples)
        k = log.axes.index(entry["axis"])
        start = int(entry["stuck_from"] * s.shape[0])
        s[start:, k] = s[start, k]
        log = ImuLog(samples=s, axes=log.axes, sample_rate_hz=rate, time=log.time)
    tmp = path + ".part.npz"
    write_log(log, tmp)
    Path(tmp).replace(path)
    return path


def _simulate(plan: list[dict], folder: Path, hours: float, rate: float, workers: int) -> None:
    from imu_model.fleet.engine import connect

    todo = [e for e in plan if not (folder / f"{e['unit']}.npz").is_file()]
    if not todo:
        print(f"simulated logs: all {len(plan)} reused from {folder}", file=sys.stderr)
        return
    start = time.monotonic()
    with connect(workers=workers) as client:
        futures = [
            client.submit(_make_unit, e, str(folder / f"{e['unit']}.npz"), hours, rate, pure=False)
            for e in todo
        ]
        for i, f in enumerate(futures, 1):
            f.result()
            if i % 10 == 0 or i == len(futures):
                print(f"simulated {i}/{len(futures)} logs", file=sys.stderr)
    print(f"simulated {len(todo)} logs in {time.monotonic() - start:.0f} s", file=sys.stderr)


def _warm(folder: Path, out: Path) -> None:
    """Analyse one unit untimed, so the compiled kernels are in the cache before any batch
    (otherwise the first batch alone pays for compiling them)."""
    from imu_model.fleet.unit import UnitOptions, analyse_unit

    first = sorted(folder.glob("U*.npz"))[0]
    analyse_unit(str(first.resolve()), first.stem, str(first), str(out), UnitOptions())


def _run(folder: Path, out: Path, workers: int) -> dict:
    from imu_model.fleet.engine import run_units
    from imu_model.fleet.inputs import unit_specs
    from imu_model.fleet.run import assemble
    from imu_model.fleet.unit import UnitOptions
    from imu_model.progress import StderrProgress

    specs = unit_specs(glob=str(folder / "U*.npz"))
    options = UnitOptions(created_utc=CREATED)
    start = time.monotonic()
    results = run_units(specs, out, options, workers=workers, progress=StderrProgress())
    batch_s = time.monotonic() - start
    start = time.monotonic()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fleet = assemble(results, out, provenance={"created_utc": CREATED})
    assemble_s = time.monotonic() - start
    peaks: dict[int, int] = {}
    for r in results:
        if r.worker_pid is not None and r.peak_rss_bytes is not None:
            peaks[r.worker_pid] = max(peaks.get(r.worker_pid, 0), r.peak_rss_bytes)
    return {
        "workers": workers,
        "units": len(results),
        "batch_s": batch_s,
        "units_per_min": 60.0 * len(results) / batch_s,
        "assemble_s": assemble_s,
        "peak_rss_mib": sorted(p / 2**20 for p in peaks.values()),
        "failed": [r.unit for r in results if not r.ok],
        "fleet": fleet,
    }


def _truth(entry: dict, axis: str, term: str) -> float:
    """The unit's true coefficient of ``term`` on ``axis`` (as _make_unit draws it)."""
    from imu_model.sim.presets import get_preset

    value = getattr(get_preset("consumer-mems").axes[axis], term)
    if term in SPREAD:
        value *= entry["scale"][axis][term]
    if entry["defect"] == "white x1.5" and axis == entry["axis"] and term == "noise_density":
        value *= 1.5
    if entry["defect"] == "random walk x3" and axis == entry["axis"] and term == "bias_random_walk":
        value *= 3.0
    return value


def _deserved(plan: list[dict], percentile: float, margin: float) -> dict[tuple[str, str], float]:
    """``{(axis, term): limit}``: the fleet's percentile of the TRUE coefficients, widened by
    the stand-out margin.  A good unit (no planted defect) whose true term lies above it
    stands out rightly: a lot with a spread has units above any percentile by construction."""
    from imu_model.fleet.percentile import percentile_of
    from imu_model.names import AXES

    limits = {}
    for axis in AXES:
        for term in SPREAD:
            truths = [
                _truth(e, axis, term)
                for e in plan
                if not (e["defect"] == "stuck axis" and e["axis"] == axis)
            ]
            limits[(axis, term)] = percentile_of(truths, percentile).value * (1.0 + margin)
    return limits


def _judge(plan: list[dict], fleet) -> dict:
    from imu_model.fleet.outliers import OUTLIER_MARGIN

    limits = _deserved(plan, fleet.percentile, OUTLIER_MARGIN)
    reasons: dict[str, list] = {}
    for o in fleet.outliers:
        reasons.setdefault(o.unit, []).append(o)
    found, right, missed, flagged, false_flags = [], [], [], [], []
    for e in plan:
        mine = reasons.get(e["unit"], [])
        if e["defect"] is None:
            if mine:
                texts = []
                wrong = False
                for o in mine:
                    limit = limits.get((o.axis, o.term)) if o.kind == "term" else None
                    if limit is not None and _truth(e, o.axis, o.term) > limit:
                        ratio = _truth(e, o.axis, o.term) / limit * (1.0 + OUTLIER_MARGIN)
                        texts.append(f"{o.text} [true value x{ratio:.3g} the true percentile]")
                    else:
                        wrong = True
                        texts.append(f"{o.text} [FALSE: the true value is inside]")
                flagged.append((e["unit"], texts))
                if wrong:
                    false_flags.append(e["unit"])
            continue
        if not mine:
            missed.append((e["unit"], e["defect"], e["axis"]))
            continue
        found.append(e["unit"])
        want = RIGHT_REASON.get(e["defect"])
        ok = any(
            o.axis == e["axis"] and (o.term == want if want else o.kind == "stuck") for o in mine
        )
        if ok:
            right.append(e["unit"])
    good = sum(e["defect"] is None for e in plan)
    return {
        "defective": len(plan) - good,
        "found": found,
        "right_reason": right,
        "missed": missed,
        "good": good,
        "good_flagged": flagged,
        "false_flags": false_flags,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--units", type=int, default=200)
    p.add_argument("--hours", type=float, default=2.0)
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--defective", type=int, default=10)
    p.add_argument("--seed", type=int, default=20261217)
    p.add_argument("--workers", default="1,2", help="worker counts to run, e.g. 1,2")
    p.add_argument("--dir", default="bench-fleet", help="folder of the logs and the outputs")
    p.add_argument("--json", help="also write the figures to this file")
    p.add_argument("--reuse", action="store_true", help="keep earlier outputs: judge again")
    args = p.parse_args(argv)
    if not 0 <= args.defective < args.units:
        p.error("--defective must be at least 0 and below --units")
    counts = [int(w) for w in args.workers.split(",")]
    base = Path(args.dir)
    folder = base / f"logs-{args.units}u-{args.hours:g}h-{args.rate:g}Hz-s{args.seed}"
    folder.mkdir(parents=True, exist_ok=True)
    plan = _plan(args.units, args.defective, args.seed)
    (folder / "plan.json").write_text(json.dumps(plan, indent=1))
    _simulate(plan, folder, args.hours, args.rate, max(counts))
    warm = base / "warm-up"
    if warm.exists():
        import shutil

        shutil.rmtree(warm)
    _warm(folder, warm)
    runs = []
    for n in counts:
        out = base / f"out-{folder.name}-w{n}"
        if out.exists() and not args.reuse:
            import shutil

            shutil.rmtree(out)  # a fresh batch: nothing reused
        runs.append(_run(folder, out, n))
    size = f"{args.units} units x {args.hours:g} h x {args.rate:g} Hz x 6 axes"
    print(f"\nfleet benchmark: {size}, {args.defective} defective, seed {args.seed}")
    if args.reuse:
        print("(--reuse: every unit was reused; the times below are not a benchmark)")
    print("| workers | batch | units/min | assemble | peak memory per worker |")
    print("|---|---|---|---|---|")
    for r in runs:
        mem = ", ".join(f"{m:.0f} MiB" for m in r["peak_rss_mib"])
        print(
            f"| {r['workers']} | {r['batch_s']:.0f} s | {r['units_per_min']:.2f} |"
            f" {r['assemble_s']:.0f} s | {mem} |"
        )
    figures: dict = {"size": size, "runs": []}
    if len(runs) >= 2:
        speedup = runs[1]["units_per_min"] / runs[0]["units_per_min"]
        a, b = runs[0]["fleet"].out_dir, runs[1]["fleet"].out_dir
        files = sorted(str(f.relative_to(a)) for f in a.rglob("*") if f.is_file())
        _, diff, err = filecmp.cmpfiles(a, b, files, shallow=False)
        same = (
            not diff
            and not err
            and files == sorted(str(f.relative_to(b)) for f in b.rglob("*") if f.is_file())
        )
        print(f"speed-up {runs[0]['workers']} -> {runs[1]['workers']} workers: {speedup:.2f}x")
        print(f"identical files: {'yes' if same else 'NO: ' + ', '.join(diff + err)}")
        figures.update(speedup=speedup, identical=same)
    j = _judge(plan, runs[-1]["fleet"])
    print(
        f"defective units found: {len(j['found'])}/{j['defective']}"
        f" ({len(j['right_reason'])} for the planted reason)"
    )
    for unit, defect, axis in j["missed"]:
        print(f"  missed {unit}: {defect} on {axis}")
    share = 100.0 * len(j["good_flagged"]) / j["good"] if j["good"] else 0.0
    false = 100.0 * len(j["false_flags"]) / j["good"] if j["good"] else 0.0
    print(f"good units flagged: {len(j['good_flagged'])}/{j['good']} ({share:.1f} %)")
    print(
        f"  of them falsely (a true value inside the fleet's true percentile x 1.05):"
        f" {len(j['false_flags'])}/{j['good']} ({false:.1f} %)"
    )
    for unit, texts in j["good_flagged"]:
        print(f"  {unit}: {'; '.join(texts)}")
    failed = sorted({u for r in runs for u in r["failed"]})
    if failed:
        print(f"units that could not be analysed: {', '.join(failed)}")
    if args.json:
        for r in runs:
            figures["runs"].append({k: v for k, v in r.items() if k != "fleet"})
        figures["judge"] = dict(j)
        Path(args.json).write_text(json.dumps(figures, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
