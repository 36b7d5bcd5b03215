"""Speed of the command line as a user feels it (issue 13): whole processes, best of three.

Every number is the wall time of a child process from start to exit (interpreter
start, imports, reading, work, writing), the best of ``--repeat`` runs (default
3; the machine is shared and the minimum is the least disturbed run), with the
child's CPU time (user + system) beside it.  Both sides of each comparison run
in the same invocation, one after the other ([b]: the two sides alternate, run by
run).

[a] start-up: ``imu-model --help``, ``imu-model <command> --help`` for every
    command the help lists, and bad options (refused with exit 2).  Target:
    each <= 0.3 s.
[b] ``imu-model analyze big.npz --rate 100 --method overlapping,modified -o
    a.json`` on one axis of 1e7 samples (61 + 61 taus, 10 per decade) against a
    Python script that loads the same .npz and calls allantools ``oadev`` +
    ``mdev`` on the same taus.  Target: ratio >= 10 x, values equal to 1e-9.
[c] the first run after an install: the package is copied (without any
    ``__pycache__``, byte-compiled like pip does) and run with empty HOME,
    XDG cache and numba cache settings, so that every compiled kernel is
    built; then the same command again (cached).  Cold minus warm is the
    compilation.  Target: < 10 s in all; a message on stderr while it
    compiles and none when cached; no kernel cache file inside the package.
[d] ``imu-model validate noise.yaml log.npz`` of a 2 h, 100 Hz, 6-axis log of
    the consumer-mems sensor with the default 100 runs, the model generated
    from another simulated log of the same sensor (as benchmarks/bench_validate.py
    does).  Target: >= 2 x faster than the baseline revision, with the same
    verdicts and p-values.

``--baseline REV`` (default: the commit the issue was measured on, when the
repository has it; ``none`` to skip) runs the same commands on that revision of
the package (``git archive`` into a temporary folder, nothing in the work tree
is touched) and prints the ratios against it.

The commands are run as ``python -m imu_model`` with PYTHONPATH set to a copy
of the package byte-compiled as ``pip install`` does (:func:`installed`), and
the data are built through the top-level names ``imu_model.simulate_log``,
``write_log``, ``generate_model`` and ``write_noise_model``, so that the
benchmark does not depend on the package's internal layout.

Run:  nice -n 10 python benchmarks/bench_cli.py [--parts abcd] [--repeat 3] [--samples 1e7]
                                               [--runs 100] [--hours 2] [--baseline REV|none]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import imu_model  # noqa: E402

#: The commit issue 13's numbers were measured on (the "today" of its targets).
ISSUE_BASELINE = "0693091"
PY = sys.executable


# --------------------------------------------------------------------------- running


@dataclass
class Timing:
    walls: list[float] = field(default_factory=list)
    cpus: list[float] = field(default_factory=list)
    rc: int | None = None
    stdout: str = ""
    stderr: str = ""

    @property
    def wall(self) -> float:
        return min(self.walls)

    @property
    def cpu(self) -> float:
        return min(self.cpus)


def child_env(src: Path, cache: Path | None, home: Path | None = None) -> dict[str, str]:
    """Environment of a child: the package from ``src``, the numba cache in ``cache``.

    ``home`` replaces HOME and XDG_CACHE_HOME (a user who never ran the program);
    with ``cache=None`` NUMBA_CACHE_DIR is removed, so the package's own choice applies.
    """
    env = dict(os.environ, PYTHONPATH=str(src))
    env.pop("NUMBA_CACHE_DIR", None)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    if home is not None:
        env["HOME"] = str(home)
        env["XDG_CACHE_HOME"] = str(home / ".cache")
    return env


def run(cmd: list[str], env: dict[str, str], cwd: Path, repeat: int = 1) -> Timing:
    """Run ``cmd`` ``repeat`` times; wall and CPU time of each, output of the last."""
    t = Timing()
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        p = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, check=False)
        t.walls.append(time.perf_counter() - start)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t.cpus.append((r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime))
        t.rc, t.stdout, t.stderr = p.returncode, p.stdout, p.stderr
    return t


def cli(*args: str) -> list[str]:
    return [PY, "-m", "imu_model", *args]


def fail(what: str, t: Timing) -> None:
    raise SystemExit(f"{what} failed (exit {t.rc}):\n{t.stdout[-2000:]}\n{t.stderr[-4000:]}")


# --------------------------------------------------------------------------- report


ROWS: list[tuple[str, ...]] = []


def row(
    part: str,
    what: str,
    ours: Timing | float,
    other: Timing | float | None,
    other_name: str,
    target: str,
    ok: bool | None,
) -> None:
    def fmt(t):
        if t is None:
            return "-"
        if isinstance(t, Timing):
            return f"{t.wall:6.2f} s ({t.cpu:5.2f} cpu)"
        return f"{t:6.2f} s"

    ow = ours.wall if isinstance(ours, Timing) else ours
    xw = other.wall if isinstance(other, Timing) else other
    ratio = f"{xw / ow:6.1f} x" if xw is not None and ow > 0 else "-"
    if isinstance(ours, Timing) and isinstance(other, Timing) and ours.cpu > 0:
        # on a shared machine the CPU ratio is the steadier one (wall depends on the load)
        ratio += f" (cpu {other.cpu / ours.cpu:.1f} x)"
    verdict = "-" if ok is None else ("ok" if ok else "MISSED")
    if other is None:
        other_name = " " * len(other_name)
    ROWS.append((part, what, fmt(ours), other_name.strip(), fmt(other), ratio, target, verdict))
    print(
        f"  {what:48s} {fmt(ours):>22}   {other_name} {fmt(other):>22}  {ratio:>20}"
        f"  {target} {verdict}",
        flush=True,
    )


def print_table() -> None:
    head = ("", "command", "imu-model", "vs", "other side", "ratio", "target", "")
    widths = [max(len(r[i]) for r in ROWS + [head]) for i in range(len(head))]
    line = "  ".join("-" * w for w in widths)
    print("\n" + "  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)))
    print(line)
    for r in ROWS:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))


# --------------------------------------------------------------------------- sides


def baseline_tree(rev: str, dest: Path) -> Path | None:
    """The package of revision ``rev`` extracted into ``dest``.

    None when git or the revision is missing.
    """
    try:
        data = subprocess.run(
            ["git", "-C", str(ROOT), "archive", "--format=tar", rev, "imu_model"],
            capture_output=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    return dest


def installed(src: Path, dest: Path) -> Path:
    """A copy of the package of ``src`` in ``dest``, byte-compiled as ``pip install`` does.

    Every side runs from such a copy, as a user's installed package does: a source tree
    without ``.pyc`` files (PYTHONDONTWRITEBYTECODE, a read-only checkout) would compile
    every module it imports on every run, which no installed package does and the
    peer's allantools (installed) does not.
    """
    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(
        src / "imu_model", dest / "imu_model", ignore=shutil.ignore_patterns("__pycache__")
    )
    subprocess.run([PY, "-m", "compileall", "-q", str(dest / "imu_model")], check=True)
    return dest


@dataclass
class Side:
    name: str
    src: Path
    cache: Path

    def env(self) -> dict[str, str]:
        return child_env(self.src, self.cache)


def commands_from_help(text: str) -> list[str]:
    """Subcommand names listed by ``imu-model --help`` (argparse's sub-parser list)."""
    names = re.findall(r"^ {4}([a-z][a-z0-9_-]*)(?: {2,}|$)", text, flags=re.MULTILINE)
    return list(dict.fromkeys(names))


# --------------------------------------------------------------------------- data


def consumer_mems_terms() -> tuple[dict, float]:
    """The consumer-mems preset's per-axis truth and rate (wherever the package keeps presets)."""
    import importlib

    for mod in (
        "imu_model.presets",
        "imu_model.sim.presets",
        "imu_model.simulate.presets",
        "imu_model.sim",
    ):
        try:
            p = importlib.import_module(mod).get_preset("consumer-mems")
        except (ImportError, AttributeError):
            continue
        return dict(p.axes), float(p.sample_rate_hz)
    raise SystemExit("cannot find get_preset('consumer-mems') in the package")


def one_axis_log(path: Path, n: int) -> None:
    terms = {
        "gyro_x": imu_model.NoiseTerms(
            noise_density=1e-3, bias_instability=1e-4, bias_random_walk=1e-6, offset=9.81
        )
    }
    imu_model.write_log(
        imu_model.simulate_log(terms, sample_rate_hz=100.0, n_samples=n, rng=1), path
    )


# --------------------------------------------------------------------------- parts


def part_a(ours: Side, base: Side | None, tmp: Path, repeat: int) -> None:
    print("\n[a] start-up (target <= 0.3 s each)")
    top = run(cli("--help"), ours.env(), tmp, 1)
    if top.rc != 0:
        fail("imu-model --help", top)
    commands = commands_from_help(top.stdout)
    cases = [["--help"]] + [[c, "--help"] for c in commands]
    # refused before any work: unknown options, a bad value, a missing argument
    bad = [
        ["--no-such-option"],
        ["analyze", "x.npz", "--no-such-option"],
        ["validate", "m.yaml", "x.npz", "--runs", "many"],
        ["analyze"],
    ]
    for args in cases + bad:
        t = run(cli(*args), ours.env(), tmp, repeat)
        want = 0 if args[-1] == "--help" else 2
        ok_rc = t.rc == want and (
            want == 0 or t.stderr.startswith("error:") or "error:" in t.stderr
        )
        b = run(cli(*args), base.env(), tmp, repeat) if base is not None else None
        row(
            "a",
            "imu-model " + " ".join(args) + ("" if ok_rc else f" [exit {t.rc}!]"),
            t,
            b,
            "baseline",
            "<= 0.3 s",
            t.wall <= 0.3 and ok_rc,
        )


def part_b(ours: Side, base: Side | None, tmp: Path, repeat: int, n: int) -> None:
    print(
        f"\n[b] analyze, one axis of {n:.3g} samples, overlapping + modified"
        " (target >= 10 x the allantools script, values to 1e-9)"
    )
    big = tmp / "big.npz"
    t0 = time.perf_counter()
    one_axis_log(big, n)
    print(
        f"  (data: {big.stat().st_size / 1e6:.0f} MB .npz,"
        f" made in {time.perf_counter() - t0:.0f} s)"
    )
    args = [
        "analyze",
        str(big),
        "--rate",
        "100",
        "--method",
        "overlapping,modified",
        "-o",
        str(tmp / "a.json"),
    ]
    warm = run(cli(*args, "-q"), ours.env(), tmp, 1)  # kernels into the cache, outside the timing
    if warm.rc != 0:
        fail("analyze", warm)
    doc = json.loads((tmp / "a.json").read_text())
    curves = doc["axes"]["gyro_x"]
    (tmp / "taus.json").write_text(
        json.dumps({e: curves[e]["tau_s"] for e in ("overlapping", "modified")})
    )
    peer = tmp / "peer.py"
    peer.write_text(PEER_SCRIPT)
    peer_cmd = [PY, str(peer), str(big), str(tmp / "taus.json"), str(tmp / "peer.npz")]
    # the two sides alternate, so that both meet the same phases of a shared machine (its
    # speed drifts by 20-30 % over tens of seconds: three runs of 1.5 s in a row can all fall
    # into one slow phase, while each run of the 16 s script spans several)
    t, p = Timing(), Timing()
    for _ in range(repeat):
        for side, cmd, env, what in (
            (t, cli(*args), ours.env(), "analyze"),
            (p, peer_cmd, dict(os.environ), "the allantools script"),
        ):
            one = run(cmd, env, tmp, 1)
            if one.rc != 0:
                fail(what, one)
            side.walls += one.walls
            side.cpus += one.cpus
            side.rc, side.stdout, side.stderr = one.rc, one.stdout, one.stderr
    doc = json.loads((tmp / "a.json").read_text())
    curves = doc["axes"]["gyro_x"]
    ref = np.load(tmp / "peer.npz")
    diffs = []
    for e in ("overlapping", "modified"):
        m_ours = np.rint(np.asarray(curves[e]["tau_s"]) * 100.0).astype(np.int64)
        dev = dict(zip(m_ours.tolist(), curves[e]["adev"], strict=True))
        m_ref = np.rint(ref[f"{e}_tau"] * 100.0).astype(np.int64)
        pairs = zip(m_ref.tolist(), ref[f"{e}_dev"].tolist(), strict=True)
        common = [(dev[k], v) for k, v in pairs if k in dev]
        if len(common) != len(m_ours):
            print(
                f"  note: {e}: {len(m_ours)} taus ours, {len(m_ref)} allantools,"
                f" {len(common)} in common"
            )
        a = np.array(common)
        diffs.append(float(np.max(np.abs(a[:, 0] / a[:, 1] - 1.0))))
    diff = max(diffs)
    n_o, n_m = len(curves["overlapping"]["tau_s"]), len(curves["modified"]["tau_s"])
    row(
        "b",
        f"analyze ({n_o} + {n_m} taus) vs allantools script",
        t,
        p,
        "script  ",
        ">= 10 x",
        p.wall / t.wall >= 10.0,
    )
    print(
        f"  max relative difference of the values: {diff:.1e} (target <= 1e-9)"
        f" {'ok' if diff <= 1e-9 else 'MISSED'}"
    )
    ROWS.append(
        (
            "b",
            "max relative difference ours / allantools",
            f"{diff:.1e}",
            "",
            "",
            "",
            "<= 1e-9",
            "ok" if diff <= 1e-9 else "MISSED",
        )
    )
    if base is not None:
        run(cli(*args, "-q"), base.env(), tmp, 1)
        b = run(cli(*args[:-1], str(tmp / "a_base.json")), base.env(), tmp, repeat)
        row("b", "analyze vs the baseline revision", t, b, "baseline", "", None)
    print(
        "  where the time goes in a whole analyze: python -X importtime -m imu_model analyze ...;"
        " python -m cProfile ..."
    )


PEER_SCRIPT = '''\
"""The peer's whole script: load the .npz, allantools oadev + mdev at the given taus."""
import json, sys
import numpy as np
import allantools
d = np.load(sys.argv[1])
y = d["gyro_x"]
rate = float(d["sample_rate_hz"])
taus = json.load(open(sys.argv[2]))
to, o, _, _ = allantools.oadev(y, rate=rate, data_type="freq", taus=np.asarray(taus["overlapping"]))
tm, m, _, _ = allantools.mdev(y, rate=rate, data_type="freq", taus=np.asarray(taus["modified"]))
np.savez(sys.argv[3], overlapping_tau=to, overlapping_dev=o, modified_tau=tm, modified_dev=m)
'''


def six_axis_data(tmp: Path, hours: float) -> tuple[Path, Path]:
    """A log of the consumer-mems sensor and the model ``generate`` makes from another log."""
    log_path, model_path = tmp / f"log6_{hours:g}h.npz", tmp / f"noise_{hours:g}h.yaml"
    if not log_path.exists():
        terms, rate = consumer_mems_terms()
        t0 = time.perf_counter()
        # seeds as in benchmarks/bench_validate.py: log rng 7, reference log 2026
        imu_model.write_log(
            imu_model.simulate_log(terms, sample_rate_hz=rate, duration_s=hours * 3600.0, rng=7),
            log_path,
        )
        ref = imu_model.simulate_log(
            terms, sample_rate_hz=rate, duration_s=hours * 3600.0, rng=2026
        )
        imu_model.write_noise_model(imu_model.generate_model(ref).model, model_path)
        print(
            f"  (data: {hours:g} h 6-axis log and its generated model,"
            f" made in {time.perf_counter() - t0:.0f} s)"
        )
    return log_path, model_path


def kernel_cache_files(tree: Path) -> list[Path]:
    return sorted(p for p in tree.rglob("*") if p.suffix in (".nbi", ".nbc"))


def part_c(ours: Side, base: Side | None, tmp: Path) -> None:
    print(
        "\n[c] first run after an install: every kernel compiled from an empty cache"
        " (target < 10 s in all)"
    )
    small = tmp / "small.csv"
    imu_model.write_log(
        imu_model.simulate_log(
            {"gyro_x": imu_model.NoiseTerms(noise_density=1e-3)},
            sample_rate_hz=100.0,
            n_samples=20_000,
            rng=3,
        ),
        small,
    )
    log6, model = six_axis_data(tmp, 0.25)
    steps = [
        ("analyze small.csv", ["analyze", str(small), "-o", str(tmp / "c.json")]),
        ("validate --runs 20 (0.25 h log)", ["validate", str(model), str(log6), "--runs", "20"]),
        (
            "validate --ahrs (2 runs of 36 s)",
            [
                "validate",
                str(model),
                str(log6),
                "--runs",
                "20",
                "--ahrs",
                "--ahrs-runs",
                "2",
                "--ahrs-hours",
                "0.01",
            ],
        ),
    ]
    for side in [ours] + ([base] if base is not None else []):
        inst = installed(side.src, tmp / f"first-run-{side.name}")
        home = tmp / f"home-{side.name}"
        home.mkdir()
        env = child_env(inst, None, home)
        total_cold = total_compile = total_compile_cpu = 0.0
        said = []
        for what, args in steps:
            cold = run(cli(*args), env, tmp, 1)
            if cold.rc not in (0, 1):
                fail(what, cold)
            warm = run(cli(*args), env, tmp, 1)
            compiled = cold.wall - warm.wall
            total_cold += cold.wall
            total_compile += compiled
            total_compile_cpu += cold.cpu - warm.cpu
            msg_cold = bool(re.search(r"compil", cold.stderr, re.IGNORECASE))
            msg_warm = bool(re.search(r"compil", warm.stderr, re.IGNORECASE))
            said.append(msg_cold and not msg_warm)
            print(
                f"  {side.name:8s} {what:34s} first run {cold.wall:6.2f} s ({cold.cpu:5.2f} cpu),"
                f" cached {warm.wall:6.2f} s ({warm.cpu:5.2f} cpu): compilation"
                f" {compiled:5.2f} s ({cold.cpu - warm.cpu:5.2f} cpu); message on stderr:"
                f" first run {'yes' if msg_cold else 'no'}, cached {'yes' if msg_warm else 'no'}"
            )
        inside = kernel_cache_files(inst / "imu_model")
        elsewhere = kernel_cache_files(home)
        print(
            f"  {side.name:8s} kernel cache files: {len(inside)} inside the installed package,"
            f" {len(elsewhere)} under the user's cache"
            + (f" ({elsewhere[0].parent.relative_to(home)})" if elsewhere else "")
        )
        if side is ours:
            row(
                "c",
                f"all kernels compiled (3 first runs - cached; {total_compile_cpu:.1f} s cpu)",
                total_compile,
                None,
                "        ",
                "< 10 s",
                total_compile < 10.0,
            )
            ROWS.append(
                (
                    "c",
                    "compile message on stderr, only when compiling",
                    "yes" if all(said) else "no",
                    "",
                    "",
                    "",
                    "yes",
                    "ok" if all(said) else "MISSED",
                )
            )
            ROWS.append(
                (
                    "c",
                    "kernel cache files inside the package",
                    str(len(inside)),
                    "",
                    "",
                    "",
                    "0",
                    "ok" if not inside else "MISSED",
                )
            )


def _report_difference(a_ours: dict, a_ref: dict) -> tuple[bool, float]:
    """(same verdicts?, largest relative difference of p-values and statistics) per axis."""
    same, worst = True, 0.0
    for axis in a_ref:
        o, b = a_ours.get(axis, {}), a_ref[axis]
        same &= o.get("passed") == b["passed"]
        for k in ("p_value", "p_value_empirical", "statistic"):
            if k in b and k in o:
                worst = max(worst, abs(o[k] - b[k]) / max(abs(b[k]), 1e-300))
    return same, worst


def part_d(
    ours: Side,
    base: Side | None,
    tmp: Path,
    repeat: int,
    hours: float,
    runs: int,
    values: Side | None = None,
) -> None:
    print(
        f"\n[d] validate, {hours:g} h, 100 Hz, 6 axes, {runs} runs"
        " (target >= 2 x the baseline, same verdicts and p-values)"
    )
    log6, model = six_axis_data(tmp, hours)
    reports = {}
    timings = {}
    sides = [ours] + ([base] if base is not None else []) + ([values] if values else [])
    for side in sides:
        args = [
            "validate",
            str(model),
            str(log6),
            "--runs",
            str(runs),
            "-q",
            "--json",
            str(tmp / f"rep-{side.name}.json"),
        ]
        run(
            cli("validate", str(model), str(log6), "--runs", "20", "-q"), side.env(), tmp, 1
        )  # kernels into the cache
        t = run(cli(*args), side.env(), tmp, 1 if side is values else repeat)
        if t.rc not in (0, 1):
            fail(f"validate ({side.name})", t)
        timings[side.name] = t
        reports[side.name] = json.loads((tmp / f"rep-{side.name}.json").read_text())
        print(
            f"  {side.name:8s} {t.wall:6.1f} s wall"
            f" (runs {', '.join(f'{w:.1f}' for w in t.walls)}), exit {t.rc}"
        )
    if base is None:
        row(
            "d",
            f"validate, {runs} runs",
            timings["ours"],
            None,
            "        ",
            "(47 s on the issue's day)",
            None,
        )
        return
    same, worst = _report_difference(reports["ours"]["axes"], reports["baseline"]["axes"])
    if values is not None:
        # the statistic itself changed after the timing baseline (honest verdicts): the
        # numbers to keep are those of the revision before the speed work
        print(
            f"  vs the timing baseline: verdicts {'the same' if same else 'DIFFERENT'}, p-values"
            f" and statistics up to {worst:.1e} apart (another statistic, not compared)"
        )
        same, worst = _report_difference(reports["ours"]["axes"], reports["values"]["axes"])
    row(
        "d",
        f"validate, {runs} runs, vs the baseline",
        timings["ours"],
        timings["baseline"],
        "baseline",
        ">= 2 x",
        timings["baseline"].wall / timings["ours"].wall >= 2.0,
    )
    ok = same and worst <= 1e-12
    print(
        f"  verdicts {'the same' if same else 'DIFFERENT'}; largest relative difference of"
        f" p-values and statistics {worst:.1e}"
        + (f" (against {values.src.name})" if values is not None else "")
    )
    ROWS.append(
        (
            "d",
            "same verdicts, p-values (rel. diff.)"
            + (f" vs {values.name}" if values is not None else ""),
            f"{'yes' if same else 'no'}, {worst:.1e}",
            "",
            "",
            "",
            "same, <= 1e-12",
            "ok" if ok else "MISSED",
        )
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--parts", default="abcd", help="which parts to run (letters a-d; default abcd)"
    )
    ap.add_argument(
        "--repeat", type=int, default=3, help="runs of each command; the best counts (default 3)"
    )
    ap.add_argument(
        "--samples",
        type=float,
        default=1e7,
        help="samples of the one-axis log of [b] (default 1e7)",
    )
    ap.add_argument(
        "--hours", type=float, default=2.0, help="length of the validate log of [d] (default 2)"
    )
    ap.add_argument("--runs", type=int, default=100, help="validate runs of [d] (default 100)")
    ap.add_argument(
        "--baseline",
        default=None,
        help=f"git revision to compare with (default {ISSUE_BASELINE} if present; 'none': skip)",
    )
    ap.add_argument(
        "--values-rev",
        metavar="REV",
        help="[d]: compare verdicts and p-values with this revision (run once, untimed) instead"
        " of the timing baseline, whose statistic may be another",
    )
    ap.add_argument(
        "--keep", metavar="DIR", help="work in DIR and keep the data (default: a temporary folder)"
    )
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    print(
        f"machine: {os.cpu_count()} cores, load average {load0[0]:.1f};"
        f" python {sys.version.split()[0]}; package {ROOT / 'imu_model'}"
    )
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(args.keep) if args.keep else Path(d)
        tmp.mkdir(parents=True, exist_ok=True)
        ours = Side("ours", installed(ROOT, tmp / "install-ours"), tmp / "numba-ours")
        base = None
        rev = args.baseline or ISSUE_BASELINE
        if str(rev).lower() != "none":
            src = baseline_tree(rev, tmp / "baseline-src")
            if src is None:
                print(f"baseline revision {rev!r} not available; comparing with the peers only")
            else:
                base = Side(
                    "baseline", installed(src, tmp / "install-baseline"), tmp / "numba-baseline"
                )
                print(f"baseline: revision {rev} of the package (git archive)")
        if "a" in args.parts:
            part_a(ours, base, tmp, args.repeat)
        if "b" in args.parts:
            part_b(ours, base, tmp, args.repeat, int(args.samples))
        if "c" in args.parts:
            part_c(ours, base, tmp)
        if "d" in args.parts:
            values = None
            if args.values_rev:
                src = baseline_tree(args.values_rev, tmp / f"values-src-{args.values_rev}")
                if src is None:
                    raise SystemExit(f"revision {args.values_rev!r} not available")
                values = Side(
                    "values", installed(src, tmp / "install-values"), tmp / "numba-values"
                )
            part_d(ours, base, tmp, args.repeat, args.hours, args.runs, values)
    print_table()
    load1 = os.getloadavg()
    print(
        f"\nload average at the start {load0[0]:.1f}, at the end {load1[0]:.1f}"
        f" (on {os.cpu_count()} cores: a load above the core count inflates every wall time;"
        " the CPU times are less disturbed)"
    )
    return 0 if all(r[-1] != "MISSED" for r in ROWS) else 1


if __name__ == "__main__":
    raise SystemExit(main())
