"""``imu-model from-datasheet``: noise.yaml from datasheet figures given with units."""

from __future__ import annotations

import argparse

from ..exceptions import InputError
from ._common import output_path
from .cmd_generate import add_model_options, base_provenance, model_options_from_args

__all__ = ["register", "run"]

DESCRIPTION = """\
Build the same noise.yaml as `generate` from datasheet figures.  Every figure
needs its unit (SI or customary: deg/h, deg/sqrt(h), deg/h/sqrt(h), ug,
ug/sqrt(Hz), m/s/sqrt(h)...); the unit's dimension is checked against the quantity.

White noise: --gyro-arw / --accel-vrw take the angle / velocity random walk
(IEEE 952 N, two-sided: ADEV at 1 s), e.g. "0.2 deg/sqrt(h)", "0.03 m/s/sqrt(h)",
"60 ug/sqrt(Hz)".  --gyro-noise-density / --accel-noise-density take a
datasheet "noise density" ND, which is often ONE-sided (rms = ND*sqrt(bandwidth)),
so it needs --density-convention: one-sided gives N = ND/sqrt(2) (a one-sided PSD
holds the power of both signs of frequency, twice the two-sided level N^2).
Datasheets are not always self-consistent; check against ADEV(1 s) when you can.

The bias instability becomes a Gauss-Markov state only with the averaging time
of the Allan minimum (--gyro-bias-tau, from the datasheet's Allan plot):
Tc = tau_min/1.893, sigma = 1.076 B (the Gauss-Markov state whose ADEV peak has
the height of the flicker floor at tau_min).

A bias drift stated as a first-order Gauss-Markov process (a sigma and a
correlation time, as tactical-grade datasheets and IMU simulators give it)
becomes one Gauss-Markov state as it is: --gyro-gm-sigma "3 deg/h"
--gyro-gm-tc "300 s" (and --accel-gm-sigma / --accel-gm-tc), besides or
instead of B.

example:
  imu-model from-datasheet --rate 200 -o noise.yaml \\
      --gyro-arw "0.2 deg/sqrt(h)" --gyro-bias-instability "5 deg/h" --gyro-bias-tau "100 s" \\
      --gyro-rrw "15 deg/h/sqrt(h)" --accel-vrw "60 ug/sqrt(Hz)" --accel-rrw "3 ug/sqrt(s)"
"""

# (option suffix, quantity, help, gyro example, accel example) per sensor
_FIGURES = (
    (
        "noise-density",
        "noise_density",
        "datasheet noise density ND (needs --density-convention), e.g.",
        "'0.01 deg/s/sqrt(Hz)'",
        "'100 ug/sqrt(Hz)'",
    ),
    ("bias-instability", "bias_instability", "bias instability B, e.g.", "'5 deg/h'", "'30 ug'"),
    (
        "bias-tau",
        "tau",
        "averaging time of the Allan-deviation minimum (needed with B), e.g.",
        "'100 s'",
        "'100 s'",
    ),
    (
        "gm-sigma",
        "bias_instability",
        "first-order Gauss-Markov bias: its stationary std sigma (with --{sensor}-gm-tc), e.g.",
        "'3 deg/h'",
        "'50 ug'",
    ),
    (
        "gm-tc",
        "tau",
        "first-order Gauss-Markov bias: its correlation time Tc (with --{sensor}-gm-sigma), e.g.",
        "'300 s'",
        "'300 s'",
    ),
    (
        "rrw",
        "bias_random_walk",
        "{what} random walk K, e.g.",
        "'15 deg/h/sqrt(h)'",
        "'3 ug/sqrt(s)'",
    ),
    (
        "rate-ramp",
        "rate_ramp",
        "{what} ramp R (kept deterministic), e.g.",
        "'10 deg/h^2'",
        "'1 ug/s'",
    ),
    (
        "resolution",
        "resolution",
        "output LSB; adds LSB^2/(12 rate) to N^2 (rate quantization is white rate noise), e.g.",
        "'0.05 deg/s'",
        "'3.33 mg'",
    ),
)


