"""One unit of the fleet: the task a worker runs, and what it gives back.

:func:`analyse_unit` takes the PATH of one log (never its samples: each
worker reads its own file, so nothing large passes through the scheduler)
and writes, in ``DIR/units/<unit>/``:

* ``coefficients.yaml``, ``analysis.json`` and ``noise.yaml`` of the unit
  (the identification, its Allan curves and its Kalman-filter noise model,
  as ``imu-model generate`` makes them);
* ``validation.json`` with ``against``: the unit's log against a given model;
* ``result.json`` (schema ``imu_model.fleet_unit/1``), written LAST: the
  input's SHA-256, the options that decided the results, the per-axis
  coefficients, curves, verdicts and data-quality findings, or the error.

Every file is written atomically, so an interrupted batch leaves each unit
either complete or absent.  A unit whose ``result.json`` records the same
input SHA-256 and options is not analysed again (its result is read back).
An error the input causes (a file that cannot be read, a log too short for
the analysis) is a result too, kept like any other; an unexpected one is
reported but retried by the next run.

Each log is screened as ``imu-model analyze`` and ``generate`` screen theirs
(:func:`imu_model.pipeline.screen_log`, with the same limits): a log too short
for an Allan analysis, or whose numbers float64 cannot square, is an error of
the unit, with the same message.  Axes whose data are stuck
(:mod:`imu_model.log.quality`), or stuck or clipped for as much of the log as
the screening leaves out, are left out of the analysis: their samples are not
the sensor's noise.  Their rows carry the finding as their error; the other
axes are analysed.

.. autosummary::
   UnitOptions
   UnitResult
   AxisResult
   analyse_unit
   read_unit_result
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import resource
import sys
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import __version__
from ..defaults import VALIDATE_ALPHA, VALIDATE_RUNS, VALIDATE_SEED
from ..exceptions import ConfigError, FitError, ImuModelError
from ..identify.coefficients import AxisCoefficients, NoiseCoefficients
from ..io.atomic import write_text
from ..log.quality import (
    STUCK_ALPHA,
    STUCK_MIN_RUN_S,
    Finding,
    SaturatedAxis,
    StuckAxis,
    finding_from_dict,
)

__all__ = [
    "UNIT_SCHEMA",
    "RESULT_FILE",
    "UNIT_FILES",
    "UnitOptions",
    "AxisResult",
    "UnitResult",
    "analyse_unit",
    "read_unit_result",
    "unit_dir",
    "file_sha256",
    "build_dropping",
]

UNIT_SCHEMA = "imu_model.fleet_unit/1"
#: The per-unit summary; written last, so its presence means the unit is complete.
RESULT_FILE = "result.json"
#: The other per-unit outputs, by role.
UNIT_FILES = {
    "coefficients": "coefficients.yaml",
    "analysis": "analysis.json",
    "noise_model": "noise.yaml",
    "validation": "validation.json",
}
#: Read size of the input hash.
_HASH_CHUNK = 1 << 20
#: Allan statistics every unit computes (the fit uses one; analysis.json keeps both).
_ESTIMATORS = ("overlapping", "modified")


def unit_dir(out_dir: str | Path, unit: str) -> Path:
    return Path(out_dir) / "units" / unit


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_HASH_CHUNK):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True, kw_only=True)
class UnitOptions:
    """What every unit is analysed with (small: it travels with each task).

    ``threads`` (compiled-kernel threads per task) and ``created_utc`` (the
    time recorded in the files written) do not change any number, so they
    are not part of :meth:`fingerprint`, which decides whether an earlier
    result can be reused.
    """

    log_format: Any = None
    estimator: str = "overlapping"
    gm_count: int | str = "auto"
    #: Absolute path of a noise model to validate every unit against, and its SHA-256.
    against: str | None = None
    against_sha256: str | None = None
    validation_runs: int = VALIDATE_RUNS
    validation_alpha: float = VALIDATE_ALPHA
    validation_seed: int = VALIDATE_SEED
    stuck_alpha: float = STUCK_ALPHA
    stuck_min_run_s: float = STUCK_MIN_RUN_S
    threads: int | None = 1
    created_utc: str | None = None

    def fingerprint(self) -> dict[str, Any]:
        """The options that decide a unit's results, as plain values."""
        from ..io.log_format import LogFormat

        # no format and the default one read a log the same way
        fmt = dataclasses.asdict(self.log_format if self.log_format is not None else LogFormat())
        d: dict[str, Any] = {
            "tool_version": __version__,
            "log_format": fmt,
            "estimator": self.estimator,
            "gm_count": self.gm_count,
            "stuck_alpha": self.stuck_alpha,
            "stuck_min_run_s": self.stuck_min_run_s,
            "against_sha256": self.against_sha256,
        }
        if self.against is not None:
            d["validation"] = {
                "runs": self.validation_runs,
                "alpha": self.validation_alpha,
                "seed": self.validation_seed,
            }
        return d

    def fingerprint_sha256(self) -> str:
        text = json.dumps(self.fingerprint(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()


@dataclass(frozen=True, kw_only=True)
class AxisResult:
    """One axis of one unit: its coefficients, curve and verdict, or why there are none."""

    axis: str
    #: ``"ok"`` or ``"error"``.
    status: str
    error: str | None = None
    coefficients: AxisCoefficients | None = None
    #: Whether the unit's noise.yaml has the axis (its model could be built).
    in_model: bool = False
    #: Overlapping Allan deviation of the log: tau (s) and deviation (axis unit).
    tau: tuple[float, ...] = ()
    adev: tuple[float, ...] = ()
    validation_passed: bool | None = None
    validation_p_value: float | None = None
    validation_cause: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "error": self.error,
            "coefficients": None if self.coefficients is None else self.coefficients.to_dict(),
            "in_model": self.in_model,
            "adev": {"tau": list(self.tau), "adev": list(self.adev)},
            "validation": None
            if self.validation_passed is None
            else {
                "passed": self.validation_passed,
                "p_value": self.validation_p_value,
                "cause": self.validation_cause,
            },
        }

    @classmethod
    def from_dict(cls, axis: str, d: Mapping[str, Any]) -> AxisResult:
        coef = d.get("coefficients")
        val = d.get("validation") or {}
        curve = d.get("adev") or {}
        return cls(
            axis=axis,
            status=str(d["status"]),
            error=d.get("error"),
            coefficients=None if coef is None else AxisCoefficients.from_dict(axis, coef),
            in_model=bool(d.get("in_model", False)),
            tau=tuple(float(t) for t in curve.get("tau", ())),
            adev=tuple(float(v) for v in curve.get("adev", ())),
            validation_passed=None if not val else bool(val["passed"]),
            validation_p_value=None
            if not val or val.get("p_value") is None
            else float(val["p_value"]),
            validation_cause=None if not val else val.get("cause"),
        )


@dataclass(frozen=True, kw_only=True)
class UnitResult:
    """What one unit gave: the content of its ``result.json``, and how the run went.

    ``reused``, ``elapsed_s``, ``worker_pid`` and ``peak_rss_bytes`` describe
    this run only and are written to no file (the outputs are the same
    whatever ran them).
    """

    unit: str
    file: str
    input_sha256: str | None
    options_sha256: str
    #: ``"ok"`` or ``"error"`` (the unit as a whole).
    status: str
    error: str | None = None
    #: The error type, and whether a rerun with the same input reuses it (an input's fault).
    error_type: str | None = None
    cacheable: bool = True
    samples: int | None = None
    duration_s: float | None = None
    sample_rate_hz: float | None = None
    rate_source: str | None = None
    measured_rate_hz: float | None = None
    measured_rate_source: str | None = None
    findings: tuple[Finding, ...] = ()
    axes: dict[str, AxisResult] = field(default_factory=dict)
    #: The noise model validated against (file name), and the verdict or why there is none.
    validation_model: str | None = None
    validation_passed: bool | None = None
    validation_error: str | None = None
    #: Files of the unit written (names in the unit's folder).
    outputs: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    options: dict[str, Any] = field(default_factory=dict)
    reused: bool = False
    elapsed_s: float = 0.0
    worker_pid: int | None = None
    peak_rss_bytes: int | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def findings_of(self, axis: str) -> tuple[Finding, ...]:
        return tuple(f for f in self.findings if f.axis == axis)

    def quality_excluded(self, axis: str) -> bool:
        """True when a data-quality finding keeps the axis out of the fleet model."""
        return any(isinstance(f, (StuckAxis, SaturatedAxis)) for f in self.findings_of(axis))

    def to_document(self) -> dict[str, Any]:
        return {
            "schema": UNIT_SCHEMA,
            "unit": self.unit,
            "file": self.file,
            "input_sha256": self.input_sha256,
            "options_sha256": self.options_sha256,
            "options": self.options,
            "status": self.status,
            "error": None
            if self.error is None
            else {"type": self.error_type, "message": self.error, "cacheable": self.cacheable},
            "log": None
            if self.samples is None
            else {
                "samples": self.samples,
                "duration_s": self.duration_s,
                "sample_rate_hz": self.sample_rate_hz,
                "rate_source": self.rate_source,
                "measured_rate_hz": self.measured_rate_hz,
                "measured_rate_source": self.measured_rate_source,
            },
            "findings": [f.to_dict() for f in self.findings],
            "validation": None
            if self.validation_model is None
            else {
                "model": self.validation_model,
                "passed": self.validation_passed,
                "error": self.validation_error,
            },
            "outputs": list(self.outputs),
            "warnings": list(self.warnings),
            "notes": list(self.notes),
            "axes": {a: r.to_dict() for a, r in self.axes.items()},
        }

    @classmethod
    def from_document(cls, doc: Mapping[str, Any], **runtime: Any) -> UnitResult:
        if not isinstance(doc, Mapping) or doc.get("schema") != UNIT_SCHEMA:
            raise ConfigError(f"not a fleet unit result (schema {UNIT_SCHEMA})")
        try:
            err = doc.get("error") or {}
            log = doc.get("log") or {}
            val = doc.get("validation") or {}
            return cls(
                unit=str(doc["unit"]),
                file=str(doc["file"]),
                input_sha256=doc.get("input_sha256"),
                options_sha256=str(doc["options_sha256"]),
                options=dict(doc.get("options") or {}),
                status=str(doc["status"]),
                error=err.get("message"),
                error_type=err.get("type"),
                cacheable=bool(err.get("cacheable", True)),
                samples=None if not log else int(log["samples"]),
                duration_s=None if not log else float(log["duration_s"]),
                sample_rate_hz=None if not log else float(log["sample_rate_hz"]),
                rate_source=log.get("rate_source"),
                measured_rate_hz=None if not log else float(log["measured_rate_hz"]),
                measured_rate_source=log.get("measured_rate_source"),
                findings=tuple(finding_from_dict(f) for f in doc.get("findings") or ()),
                axes={a: AxisResult.from_dict(a, r) for a, r in (doc.get("axes") or {}).items()},
                validation_model=val.get("model"),
                validation_passed=val.get("passed"),
                validation_error=val.get("error"),
                outputs=tuple(doc.get("outputs") or ()),
                warnings=tuple(doc.get("warnings") or ()),
                notes=tuple(doc.get("notes") or ()),
                **runtime,
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"malformed fleet unit result ({exc})") from None


def read_unit_result(path: str | Path) -> UnitResult:
    """A unit's ``result.json``."""
    from ..io.documents import read_json

    return UnitResult.from_document(read_json(path, what="fleet unit result"))


def _now_utc() -> str:
    from datetime import UTC, datetime

    return datetime.now(UTC).isoformat(timespec="seconds")


def _peak_rss_bytes() -> int:
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(rss if sys.platform == "darwin" else rss * 1024)  # Linux counts KiB


def _set_threads(threads: int | None) -> None:
    if threads is None:
        return
    import numba

    # thread-local in numba: the parallel kernels this task launches use this many threads
    numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))


