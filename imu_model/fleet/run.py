"""The fleet stage as one call: logs in, the fleet table, model and report out.

.. autosummary::
   run_fleet
   FleetResult
   nominal_rate
"""

from __future__ import annotations

import math
import warnings
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..defaults import VALIDATE_ALPHA, VALIDATE_RUNS, VALIDATE_SEED
from ..exceptions import ConfigError, ImuModelWarning, InputError
from ..log.quality import RATE_TOLERANCE, RateOffNominal, check_rate
from ..names import check_estimator
from ..progress import ProgressCallback
from .engine import run_units
from .inputs import UnitSpec, unit_specs
from .outliers import OUTLIER_MARGIN, Outlier, find_outliers
from .percentile import (
    DEFAULT_PERCENTILE,
    PercentileEstimate,
    check_percentile,
    contributing_units,
    fleet_coefficients,
    fleet_percentiles,
)
from .report import write_fleet_report
from .table import FleetTable
from .unit import UnitOptions, UnitResult, build_dropping, file_sha256

__all__ = ["FLEET_FILES", "FleetResult", "run_fleet", "nominal_rate", "assemble"]

#: The fleet's own outputs in the output folder (the units' are under ``units/``).
FLEET_FILES = {"table": "fleet.csv", "report": "fleet.md", "model": "fleet-noise.yaml"}

#: Significant digits to which unit rates are grouped when the nominal rate is their most common.
_RATE_DIGITS = 4


@dataclass(frozen=True, kw_only=True, eq=False)
class FleetResult:
    """What :func:`run_fleet` produced.

    ``table`` is the fleet table (``fleet.csv``); ``model`` the fleet's
    NoiseModel (``fleet-noise.yaml``; None when no unit gave coefficients);
    ``outliers`` every reason a unit stands out; ``units`` every unit's
    result in input order.
    """

    table: FleetTable
    model: Any
    outliers: tuple[Outlier, ...]
    units: tuple[UnitResult, ...]
    percentiles: Mapping[str, Mapping[str, PercentileEstimate]]
    percentile: float
    nominal_rate_hz: float | None
    out_dir: Path
    notes: tuple[str, ...] = ()
    files: Mapping[str, Path] = field(default_factory=dict)

    @property
    def failed(self) -> tuple[str, ...]:
        return tuple(r.unit for r in self.units if not r.ok)

    @property
    def standing_out(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(o.unit for o in self.outliers))

    @property
    def reused(self) -> tuple[str, ...]:
        return tuple(r.unit for r in self.units if r.reused)


