"""``imu-model demo``: the whole pipeline on an embedded simulated IMU, no arguments needed."""

from __future__ import annotations

import argparse
import contextlib
import itertools
import math
import os
import shutil
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from ..defaults import EXPORT_FORMATS as FORMATS
from ..defaults import PRESET_NAMES
from ..exceptions import InputError
from ..units import customary
from ._common import add_progress_option, parse_duration, progress_from_args

if TYPE_CHECKING:
    from ..sim.presets import Preset

_EXT = {
    "kalibr": "kalibr_imu.yaml",
    "openvins": "openvins_imu.yaml",
    "vins": "vins_imu.yaml",
    "matlab": "imu_params.m",
    "json": "noise.json",
}


def register(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="the whole pipeline on an embedded simulated IMU",
        description=(
            "Simulate the documented 'consumer-mems' preset (6 axes, 100 Hz, 2 h, fixed seed),"
            " then "
            "analyse, identify, build the Kalman-filter noise model, export it and validate it, "
            "writing every output to one folder and printing the identified values next to the "
            "preset's truth. Runs with no arguments."
        ),
    )
    p.add_argument(
        "--out", metavar="DIR", help="output folder (default: a new imu-model-demo-<time> folder)"
    )
    p.add_argument(
        "--preset", default="consumer-mems", choices=list(PRESET_NAMES), help="simulated sensor"
    )
    p.add_argument("--seed", type=int, help="random seed (default: the preset's fixed seed)")
    p.add_argument(
        "--duration",
        metavar="D",
        help="log length (90, 90s, 30min, 2h; default: the preset's, 2h)",
    )
    p.add_argument(
        "--estimator",
        choices=["overlapping", "modified"],
        default="overlapping",
        help="statistic the fit uses",
    )
    add_progress_option(p)
    p.set_defaults(func=run)


#: Bytes per sample the simulation of one axis holds on top of the log: the flicker
#: generator's kernel, index and white noise (three columns) and its four FFT arrays of
#: twice the log's length (eight), and the axis being summed (one).  The largest transient
#: of the demo: measured, the simulation of a 10 h log (3.6e6 samples, 6 axes) peaks at
#: 152 bytes per sample above what the process held, 56 of them the log and its time column;
#: writing, analysing and validating that log add at most 48, 39 and 67 to it.
SIMULATION_BYTES_PER_SAMPLE = 8 * 12


def demo_peak_bytes(n_samples: int, n_axes: int) -> int:
    """Bytes the demo's pipeline holds at its peak for a simulated log of that size.

    The log (its columns and time) plus the larger of the simulation's transient and
    the in-memory Allan engine's work on one axis (:mod:`imu_model.allan.footprint`).
    """
    from ..allan.footprint import IN_MEMORY_BYTES_PER_SAMPLE

    log = 8 * n_samples * (n_axes + 1)
    return log + max(SIMULATION_BYTES_PER_SAMPLE, IN_MEMORY_BYTES_PER_SAMPLE) * n_samples


def _duration_text(seconds: float) -> str:
    """A duration in the syntax --duration reads, rounded down (a length that fits)."""
    if seconds >= 7200:
        return f"{math.floor(seconds / 3600):d}h"
    if seconds >= 120:
        return f"{math.floor(seconds / 60):d}min"
    return f"{math.floor(seconds):d}s"


