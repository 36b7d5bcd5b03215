"""Benchmark: `imu-model analyze` on logs larger than memory (issue 11 part 2).

Targets: peak RSS of ``imu-model analyze`` under 1.5 GB on a 24 h / 200 Hz /
6-axis ``.npz``, on a 72 h / 1 kHz one-axis ``.npz`` and on a CSV of 2e7 rows
with a time column (``--only`` picks one), with the time per sample
no worse than 1.5x the in-memory engine's in the same run; the results equal to
1e-12 relative.

For each log the script

1. checks the free disk space of the temporary folder (``df``) for the log and the
   scratch files, and scales the log down, saying so, when they do not fit;
2. writes the log there (``simulate_log`` + ``write_log``: white rate noise and a
   random walk, gyro offsets, gravity on accel_z), untimed;
3. runs, each in a fresh child process (its peak RSS is its own, from
   ``wait4``), ``python -m imu_model analyze LOG --out-of-core always`` and the
   same with ``--out-of-core never`` (the in-memory engine), both with
   ``--method overlapping,modified`` and ``-o``.  The in-memory run is skipped
   (and said so) when its estimated peak exceeds 80 % of the memory available;
4. prints peak RSS, wall and CPU time (user + sys of the child: on a shared
   machine the wall time depends on the load, the CPU time much less), the time
   per sample and the ratio, and the largest relative difference of every
   number in the two analysis files.

Nothing is timed by a test; this prints figures.  Exit status 1 if a target
is missed (RSS over 1.5 GB, CPU ratio over 1.5, values apart by more than 1e-12).

Usage::

    nice -n 10 python benchmarks/bench_memory.py            # both logs (~3 GB of files)
    nice -n 10 python benchmarks/bench_memory.py --scale 0.1  # a quick run
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RSS_LIMIT = 1.5e9
RATIO_LIMIT = 1.5
RTOL = 1e-12

LOGS = {
    "24 h, 200 Hz, 6 axes": {"hours": 24.0, "rate": 200.0, "axes": 6},
    "72 h, 1 kHz, 1 axis": {"hours": 72.0, "rate": 1000.0, "axes": 1},
    # a text log with a time column: the reader checks the times chunk by chunk
    "CSV, 2e7 rows with a time column, 100 Hz, 1 axis": {
        "hours": 2e7 / 100.0 / 3600.0,
        "rate": 100.0,
        "axes": 1,
        "suffix": ".csv",
    },
}


def write_big_log(path: Path, hours: float, rate: float, n_axes: int, seed: int) -> int:
    """Simulate and write the log, one axis at a time (untimed set-up)."""
    from imu_model import ImuLog, NoiseTerms, write_log
    from imu_model.sim.generators import simulate_rate

    n = int(round(hours * 3600 * rate))
    names = ("gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z")[:n_axes]
    rng = np.random.default_rng(seed)
    samples = np.empty((n, n_axes))
    for j, axis in enumerate(names):
        gyro = axis.startswith("gyro")
        terms = NoiseTerms(
            noise_density=1e-4 if gyro else 1e-3, bias_random_walk=1e-6 if gyro else 1e-5
        )
        samples[:, j] = simulate_rate(terms, n, rate, rng=rng)
        samples[:, j] += 9.81 if axis == "accel_z" else (1e-3 if gyro else 0.0)
    # a .csv gets a time column (t = k / rate, as printed by repr)
    time_s = np.arange(n) / rate if path.suffix == ".csv" else None
    log = ImuLog(samples=samples, axes=names, sample_rate_hz=rate, time=time_s, source=path.name)
    write_log(log, path)
    return n


#: Runs the command line in-process and, at exit, saves /proc/self/status: its VmHWM is the
#: peak RSS of this process alone (ru_maxrss of an exec'd child can include the RSS its
#: parent had when it forked).
LAUNCH = (
    "import atexit, sys\n"
    "status = sys.argv[1]\n"
    "def save():\n"
    "    with open('/proc/self/status') as a, open(status, 'w') as b:\n"
    "        b.write(a.read())\n"
    "atexit.register(save)\n"
    "from imu_model.cli import main\n"
    "sys.exit(main(sys.argv[2:]))\n"
)


#: Reads a log into a scratch folder and nothing else (the reader's own peak, VmHWM).
READ = (
    "import sys\n"
    "from pathlib import Path\n"
    "from imu_model._scratch import Scratch\n"
    "from imu_model.io.logs import read_log\n"
    "with Scratch(Path(sys.argv[2])) as s:\n"
    "    log = read_log(sys.argv[3], scratch=s)\n"
    "    with open('/proc/self/status') as a, open(sys.argv[1], 'w') as b:\n"
    "        b.write(a.read())\n"
)


def reader_peak(path: Path, env: dict[str, str], work: Path) -> int:
    """Peak RSS of reading ``path`` out of core in a child (the time checks included)."""
    status_file = work / "status-read.txt"
    subprocess.run(
        [sys.executable, "-c", READ, str(status_file), str(work), str(path)], env=env, check=True
    )
    for line in status_file.read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return 0


def run_child(args: list[str], env: dict[str, str], work: Path) -> dict:
    """Run ``imu-model ARGS`` in a child; wall, CPU (user + sys) and peak RSS (VmHWM)."""
    status_file = work / "status.txt"
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-c", LAUNCH, str(status_file), *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"imu-model {' '.join(args)} failed ({proc.returncode}):\n{err}{out}")
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = ru.ru_utime + ru.ru_stime - run_child.cpu_before
    run_child.cpu_before = ru.ru_utime + ru.ru_stime
    hwm = None
    for line in status_file.read_text().splitlines():
        if line.startswith("VmHWM:"):
            hwm = int(line.split()[1]) * 1024
    return {"wall": wall, "cpu": cpu, "rss": hwm, "stderr": err.decode()}


run_child.cpu_before = 0.0


def memory_available() -> int:
    with open("/proc/meminfo") as fh:
        for line in fh:
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    return 4 << 30


def disk_free(path: Path) -> int:
    st = os.statvfs(path)
    return st.f_bavail * st.f_frsize


def in_memory_peak(n: int, axes: int) -> int:
    # imu_model.allan.footprint.in_memory_peak (not imported: this process stays small)
    return 8 * n * axes + 40 * n


def numbers(doc, path=""):
    """Every number of an analysis document, by its path (provenance and times left out)."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            if k in ("created_utc", "provenance", "tool", "notes", "warnings", "source"):
                continue
            yield from numbers(v, f"{path}/{k}")
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from numbers(v, f"{path}[{i}]")
    elif isinstance(doc, (int, float)) and not isinstance(doc, bool):
        yield path, float(doc)