def nominal_rate(
    results: Sequence[UnitResult], given: float | None = None
) -> tuple[float | None, str]:
    """(the fleet's nominal sample rate, where it came from): ``given``, else the most common
    measured rate of the units (grouped to 4 significant digits; a tie goes to the lower)."""
    if given is not None:
        return float(given), "given"
    rates = [r.measured_rate_hz for r in results if r.measured_rate_hz]
    if not rates:
        return None, "no unit was read"
    groups = Counter(float(f"{x:.{_RATE_DIGITS}g}") for x in rates)
    best = min(groups, key=lambda g: (-groups[g], g))
    members = sorted(x for x in rates if float(f"{x:.{_RATE_DIGITS}g}") == best)
    source = f"the most common rate, {groups[best]} of {len(rates)} units"
    return members[(len(members) - 1) // 2], source


def _rate_findings(
    results: Sequence[UnitResult], nominal: float | None
) -> dict[str, RateOffNominal]:
    out = {}
    if nominal is None:
        return out
    for r in results:
        if r.measured_rate_hz:
            f = check_rate(
                r.measured_rate_hz,
                nominal,
                tolerance=RATE_TOLERANCE,
                source=r.measured_rate_source or "measured",
            )
            if f is not None:
                out[r.unit] = f
    return out


def _median_int(values: list[int]) -> int:
    values = sorted(values)
    return values[(len(values) - 1) // 2]


def _fleet_provenance(
    results: Sequence[UnitResult],
    base: Mapping[str, Any],
    *,
    percentile: float,
    nominal: float,
) -> dict[str, Any]:
    used = [r for r in results if r.ok and any(contributing_units([r], a) for a in r.axes)]
    samples = _median_int([r.samples for r in used if r.samples] or [0])
    units = []
    for r in results:
        entry: dict[str, Any] = {
            "unit": r.unit,
            "file": r.file,
            "sha256": r.input_sha256,
            "samples": r.samples,
            "duration_s": r.duration_s,
            "sample_rate_hz": r.sample_rate_hz,
            "noise_model": f"units/{r.unit}/noise.yaml" if "noise.yaml" in r.outputs else None,
            "in_fleet_model": [a for a in r.axes if contributing_units([r], a)],
        }
        if r.error:
            entry["error"] = r.error
        units.append(entry)
    prov = dict(base)
    prov["input"] = {
        "kind": "fleet",
        "file": FLEET_FILES["table"],
        "percentile": percentile,
        "units_total": len(results),
        "units_used": len(used),
        # a typical unit's log: the reference length validation scales the model's scatter to
        "samples": samples,
        "duration_s": samples / nominal,
        "sample_rate_hz": nominal,
        "units": units,
    }
    return prov


def assemble(
    results: Sequence[UnitResult],
    out_dir: str | Path,
    *,
    percentile: float = DEFAULT_PERCENTILE,
    margin: float = OUTLIER_MARGIN,
    nominal_rate_hz: float | None = None,
    estimator: str = "overlapping",
    gm_count: int | str = "auto",
    against: str | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> FleetResult:
    """The fleet from the units' results: table, percentiles, outliers, model, report, files.

    Called by :func:`run_fleet` once every unit is done; on its own, it
    rebuilds the fleet's files from results read back
    (:func:`~imu_model.fleet.unit.read_unit_result`).
    """
    from ..io.noise_yaml import write_noise_model
    from ..pipeline import base_provenance

    percentile = check_percentile(percentile)
    out = Path(out_dir)
    out.mkdir(exist_ok=True)
    nominal, nominal_source = nominal_rate(results, nominal_rate_hz)
    rate_off = _rate_findings(results, nominal)
    notes: list[str] = []
    if rate_off:
        others = ", ".join(f"{u} ({f.measured_hz:.6g} Hz)" for u, f in rate_off.items())
        notes.append(
            f"sample rates differ across units: nominal {nominal:g} Hz; off it by more than"
            f" {100 * RATE_TOLERANCE:g} %: {others}"
        )
    percentiles = fleet_percentiles(results, percentile)
    counts = [est.n for terms in percentiles.values() for est in terms.values()]
    if counts and all(est.rank == est.n for t in percentiles.values() for est in t.values()):
        # ceil(p n) = n: the percentile is the largest unit, which nothing lies above
        need = math.ceil(1.0 / (1.0 - percentile / 100.0) - 1e-9)
        notes.append(
            f"with {max(counts)} units the {percentile:g}th percentile of every term is its largest"
            f" value, so no term can stand out above it; that takes {need} units or more, or a"
            " lower percentile"
        )
    outliers = find_outliers(
        results, percentiles, percentile=percentile, margin=margin, rate_findings=rate_off
    )
    reasons: dict[tuple[str, str], list[str]] = {}
    for o in outliers:
        reasons.setdefault((o.unit, o.axis or ""), []).append(o.text)
    table = FleetTable.from_results(results).with_reasons(reasons)
    files: dict[str, Path] = {}
    files["table"] = table.write_csv(out / FLEET_FILES["table"])
    model = None
    if percentiles and nominal is not None:
        coefficients = fleet_coefficients(
            results,
            percentiles,
            percentile=percentile,
            sample_rate_hz=nominal,
            estimator=estimator,
        )
        prov = {**base_provenance(), **dict(provenance or {})}
        prov = _fleet_provenance(results, prov, percentile=percentile, nominal=nominal)
        model, dropped = build_dropping(coefficients, gm_count=gm_count, provenance=prov)
        for axis, why in dropped.items():
            notes.append(f"the fleet model has no {axis}: {why}")
        if model is not None:
            write_noise_model(model, out / FLEET_FILES["model"])  # atomic
            files["model"] = out / FLEET_FILES["model"]
    if model is None:
        # an earlier batch's fleet model in the folder is not this batch's
        (out / FLEET_FILES["model"]).unlink(missing_ok=True)
    files["report"] = write_fleet_report(
        out,
        results=results,
        percentiles=percentiles,
        outliers=outliers,
        percentile=percentile,
        margin=margin,
        nominal_rate_hz=nominal,
        nominal_source=nominal_source,
        model_file=FLEET_FILES["model"] if model is not None else None,
        against=None if against is None else Path(against).name,
        notes=notes,
    )
    for n in notes:
        warnings.warn(n, ImuModelWarning, stacklevel=2)
    return FleetResult(
        table=table,
        model=model,
        outliers=outliers,
        units=tuple(results),
        percentiles=percentiles,
        percentile=percentile,
        nominal_rate_hz=nominal,
        out_dir=out,
        notes=tuple(notes),
        files=files,
    )


def _check_validation_options(runs: Any, seed: Any) -> None:
    """The options of the validation against ``against``, refused before any unit runs (each
    unit would fail alike), with the validation's limit and wording."""
    import numpy as np

    from ..validate.check import check_runs

    check_runs(runs, param="validation_runs")
    try:
        # the simulations' generator is numpy's: what it refuses as a seed, the validation would
        np.random.default_rng(seed)
    except (TypeError, ValueError):
        raise InputError(
            f"validation_seed must be a non-negative integer; got {seed!r}",
            param="validation_seed",
        ) from None


def _check_against(reference: Any) -> None:
    """Refuse a model the validation cannot use before any unit runs: its per-axis inputs
    (:func:`imu_model.validate.specs.specs_from_model`) depend on the model only, so every
    unit would fail on them alike."""
    from ..exceptions import ImuModelError
    from ..validate.specs import specs_from_model

    try:
        specs_from_model(reference)
    except ImuModelError as exc:
        raise InputError(f"against: {exc}", param="against") from None


def run_fleet(
    paths: Sequence[str | Path] = (),
    out_dir: str | Path | None = None,
    *,
    list_file: str | Path | None = None,
    glob: str | None = None,
    units: Sequence[UnitSpec] | None = None,
    against: str | Path | None = None,
    percentile: float = DEFAULT_PERCENTILE,
    margin: float = OUTLIER_MARGIN,
    log_format: Any = None,
    estimator: str = "overlapping",
    gm_count: int | str = "auto",
    validation_runs: int = VALIDATE_RUNS,
    validation_alpha: float = VALIDATE_ALPHA,
    validation_seed: int = VALIDATE_SEED,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    provenance: Mapping[str, Any] | None = None,
    progress: ProgressCallback | None = None,
) -> FleetResult:
    """Characterize a fleet of units, one static log each, on a Dask cluster.

    Parameters
    ----------
    paths, list_file, glob : optional
        The units' logs: paths, a list file (one path per line, or a table with
        ``path`` and ``unit`` columns) or a glob; exactly one (see
        :func:`~imu_model.fleet.inputs.unit_specs`).  ``units`` gives the
        :class:`~imu_model.fleet.inputs.UnitSpec` list directly instead.
    out_dir : path
        Output folder (created): ``units/<unit>/`` per unit, ``fleet.csv``,
        ``fleet.md`` with ``plots/``, ``fleet-noise.yaml``.
    against : path, optional
        A noise.yaml every unit's log is validated against.
    percentile : float
        In (0, 100): the fleet model holds each term at this percentile of
        the units, and a term stands out above it (default 95).
    margin : float
        Relative margin above the percentile before a term stands out.
    log_format : LogFormat, optional
        How to read the logs (one format for the fleet).
    estimator, gm_count
        As for :func:`imu_model.pipeline.generate`, for every unit and the fleet model.
    validation_runs, validation_alpha, validation_seed
        Of the validation against ``against``.
    workers : int, optional
        Worker processes of the local cluster (default one per core).
    scheduler : str, optional
        Address of a running Dask scheduler to use instead (``tcp://host:8786``).
    client : distributed.Client, optional
        A client to use as it is (not closed).
    provenance : mapping, optional
        Merged into the provenance of every model written (e.g. ``command_line``,
        or ``created_utc`` to make two runs write identical files).
    progress : callable, optional
        ``progress(label, fraction)`` as units finish (done/total, rate, failures, ETA).

    Returns
    -------
    FleetResult
        ``.table`` is the fleet table (one row per unit and axis).

    Raises
    ------
    InputError
        Before any work: no or several input sources, an empty list, a glob
        matching nothing, missing files, a bad percentile, validation options
        the validation refuses (``validation_runs`` under 20, a negative
        ``validation_seed``), an ``against`` model that cannot be read or
        validated against, an unreachable scheduler.  A bad unit is a row
        with its error, never an exception.
    """
    percentile = check_percentile(percentile)
    if out_dir is None:
        raise InputError("out_dir: give the output folder", param="out_dir")
    if not (math.isfinite(margin) and margin >= 0):
        raise InputError(f"margin must be >= 0; got {margin!r}", param="margin")
    check_estimator(estimator)
    _check_validation_options(validation_runs, validation_seed)
    specs = tuple(units) if units is not None else unit_specs(paths, list_file=list_file, glob=glob)
    if not specs:
        raise InputError("units: the fleet has no unit", param="units")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"out_dir {str(out)!r} exists and is not a folder", param="out_dir")
    if not out.parent.is_dir():
        raise InputError(
            f"out_dir {str(out)!r}: folder {str(out.parent)!r} does not exist", param="out_dir"
        )
    against_path = against_sha = None
    if against is not None:
        from ..io.noise_yaml import read_noise_model
        from ..pipeline import input_kind

        against_path = Path(against).resolve()
        if not against_path.is_file():
            raise InputError(f"against {str(against)!r} does not exist", param="against")
        try:
            kind = input_kind(against_path)
        except ConfigError as exc:
            raise InputError(f"against: {exc}", param="against") from None
        if kind != "noise_model":
            raise InputError(
                f"against: {against_path.name} holds {kind.replace('_', ' ')} data, not a noise"
                " model (noise.yaml)",
                param="against",
            )
        try:
            reference = read_noise_model(against_path)
        except ConfigError as exc:
            raise InputError(f"against: {exc}", param="against") from None
        _check_against(reference)
        against_sha = file_sha256(against_path)
    prov = {**dict(provenance or {})}
    from ..pipeline import base_provenance

    created = prov.get("created_utc") or base_provenance()["created_utc"]
    options = UnitOptions(
        log_format=log_format,
        estimator=estimator,
        gm_count=gm_count,
        against=None if against_path is None else str(against_path),
        against_sha256=against_sha,
        validation_runs=validation_runs,
        validation_alpha=validation_alpha,
        validation_seed=validation_seed,
        created_utc=created,
    )
    # the folders are made by the tasks (and by assemble): an unreachable scheduler leaves none
    results = run_units(
        specs, out, options, workers=workers, scheduler=scheduler, client=client, progress=progress
    )
    rate = getattr(log_format, "rate_hz", None)
    return assemble(
        results,
        out,
        percentile=percentile,
        margin=margin,
        nominal_rate_hz=rate,
        estimator=estimator,
        gm_count=gm_count,
        against=None if against_path is None else str(against_path),
        provenance={**prov, "created_utc": created},
    )
