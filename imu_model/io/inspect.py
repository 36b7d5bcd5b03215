"""What a file holds before any analysis (``imu-model inspect``).

:func:`inspect_file` describes, as a JSON-ready dict:

* a ROS 1 / ROS 2 / MCAP bag: every topic with its type, message count,
  rate, duration and gaps, from the bag's index (receive times; no payload
  is read, so a bag of camera images costs its index only);
* a PX4 ULog: every logged message and instance, the same statistics of its
  ``timestamp``, and which IMU triads it carries;
* a text or ``.npz`` log: the columns read (canonical name and source
  column), the rows, the sample rate and where it came from, the duration,
  the timestamp problems (backward steps, duplicated samples, gaps; the rule
  of :func:`imu_model.log.check_timestamps`) and the value range of every
  column in SI units.

.. autosummary::
   inspect_file
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import LogFormatError
from ..log.timing import check_timestamps
from ..names import rate_unit
from .log_format import LogFormat

__all__ = ["inspect_file"]

#: Format names for people.
_FORMAT_TEXT = {
    "ros1": "ROS 1 bag",
    "ros2-sqlite3": "ROS 2 bag (sqlite3 storage)",
    "ros2-mcap": "ROS 2 bag (mcap storage)",
    "mcap": "MCAP file",
    "ulog": "PX4 ULog",
}


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(f.stat().st_size for f in path.iterdir() if f.is_file())
    return path.stat().st_size


def inspect_file(path: str | os.PathLike, fmt: LogFormat | None = None) -> dict[str, Any]:
    """Describe ``path`` (a bag, a ULog, or a text / npz log read with ``fmt``).

    Returns
    -------
    dict
        ``kind`` (``"bag"``, ``"ulog"`` or ``"log"``), ``file``, ``format``,
        ``size_bytes``; bags and ULogs: ``streams`` (one dict per topic or
        message, :meth:`~imu_model.io.bags.StreamInfo.as_dict`) and
        ``imu_default`` (what the commands read without a topic, or None);
        logs: ``columns``, ``rows``, ``samples``, ``sample_rate_hz``,
        ``rate_source``, ``duration_s``, ``timing`` and ``ranges``.

    Raises
    ------
    LogFormatError
        The file cannot be read.
    """
    from .bags import detect_format, list_streams

    p = Path(path)
    kind = detect_format(p)
    if kind is not None:
        infos = list_streams(p)
        if kind == "ulog":
            fmt_name = "ulog"
        elif kind == "ros2":
            folder = p.parent if p.name == "metadata.yaml" else p
            mcap = any(f.suffix == ".mcap" for f in folder.iterdir())
            fmt_name = "ros2-mcap" if mcap else "ros2-sqlite3"
            p = folder
        elif kind == "sqlite3":
            fmt_name = "ros2-sqlite3"
        elif kind == "mcap":
            fmt_name = "ros2-mcap" if (p.parent / "metadata.yaml").is_file() else "mcap"
        else:
            fmt_name = "ros1"
        if kind == "ulog":
            default = next(
                (i.label for i in infos if i.name == "sensor_combined" and not i.instance), None
            )
        else:
            full = [i for i in infos if i.imu and i.count]
            default = full[0].name if len(full) == 1 else None
        return {
            "kind": "ulog" if kind == "ulog" else "bag",
            "file": str(path),
            "format": fmt_name,
            "format_text": _FORMAT_TEXT[fmt_name],
            "size_bytes": _size(p),
            "imu_default": default,
            "streams": [i.as_dict() | {"label": i.label} for i in infos],
        }
    return _inspect_log(p, str(path), fmt if fmt is not None else LogFormat())


def _inspect_log(p: Path, path: str, fmt: LogFormat) -> dict[str, Any]:
    from .logs import read_log

    # Read whatever the timestamps are (the split mode keeps every problem visible in the time
    # column except the duplicates, which it drops and counts).
    split = dataclasses.replace(fmt, gaps="split")
    rate_known = True
    try:
        log = read_log(p, split)
    except LogFormatError as exc:
        if exc.param != "rate_hz":
            raise
        # no time column and no rate: still worth describing, at a stand-in rate of 1 Hz
        log = read_log(p, dataclasses.replace(split, rate_hz=1.0))
        rate_known = False
    md = log.metadata
    rows = int(md.get("rows_read", log.n_samples))
    timing: dict[str, Any] | None = None
    if log.time is not None:
        rep = check_timestamps(log.time)
        gaps = rep.gap_steps_s
        timing = {
            "median_step_s": rep.median_step_s if log.n_samples > 1 else None,
            "backward_steps": int(rep.backward.size),
            "duplicated_samples": rows - log.n_samples,
            "gaps": int(rep.gaps.size),
            "largest_gap_s": float(gaps.max()) if gaps.size else None,
            "first_time_s": float(log.time[0]) if log.n_samples else None,
            "last_time_s": float(log.time[-1]) if log.n_samples else None,
        }
    ranges: dict[str, Any] = {}
    for axis in log.axes:
        v = log.column(axis)
        ranges[axis] = _range(v, rate_unit(axis))
    if log.temperature is not None:
        ranges["temperature"] = _range(log.temperature, "degC")
    notes = [n for n in log.notes if not n.startswith("analysed as")]
    return {
        "kind": "log",
        "file": path,
        "format": md.get("format"),
        "size_bytes": _size(p),
        "sha256": md.get("sha256"),
        "columns": dict(md.get("columns") or {}),
        "units": md.get("units"),
        "rows": rows,
        "samples": log.n_samples,
        "sample_rate_hz": log.sample_rate_hz if rate_known else None,
        "rate_source": log.rate_source if rate_known else None,
        "duration_s": log.duration_s if rate_known else None,
        "timing": timing,
        "ranges": ranges,
        "notes": notes,
    }


def _range(v: np.ndarray, unit: str) -> dict[str, Any]:
    if v.size == 0:
        return {"unit": unit, "min": None, "max": None, "mean": None, "std": None}
    lo, hi = float(v.min()), float(v.max())
    # in units of the largest magnitude: the sums of values near 1e300 would overflow
    scale = max(abs(lo), abs(hi)) or 1.0
    u = v / scale
    return {
        "unit": unit,
        "min": lo,
        "max": hi,
        "mean": scale * float(u.mean()),
        "std": scale * float(u.std()),
    }