#: DatasheetFigures field of an option whose quantity name is not the field's.
_FIELDS = {"bias-tau": "bias_tau", "gm-sigma": "gm_sigma", "gm-tc": "gm_tc"}


def _field_options(figures) -> dict[str, str]:
    """{library parameter ``<sensor>_<field>``: the option the figure was given with}."""
    names: dict[str, str] = {}
    for fig in figures:
        for suffix, quantity, *_ in _FIGURES:
            names[f"{fig.sensor}_{_FIELDS.get(suffix, quantity)}"] = f"--{fig.sensor}-{suffix}"
        walk = f"--{fig.sensor}-{'arw' if fig.sensor == 'gyro' else 'vrw'}"
        if walk in fig.given:  # N given as the random walk, not as a noise density
            names[f"{fig.sensor}_noise_density"] = walk
    return names


def _figure_help(text: str, example: str, sensor: str) -> str:
    what = "rate" if sensor == "gyro" else "acceleration"
    return f"{text.format(what=what, sensor=sensor)} {example}"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "from-datasheet",
        help="build noise.yaml from datasheet figures given with units",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "-o", "--output", required=True, metavar="noise.yaml", help="where to write the noise model"
    )
    p.add_argument(
        "--rate",
        required=True,
        type=float,
        metavar="HZ",
        help="IMU sample rate (the default filter step is 1/rate)",
    )
    p.add_argument(
        "--density-convention",
        choices=("one-sided", "two-sided"),
        help="how the datasheet's noise density is defined (required with --*-noise-density)",
    )
    g = p.add_argument_group("gyroscope figures")
    g.add_argument(
        "--gyro-arw", metavar="VALUE", help="angle random walk N, e.g. '0.2 deg/sqrt(h)'"
    )
    for suffix, _, text, example, _ in _FIGURES:
        g.add_argument(
            f"--gyro-{suffix}", metavar="VALUE", help=_figure_help(text, example, "gyro")
        )
    a = p.add_argument_group("accelerometer figures")
    a.add_argument(
        "--accel-vrw",
        metavar="VALUE",
        help="velocity random walk N, e.g. '60 ug/sqrt(Hz)' or '0.03 m/s/sqrt(h)'",
    )
    for suffix, _, text, _, example in _FIGURES:
        a.add_argument(
            f"--accel-{suffix}", metavar="VALUE", help=_figure_help(text, example, "accel")
        )
    add_model_options(p)
    p.set_defaults(func=run)


def _figures(args: argparse.Namespace, sensor: str):
    from ..identify.datasheet import DatasheetFigures, density_to_two_sided, parse_quantity

    walk = "arw" if sensor == "gyro" else "vrw"
    given: dict[str, str] = {}
    values: dict[str, float] = {}
    notes: list[str] = []

    def opt(suffix: str) -> str | None:
        return getattr(args, f"{sensor}_{suffix.replace('-', '_')}")

    rw = opt(walk)
    if rw is not None:
        given[f"--{sensor}-{walk}"] = rw
        values["noise_density"] = parse_quantity(
            rw, quantity="noise_density", sensor=sensor, option=f"--{sensor}-{walk}"
        )
    for suffix, quantity, *_ in _FIGURES:
        text = opt(suffix)
        if text is None:
            continue
        option = f"--{sensor}-{suffix}"
        given[option] = text
        v = parse_quantity(text, quantity=quantity, sensor=sensor, option=option)
        if suffix == "noise-density":
            if rw is not None:
                raise InputError(
                    f"give either --{sensor}-{walk} or {option}, not both: datasheets often"
                    " disagree between them (a one-sided density is sqrt(2) x the two-sided N);"
                    " pick the one you trust and check it against ADEV(1 s)"
                )
            if args.density_convention is None:
                raise InputError(
                    f"{option} needs --density-convention one-sided|two-sided: a datasheet noise"
                    " density is often one-sided (rms = ND*sqrt(bandwidth)), which gives"
                    " N = ND/sqrt(2)"
                )
            values["noise_density"] = density_to_two_sided(v, args.density_convention)
            given["--density-convention"] = args.density_convention
            if args.density_convention == "one-sided":
                notes.append(
                    f"{sensor}: one-sided noise density {text} -> N = ND/sqrt(2)"
                    " (a one-sided PSD is twice the two-sided N^2)"
                )
        else:
            values[_FIELDS.get(suffix, quantity)] = v
    if not given:
        return None
    if ("gm_sigma" in values) != ("gm_tc" in values):
        raise InputError(
            f"--{sensor}-gm-sigma and --{sensor}-gm-tc go together: a Gauss-Markov bias is"
            " stated by its sigma (stationary std) and its correlation time"
        )
    return DatasheetFigures(sensor=sensor, given=given, notes=tuple(notes), **values)


