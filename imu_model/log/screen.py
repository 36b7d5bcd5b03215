"""The data checks of a log read for analysis, in one pass (:func:`screen`).

Units no sensor at rest produces (:mod:`imu_model.log.sanity`), numbers float64
cannot square, a start unlike the rest (:mod:`imu_model.log.drift`), stuck and
saturated axes (:mod:`imu_model.log.quality`), every one from one scan of the samples
(:mod:`imu_model.log.scan`): in memory a few vectorised passes, out of core the whole
log in chunks.  :func:`imu_model.pipeline.screen_log` is the entry of the commands.

.. autosummary::
   screen
   UNUSABLE_FRACTION
"""

from __future__ import annotations

from ..exceptions import InputError
from .imu_log import ImuLog

__all__ = ["screen", "UNUSABLE_FRACTION"]


def screen(log: ImuLog, log_format=None) -> ImuLog:
    """The checks of :func:`imu_model.pipeline.screen_log`: findings as warnings on the log,
    unusable axes left out; a log held out of core is read in chunks."""
    if log.metadata.get("out_of_core"):
        return _screen_out_of_core(log, log_format)
    return _screen(log, log_format)


def _scan(log: ImuLog, *, out_of_core: bool = False) -> dict:
    """The one pass of every data check over the log (:func:`imu_model.log.scan.scan_log`),
    :data:`imu_model.log.scan.SCAN_CHUNK` rows at a time; out of core each chunk's pages are
    given back once read."""
    import math

    from .._scratch import release
    from .drift import drift_block, motion_block
    from .quality import SATURATION_MIN_COUNT, SATURATION_NEIGHBOURS, STUCK_MIN_RUN_S
    from .scan import scan_log

    stats = scan_log(
        log.samples,
        run_floor=max(2, math.ceil(STUCK_MIN_RUN_S * log.sample_rate_hz)),
        mean_block=drift_block(log),
        std_block=motion_block(log.sample_rate_hz),
        saturation_min_count=SATURATION_MIN_COUNT,
        neighbours=SATURATION_NEIGHBOURS,
        release=release if out_of_core else None,
    )
    return dict(zip(log.axes, stats, strict=True))


def _screen_out_of_core(log: ImuLog, log_format) -> ImuLog:
    """:func:`screen_log` of a log larger than memory: the same checks over the whole log,
    read chunk by chunk (:data:`imu_model.log.scan.SCAN_CHUNK` samples at a time); an axis
    left out is sliced off the memory map, not copied."""
    import dataclasses

    stats = _scan(log, out_of_core=True)
    out = log.with_findings(warnings=_findings(log, log_format, stats))
    drop, kept = _unusable_axes(out, stats)
    out = out.with_findings(warnings=tuple(kept))
    if drop:
        text = _dropped_text(out, drop)
        keep = [a for a in log.axes if a not in drop]
        cols = [log.axes.index(a) for a in keep]
        step = cols[1] - cols[0] if len(cols) > 1 else 1
        if cols == list(range(cols[0], cols[-1] + 1, step)):
            samples = log.samples[:, cols[0] : cols[-1] + 1 : step]
        else:
            samples = log.samples[:, cols]
        out = dataclasses.replace(
            out.with_findings(warnings=(text,)),
            samples=samples,
            axes=tuple(keep),
            metadata={**out.metadata, "unusable_axes": drop},
        )
    return out


def _findings(log: ImuLog, log_format, stats: dict) -> tuple[str, ...]:
    import warnings

    from ..exceptions import DataQualityWarning
    from .drift import start_drift
    from .sanity import check_representable, unit_suspicions

    check_representable(log, stats)
    gyro_unit = getattr(log_format, "gyro_unit", "rad/s")
    accel_unit = getattr(log_format, "accel_unit", "m/s^2")
    found = unit_suspicions(log, gyro_unit=gyro_unit, accel_unit=accel_unit, stats=stats)
    if not found:  # with wrong units the start's drift is the least of the problems
        drift = start_drift(log, stats)
        if drift is not None:
            found.append(drift.text(already_skipped_s=getattr(log_format, "skip_s", 0.0)))
    for text in found:
        warnings.warn(text, DataQualityWarning, stacklevel=3)
    return tuple(found)


def _screen(log: ImuLog, log_format) -> ImuLog:
    stats = _scan(log)
    return _leave_out_unusable_axes(
        log.with_findings(warnings=_findings(log, log_format, stats)), stats
    )


#: Share of an axis's samples stuck or clipped above which the axis is left out: below it, the
#: samples without noise lower an Allan variance by about that share, inside its scatter.
UNUSABLE_FRACTION = 0.01


def _unusable_axes(log: ImuLog, stats: dict) -> tuple[dict[str, str], list[str]]:
    """(axes to leave out and why, the findings on the axes kept), issuing the latter."""
    import warnings

    from ..exceptions import DataQualityWarning
    from .quality import saturation_of_scan, stuck_of_scan

    drop: dict[str, str] = {}
    kept: list[str] = []
    for axis in log.axes:
        st = stats[axis]
        found = [stuck_of_scan(st, axis=axis, sample_rate_hz=log.sample_rate_hz)]
        found += list(saturation_of_scan(st, axis=axis))
        found = [f for f in found if f is not None]
        if not found:
            continue
        text = "; ".join(f.text() for f in found)
        if max(f.fraction for f in found) >= UNUSABLE_FRACTION:
            drop[axis] = text
        else:
            kept.append(f"{text}: under {100 * UNUSABLE_FRACTION:g} % of the log, the axis is kept")
    for text in kept:
        warnings.warn(text, DataQualityWarning, stacklevel=4)
    return drop, kept


def _dropped_text(log: ImuLog, drop: dict[str, str]) -> str:
    """The warning for the axes left out (issued); every axis unusable is bad input."""
    import warnings

    from ..exceptions import DataQualityWarning

    if len(drop) == len(log.axes):
        raise InputError(
            "no usable axis in the log: " + "; ".join(drop.values()) + " (a dead or clipped"
            " sensor, or a log of the wrong columns)"
        )
    text = (
        "; ".join(drop.values())
        + f": {', '.join(drop)} left out (its data are no sensor noise); the other axes are"
        " analysed"
    )
    warnings.warn(text, DataQualityWarning, stacklevel=4)
    return text


def _leave_out_unusable_axes(log: ImuLog, stats: dict) -> ImuLog:
    """Stuck and saturated axes (:mod:`imu_model.log.quality`): named, and left out when they
    cover :data:`UNUSABLE_FRACTION` of the log (``log.metadata["unusable_axes"]`` says why)."""
    import dataclasses

    drop, kept = _unusable_axes(log, stats)
    log = log.with_findings(warnings=tuple(kept))
    if not drop:
        return log
    text = _dropped_text(log, drop)
    out = log.without_axes(list(drop), warning=text)
    return dataclasses.replace(out, metadata={**out.metadata, "unusable_axes": drop})
