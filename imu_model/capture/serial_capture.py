"""Record a live IMU from a serial port into a canonical log that is valid at every moment.

The port can be a device (``/dev/ttyUSB0``, ``COM3``) or any pyserial URL
(``loop://``, ``socket://host:port``, ``rfc2217://host:port``); it is opened and
read by :mod:`imu_model.capture.ports`, the only module that imports pyserial.

Design
------
* A **reader thread** does nothing but read the port and hand
  ``(arrival time, bytes)`` to a queue, so the operating-system buffer is
  drained even while the main thread parses, writes or fsyncs.  When the
  port fails it reports the loss and, for ``reconnect_s`` seconds, tries
  to reopen the same port (a re-plugged USB adapter, a restarted emulator).
* The **main thread** parses (:mod:`imu_model.capture.protocols`), assigns
  sample times, and every ``flush_interval_s`` (0.5 s) appends the complete
  lines it has to the log with one ``write`` and ``fsync``: the file holds a
  header and whole lines only, at every flush and after any ending.
* SIGINT (Ctrl-C) and SIGTERM only set a flag; the loop then drains what
  was read, writes it, closes the log and writes the sidecar.

Columns
-------
``time, host_time, [counter,] <axes...>, [temperature]`` in SI.
``host_time`` is the host's arrival time (s since the capture started) of
the read that completed the sample.  ``time`` is the device's time when the
protocol carries one (``source: device``); otherwise a sample clock fitted
to the arrivals (``source: counter`` when a sample counter fixes the slot of
every sample, ``host`` when each line or frame, good or rejected, is counted
as one slot): ``t = t_anchor + (slot - slot_anchor) * period`` with the
period measured from the arrivals.  Ports deliver samples in bursts (USB
adapters every 1-16 ms), so raw arrival times would repeat and jump; the
fitted clock keeps the intervals uniform, leaves a hole where a sample was
rejected, and restarts at the arrivals after a port loss or a silence.

Sidecar
-------
``LOG.meta.json`` (schema ``imu_model.capture/1``): port settings, protocol,
start and end time, counts, measured rate and jitter, gaps, per-axis
saturation and quantization step, warm-up suggestion (README table).

.. autosummary::
   PortSettings
   CaptureOptions
   CaptureStatus
   CaptureResult
   open_port
   capture"""

from __future__ import annotations

import contextlib
import math
import os
import queue
import signal
import threading
import time as _time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..defaults import MAX_RATE_HZ, MIN_RATE_HZ
from ..exceptions import InputError
from ..io.documents import write_json
from ..names import AXES
from .clock import UNMEASURED_PERIOD, SlotClock
from .frames import FrameFormat, FrameParser
from .ports import PortSettings, Reader, open_port
from .protocols import TextFormat, TextParser
from .stats import GAP_FACTOR, CaptureStats
from .writer import LogWriter, Part, check_writable, part_path, sidecar_path, utc

__all__ = ["CAPTURE_SCHEMA", "CaptureOptions", "CaptureStatus", "CaptureResult", "capture"]

CAPTURE_SCHEMA = "imu_model.capture/1"


#: Holes of at least this many samples are reported as events while recording.
_LONG_GAP = 10
#: The live rate is the sample count over the last this many seconds.
_RATE_WINDOW_S = 5.0
#: After this long without a valid sample the status line says what arrives instead.
_SILENCE_DIAGNOSIS_S = 3.0


#: Shortest part of a split capture (a part per 1e-300 s never ended).
MIN_SPLIT_S = 1.0