def build_dropping(
    coefficients: NoiseCoefficients, **build_options: Any
) -> tuple[Any, dict[str, str]]:
    """``build_model`` on every axis it can take: (model or None, {left-out axis: why}).

    An axis whose model cannot be built (no usable or no white-noise term) is
    left out with the error, instead of ending the unit.
    """
    from ..model.build import build_model

    try:
        return build_model(coefficients, **build_options), {}
    except FitError:
        pass
    dropped: dict[str, str] = {}
    for axis, c in coefficients.axes.items():
        try:
            build_model(dataclasses.replace(coefficients, axes={axis: c}), **build_options)
        except FitError as exc:
            dropped[axis] = str(exc)
    keep = {a: c for a, c in coefficients.axes.items() if a not in dropped}
    if not keep:
        return None, dropped
    return build_model(dataclasses.replace(coefficients, axes=keep), **build_options), dropped


def _select_axes(log: Any, axes: list[str]) -> Any:
    from ..log.imu_log import ImuLog

    if list(axes) == list(log.axes):
        return log
    idx = [log.axes.index(a) for a in axes]
    return ImuLog(
        samples=log.samples[:, idx],
        axes=tuple(axes),
        sample_rate_hz=log.sample_rate_hz,
        time=log.time,
        temperature=log.temperature,
        segments=log.segments,
        source=log.source,
        rate_source=log.rate_source,
        notes=log.notes,
        metadata=dict(log.metadata),
    )


