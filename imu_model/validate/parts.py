"""Validation of a log whose gyro and accel triads were sampled apart (two rates).

Each triad's log is compared with the model's triad of the same sensor at that
triad's own rate and step (:func:`~imu_model.validate.check.validate_log`), and
the verdicts are joined into one report.  The false-alarm rate stays ``alpha``
per log: every compared axis of every triad gets the same Sidak level
``1 - (1 - alpha)^(1/K)`` over all K compared axes, as when the axes share one
log, since the axes are independent under the model either way.

.. autosummary::
   validate_model_logs
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from ..exceptions import InputError
from ..log.imu_log import ImuLog
from ..names import sensor_of
from ..stats import sidak_level
from .check import DEFAULT_ALPHA, validate_log, validate_model
from .report import ValidationReport
from .specs import specs_from_model

__all__ = ["validate_model_logs"]


def validate_model_logs(
    model, logs: Sequence[ImuLog], *, alpha: float = DEFAULT_ALPHA, rng=None, **options
) -> ValidationReport:
    """Validate ``model`` against the logs of one recording, one per time base.

    One log is :func:`~imu_model.validate.check.validate_model` itself (same
    numbers).  Several (gyro and accel sampled apart) are each validated
    against the model's axes of their sensor, at their own rate, with the
    simulations of each drawn from its own child of ``rng`` (an int seed is
    recorded in the report); ``options`` are those of ``validate_log``.

    Returns
    -------
    ValidationReport
        The axes of every part; ``sample_rate_hz``, ``n_samples`` and
        ``duration_s`` of the first part, and every part's in
        ``info["sensors"]``.
    """
    logs = list(logs)
    if not logs:
        raise InputError("logs must hold at least one log", param="logs")
    if len(logs) == 1:
        return validate_model(model, logs[0], alpha=alpha, rng=rng, **options)
    specs = specs_from_model(model)
    parts = []
    for log in logs:
        sensors = {sensor_of(a) for a in log.axes}
        if len(sensors) != 1:
            raise InputError(
                "logs: each log of a recording sampled apart must hold one sensor's axes;"
                f" got {', '.join(log.axes)}",
                param="logs",
            )
        (sensor,) = sensors
        part_specs = {a: s for a, s in specs.items() if sensor_of(a) == sensor}
        if not part_specs:
            raise InputError(
                f"the model has no {sensor} axes for the {sensor} log; it has {', '.join(specs)}"
            )
        parts.append((sensor, log, part_specs))
    n_total = sum(len([a for a in log.axes if a in sp]) for _, log, sp in parts)
    seed = int(rng) if isinstance(rng, (int, np.integer)) else None
    children = np.random.default_rng(rng).spawn(len(parts))
    reports = []
    for (_, log, sp), child in zip(parts, children, strict=True):
        k = len([a for a in log.axes if a in sp])
        # the share of the per-log false-alarm rate that keeps every axis at the same level
        share = sidak_level(alpha, k / n_total)
        reports.append(validate_log(log, sp, alpha=share, rng=child, **options))
    first = reports[0]
    notes = [f"{s}: {n}" for (s, _, _), r in zip(parts, reports, strict=True) for n in r.notes]
    sensors = {
        s: {
            "sample_rate_hz": r.sample_rate_hz,
            "n_samples": r.n_samples,
            "duration_s": r.duration_s,
        }
        for (s, _, _), r in zip(parts, reports, strict=True)
    }
    return replace(
        first,
        passed=all(r.passed for r in reports),
        axes={a: v for r in reports for a, v in r.axes.items()},
        alpha=float(alpha),
        seed=seed,
        notes=tuple(notes),
        info={**first.info, "sensors": sensors},
        simulation=None,
    )