@dataclass(frozen=True, kw_only=True)
class CaptureOptions:
    """How long and how to record.

    Parameters
    ----------
    duration_s : float, optional
        Stop after this long (None: until SIGINT/SIGTERM or ``stop_event``).
    warmup_s : float
        Discard samples that arrive within this time of the start.
    split_s : float, optional
        Roll to a new file (``LOG-part001.csv`` ...) every this long.
    reconnect_s : float
        After the port disappears, try to reopen it for this long and
        continue into the same log; 0 stops cleanly at once.
    nominal_rate_hz : float, optional
        The device's rate: used before the rate is measured and to tell
        gaps from ordinary intervals.
    flush_interval_s : float
        Write and fsync at least this often (<= 1 s).
    overwrite : bool
        Replace an existing log instead of refusing.
    """

    duration_s: float | None = None
    warmup_s: float = 0.0
    split_s: float | None = None
    reconnect_s: float = 10.0
    nominal_rate_hz: float | None = None
    flush_interval_s: float = 0.5
    overwrite: bool = False
    sidecar_interval_s: float = 60.0

    def __post_init__(self) -> None:
        def positive(name, v, allow_none=True, allow_zero=False):
            if v is None and allow_none:
                return
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            if not ok or v < 0 or (v == 0 and not allow_zero):
                sign = "non-negative" if allow_zero else "positive"
                raise InputError(f"{name} must be a {sign} number; got {v!r}", param=name)

        positive("duration_s", self.duration_s)
        positive("warmup_s", self.warmup_s, allow_none=False, allow_zero=True)
        positive("split_s", self.split_s)
        if self.split_s is not None and self.split_s < MIN_SPLIT_S:
            # each part is a file with its sidecar: a part shorter than a second is no log
            raise InputError(
                f"split_s must be at least {MIN_SPLIT_S:g} s; got {self.split_s!r}",
                param="split_s",
            )
        positive("reconnect_s", self.reconnect_s, allow_none=False, allow_zero=True)
        positive("nominal_rate_hz", self.nominal_rate_hz)
        if self.nominal_rate_hz is not None and not (
            MIN_RATE_HZ <= self.nominal_rate_hz <= MAX_RATE_HZ
        ):
            raise InputError(
                f"nominal_rate_hz must be between {MIN_RATE_HZ:g} and {MAX_RATE_HZ:g} Hz; got"
                f" {self.nominal_rate_hz!r}",
                param="nominal_rate_hz",
            )
        positive("flush_interval_s", self.flush_interval_s, allow_none=False)
        if self.flush_interval_s > 1.0:
            raise InputError(
                f"flush_interval_s must be at most 1 s; got {self.flush_interval_s!r}",
                param="flush_interval_s",
            )
        if self.duration_s is not None and self.warmup_s >= self.duration_s:
            raise InputError(
                f"warmup_s ({self.warmup_s / 60:g} min) discards the whole duration"
                f" ({self.duration_s:g} s)",
                param="warmup_s",
            )


@dataclass(frozen=True, kw_only=True)
class CaptureStatus:
    """A snapshot for the live display (about once a second)."""

    elapsed_s: float
    duration_s: float | None
    samples: int
    rate_hz: float | None
    corrupt: int
    gaps: int
    state: str  # "waiting", "warm-up", "recording", "port lost"
    message: str = ""


@dataclass(frozen=True, kw_only=True)
class CaptureResult:
    """What a capture produced: the files and the sidecar document."""

    paths: tuple[Path, ...]
    sidecar: Path
    meta: dict[str, Any]
    ended_by: str

    @property
    def n_samples(self) -> int:
        return int(self.meta["counts"]["samples"])