def _analyse(
    path: str, given: str, options: UnitOptions, base: dict[str, Any]
) -> tuple[dict[str, Any], list[tuple[str, Any]]]:
    """The result fields and the files to write ``[(name, writer)]``; raises ImuModelError."""
    from ..allan.estimators import allan_curves
    from ..identify.fit import identify
    from ..io.documents import write_analysis, write_coefficients, write_json
    from ..io.logs import read_log
    from ..io.noise_yaml import write_noise_model
    from ..log.quality import check_log
    from ..pipeline import screen_log

    raw = read_log(path, options.log_format)
    # the checks and limits of every command that analyses a log (analyze, generate): a log
    # too short for an Allan analysis or whose numbers float64 cannot square is refused, as
    # there; an axis stuck or clipped for much of the log is left out, with the reason
    log = screen_log(raw, options.log_format)
    screened_out = dict(log.metadata.get("unusable_axes", {}))
    quality = check_log(
        raw, stuck_alpha=options.stuck_alpha, stuck_min_run_s=options.stuck_min_run_s
    )
    fields: dict[str, Any] = {
        "samples": log.n_samples,
        "duration_s": log.duration_s,
        "sample_rate_hz": log.sample_rate_hz,
        "rate_source": log.rate_source,
        "measured_rate_hz": quality.measured_rate_hz,
        "measured_rate_source": quality.rate_source,
        "findings": quality.findings,
    }
    axes: dict[str, AxisResult] = {}
    for f in quality.findings:
        if isinstance(f, StuckAxis):
            axes[f.axis] = AxisResult(axis=f.axis, status="error", error=f.text())
    for axis, why in screened_out.items():
        if axis not in axes:
            axes[axis] = AxisResult(axis=axis, status="error", error=why)
    usable = [a for a in log.axes if a not in axes]
    if not usable:
        fields["axes"] = axes
        fields["status"] = "error"
        fields["error"] = "every axis of the log is stuck: " + "; ".join(
            f.text() for f in quality.findings if isinstance(f, StuckAxis)
        )
        fields["error_type"] = "InsufficientDataError"
        return fields, []
    work = _select_axes(log, usable)
    curves = allan_curves(work, estimators=_ESTIMATORS)
    # One bias model for every unit, the flicker floor (gauss_markov=0): the fleet model takes
    # each term's percentile over the units, which compares like with like only when every
    # unit's drift has the same parameters (a per-log choice, as ``generate --bias-model auto``
    # makes, would mix B, Gauss-Markov sigma/Tc and K across units).
    coefficients = identify(curves, estimator=options.estimator, gauss_markov=0)
    facts = {
        "kind": "log",
        "file": Path(given).name,
        "sha256": log.metadata.get("sha256"),
        "samples": log.n_samples,
        "duration_s": log.duration_s,
        "sample_rate_hz": log.sample_rate_hz,
        "rate_source": log.rate_source,
    }
    prov = {**base, "input": facts}
    # the provenance generate records for a log (the input's facts), with the fleet's options
    model, dropped = build_dropping(coefficients, gm_count=options.gm_count, provenance=prov)
    writes: list[tuple[str, Any]] = [
        (UNIT_FILES["coefficients"], lambda p: write_coefficients(coefficients, p)),
        (UNIT_FILES["analysis"], lambda p: write_analysis(curves, p)),
    ]
    if model is not None:
        writes.append((UNIT_FILES["noise_model"], lambda p: write_noise_model(model, p)))
    report = None
    if options.against is not None:
        from ..io.noise_yaml import read_noise_model
        from ..validate.check import validate_model

        fields["validation_model"] = Path(options.against).name
        try:
            if file_sha256(options.against) != options.against_sha256:
                raise ConfigError(
                    f"against: {Path(options.against).name} changed during the run",
                    param="against",
                )
            reference = read_noise_model(options.against)
            report = validate_model(
                reference,
                work,
                runs=options.validation_runs,
                alpha=options.validation_alpha,
                rng=options.validation_seed,
                model_source=Path(options.against).name,
            )
        except ImuModelError as exc:
            fields["validation_error"] = str(exc)
        if report is not None:
            fields["validation_passed"] = bool(report.passed)
            doc = report.to_dict()
            writes.append((UNIT_FILES["validation"], lambda p: write_json(p, doc)))
    for axis in usable:
        c = coefficients.axes.get(axis)
        curve = curves.get(axis, "overlapping")
        v = None if report is None else report.axes.get(axis)
        axes[axis] = AxisResult(
            axis=axis,
            status="ok" if axis not in dropped else "error",
            error=dropped.get(axis),
            coefficients=c,
            in_model=model is not None and axis not in dropped,
            tau=tuple(float(t) for t in curve.tau),
            adev=tuple(float(x) for x in curve.adev),
            validation_passed=None if v is None else bool(v.passed),
            validation_p_value=None if v is None else float(v.p_value),
            validation_cause=None if v is None else v.cause,
        )
    fields["axes"] = {a: axes[a] for a in raw.axes}
    fields["notes"] = tuple(log.notes) + (tuple(model.notes) if model is not None else ())
    if model is None:
        fields["status"] = "error"
        fields["error"] = "no axis gives a noise model: " + "; ".join(dropped.values())
        fields["error_type"] = "FitError"
    else:
        fields["status"] = "ok"
    return fields, writes