def largest_difference(a: Path, b: Path) -> float:
    da = dict(numbers(json.loads(a.read_text())))
    db = dict(numbers(json.loads(b.read_text())))
    if da.keys() != db.keys():
        return float("inf")
    worst = 0.0
    for k, x in da.items():
        y = db[k]
        if x == y or (np.isnan(x) and np.isnan(y)):
            continue
        worst = max(worst, abs(y - x) / max(abs(x), abs(y)))
    return worst


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def main() -> int:
    if len(sys.argv) == 6 and sys.argv[1] == "--write":
        _, _, path, hours, rate, axes = sys.argv
        write_big_log(Path(path), float(hours), float(rate), int(axes), seed=11)
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scale", type=float, default=1.0, help="fraction of each log's length")
    ap.add_argument("--dir", help="folder for the logs and scratch files (default: temporary)")
    ap.add_argument("--keep", action="store_true", help="keep the logs")
    ap.add_argument("--only", choices=list(LOGS), help="one of the logs")
    opts = ap.parse_args()

    base = Path(opts.dir) if opts.dir else Path(tempfile.gettempdir())
    work = Path(tempfile.mkdtemp(prefix="bench_memory-", dir=base))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    print(f"load average at start: {os.getloadavg()}")
    print(f"folder: {work}; free {disk_free(work) / 1e9:.1f} GB (df)")
    print(f"memory available: {memory_available() / 1e9:.1f} GB; {os.cpu_count()} cores")
    missed = []
    rows = []
    try:
        # the compiled kernels loaded (or compiled) once before anything is timed
        warm = work / "warm.npz"
        subprocess.run(
            [sys.executable, __file__, "--write", str(warm), "0.01", "100", "2"],
            env=env,
            check=True,
        )
        for mode in ("always", "never"):
            run_child(
                [
                    "analyze",
                    str(warm),
                    "--out-of-core",
                    mode,
                    "-q",
                    "--table",
                    "none",
                    "--method",
                    "overlapping,modified,standard",
                    "--scratch-dir",
                    str(work),
                ],
                env,
                work,
            )
        warm.unlink()
        for label, spec in LOGS.items():
            if opts.only and label != opts.only:
                continue
            hours = spec["hours"] * opts.scale
            n = int(round(hours * 3600 * spec["rate"]))
            # the log, its copy in the scratch folder, one axis's phase, the output
            need = 8 * n * spec["axes"] * 2 + 8 * n + (1 << 28)
            free = disk_free(work)
            if need > 0.9 * free:
                factor = 0.9 * free / need
                hours *= factor
                n = int(round(hours * 3600 * spec["rate"]))
                print(
                    f"NOTE: {label}: the disk holds {free / 1e9:.1f} GB, the run needs"
                    f" {need / 1e9:.1f} GB; scaled down to {hours:.3g} h"
                )
            elif opts.scale != 1.0:
                print(f"NOTE: {label}: scaled by --scale {opts.scale} to {hours:.3g} h")
            log_path = work / f"log-{spec['axes']}axes{spec.get('suffix', '.npz')}"
            t0 = time.perf_counter()
            # in a child: this process must not grow (the children's RSS is measured)
            subprocess.run(
                [
                    sys.executable,
                    __file__,
                    "--write",
                    str(log_path),
                    str(hours),
                    str(spec["rate"]),
                    str(spec["axes"]),
                ],
                env=env,
                check=True,
            )
            run_child.cpu_before = _children_cpu()
            print(
                f"\n[{label}] {n} samples x {spec['axes']} axes,"
                f" {log_path.stat().st_size / 1e9:.2f} GB {log_path.suffix}"
                f" (written in {time.perf_counter() - t0:.0f} s)"
            )
            common = ["analyze", str(log_path), "--method", "overlapping,modified"]
            common += ["--table", "none", "-q", "--scratch-dir", str(work)]
            ooc = run_child(
                [*common, "--out-of-core", "always", "-o", str(work / "ooc.json")], env, work
            )
            peak = in_memory_peak(n, spec["axes"])
            avail = memory_available()
            pair = None  # the in-memory run and an out-of-core run of the same samples
            if peak < 0.3 * avail:
                mem = run_child(
                    [*common, "--out-of-core", "never", "-o", str(work / "mem.json")], env, work
                )
                pair = (ooc, mem, n)
            else:
                # a shared machine: not more than 30 % of its free memory; both engines on
                # the same first part of the log instead
                part = max(0.3 * avail / peak, 0.05)
                until = f"{hours * 3600 * part:.0f}s"
                print(
                    f"NOTE: the in-memory engine would need about {peak / 1e9:.1f} GB of the"
                    f" {avail / 1e9:.1f} GB available; both engines compared on the first"
                    f" {until} ({part:.0%}) of the log (--until {until})"
                )
                cut = ["--until", until]
                mem = run_child(
                    [*common, *cut, "--out-of-core", "never", "-o", str(work / "mem.json")],
                    env,
                    work,
                )
                ooc_cut = run_child(
                    [*common, *cut, "--out-of-core", "always", "-o", str(work / "ooc.json")],
                    env,
                    work,
                )
                pair = (ooc_cut, mem, int(n * part))
            shown = [("out of core", ooc, n)]
            if pair is not None and pair[2] != n:
                shown.append(("out of core, the same part", pair[0], pair[2]))
            if pair is not None:
                same = ", the same part" if pair[2] != n else ""
                shown.append(("in memory" + same, *pair[1:]))
            for name, r, k in shown:
                samples = k * spec["axes"]
                print(
                    f"  {name:28s} peak RSS {r['rss'] / 1e9:6.3f} GB   wall {r['wall']:7.1f} s"
                    f"   CPU {r['cpu']:7.1f} s   {1e9 * r['cpu'] / samples:6.1f} ns CPU/sample"
                    f"   {1e9 * r['wall'] / samples:6.1f} ns wall/sample"
                )
            if log_path.suffix == ".csv":
                read = reader_peak(log_path, env, work)
                print(
                    f"  the reader alone (read_log out of core): peak RSS {read / 1e9:.3f} GB"
                    f" ({read / n:.1f} bytes per row)"
                )
            ok_rss = ooc["rss"] < RSS_LIMIT
            line = {"log": label, "samples": n, "rss_gb": ooc["rss"] / 1e9, "rss_ok": ok_rss}
            if not ok_rss:
                missed.append(f"{label}: RSS {ooc['rss'] / 1e9:.2f} GB")
            if pair is not None:
                a, b, _ = pair
                ratio_cpu = a["cpu"] / b["cpu"]
                ratio_wall = a["wall"] / b["wall"]
                diff = largest_difference(work / "mem.json", work / "ooc.json")
                print(
                    f"  time ratio out of core / in memory: CPU {ratio_cpu:.2f}, wall"
                    f" {ratio_wall:.2f} (target <= {RATIO_LIMIT})"
                )
                print(f"  largest relative difference of the two analysis files: {diff:.2e}")
                line |= {"ratio_cpu": ratio_cpu, "ratio_wall": ratio_wall, "diff": diff}
                line |= {"rss_in_memory_gb": b["rss"] / 1e9}
                if ratio_cpu > RATIO_LIMIT:
                    missed.append(f"{label}: CPU ratio {ratio_cpu:.2f}")
                if diff > RTOL:
                    missed.append(f"{label}: values apart by {diff:.2e}")
            rows.append(line)
            left = list(work.glob("imu_model-scratch-*"))
            print(f"  scratch folders left behind: {len(left)}")
            if left:
                missed.append(f"{label}: {len(left)} scratch folders left")
            for f in (log_path, work / "ooc.json", work / "mem.json"):
                if not opts.keep and f.exists():
                    f.unlink()
    finally:
        if not opts.keep:
            shutil.rmtree(work, ignore_errors=True)
    print(f"\nload average at end: {os.getloadavg()}")
    print("summary:", json.dumps(rows))
    if missed:
        print("MISSED: " + "; ".join(missed))
        return 1
    print("all targets met")
    return 0


if __name__ == "__main__":
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    sys.exit(main())