def run(args: argparse.Namespace) -> int:
    from ..identify.datasheet import datasheet_coefficients
    from ..io.log_format import check_rate
    from ..io.noise_yaml import write_noise_model
    from ..model.build import build_model
    from .cmd_generate import print_summary

    out = output_path(args.output, what="noise model")
    # the rate cap every reader applies (export and validate refuse a noise.yaml above it)
    check_rate(args.rate, "sample_rate_hz")
    opts = model_options_from_args(args)
    figures = [f for f in (_figures(args, "gyro"), _figures(args, "accel")) if f is not None]
    if not figures:
        raise InputError(
            "no datasheet figures given; give at least --gyro-arw or --accel-vrw, each with its"
            " unit"
        )
    try:
        coefficients = datasheet_coefficients(figures, sample_rate_hz=args.rate, dt=args.dt)
    except InputError as exc:
        names = _field_options(figures)
        if exc.param not in names:
            raise
        raise InputError(exc.worded_for(names)) from None
    prov = base_provenance(args, ())
    prov["input"] = {
        "kind": "datasheet",
        "figures": coefficients.info["datasheet"],
        "sample_rate_hz": args.rate,
    }
    model = build_model(coefficients, provenance=prov, **opts)
    _check_readers_accept(model, figures)
    write_noise_model(model, out)
    print_summary(model, out, None)
    return 0


def _check_readers_accept(model, figures) -> None:
    """Refuse, before writing, a model that imu_model's own readers would refuse.

    The checks are the readers' themselves, not copies: noise.yaml's reader
    (:func:`imu_model.io.schema.check_noise_model`, then
    :func:`imu_model.io.noise_yaml.model_from_document` on the document the writer makes)
    and validate's simulation model (:func:`imu_model.validate.specs.specs_from_model`,
    which needs independent rate-error states in the discrete matrices).  Figures within
    the datasheet module's VARIANCE_RANGE can still fail the last one: a white noise with
    ``N^2 dt`` above about 1 (SI) makes the Van Loan exponential leak round-off between
    the states (real IMUs have N^2 dt near 1e-8 dt).
    """
    import numpy as np

    from ..exceptions import ImuModelError
    from ..io.noise_yaml import model_from_document, model_to_document
    from ..io.schema import check_noise_model
    from ..validate.specs import specs_from_model

    try:
        with np.errstate(all="ignore"):  # the reason is told in the error, not as a warning
            doc = model_to_document(model)
            check_noise_model(doc)
            model_from_document(doc)
            specs_from_model(model)
    except ImuModelError as exc:
        given = ", ".join(f"{o} {t!r}" for f in figures for o, t in f.given.items())
        raise InputError(
            f"the figures {given} give a noise model that imu_model itself cannot use (the"
            f" noise.yaml reader or imu-model validate refuses it): {exc}"
        ) from None
