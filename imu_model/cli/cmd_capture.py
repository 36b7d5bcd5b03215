"""``imu-model capture``: record a live IMU over a serial port into a canonical log."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..exceptions import ConfigError, InputError
from ._common import (
    add_progress_option,
    add_unit_options,
    check_outputs,
    output_path,
    parse_duration,
)

__all__ = ["register", "run", "add_protocol_options", "protocol_from_args", "parse_duration"]

#: Settings a --device file may hold (same names as the options, '-' -> '_').
DEVICE_KEYS = {
    "port": str, "baud": int, "parity": str, "stopbits": int, "rtscts": bool, "xonxoff": bool,
    "protocol": str, "fields": str, "delimiter": str, "checksum": str, "frames": str,
    "gyro_unit": str, "accel_unit": str, "time_unit": str, "rate": float, "reconnect": float,
}  # fmt: skip
DEVICE_SCHEMA = "imu_model.device/1"
_DEFAULTS: dict[str, Any] = {
    "baud": 115200, "parity": "N", "stopbits": 1, "rtscts": False, "xonxoff": False,
    "protocol": None, "fields": None, "delimiter": "auto", "checksum": "optional",
    "gyro_unit": "rad/s", "accel_unit": "m/s^2", "time_unit": "s", "rate": None, "reconnect": 10.0,
}  # fmt: skip


def add_protocol_options(parser: argparse.ArgumentParser, *, sending: bool) -> None:
    """Options that describe the wire protocol, shared by capture and emulate."""
    g = parser.add_argument_group("protocol")
    g.add_argument(
        "--protocol",
        choices=["csv", "binary"],
        help="text lines (default) or binary frames (--frames)",
    )
    g.add_argument(
        "--fields",
        metavar="LIST",
        help="text field order, comma separated: axis names, time, counter, temperature, _ to skip"
        " (default gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z)",
    )
    g.add_argument(
        "--delimiter",
        choices=["auto", "comma", "space", "tab", "semicolon"],
        help="text field separator (default auto: commas if the line has one, else whitespace)",
    )
    if sending:
        g.add_argument(
            "--checksum",
            choices=["required", "none"],
            nargs="?",
            const="required",
            default="none",
            help="NMEA-style *hh checksums: on every line (required; a bare --checksum means it)"
            " or none (default), as capture's --checksum names them",
        )
    else:
        g.add_argument(
            "--checksum",
            choices=["optional", "required", "none"],
            help="NMEA-style *hh checksums: verify when present (default), require, or ignore '*'",
        )
    g.add_argument(
        "--frames",
        metavar="FILE.yaml",
        help="binary frame description: a YAML file (schema imu_model.frame/1) giving the sync"
        " bytes, the field layout with scales and units, and the checksum of each frame; or the"
        " name of one installed with imu_model: witmotion-wt901, vectornav-common-imu,"
        " vectornav-common-rate-accel",
    )
    add_unit_options(
        g, gyro="gyro text fields", accel="accel text fields", time="the time text field"
    )


def protocol_from_args(args: argparse.Namespace, settings: dict[str, Any] | None = None):
    """A TextFormat or FrameFormat from the protocol options (``settings`` fills the gaps)."""
    from ..capture.frames import read_frame_file
    from ..capture.protocols import DEFAULT_FIELDS, TextFormat

    s = dict(settings or {})

    def pick(name):
        v = getattr(args, name, None)
        return v if v is not None else s.get(name, _DEFAULTS.get(name))

    protocol = pick("protocol")
    frames = pick("frames")
    if protocol is None:
        protocol = "binary" if frames else "csv"
    if protocol == "binary":
        if not frames:
            raise InputError(
                "--protocol binary needs --frames FILE.yaml describing the frames"
                " (schema imu_model.frame/1: sync bytes, field layout, checksum)"
            )
        for opt in ("fields", "delimiter", "gyro_unit", "accel_unit", "time_unit"):
            if getattr(args, opt, None) is not None:
                raise InputError(
                    f"--{opt.replace('_', '-')} is for the text protocol; a frame file sets the"
                    " layout"
                )
        return read_frame_file(frames)
    if frames:
        raise InputError("--frames is for --protocol binary")
    fields = pick("fields")
    fields_t = tuple(f.strip() for f in fields.split(",")) if fields else DEFAULT_FIELDS
    checksum = pick("checksum")
    return TextFormat(
        fields=fields_t,
        delimiter=pick("delimiter"),
        checksum=checksum,
        gyro_unit=pick("gyro_unit"),
        accel_unit=pick("accel_unit"),
        time_unit=pick("time_unit"),
    )


def _device_settings(path: str | None) -> dict[str, Any]:
    if not path:
        return {}
    from ..io.documents import read_yaml
    from ..io.schema import CONFIG_LIMIT

    doc = read_yaml(path, what="device file", limit=CONFIG_LIMIT)
    if not isinstance(doc, dict) or doc.get("schema") != DEVICE_SCHEMA:
        got = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        raise ConfigError(f"device file {path!r}: schema is {got!r}, expected {DEVICE_SCHEMA!r}")
    out = {}
    for key, value in doc.items():
        if key in ("schema", "description", "notes"):
            continue
        if key not in DEVICE_KEYS:
            raise ConfigError(
                f"device file {path!r}: unknown key {key!r}; allowed: {', '.join(DEVICE_KEYS)}"
            )
        typ = DEVICE_KEYS[key]
        if key == "fields" and isinstance(value, list):
            value = ",".join(map(str, value))
        if typ is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, typ) or (typ is not bool and isinstance(value, bool)):
            raise ConfigError(
                f"device file {path!r}: {key} must be a {typ.__name__}; got {value!r}"
            )
        out[key] = value
    if "frames" in out and not Path(out["frames"]).is_absolute():
        # beside the device file when it is there; else the name may be a shipped frame file
        beside = Path(path).parent / out["frames"]
        if beside.is_file():
            out["frames"] = str(beside)
    return out


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "capture",
        help="record a live IMU over a serial port",
        description=(
            "Record a static IMU from a serial port (or any pyserial URL: loop://, socket://host:port,"
            " rfc2217://host:port) into a canonical CSV log that is valid at every moment, plus a"
            " LOG.meta.json sidecar.  Ctrl-C, SIGTERM or the end of --duration close it cleanly."
        ),
        epilog=(
            "examples:\n"
            "  imu-model capture --port /dev/ttyUSB0 --baud 921600 --duration 2h -o static.csv\n"
            "  imu-model capture --port /dev/ttyUSB0 --frames witmotion-wt901.yaml -o wt.csv\n"
            "  imu-model capture --port socket://192.168.1.20:4000 --fields"
            " counter,gyro_x,gyro_y,gyro_z"
            " --gyro-unit deg/s -o run.csv"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="LOG.csv",
        help="the log to write (refuses to overwrite)",
    )
    g = p.add_argument_group("port")
    g.add_argument(
        "--port", help="serial device or pyserial URL (required unless --device gives it)"
    )
    g.add_argument("--baud", type=int, help="baud rate (default 115200)")
    g.add_argument("--parity", choices=["N", "E", "O"], help="parity (default N)")
    g.add_argument("--stopbits", type=int, choices=[1, 2], help="stop bits (default 1)")
    g.add_argument(
        "--rtscts", action="store_true", default=None, help="RTS/CTS hardware flow control"
    )
    g.add_argument(
        "--xonxoff", action="store_true", default=None, help="XON/XOFF software flow control"
    )
    g.add_argument(
        "--device",
        metavar="FILE.yaml",
        help="port and protocol settings: a YAML file (schema imu_model.device/1) whose keys are"
        " these options' names with '_' (port, baud, protocol, fields, gyro_unit, rate, ...);"
        " options given here override it",
    )
    add_protocol_options(p, sending=False)
    r = p.add_argument_group("recording")
    r.add_argument(
        "--rate",
        type=float,
        metavar="HZ",
        help="nominal sample rate of the device (measured anyway)",
    )
    r.add_argument(
        "--duration", metavar="D", help="stop after D (90, 90s, 30min, 2h; default: until Ctrl-C)"
    )
    r.add_argument(
        "--warmup",
        metavar="D",
        help="discard the first D (a plain number is minutes: 10, 10min, 90s)",
    )
    r.add_argument(
        "--split",
        metavar="D",
        help="start a new file every D (a plain number is hours: 2, 2h, 30min; LOG-part001.csv"
        " ...)",
    )
    r.add_argument(
        "--reconnect",
        metavar="S",
        type=float,
        help="if the port disappears, try to reopen it for S seconds and continue (default 10; 0:"
        " stop at once)",
    )
    r.add_argument("--overwrite", action="store_true", help="replace an existing log")
    add_progress_option(p)
    p.set_defaults(func=run)


class _Live:
    """The live status line on stderr (rewritten in place on a terminal)."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.shown = False
        self.last_line = -1e9

    @staticmethod
    def _hms(s: float) -> str:
        s = int(round(s))
        return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"

    def __call__(self, st) -> None:
        if st.state == "done":
            self.close()
            return
        parts = [f"capture {self._hms(st.elapsed_s)}"]
        if st.duration_s:
            parts[0] += (
                f" / {self._hms(st.duration_s)} ({self._hms(max(st.duration_s - st.elapsed_s, 0))}"
                " left)"
            )
        rate = "-" if st.rate_hz is None else f"{st.rate_hz:.1f} Hz"
        parts += [f"{st.samples:,} samples", rate, f"corrupt {st.corrupt}", f"gaps {st.gaps}"]
        if st.state != "recording":
            parts.append(f"[{st.state}]")
        if st.message:
            parts.append(st.message)
        line = "  ".join(parts)
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K")
            self.shown = True
        elif st.elapsed_s - self.last_line >= 10.0:
            self.stream.write(line + "\n")
            self.last_line = st.elapsed_s
        self.stream.flush()

    def event(self, msg: str) -> None:
        if self.tty and self.shown:
            self.stream.write("\r\x1b[K")
        self.stream.write(f"capture: {msg}\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.shown:
            self.stream.write("\n")
            self.stream.flush()
            self.shown = False


def _print_summary(result) -> None:
    from ..names import AXES
    from ..units import adev_customary

    m = result.meta
    c = m["counts"]
    t = m["timing"]
    files = ", ".join(m["files"])
    print(
        f"capture: {c['samples']:,} samples in {m['elapsed_s']:.1f} s -> {files} (+"
        f" {result.sidecar.name})"
    )
    print(f"  ended by: {result.ended_by}")
    if t["rate_hz"] is not None:
        if t["source"] == "device":
            jit = (
                ""
                if t["jitter_s"] is None
                else f", jitter of the device time {t['jitter_s']:.3g} s"
            )
        else:
            j = t.get("arrival_jitter_s")
            jit = "" if j is None else f", arrival jitter {j:.3g} s"
        print(f"  rate {t['rate_hz']:.6g} Hz ({t['source']} clock){jit}")
    reasons = ", ".join(f"{k} {v}" for k, v in c["corrupt_by_reason"].items())
    print(
        f"  rejected {c['corrupt']}{f' ({reasons})' if reasons else ''};"
        f" incomplete groups {c['incomplete_groups']}; leading bytes {c['leading_bytes']};"
        f" discarded warm-up {c['discarded_warmup']}"
    )
    g = m["gaps"]
    print(
        f"  gaps: {g['n_time_gaps']} in the time column ({c['missing_samples']} samples missing),"
        f" {len(g['port_lost'])} port loss(es)"
    )
    print(f"  {'column':<12}{'mean':>16}{'std':>14}{'quant. step':>14}  saturated")
    for col, a in m["axes"].items():
        if a["mean"] is None:
            continue
        step = "-" if a["quantization_step"] is None else f"{a['quantization_step']:.4g}"
        std = "-" if a["std"] is None else f"{a['std']:.4g}"
        extra = ""
        if col in AXES and a["std"] is not None:
            label, f = adev_customary(col)
            extra = f"  ({a['std'] * f:.4g} {label})"
        sat = "yes" if a["saturated"] else "no"
        print(f"  {col:<12}{a['mean']:>16.8g}{std:>14}{step:>14}  {sat}{extra}")
    w = m["warmup"]
    if w["suggested_trim_min"] is None:
        print(f"  warm-up: no suggestion ({w['reason']})")
    else:
        print(
            f"  warm-up: trim the first {w['suggested_trim_min']:g} min (drift of the block means;"
            f" {w['reason']})"
        )


def run(args: argparse.Namespace) -> int:
    from ..capture.serial_capture import CaptureOptions, PortSettings, capture
    from ..exceptions import CaptureError

    dev = _device_settings(args.device)

    def pick(name):
        v = getattr(args, name, None)
        return v if v is not None else dev.get(name, _DEFAULTS.get(name))

    port = pick("port")
    if not port:
        raise InputError(
            "give the port with --port (a device such as /dev/ttyUSB0, or a pyserial URL)"
        )
    from ..capture.frames import resolve_frame_file
    from ..capture.writer import sidecar_path

    frames = pick("frames")
    output_path(args.output, what="-o")
    check_outputs(
        {"-o": args.output, "the sidecar": sidecar_path(Path(args.output))},
        {
            "--device": args.device,
            "--frames": resolve_frame_file(frames) if frames else None,
            "--port": port,
        },
    )
    protocol = protocol_from_args(args, dev)
    settings = PortSettings(
        port=port,
        baudrate=pick("baud"),
        parity=pick("parity"),
        stopbits=pick("stopbits"),
        rtscts=bool(pick("rtscts")),
        xonxoff=bool(pick("xonxoff")),
    )
    warmup_s = (
        0.0
        if args.warmup is None
        else parse_duration(args.warmup, option="--warmup", default_unit="min", allow_zero=True)
    )
    split_s = None
    if args.split is not None:
        split_s = parse_duration(args.split, option="--split", default_unit="h")
    options = CaptureOptions(
        duration_s=None
        if args.duration is None
        else parse_duration(args.duration, option="--duration"),
        warmup_s=warmup_s,
        split_s=split_s,
        reconnect_s=pick("reconnect"),
        nominal_rate_hz=pick("rate"),
        overwrite=args.overwrite,
    )
    live = None if args.quiet else _Live()
    result = capture(
        settings,
        protocol,
        args.output,
        options=options,
        status=live,
        events=(live.event if live else None),
    )
    if live:
        live.close()
    _print_summary(result)
    if result.ended_by == "port lost":
        raise CaptureError(
            f"port {settings.port!r} disappeared and did not return within --reconnect"
            f" {options.reconnect_s:g} s;"
            f" the log is complete up to the loss ({result.n_samples} samples in"
            f" {', '.join(map(str, result.paths))})"
        )
    if result.n_samples == 0:
        # A header-only log would only fail later in analyze: say now what arrived instead.
        counts = {k: v for k, v in result.meta["counts"].items() if k != "samples" and v}
        got = ", ".join(f"{k} {v}" for k, v in counts.items()) or "nothing at all"
        raise CaptureError(
            f"no sample was recorded from {settings.port!r} ({got}); check --baud, --protocol and"
            " --fields"
            " (or --warmup against --duration); the empty log and its sidecar were left for"
            " inspection"
        )
    return 0