def capture(
    port: str | PortSettings | Any,
    protocol: TextFormat | FrameFormat,
    output: str | Path,
    *,
    options: CaptureOptions | None = None,
    status: Callable[[CaptureStatus], None] | None = None,
    events: Callable[[str], None] | None = None,
    stop_event: threading.Event | None = None,
    handle_signals: bool = True,
) -> CaptureResult:
    """Record samples from ``port`` into the canonical log ``output`` and its sidecar.

    Parameters
    ----------
    port : str, PortSettings or open port
        A device/URL (opened with default settings), full :class:`PortSettings`,
        or an already open pyserial-like object (``read``, ``close``; it is
        closed at the end and cannot be reopened after a loss).
    protocol : TextFormat or FrameFormat
        How the device writes samples.
    output : path
        The log (``.csv``); with ``options.split_s`` the parts are
        ``LOG-part001.csv`` ... and ``LOG.meta.json`` sums them up.
    options : CaptureOptions
    status : callable, optional
        Called about once a second with a :class:`CaptureStatus`.
    events : callable, optional
        Called with one-line messages (port lost, reconnected, gaps).
    stop_event : threading.Event, optional
        Set it to end the capture (as SIGINT does).
    handle_signals : bool
        Turn SIGINT and SIGTERM into a clean stop (main thread only).

    Returns
    -------
    CaptureResult
        ``ended_by`` is ``"duration"``, ``"SIGINT"``, ``"SIGTERM"``, ``"stop"``
        or ``"port lost"`` (the log is complete up to the loss).

    Raises
    ------
    InputError
        Bad options, an output that cannot be written or already exists.
    CaptureError
        The port cannot be opened or configured.  Raised before the log is
        created.
    """
    options = options or CaptureOptions()
    output = Path(output)
    if output.name.endswith(".gz"):
        raise InputError(
            "capture writes plain CSV so that the log is valid at every flush; drop the .gz of"
            f" {str(output)!r}"
        )
    if output.is_dir():
        raise InputError(
            f"log {str(output)!r} is a directory; give a file name such as"
            f" {str(output / 'static.csv')!r}"
        )
    folder = output.parent if str(output.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"cannot write log {str(output)!r}: folder {str(folder)!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(
            f"cannot write log {str(output)!r}: folder {str(folder)!r} is not writable"
        )
    first_path = part_path(output, 1) if options.split_s else output
    for p in (first_path, sidecar_path(output)):
        if p.exists() and not options.overwrite:
            raise InputError(
                f"{str(p)!r} already exists; choose another name, or overwrite it (overwrite=True)"
            )
    for p in (first_path, sidecar_path(output)):
        check_writable(p)
    if isinstance(protocol, TextFormat):
        parser: TextParser | FrameParser = TextParser(protocol)
    elif isinstance(protocol, FrameFormat):
        parser = FrameParser(protocol)
    else:
        raise InputError(
            f"protocol must be a TextFormat or a FrameFormat; got {type(protocol).__name__}"
        )

    if isinstance(port, str):
        port = PortSettings(port=port)
    if isinstance(port, PortSettings):
        settings = port
        handle = open_port(settings)
        reopen = lambda: open_port(settings)  # noqa: E731
        port_info = settings.to_dict()
    else:
        handle = port
        reopen = None
        port_info = {
            "port": getattr(port, "port", None) or getattr(port, "name", None) or repr(port)
        }
        for key in ("baudrate", "parity", "stopbits"):
            if hasattr(port, key):
                port_info[key] = getattr(port, key)
    try:
        return _Capture(
            handle,
            reopen,
            parser,
            protocol,
            output,
            options,
            port_info,
            status,
            events,
            stop_event,
            handle_signals,
        ).run()
    finally:
        with contextlib.suppress(Exception):  # closing a vanished port
            handle.close()