def _finish(folder: Path, result: UnitResult, writes: list[tuple[str, Any]]) -> UnitResult:
    """Write the unit's files, then result.json; remove outputs of an earlier run it lacks."""
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for name, writer in writes:
        writer(folder / name)  # each document writer is atomic (imu_model.io.atomic)
        names.append(name)
    for stale in UNIT_FILES.values():
        if stale not in names and (folder / stale).exists():
            (folder / stale).unlink()
    result = dataclasses.replace(result, outputs=tuple(names))
    text = json.dumps(_finite(result.to_document()), indent=1) + "\n"
    write_text(folder / RESULT_FILE, text)
    return result


def _finite(obj: Any) -> Any:
    """JSON has no NaN or inf: an undefined number is written as null."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _previous(folder: Path, sha: str, options_sha: str) -> UnitResult | None:
    """The earlier result of the unit when it holds for this input and these options."""
    path = folder / RESULT_FILE
    if not path.is_file():
        return None
    try:
        prev = read_unit_result(path)
    except ImuModelError:
        return None
    if prev.input_sha256 != sha or prev.options_sha256 != options_sha or not prev.cacheable:
        return None
    if not all((folder / name).is_file() for name in prev.outputs):
        return None
    return prev


def _remove_temporaries(folder: Path) -> None:
    """Temporary files a killed run left in the unit's folder (this task owns the folder)."""
    if folder.is_dir():
        for tmp in folder.glob(".*.tmp*"):
            with contextlib.suppress(OSError):
                tmp.unlink()


