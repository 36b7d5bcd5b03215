"""Result types of the Allan stage: `AllanCurve` and `AllanCurves`.

One :class:`AllanCurve` is one statistic (``overlapping``, ``modified`` or
``standard`` Allan variance) of one axis at a set of averaging times
``tau = m * tau0``.  :class:`AllanCurves` collects them for a log, with the
facts an output must record (sample rate, samples, confidence level,
segments).  ``to_dict``/``from_dict`` give the ``analysis.json`` layout
(``imu_model.analysis/1``, docs/formats.md §3); the file I/O is in
:mod:`imu_model.io.documents`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._arrays import FloatArray, readonly
from ..exceptions import ConfigError, InputError
from ..names import AXES, ESTIMATORS, SENSORS, rate_unit, sensor_of
from .blocks import BlockMeans

__all__ = ["AllanCurve", "AllanCurves", "ANALYSIS_SCHEMA", "TimeBase"]

ANALYSIS_SCHEMA = "imu_model.analysis/1"


_ARRAYS = ("m", "tau", "avar", "ci_low", "ci_high", "edf", "n_terms", "alpha")


@dataclass(frozen=True, kw_only=True, eq=False)
class AllanCurve:
    """One Allan statistic of one axis.

    Attributes
    ----------
    axis : str
        Canonical axis name.
    estimator : {"overlapping", "modified", "standard"}
        Which Allan variance (docs/theory.md §2.1-2.2; standard = non-overlapping).
    tau0 : float
        Sample period, s.
    m : ndarray of int, shape (n_tau,)
        Averaging factors; ``tau = m * tau0``.
    tau : ndarray, shape (n_tau,)
        Averaging times, s.
    avar : ndarray, shape (n_tau,)
        The variance, (axis unit)^2.  ``adev`` is its square root.
    ci_low, ci_high : ndarray, shape (n_tau,)
        Bounds of the deviation at confidence ``ci`` (chi-square, docs/theory.md §4.1).
    edf : ndarray, shape (n_tau,)
        Equivalent degrees of freedom behind each value.
    n_terms : ndarray of int, shape (n_tau,)
        Number of summed terms (pooled over segments).
    alpha : ndarray of int, shape (n_tau,)
        Power-law noise exponent identified at each tau (S_y ~ f^alpha).
    ci : float
        Confidence level of the bounds (erf(1/sqrt 2) = 0.6827, "68.3 %", by default).
    unit : str
        Unit of the deviation (the axis rate unit, SI).
    """

    axis: str
    estimator: str
    tau0: float
    m: NDArray[np.int64]
    tau: FloatArray
    avar: FloatArray
    ci_low: FloatArray
    ci_high: FloatArray
    edf: FloatArray
    n_terms: NDArray[np.int64]
    alpha: NDArray[np.int64]
    ci: float = 0.6826894921370859
    unit: str = ""

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise InputError(f"unknown axis {self.axis!r}")
        if self.estimator not in ESTIMATORS:
            raise InputError(f"estimator must be one of {ESTIMATORS}; got {self.estimator!r}")
        ints = {"m", "n_terms", "alpha"}
        n = None
        for name in _ARRAYS:
            a = readonly(
                np.array(getattr(self, name), dtype=np.int64 if name in ints else np.float64)
            )
            if a.ndim != 1:
                raise InputError(f"{name} must be one-dimensional; got shape {a.shape}")
            if n is None:
                n = a.shape[0]
            elif a.shape[0] != n:
                raise InputError(f"{name} has {a.shape[0]} values but m has {n}")
            object.__setattr__(self, name, a)
        if not self.unit:
            object.__setattr__(self, "unit", rate_unit(self.axis))

    @property
    def adev(self) -> FloatArray:
        """The deviation, sqrt(avar), in the axis unit."""
        return np.sqrt(self.avar)

    def __len__(self) -> int:
        return int(self.m.shape[0])

    def select(self, mask) -> AllanCurve:
        """A curve keeping only the taus where ``mask`` is true."""
        mask = np.asarray(mask)
        kw = {name: getattr(self, name)[mask] for name in _ARRAYS}
        return AllanCurve(
            axis=self.axis,
            estimator=self.estimator,
            tau0=self.tau0,
            ci=self.ci,
            unit=self.unit,
            **kw,
        )

    def to_dict(self) -> dict[str, Any]:
        """The per-estimator block of ``analysis.json`` (docs/formats.md §3), with m and alpha."""
        return {
            "tau_s": self.tau.tolist(),
            "adev": self.adev.tolist(),
            "ci_low": self.ci_low.tolist(),
            "ci_high": self.ci_high.tolist(),
            "edf": self.edf.tolist(),
            "n_terms": self.n_terms.tolist(),
            "m": self.m.tolist(),
            "alpha": self.alpha.tolist(),
        }

    @staticmethod
    def value_problem(tau, adev, ci_low=None, ci_high=None) -> str | None:
        """What is wrong with curve values read from a file (None: nothing): tau positive and
        increasing, deviations finite and > 0, bounds (where given) around the deviation."""
        tau, adev = np.asarray(tau, dtype=np.float64), np.asarray(adev, dtype=np.float64)
        if tau.shape != adev.shape or tau.ndim != 1 or tau.size == 0:
            return (
                "tau_s and adev must be equal-length non-empty lists;"
                f" got {tau.shape} and {adev.shape}"
            )
        bad = np.flatnonzero(~(np.isfinite(tau) & (tau > 0)))
        if bad.size:
            return f"tau_s[{bad[0]}] = {float(tau[bad[0]])!r} is not a positive number of seconds"
        bad = np.flatnonzero(np.diff(tau) <= 0)
        if bad.size:
            i = int(bad[0])
            return (
                f"tau_s must increase; tau_s[{i + 1}] = {float(tau[i + 1])!r}"
                f" follows {float(tau[i])!r}"
            )
        bad = np.flatnonzero(~(np.isfinite(adev) & (adev > 0)))
        if bad.size:
            i = int(bad[0])
            return (
                f"adev[{i}] = {float(adev[i])!r} at tau = {float(tau[i]):g} s;"
                " a deviation must be a positive number"
            )
        for name, b, wrong in (
            ("ci_low", ci_low, lambda v: v > adev),
            ("ci_high", ci_high, lambda v: v < adev),
        ):
            if b is None:
                continue
            v = np.asarray(b, dtype=np.float64)
            if v.shape != adev.shape:
                return f"{name} has {v.size} values for {adev.size} taus"
            given = ~np.isnan(v)
            bad = np.flatnonzero(
                given & (~np.isfinite(v) | wrong(v))
            )  # symmetric error bars of other tools may dip below 0
            if bad.size:
                i = int(bad[0])
                return (
                    f"{name}[{i}] = {float(v[i])!r} at tau = {float(tau[i]):g} s does not bound"
                    f" adev = {float(adev[i])!r}"
                )
        return None

    @classmethod
    def from_dict(
        cls, d: Mapping[str, Any], *, axis: str, estimator: str, tau0: float, ci: float
    ) -> AllanCurve:
        """Inverse of :meth:`to_dict`; ``m`` and ``alpha`` are recomputed/zeroed when absent."""
        try:
            tau = np.asarray(d["tau_s"], dtype=np.float64)
            adev = np.asarray(d["adev"], dtype=np.float64)
            n = tau.shape[0]
            problem = cls.value_problem(tau, adev, d.get("ci_low"), d.get("ci_high"))
            if problem:
                raise ConfigError(f"{axis}/{estimator}: {problem}")
            m = np.asarray(d.get("m", np.rint(tau / tau0)), dtype=np.int64)
            return cls(
                axis=axis,
                estimator=estimator,
                tau0=tau0,
                m=m,
                tau=tau,
                avar=adev**2,
                ci_low=np.asarray(d.get("ci_low", [np.nan] * n), dtype=np.float64),
                ci_high=np.asarray(d.get("ci_high", [np.nan] * n), dtype=np.float64),
                edf=np.asarray(d.get("edf", [np.nan] * n), dtype=np.float64),
                n_terms=np.asarray(d.get("n_terms", [0] * n), dtype=np.int64),
                alpha=np.asarray(d.get("alpha", [0] * n), dtype=np.int64),
                ci=ci,
                unit=str(d.get("unit", "")) or rate_unit(axis),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{axis}/{estimator}: malformed curve ({exc})") from None


@dataclass(frozen=True, kw_only=True)
class TimeBase:
    """The sampling of one sensor's triad when the triads of a log have their own
    (separate gyro and accel topics at two rates): rate, samples, pooled segments."""

    sample_rate_hz: float
    n_samples: int
    segments: tuple[tuple[int, int], ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "sample_rate_hz": self.sample_rate_hz,
            "n_samples": self.n_samples,
            "segments": [list(s) for s in self.segments],
        }


@dataclass(frozen=True, kw_only=True, eq=False)
class AllanCurves:
    """All Allan curves of one log.

    Attributes
    ----------
    sample_rate_hz : float
        The sample rate; with ``time_bases``, that of the first sensor's triad.
    n_samples : int
        Samples per axis that entered the statistics (likewise).
    curves : dict
        ``{axis: {estimator: AllanCurve}}`` in log axis order.
    ci : float
        Confidence level of every interval.
    segments : tuple of (start, stop)
        Contiguous row ranges that were pooled (one range when there were no gaps).
    info : dict
        Provenance and findings (source, rate source, notes, tool version...).
    time_bases : dict
        ``{sensor: TimeBase}`` when the gyro and accel triads were sampled apart
        (:meth:`combine`); empty when every axis has ``sample_rate_hz``.  Each
        curve's ``tau0`` is that of its own triad.
    blocks : dict
        ``{axis: BlockMeans}``, the means of the rate over up to ``MAX_BLOCKS`` blocks
        (:mod:`imu_model.allan.blocks`), for the likelihood of the bias model; empty for
        curves read from a table or from an analysis file written without them.
    """

    sample_rate_hz: float
    n_samples: int
    curves: dict[str, dict[str, AllanCurve]]
    ci: float = 0.6826894921370859
    segments: tuple[tuple[int, int], ...] = ()
    info: dict[str, Any] = field(default_factory=dict)
    time_bases: dict[str, TimeBase] = field(default_factory=dict)
    blocks: dict[str, BlockMeans] = field(default_factory=dict)

    @property
    def tau0(self) -> float:
        return 1.0 / self.sample_rate_hz

    def rate_of(self, axis: str) -> float:
        """Sample rate of the triad of ``axis`` (a canonical axis name), Hz."""
        tb = self.time_bases.get(sensor_of(axis))
        return self.sample_rate_hz if tb is None else tb.sample_rate_hz

    @property
    def sensor_rates_hz(self) -> dict[str, float]:
        """``{sensor: rate}`` of :attr:`time_bases` (empty for one time base)."""
        return {s: tb.sample_rate_hz for s, tb in self.time_bases.items()}

    @classmethod
    def combine(cls, parts: Sequence[AllanCurves]) -> AllanCurves:
        """The curves of the triads of one log sampled apart, as one set (gyro first).

        Each part holds the axes of one sensor at its own time base; the result
        records each in :attr:`time_bases` and takes ``sample_rate_hz``,
        ``n_samples`` and ``segments`` from the first.  One part is returned as it is.
        """
        parts = list(parts)
        if len(parts) == 1:
            return parts[0]
        if not parts:
            raise InputError("parts must hold at least one AllanCurves", param="parts")
        bases: dict[str, TimeBase] = {}
        curves: dict[str, dict[str, AllanCurve]] = {}
        blocks: dict[str, BlockMeans] = {}
        for part in parts:
            blocks.update(part.blocks)
            sensors = {sensor_of(a) for a in part.curves}
            if len(sensors) != 1 or part.time_bases:
                raise InputError(
                    "parts must each hold the axes of one sensor at one time base; got"
                    f" {sorted(part.curves)}",
                    param="parts",
                )
            (sensor,) = sensors
            if sensor in bases:
                raise InputError(f"parts: two parts hold {sensor} axes", param="parts")
            if part.ci != parts[0].ci:
                raise InputError("parts must share one confidence level ci", param="parts")
            bases[sensor] = TimeBase(
                sample_rate_hz=part.sample_rate_hz,
                n_samples=part.n_samples,
                segments=tuple(part.segments),
            )
            curves.update(part.curves)
        order = sorted(parts, key=lambda c: SENSORS.index(sensor_of(next(iter(c.curves)))))
        first = order[0]
        info = dict(first.info)
        notes: list[str] = []
        for part in order:
            notes += [n for n in part.info.get("notes", ()) if n not in notes]
        info["notes"] = notes
        for key in ("rate_source", "tau0_s"):
            if key in info:
                info[key] = {sensor_of(next(iter(c.curves))): c.info.get(key) for c in order}
        return cls(
            sample_rate_hz=first.sample_rate_hz,
            n_samples=first.n_samples,
            curves={a: curves[a] for a in AXES if a in curves},
            ci=first.ci,
            segments=first.segments,
            info=info,
            time_bases={s: bases[s] for s in SENSORS if s in bases},
            blocks={a: blocks[a] for a in AXES if a in blocks},
        )

    @property
    def axes(self) -> tuple[str, ...]:
        return tuple(self.curves)

    def get(self, axis: str, estimator: str) -> AllanCurve:
        """The curve of ``axis`` and ``estimator``, or a precise error."""
        try:
            return self.curves[axis][estimator]
        except KeyError:
            have = {a: sorted(c) for a, c in self.curves.items()}
            raise InputError(f"no {estimator!r} curve for {axis!r}; available: {have}") from None

    def __iter__(self) -> Iterator[AllanCurve]:
        for per_axis in self.curves.values():
            yield from per_axis.values()

    def to_dict(self) -> dict[str, Any]:
        """The ``analysis.json`` document (docs/formats.md §3), extra keys included."""
        axes: dict[str, Any] = {}
        for axis, per in self.curves.items():
            block: dict[str, Any] = {"unit": rate_unit(axis)}
            for est, curve in per.items():
                block[est] = curve.to_dict()
            if axis in self.blocks:
                block["block_means"] = self.blocks[axis].to_dict()
            axes[axis] = block
        doc = {
            "schema": ANALYSIS_SCHEMA,
            "sample_rate_hz": self.sample_rate_hz,
            "n_samples": self.n_samples,
            "ci": self.ci,
            "segments": [list(s) for s in self.segments],
        }
        if self.time_bases:
            # each triad at its own rate: the top-level figures are the first sensor's
            doc["sensors"] = {s: tb.to_dict() for s, tb in self.time_bases.items()}
        return {
            **doc,
            **{k: v for k, v in self.info.items() if k not in ("schema", "axes", "sensors")},
            "axes": axes,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> AllanCurves:
        """Read an ``analysis.json`` document; ConfigError on another schema or bad content."""
        if not isinstance(d, Mapping) or d.get("schema") != ANALYSIS_SCHEMA:
            got = d.get("schema") if isinstance(d, Mapping) else type(d).__name__
            raise ConfigError(
                f"not an analysis file: schema is {got!r}, expected {ANALYSIS_SCHEMA!r}"
            )
        try:
            rate = float(d["sample_rate_hz"])
            n_samples = int(d["n_samples"])
            ci = float(d.get("ci", 0.6826894921370859))
            axes_in = d["axes"]
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"analysis file lacks a valid {exc} field") from None
        bases = _time_bases(d.get("sensors"))
        curves: dict[str, dict[str, AllanCurve]] = {}
        blocks: dict[str, BlockMeans] = {}
        for axis, block in axes_in.items():
            if axis not in AXES:
                raise ConfigError(f"analysis file has unknown axis {axis!r}")
            tb = bases.get(sensor_of(axis))
            tau0 = 1.0 / (rate if tb is None else tb.sample_rate_hz)
            curves[axis] = {
                est: AllanCurve.from_dict(block[est], axis=axis, estimator=est, tau0=tau0, ci=ci)
                for est in ESTIMATORS
                if est in block
            }
            if isinstance(block.get("block_means"), Mapping):
                blocks[axis] = BlockMeans.from_dict(axis, tau0, block["block_means"])
        info = {
            k: v
            for k, v in d.items()
            if k
            not in ("schema", "sample_rate_hz", "n_samples", "ci", "segments", "axes", "sensors")
        }
        segs = tuple(tuple(s) for s in d.get("segments", ()))
        return cls(
            sample_rate_hz=rate,
            n_samples=n_samples,
            curves=curves,
            ci=ci,
            segments=segs,
            info=info,
            time_bases=bases,
            blocks=blocks,
        )


def _time_bases(block: Any) -> dict[str, TimeBase]:
    """The ``sensors`` block of an analysis file (absent in files of one time base)."""
    if block is None:
        return {}
    try:
        out = {
            str(s): TimeBase(
                sample_rate_hz=float(v["sample_rate_hz"]),
                n_samples=int(v["n_samples"]),
                segments=tuple(tuple(int(x) for x in seg) for seg in v.get("segments", ())),
            )
            for s, v in dict(block).items()
        }
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(f"analysis file: its sensors block lacks a valid {exc} field") from None
    unknown = sorted(set(out) - set(SENSORS))
    if unknown:
        raise ConfigError(f"analysis file: unknown sensors {unknown} in its sensors block")
    bad = [s for s, tb in out.items() if not (tb.sample_rate_hz > 0 and tb.n_samples > 0)]
    if bad:
        raise ConfigError(f"analysis file: sensors.{bad[0]} needs a positive rate and samples")
    return out
