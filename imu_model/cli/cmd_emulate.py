"""``imu-model emulate``: a virtual IMU on a pseudo-terminal."""

from __future__ import annotations

import argparse
import os
import signal
import sys

from ..exceptions import InputError
from ._common import check_outputs, output_path, parse_duration
from .cmd_capture import add_protocol_options, protocol_from_args

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "emulate",
        help="a virtual IMU on a pseudo-terminal (for trying capture without hardware)",
        description=(
            "Open a pseudo-terminal, print its device path on stdout, and stream simulated static"
            " IMU"
            " samples in the chosen protocol until Ctrl-C, SIGTERM or --duration.  Point"
            " 'imu-model capture --port PATH' (with the same protocol options) at it."
        ),
        epilog=(
            "examples:\n"
            "  imu-model emulate --rate 200                       # text lines, consumer-mems"
            " preset\n"
            "  imu-model emulate --frames vectornav-common-imu.yaml --rate 400\n"
            "  imu-model emulate --model noise.yaml --fields counter,gyro_x,gyro_y,gyro_z"
            " --checksum\n"
            "  imu-model emulate --link /tmp/imu --vanish-after 5 --vanish-for 2   # a pulled cable"
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument("--preset", default=None, help="simulated sensor (default consumer-mems)")
    src.add_argument(
        "--model",
        metavar="FILE.yaml",
        help="noise.yaml or coefficients.yaml whose axes: block to simulate",
    )
    p.add_argument(
        "--rate",
        type=float,
        metavar="HZ",
        help="sample rate (default: the preset's or model's, else 100)",
    )
    add_protocol_options(p, sending=True)
    t = p.add_argument_group("testing")
    t.add_argument(
        "--corrupt",
        type=float,
        default=0.0,
        metavar="FRACTION",
        help="fraction of samples sent corrupted",
    )
    t.add_argument("--seed", type=int, help="seed of the noise and the corruption")
    t.add_argument("--duration", metavar="D", help="stop after D (90, 90s, 30min, 2h)")
    t.add_argument(
        "--link", metavar="PATH", help="symlink to the pty, kept pointing at the current one"
    )
    t.add_argument(
        "--record", metavar="FILE.csv", help="write every sample sent: seq,status,<columns>"
    )
    t.add_argument(
        "--vanish-after",
        type=float,
        metavar="S",
        help="close the port after S seconds (a pulled cable)",
    )
    t.add_argument(
        "--vanish-for",
        type=float,
        default=2.0,
        metavar="S",
        help="...and reopen it S seconds later (default 2)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..capture.emulator import Emulator, terms_from_model
    from ..capture.frames import FrameFormat
    from ..sim.presets import get_preset

    if sys.platform == "win32":
        raise InputError(
            "emulate needs a pseudo-terminal (Linux, macOS); on Windows use a com0com pair instead"
        )
    from ..capture.frames import resolve_frame_file

    check_outputs(
        {"--record": args.record, "--link": args.link},
        {
            "--model": args.model,
            "--frames": resolve_frame_file(args.frames) if args.frames else None,
        },
    )
    if args.record is not None:
        output_path(args.record, what="--record")
        if os.path.lexists(args.record):
            # the record is written as it streams, not replaced at the end: an existing file
            # would be lost at the first line
            raise InputError(f"--record {args.record!r} exists; give a new file name")
    if args.link is not None and not os.path.islink(args.link):
        # (an existing link is re-pointed at the new pty, as before; the output check would
        # follow it to the old pty and refuse a device)
        output_path(args.link, what="--link")
    if args.link and os.path.lexists(args.link) and not os.path.islink(args.link):
        raise InputError(
            f"--link {args.link!r} exists and is not a symbolic link; the link would replace it:"
            " give a new path (e.g. /tmp/imu)"
        )
    protocol = protocol_from_args(args)
    if args.model:
        terms, model_rate = terms_from_model(args.model)
        rate = args.rate if args.rate is not None else (model_rate or 100.0)
    else:
        preset = get_preset(args.preset or "consumer-mems")
        terms = preset.axes
        rate = args.rate if args.rate is not None else preset.sample_rate_hz
    emu = Emulator(
        protocol=protocol,
        terms=terms,
        sample_rate_hz=rate,
        checksum=args.checksum == "required" and not isinstance(protocol, FrameFormat),
        corrupt=args.corrupt,
        seed=args.seed,
        link=args.link,
        record=args.record,
        duration_s=None
        if args.duration is None
        else parse_duration(args.duration, option="--duration"),
        vanish_after_s=args.vanish_after,
        vanish_for_s=args.vanish_for,
    )
    path = emu.open()
    print(path, flush=True)
    print(
        f"emulate: streaming {', '.join(protocol.columns)} at {rate:g} Hz on {path}"
        f" ({'binary ' + protocol.name if isinstance(protocol, FrameFormat) else 'text'}); Ctrl-C"
        " to stop",
        file=sys.stderr,
        flush=True,
    )

    def stop(_signum, _frame):
        emu.request_stop()

    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        emu.run()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    s = emu.summary()
    print(
        f"emulate: sent {s['sent']:,} samples ({s['sent_corrupt']} corrupted, {s['clipped']}"
        " saturated),"
        f" {s['unheard']:,} produced while nobody listened",
        file=sys.stderr,
    )
    return 0