def error_result(
    unit: str,
    given: str,
    options: UnitOptions,
    exc: BaseException,
    *,
    sha: str | None = None,
    cacheable: bool = False,
) -> UnitResult:
    """The result of a unit that failed as a whole."""
    message = str(exc) if isinstance(exc, ImuModelError) else f"{type(exc).__name__}: {exc}"
    if not cacheable and not isinstance(exc, ImuModelError | OSError):
        message = f"internal error ({message})"
    return UnitResult(
        unit=unit,
        file=given,
        input_sha256=sha,
        options_sha256=options.fingerprint_sha256(),
        options=options.fingerprint(),
        status="error",
        error=" ".join(message.split()),
        error_type=type(exc).__name__,
        cacheable=cacheable,
    )


def analyse_unit(
    path: str, unit: str, given: str, out_dir: str, options: UnitOptions
) -> UnitResult:
    """Analyse one unit's log and write its results (the task every worker runs).

    Parameters
    ----------
    path : str
        Absolute path of the unit's log (each worker reads its own file).
    unit : str
        The unit's name (its folder ``out_dir/units/<unit>``).
    given : str
        The path as the user gave it (recorded).
    out_dir : str
        The fleet's output folder.
    options : UnitOptions

    Returns
    -------
    UnitResult
        Never raises for a bad unit: the error is the result.
    """
    start = time.monotonic()
    folder = unit_dir(out_dir, unit)
    _remove_temporaries(folder)
    runtime = {"worker_pid": os.getpid()}
    options_sha = options.fingerprint_sha256()
    try:
        sha = file_sha256(path)
    except OSError as exc:
        result = error_result(unit, given, options, exc)
        result = _finish(folder, result, [])
        return dataclasses.replace(
            result,
            elapsed_s=time.monotonic() - start,
            peak_rss_bytes=_peak_rss_bytes(),
            **runtime,
        )
    prev = _previous(folder, sha, options_sha)
    if prev is not None:
        return dataclasses.replace(
            prev,
            reused=True,
            elapsed_s=time.monotonic() - start,
            peak_rss_bytes=_peak_rss_bytes(),
            **runtime,
        )
    _set_threads(options.threads)
    base = {
        "tool": "imu-model",
        "tool_version": __version__,
        "created_utc": options.created_utc or _now_utc(),
        "fleet": {"unit": unit, "options": options.fingerprint()},
    }
    writes: list[tuple[str, Any]] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            fields, writes = _analyse(path, given, options, base)
            result = UnitResult(
                unit=unit,
                file=given,
                input_sha256=sha,
                options_sha256=options_sha,
                options=options.fingerprint(),
                **fields,
            )
        except ImuModelError as exc:
            result = error_result(unit, given, options, exc, sha=sha, cacheable=True)
        except Exception as exc:  # noqa: BLE001 - one unit's failure is its row, never the batch's
            result = error_result(unit, given, options, exc, sha=sha)
    texts = tuple(dict.fromkeys(" ".join(str(w.message).split()) for w in caught))
    result = dataclasses.replace(result, warnings=texts)
    result = _finish(folder, result, writes)
    return dataclasses.replace(
        result, elapsed_s=time.monotonic() - start, peak_rss_bytes=_peak_rss_bytes(), **runtime
    )
