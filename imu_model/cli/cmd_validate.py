"""``imu-model validate noise.yaml LOG``: does LOG still match the noise model?

Exit status (docs/formats.md §10): 0 every axis passes; 1 the validation ran and at
least one axis does not match the model; 2 bad input or usage (a noise.yaml
of another schema or corrupted, a log that cannot be read, a rate the model
cannot be compared at, a log too short for the model's tau range...).  A
failure to run is never reported as 1: a CI job reading 1 knows the sensor
or the config changed, not the invocation.
"""

from __future__ import annotations

import argparse
import math

from ..defaults import VALIDATE_ALPHA as DEFAULT_ALPHA
from ..defaults import VALIDATE_RUNS as DEFAULT_RUNS
from ..defaults import VALIDATE_SEED as DEFAULT_SEED
from ..defaults import VALIDATE_TAUS as DEFAULT_TAUS
from ..defaults import VALIDATE_TOLERANCE as DEFAULT_TOLERANCE
from ..exceptions import ConfigError, ImuModelError, InputError
from ._common import (
    add_log_options,
    add_progress_option,
    check_analysis_options,
    check_outputs,
    input_files,
    output_path,
    plot_path,
    print_log_notes,
    progress_from_args,
    read_log_from_args,
)

DESCRIPTION = """\
Regression check for a sensor or a config: simulate the noise model of NOISE.yaml
exactly as a Kalman filter sees it (its discrete state space, Gauss-Markov
approximation included) RUNS times at LOG's rate and length, compute the same
Allan statistic on the simulations and on LOG over the model's tau range, and
test each axis with one statistic (mean squared excess of ln AVAR over the
simulated scatter, beyond a dead zone of --tolerance) whose Monte Carlo null
distribution gives a p-value.  The false-alarm rate --alpha is per log, split
over the axes (Sidak).  Prints per axis: pass/fail, p-value, the tau bands where
LOG leaves the simulated envelope and the likely cause (white noise, bias
instability or random walk up/down).

exit status: 0 all axes pass, 1 some axis does not match the model,
2 bad input or usage (never 1)."""


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "validate",
        help="regression check: does LOG still match the model?",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "model", metavar="noise.yaml", help="noise model written by 'imu-model generate'"
    )
    p.add_argument(
        "log",
        metavar="LOG",
        nargs="+",
        help="the log to check (CSV, CSV.GZ, NPZ, a ROS bag or a PX4 ULog; see the log options);"
        " several: runs of the sensor, each judged on its own (one line each) with --alpha the"
        " false-alarm rate over all of them",
    )
    p.add_argument(
        "--json",
        metavar="report.json",
        help="write every number of the verdict and the curves as JSON",
    )
    p.add_argument(
        "--plot", metavar="FILE.png", help="plot the measured curves over the simulated envelopes"
    )
    p.add_argument(
        "--ahrs",
        action="store_true",
        help="also run the AHRS filter consistency Monte Carlo with this model (NEES, tilt error,"
        " heading"
        " drift per hour without magnetometer); needs gyro and accel in the model; reported, not"
        " part of the exit status",
    )
    p.add_argument(
        "--runs",
        type=int,
        default=DEFAULT_RUNS,
        help=f"simulated logs (>= 20; default {DEFAULT_RUNS}); more runs, finer p-values",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=DEFAULT_SEED,
        help=f"seed of the simulations (default {DEFAULT_SEED}: repeatable)",
    )
    p.add_argument(
        "--alpha",
        type=float,
        default=DEFAULT_ALPHA,
        help="false-alarm rate per log: probability that a log matching the model fails (default"
        f" {DEFAULT_ALPHA})",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=DEFAULT_TOLERANCE,
        help="relative deviation of the Allan deviation accepted as model approximation (default"
        f" {DEFAULT_TOLERANCE}; the model's own stated mismatch is used when larger)",
    )
    p.add_argument(
        "--taus",
        default=DEFAULT_TAUS,
        help=f"comparison tau grid (default {DEFAULT_TAUS}), inside the model's tau range",
    )
    p.add_argument(
        "--estimator",
        choices=["overlapping", "modified", "standard"],
        default="overlapping",
        help="Allan statistic compared (default overlapping)",
    )
    p.add_argument(
        "--ahrs-runs", type=int, default=50, help="Monte Carlo runs of the AHRS check (default 50)"
    )
    p.add_argument(
        "--ahrs-hours", type=float, default=1.0, help="length of each AHRS run in hours (default 1)"
    )
    add_log_options(p)
    add_progress_option(p)
    p.set_defaults(func=run)


def _load_model(path: str):
    from ..io.noise_yaml import load_model

    try:
        return load_model(path)
    except ImuModelError:
        raise
    except Exception as exc:  # a document that passed the schema check but is not usable
        raise ConfigError(f"cannot use the noise model {path!r}: {exc}") from None


def run(args: argparse.Namespace) -> int:
    # an unexpected failure goes to the CLI's one catch point (exit 3, never 1: a crash must
    # not read as "the log does not match the model")
    if args.seed is not None and args.seed < 0:
        raise InputError(f"seed must be a non-negative integer; got {args.seed}", param="seed")
    return _run(args)