class _Capture:
    """The main loop of :func:`capture` (one instance per capture)."""

    def __init__(
        self,
        handle,
        reopen,
        parser,
        protocol,
        output,
        options,
        port_info,
        status,
        events,
        stop_event,
        handle_signals,
    ):
        self.handle = handle
        self.reopen = reopen
        self.parser = parser
        self.protocol = protocol
        self.output = output
        self.opt = options
        self.port_info = port_info
        self.status_cb = status
        self.events_cb = events
        self.stop = stop_event or threading.Event()
        self.handle_signals = handle_signals
        self.ended_by = "stop"
        cols = parser.columns
        self.has_time = "time" in cols
        self.has_counter = "counter" in cols
        self.value_cols = tuple(c for c in cols if c in AXES or c == "temperature")
        self.value_idx = [cols.index(c) for c in self.value_cols]
        self.time_idx = cols.index("time") if self.has_time else None
        self.counter_idx = cols.index("counter") if self.has_counter else None
        self.header = (
            ["time", "host_time"]
            + (["counter"] if self.has_counter else [])
            + list(self.value_cols)
        )
        if self.has_time:
            self.time_source = "device"
        elif self.has_counter:
            self.time_source = "counter"
        else:
            self.time_source = "host"
        full = protocol.full_scale if isinstance(protocol, FrameFormat) else {}
        self.full_scale = full
        self.time_mod = self.counter_mod = None
        if isinstance(protocol, FrameFormat):
            if self.has_time:
                self.time_mod = protocol.field("time").modulus
            if self.has_counter:
                self.counter_mod = protocol.field("counter").modulus
        period = None if options.nominal_rate_hz is None else 1.0 / options.nominal_rate_hz
        self.clock = SlotClock(period)
        self.pending: list = []  # (arrival_s, slot, values)
        self.slot = 0
        self.time_offset = 0.0
        self.counter_offset = 0
        self.last_time: float | None = None
        self.last_counter: int | None = None
        self.port_gaps: list[dict[str, Any]] = []
        self.lost_at: float | None = None
        self.lost_msg = ""
        self.discarded_warmup = 0
        self.parts: list[Part] = []
        self.total = CaptureStats(
            self.value_cols, nominal_rate_hz=options.nominal_rate_hz, full_scale=full
        )
        self.samples = 0
        self._recent: list[tuple[float, int]] = []

    # -------------------------------------------------------------- helpers
    def _event(self, msg: str) -> None:
        if self.events_cb is not None:
            self.events_cb(msg)

    def _open_part(self, index: int, start_s: float) -> Part:
        path = part_path(self.output, index) if self.opt.split_s else self.output
        comments = [
            f"imu-model {__version__} capture from {self.port_info.get('port')} started"
            f" {utc(self.start_wall)}",
            f"time: {self._time_note()}; host_time: host arrival time in s since the start",
            "units: gyro rad/s, accel m/s^2, temperature degC; sidecar: "
            + sidecar_path(self.output).name,
        ]
        if self.opt.split_s:
            comments.append(f"part {index} of a capture split every {self.opt.split_s / 3600:g} h")
        writer = LogWriter(path, ",".join(self.header), comments, overwrite=self.opt.overwrite)
        stats = CaptureStats(
            self.value_cols, nominal_rate_hz=self.opt.nominal_rate_hz, full_scale=self.full_scale
        )
        part = Part(path, writer, stats, start_s)
        self.parts.append(part)
        return part

    def _time_note(self) -> str:
        return {
            "device": "device time in s",
            "counter": "sample counter times the measured period, anchored to the host arrivals",
            "host": "uniform clock fitted to the host arrivals"
            " (one slot per line/frame, rejected ones too)",
        }[self.time_source]

    # -------------------------------------------------------------- records
    def _take(self, records) -> None:
        """Turn parser records into pending (arrival, slot, values, time-or-None)."""
        for arrival, skipped, values in records:
            if self.has_counter:
                c = values[self.counter_idx] + self.counter_offset
                if (
                    self.counter_mod is not None
                    and self.last_counter is not None
                    and c < self.last_counter - self.counter_mod / 2
                ):
                    self.counter_offset += int(self.counter_mod)
                    c += int(self.counter_mod)
                self.last_counter = c
                slot = c
            else:
                self.slot += 1 + skipped
                slot = self.slot
            t = None
            if self.has_time:
                t = values[self.time_idx] + self.time_offset
                if (
                    self.time_mod is not None
                    and self.last_time is not None
                    and t < self.last_time - self.time_mod / 2
                ):
                    self.time_offset += self.time_mod
                    t += self.time_mod
                self.last_time = t
            self.pending.append((arrival, slot, values, t))
        if not self.has_time and records:
            n = len(records)
            self.clock.push([p[0] for p in self.pending[-n:]], [p[1] for p in self.pending[-n:]])

    def _process(self, *, final: bool) -> None:
        """Assign times to the pending records and hand whole lines to the writers."""
        if not self.pending:
            return
        if self.has_time:
            times = [p[3] for p in self.pending]
        else:
            times = self.clock.take(final=final)
            if times is None:
                return
        rows = self.pending
        self.pending = []
        keep_from = self.opt.warmup_s
        batch_t, batch_h, batch_v = [], [], []
        part = self.parts[-1] if self.parts else None
        for (arrival, _slot, values, _t), t in zip(rows, times, strict=True):
            if arrival < keep_from:
                self.discarded_warmup += 1
                continue
            if self.opt.duration_s is not None and arrival > self.opt.duration_s:
                continue
            if part is None or (self.opt.split_s and arrival >= part.start_s + self.opt.split_s):
                if part is not None:
                    self._feed_stats(part, batch_t, batch_h, batch_v)
                    batch_t, batch_h, batch_v = [], [], []
                    self._close_part(part)
                start = 0.0 if part is None else part.start_s + self.opt.split_s
                if self.opt.split_s:
                    while arrival >= start + self.opt.split_s:
                        start += self.opt.split_s
                part = self._open_part(len(self.parts) + 1, start)
            vals = [values[i] for i in self.value_idx]
            if self.has_counter:
                row = (
                    f"{t!r},{arrival!r},{values[self.counter_idx]!r},"
                    + ",".join(map(repr, vals))
                    + "\n"
                )
            else:
                row = f"{t!r},{arrival!r}," + ",".join(map(repr, vals)) + "\n"
            part.writer.add(row)
            part.samples += 1
            batch_t.append(t)
            batch_h.append(arrival)
            batch_v.append(vals)
        if part is not None:
            self._feed_stats(part, batch_t, batch_h, batch_v)

    def _feed_stats(self, part: Part, t, h, v) -> None:
        if not t:
            return
        ta, ha, va = np.asarray(t), np.asarray(h), np.asarray(v, dtype=np.float64)
        n_gaps = self.total.n_gaps
        part.stats.update(ta, ha, va)
        self.total.update(ta, ha, va)
        self.samples += len(t)
        # single rejected samples show in the status line; longer holes get a message
        for g in self.total.gaps[n_gaps : self.total.n_gaps]:
            if g["kind"] != "time" or g["missing_samples"] >= _LONG_GAP:
                self._event(
                    f"{g['kind']} gap in the time column at t={g['start_s']:.6f} s:"
                    f" {g['duration_s']:.6g} s"
                    f" ({g['missing_samples']} samples missing)"
                )

    def _close_part(self, part: Part) -> None:
        part.writer.close()
        if self.opt.split_s:
            write_json(
                sidecar_path(part.path), self._meta(stats=part.stats, parts=[part], final=True)
            )

    # -------------------------------------------------------------- sidecar
    def _meta(self, *, stats: CaptureStats, parts: list[Part], final: bool) -> dict[str, Any]:
        now_wall = _time.time()
        elapsed = _time.monotonic() - self.start_mono
        summary = stats.summary(time_source=self.time_source)
        if (
            self.time_source != "device"
            and self.clock.period
            and self.clock.period != UNMEASURED_PERIOD
        ):
            # the fitted clock's final period (the lower-envelope slope over the last segment) is
            # the best rate estimate; the time-column intervals mix the earlier, shorter fits
            summary["timing"]["time_column_rate_hz"] = summary["timing"]["rate_hz"]
            summary["timing"]["rate_hz"] = 1.0 / self.clock.period
            summary["timing"]["period_s"] = self.clock.period
        counts = self.parser.counts.to_dict()
        if len(parts) == 1 and self.opt.split_s:
            lo, hi = parts[0].start_s, parts[0].start_s + self.opt.split_s
            gaps = [g for g in self.port_gaps if lo <= g["start_s"] < hi]
        else:
            gaps = list(self.port_gaps)
        return {
            "schema": CAPTURE_SCHEMA,
            "imu_model_version": __version__,
            "log": self.output.name,
            "files": [p.path.name for p in parts],
            "status": "complete" if final else "recording",
            "ended_by": self.ended_by if final else None,
            "port": self.port_info,
            "protocol": self.protocol.describe(),
            "columns": self.header,
            "start_utc": utc(self.start_wall),
            "end_utc": utc(now_wall),
            "elapsed_s": elapsed,
            "options": {
                "duration_s": self.opt.duration_s,
                "warmup_min": self.opt.warmup_s / 60.0,
                "split_h": None if self.opt.split_s is None else self.opt.split_s / 3600.0,
                "reconnect_s": self.opt.reconnect_s,
            },
            "counts": {
                "samples": summary["n_samples"],
                "discarded_warmup": self.discarded_warmup,
                **counts,
                "missing_samples": summary["missing_samples"],
            },
            "timing": {
                **summary["timing"],
                "clock_restarts": self.clock.restarts,
                **({"note": self.clock.note} if self.clock.note else {}),
            },  # fmt: skip
            "gaps": {
                "port_lost": gaps,
                "time": summary["gaps"],
                "n_time_gaps": summary["n_gaps"],
                "gap_rule": f"interval > {GAP_FACTOR} x the nominal (or median) period",
            },
            "axes": summary["axes"],
            "warmup": summary["warmup"],
        }

    def _write_sidecar(self, *, final: bool) -> Path:
        path = sidecar_path(self.output)
        meta = self._meta(stats=self.total, parts=self.parts, final=final)
        write_json(path, meta)  # atomic: a reader never sees half a sidecar
        self.meta = meta
        return path

    # -------------------------------------------------------------- loop
    def _status(self, now: float, state: str, message: str = "") -> None:
        if self.status_cb is None:
            return
        elapsed = now - self.start_mono
        self._recent.append((elapsed, self.samples + len(self.pending)))
        self._recent = [r for r in self._recent if elapsed - r[0] <= _RATE_WINDOW_S]
        rate = None
        if len(self._recent) >= 2 and self._recent[-1][0] > self._recent[0][0]:
            rate = (self._recent[-1][1] - self._recent[0][1]) / (
                self._recent[-1][0] - self._recent[0][0]
            )
        self.status_cb(
            CaptureStatus(
                elapsed_s=elapsed,
                duration_s=self.opt.duration_s,
                samples=self.samples + len(self.pending),
                rate_hz=rate,
                corrupt=self.parser.counts.corrupt_total + self.parser.counts.incomplete,
                gaps=self.total.n_gaps + len(self.port_gaps),
                state=state,
                message=message,
            )
        )

    def _install_signals(self):
        if not self.handle_signals or threading.current_thread() is not threading.main_thread():
            return {}
        old = {}

        def handler(signum, _frame):
            if not self.stop.is_set():
                self.ended_by = signal.Signals(signum).name
            self.stop.set()

        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, handler)
        return old

    def _handle(self, kind: str, t_mono: float, payload) -> bool:
        """One reader message; False when the port is gone for good."""
        t = t_mono - self.start_mono
        if kind == "data":
            self._take(self.parser.feed(payload, t))
        elif kind == "lost":
            self.lost_at = t
            self.lost_msg = payload
            self.parser.reset()
            self._process(final=True)
            retry = (
                f"; retrying for {self.opt.reconnect_s:g} s"
                if self.reopen and self.opt.reconnect_s > 0
                else ""
            )
            self._event(f"port lost at {t:.3f} s: {payload}{retry}")
        elif kind == "back":
            gap = {
                "kind": "port_lost",
                "start_s": self.lost_at,
                "end_s": t,
                "duration_s": t - self.lost_at,
                "reason": self.lost_msg,
            }
            self.port_gaps.append(gap)
            self.clock.new_segment()
            self.last_counter = None if self.counter_mod is None else self.last_counter
            for part in self.parts[-1:]:
                part.writer.comment(
                    f"port lost from host_time {self.lost_at:.6f} s to {t:.6f} s ({self.lost_msg})"
                )
            self._event(
                f"port back at {t:.3f} s after {t - self.lost_at:.3f} s; continuing into the same"
                " log"
            )
            self.lost_at = None
        elif kind == "gone":
            self.ended_by = "port lost"
            return False
        return True

    def run(self) -> CaptureResult:
        self.start_mono = _time.monotonic()
        self.start_wall = _time.time()
        q: queue.Queue = queue.Queue()
        reader_stop = threading.Event()
        reader = Reader(self.handle, self.reopen, q, reader_stop, self.opt.reconnect_s)
        old_handlers = self._install_signals()
        last_flush = last_status = last_sidecar = self.start_mono
        end = None if self.opt.duration_s is None else self.start_mono + self.opt.duration_s
        alive = True
        try:
            if not self.opt.split_s:
                self._open_part(1, 0.0)
            self._write_sidecar(final=False)
            reader.start()
            while alive:
                timeout = 0.05 if end is None else max(0.0, min(0.05, end - _time.monotonic()))
                try:
                    item = q.get(timeout=timeout)
                except queue.Empty:
                    item = None
                while item is not None and alive:
                    alive = self._handle(*item)
                    if end is not None and item[1] >= end:
                        break
                    try:
                        item = q.get_nowait()
                    except queue.Empty:
                        item = None
                now = _time.monotonic()
                if self.stop.is_set():
                    break
                if end is not None and now >= end:
                    self.ended_by = "duration"
                    break
                if now - last_flush >= self.opt.flush_interval_s:
                    self._process(final=False)
                    for part in self.parts[-1:]:
                        part.writer.flush()
                    last_flush = now
                if now - last_status >= 1.0:
                    state = "recording"
                    if self.lost_at is not None:
                        state = "port lost"
                    elif now - self.start_mono < self.opt.warmup_s:
                        state = "warm-up"
                    elif self.samples + len(self.pending) == 0:
                        state = "waiting"
                    self._status(now, state, self._diagnosis(now))
                    last_status = now
                if now - last_sidecar >= self.opt.sidecar_interval_s:
                    self._write_sidecar(final=False)
                    last_sidecar = now
        finally:
            reader_stop.set()
            reader.join(timeout=2.0)
            for sig, h in old_handlers.items():
                signal.signal(sig, h)
        # what the reader delivered before it stopped
        while alive:
            try:
                item = q.get_nowait()
            except queue.Empty:
                break
            if end is not None and item[1] > end:
                continue
            alive = self._handle(*item)
        if self.lost_at is not None and not any(
            g["start_s"] == self.lost_at for g in self.port_gaps
        ):
            self.port_gaps.append(
                {
                    "kind": "port_lost",
                    "start_s": self.lost_at,
                    "end_s": None,
                    "duration_s": None,
                    "reason": self.lost_msg + " (did not return)",
                }  # fmt: skip
            )
        self._process(final=True)
        if not self.parts:
            self._open_part(1, 0.0)
        self._close_part(self.parts[-1])
        sidecar = self._write_sidecar(final=True)
        self._status(_time.monotonic(), "done")
        return CaptureResult(
            paths=tuple(p.path for p in self.parts),
            sidecar=sidecar,
            meta=self.meta,
            ended_by=self.ended_by,
        )

    def _diagnosis(self, now: float) -> str:
        c = self.parser.counts
        if now - self.start_mono > _SILENCE_DIAGNOSIS_S and c.good == 0:
            if c.received or c.leading_bytes or c.garbage_bytes:
                return (
                    "bytes arrive but no valid sample: check the baud rate and the protocol"
                    " (text fields or frame file)"
                )
            return "no data from the port yet"
        return ""