def check_duration(duration_s: float, preset: Preset) -> int:
    """The number of samples of a demo of ``duration_s``, or InputError (param ``duration``).

    At least the fewest samples an analysis takes, and a log whose pipeline fits in half
    the memory available (the Allan engine's own rule), checked before anything is
    simulated or written: past it the process would be killed by the system
    (exit 137) with nothing to show.
    """
    from .._scratch import memory_available
    from ..log.sanity import MIN_ANALYSIS_SAMPLES

    rate = preset.sample_rate_hz
    shortest = MIN_ANALYSIS_SAMPLES / rate
    n = round(duration_s * rate)
    if n < MIN_ANALYSIS_SAMPLES:
        raise InputError(
            f"duration must be at least {shortest:g} s ({MIN_ANALYSIS_SAMPLES} samples at"
            f" {rate:g} Hz, the fewest an analysis takes); got {duration_s:g} s",
            param="duration",
        )
    axes = len(preset.axes)
    need = demo_peak_bytes(n, axes)
    budget = memory_available() // 2
    if need > budget:
        per_sample = demo_peak_bytes(1, axes)
        longest = (budget // per_sample) / rate
        fits = (
            f"at most {_duration_text(longest)} fits"
            if longest >= shortest
            else "not even the shortest demo fits"
        )
        count = f"{n:,}" if n < 1e15 else f"{n:.3g}"
        raise InputError(
            f"duration {duration_s / 3600:.4g} h is too long for this machine: the demo holds"
            f" about {need / 1e9:.3g} GB ({per_sample} bytes per sample, {count} samples of"
            f" {axes} axes) and uses at most half of the {2 * budget / 1e9:.3g} GB of memory"
            f" available; {fits}",
            param="duration",
        )
    return n


class _Staging:
    """The demo's folder, built under a hidden name beside it and put in place at the end.

    Every output is written into the staging folder; :meth:`publish` moves it to the
    folder the user named (a rename when that does not exist or is empty, else file by
    file, replacing the demo's own files of an earlier run).  On any failure, Ctrl-C
    included, the staging folder and the parent folders created for it are removed: the
    demo's folder is complete or not created.
    """

    def __init__(self, target: Path) -> None:
        self.target = target
        if target.exists() and not target.is_dir():
            raise InputError(
                f"out {str(target)!r} is a file, not a folder; give a new or existing folder",
                param="out",
            )
        parent = target.parent
        self._created: list[Path] = []  # parent folders made here, deepest first
        p = parent
        while not p.exists():
            self._created.insert(0, p)
            p = p.parent
        if not p.is_dir():
            raise InputError(
                f"out {str(target)!r}: {str(p)!r} is a file, not a folder", param="out"
            )
        try:
            parent.mkdir(parents=True, exist_ok=True)
            self.path = self._make(parent / f".{target.name}.partial-{os.getpid()}")
        except OSError as exc:
            self._remove_parents()
            raise InputError(
                f"out {str(target)!r}: the folder cannot be created ({exc.strerror or exc})",
                param="out",
            ) from None

    @staticmethod
    def _make(base: Path) -> Path:
        # mkdir, not tempfile.mkdtemp: the folder keeps the user's umask (mkdtemp's is 0700)
        # once it is renamed into place
        for k in itertools.count():
            p = base.with_name(f"{base.name}-{k}") if k else base
            try:
                p.mkdir()
                return p
            except FileExistsError:
                continue
        raise AssertionError("unreachable")

    def _remove_parents(self) -> None:
        for p in reversed(self._created):
            with contextlib.suppress(OSError):
                p.rmdir()  # only when still empty

    def discard(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)
        self._remove_parents()

    def publish(self, stale: list[str]) -> None:
        """Move the outputs into place; ``stale``: names of the demo's outputs this run did
        not write, removed from an existing folder so that none contradicts the model."""
        t = self.target
        if not t.exists() or (t.is_dir() and not any(t.iterdir())):
            os.replace(self.path, t)  # one rename: the folder appears complete
            return
        for src in sorted(self.path.rglob("*")):
            dst = t / src.relative_to(self.path)
            if src.is_dir():
                dst.mkdir(exist_ok=True)
            else:
                os.replace(src, dst)
        for name in stale:
            with contextlib.suppress(FileNotFoundError):
                (t / name).unlink()
        shutil.rmtree(self.path, ignore_errors=True)


def _new_out_dir() -> Path:
    base = Path(f"imu-model-demo-{time.strftime('%Y%m%d-%H%M%S')}")
    d, k = base, 1
    while d.exists():
        k += 1
        d = Path(f"{base}-{k}")
    return d


def truth_table(preset: Preset, coefficients, file=None) -> None:
    """Identified coefficients next to the preset's truth, in customary units."""
    file = sys.stdout if file is None else file
    print("\nidentified (95 % interval) against the preset's truth:", file=file)
    print(
        f"{'axis':8} {'term':17} {'truth':>10} {'identified':>10}  {'95 % interval':>23} "
        f" {'error':>7}  unit",
        file=file,
    )
    for axis, terms in preset.axes.items():
        got = coefficients.axes.get(axis)
        if got is None:
            continue
        truth = {
            # rate quantization is white noise (docs/theory.md §7.4): the N to find includes it
            "noise_density": terms.effective_noise_density(preset.sample_rate_hz),
            "bias_instability": terms.bias_instability,
            "bias_random_walk": terms.bias_random_walk,
        }
        for term, value in truth.items():
            label, f = customary(axis, term)
            est = got.term(term)
            if est is None:
                reason = got.null_reasons.get(term, "not supported by the data")
                print(f"{axis:8} {term:17} {value * f:10.4g} {'null':>10}  ({reason})", file=file)
                continue
            lo, hi = est.ci95
            err = (est.value / value - 1) * 100 if value else float("nan")
            print(
                f"{axis:8} {term:17} {value * f:10.4g} {est.value * f:10.4g}  [{lo * f:10.4g},"
                f" {hi * f:10.4g}]"
                f"  {err:+6.1f}%  {label}",
                file=file,
            )


def run(args: argparse.Namespace) -> int:
    from .._random import as_generator
    from ..sim.presets import get_preset

    preset = get_preset(args.preset)
    seed = preset.seed if args.seed is None else args.seed
    duration = (
        preset.duration_s
        if args.duration is None
        else parse_duration(args.duration, option="--duration")
    )
    check_duration(duration, preset)
    # the seed is checked where every stochastic function turns it into a generator
    rng = as_generator(seed)
    staging = _Staging(Path(args.out) if args.out else _new_out_dir())
    try:
        shown = _pipeline(args, preset, seed, rng, duration, staging.path, staging.target)
        staging.publish(stale=[_EXT[f] for f in FORMATS if _EXT[f] not in shown])
    except BaseException:
        staging.discard()
        raise
    print("  " + ", ".join(shown))
    return 0


def _pipeline(args, preset, seed, rng, duration, out: Path, target: Path) -> list[str]:
    """Every step of the demo, its outputs written into ``out``; returns their names."""
    from ..export.formats import export_text
    from ..io.atomic import write_text
    from ..io.documents import write_analysis, write_coefficients, write_json
    from ..io.logs import write_log
    from ..io.noise_yaml import write_noise_model
    from ..pipeline import generate_model
    from ..report.markdown import write_report
    from ..report.plots import plot_allan
    from ..sim.generators import simulate_log
    from ..validate.check import DEFAULT_SEED, validate_model

    progress = progress_from_args(args)
    t0 = time.perf_counter()
    print(
        f"demo: simulating '{preset.name}' ({preset.description}), {duration / 3600:g} h, seed"
        f" {seed}"
    )
    log = simulate_log(
        preset.axes,
        sample_rate_hz=preset.sample_rate_hz,
        duration_s=duration,
        rng=rng,
        with_time=True,
        source=f"preset {preset.name} (seed {seed})",
    )
    write_log(log, out / "log.npz")
    result = generate_model(
        log,
        estimator=args.estimator,
        provenance={
            "command_line": "imu-model demo",
            "input": {"kind": "simulation", "preset": preset.name, "seed": seed},
        },
        progress=progress,
    )
    write_analysis(result.curves, out / "analysis.json")
    plot_allan(result.curves, out / "adev.png", title=f"imu-model demo: {preset.name}")
    write_coefficients(result.coefficients, out / "coefficients.yaml")
    write_noise_model(result.model, out / "noise.yaml")
    validation = validate_model(
        result.model, log, rng=DEFAULT_SEED, model_source="noise.yaml", progress=progress
    )
    if progress is not None:
        progress.close()
    write_json(out / "validation.json", validation.to_dict())
    written = write_report(
        out / "report", model=result.model, curves=result.curves, validation=validation
    )
    # an export whose reader needs what this model has not (Kalibr, OpenVINS and VINS need a
    # bias random walk, which a log of minutes cannot show) is left out and said why: the
    # demo shows the pipeline on the log it was given, and the model is still complete
    skipped: dict[str, str] = {}
    for fmt in FORMATS:
        try:
            text = export_text(result.model, fmt)
        except InputError as exc:
            skipped[fmt] = str(exc)
            continue
        write_text(out / _EXT[fmt], text)
    truth_table(preset, result.coefficients)
    print()
    for line in validation.summary_lines():
        print(line)
    for reason in dict.fromkeys(skipped.values()):
        names = ", ".join(_EXT[f] for f, r in skipped.items() if r == reason)
        print(f"\nnot written: {names}: {reason}")
    print(f"\nfinished in {time.perf_counter() - t0:.0f} s; outputs in {target}/:")
    names = [
        "log.npz",
        "analysis.json",
        "adev.png",
        "coefficients.yaml",
        "noise.yaml",
        "validation.json",
    ]
    return (
        names
        + [f"report/{p.name}" for p in written]
        + [_EXT[f] for f in FORMATS if f not in skipped]
    )