def _run(args: argparse.Namespace) -> int:
    from ..report.validation_plot import plot_validation
    from ..validate.check import with_ahrs, with_unusable_axes
    from ..validate.parts import validate_model_logs

    json_path = output_path(args.json, what="JSON report") if args.json is not None else None
    plot_file = plot_path(args.plot) if args.plot is not None else None
    plots = {"--plot": plot_file}
    if plot_file is not None and len(args.log) > 1:  # one figure per run
        plots = {f"--plot of run {i + 1}": _run_plot(plot_file, i) for i in range(len(args.log))}
    check_outputs(
        {"--json": json_path, **plots},
        {
            "the noise model": args.model,
            **input_files(args.log, "the log"),
            "the --log-format file": args.log_format,
        },
    )
    check_analysis_options(args.taus)
    if args.ahrs_runs < 2 or not (math.isfinite(args.ahrs_hours) and args.ahrs_hours > 0):
        raise InputError(
            f"--ahrs-runs must be >= 2 and --ahrs-hours positive; got {args.ahrs_runs},"
            f" {args.ahrs_hours}"
        )
    progress = progress_from_args(args)
    model = _load_model(args.model)
    ahrs_noise = None
    if args.ahrs:
        from ..ahrs.filter import AhrsNoise

        ahrs_noise = AhrsNoise.from_model(
            model
        )  # before the long work: a gyro-only model is a usage error
    if len(args.log) > 1:
        return _run_many(args, model, ahrs_noise, json_path, plots, progress)
    source = read_log_from_args(args, args.log[0], progress=progress)
    if source.stream is not None:  # say which topic (or ULog message) was read, and how
        print_log_notes(source)
    report = validate_model_logs(model, source.logs, **_check_options(args), progress=progress)
    unusable = _unusable_axes(source)
    report = with_unusable_axes(
        report, {a: why for a, why in unusable.items() if a in {x.axis for x in model.axes}}
    )
    if ahrs_noise is not None:
        report = with_ahrs(report, _ahrs_check(args, model, ahrs_noise, progress))
    if progress is not None:
        progress.close()
    # the files first: a reader that closes stdout (| head) ends the printing only
    if json_path is not None:
        from ..io.documents import write_json

        write_json(json_path, report.to_dict())
    if plot_file is not None:
        plot_validation(report, plot_file)
    for line in report.summary_lines():
        print(line)
    return 0 if report.passed else 1


def _unusable_axes(source) -> dict[str, str]:
    """The axes the screening left out of each log of ``source`` (stuck, clipped), and why."""
    return {k: v for log in source.logs for k, v in log.metadata.get("unusable_axes", {}).items()}


def _check_options(args: argparse.Namespace) -> dict:
    """The options of the statistical check, named as the library names them."""
    return {
        "runs": args.runs,
        "alpha": args.alpha,
        "tolerance": args.tolerance,
        "estimator": args.estimator,
        "taus": args.taus,
        "rng": args.seed,
        "model_source": args.model,
    }


def _ahrs_check(args: argparse.Namespace, model, ahrs_noise, progress):
    """The AHRS consistency Monte Carlo (it depends on the model only)."""
    from ..ahrs.consistency import consistency_monte_carlo

    return consistency_monte_carlo(
        ahrs_noise,
        duration_s=args.ahrs_hours * 3600.0,
        # the attitude filter propagates with the gyro: its step is the gyro's
        sample_rate_hz=1.0 / model.dt_of("gyro"),
        runs=args.ahrs_runs,
        rng=args.seed,
        progress=progress,
    )


def _run_plot(plot_file, i: int):
    """FILE-run2.png: the figure of run ``i`` (0-based) when several runs are validated."""
    return plot_file.with_name(f"{plot_file.stem}-run{i + 1}{plot_file.suffix}")


def _run_many(args, model, ahrs_noise, json_path, plots, progress) -> int:
    """Several runs: each read and judged on its own, one line each; exit 1 if any fails."""
    from ..report.validation_plot import plot_validation
    from ..validate.runs import validate_runs

    sources = []
    for i, path in enumerate(args.log):
        src = read_log_from_args(args, path, progress=progress)
        if src.stream is not None:
            print_log_notes(src, prefix=f"run {i + 1}: ")
        sources.append(src)
    result = validate_runs(
        model,
        [src.logs for src in sources],
        **_check_options(args),
        unusable=[_unusable_axes(src) for src in sources],
        progress=progress,
    )
    ahrs = None
    if ahrs_noise is not None:  # the filter check depends on the model only: once
        ahrs = _ahrs_check(args, model, ahrs_noise, progress)
    if progress is not None:
        progress.close()
    if json_path is not None:
        from ..io.documents import write_json

        doc = result.to_dict()
        if ahrs is not None:
            doc["ahrs"] = ahrs.to_dict()
        write_json(json_path, doc)
    if plots.get("--plot", True) is not None:
        for i, rep in enumerate(result.reports):
            plot_validation(rep, plots[f"--plot of run {i + 1}"])
    for line in result.summary_lines():
        print(line)
    if ahrs is not None:
        for line in ahrs.summary_lines():
            print(line)
    return 0 if result.passed else 1
