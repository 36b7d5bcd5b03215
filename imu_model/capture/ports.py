"""Serial ports: settings, opening, and the reader thread that drains them.

This is the only module that imports :mod:`serial` (pyserial).  A port is a device
(``/dev/ttyUSB0``, ``COM3``) or a pyserial URL of a documented scheme
(``loop://``, ``socket://host:port``, ``rfc2217://host:port``).  The reader thread
does nothing but read the port and hand ``(arrival time, bytes)`` to a queue, so the
operating-system buffer is drained even while the main thread parses, writes or
fsyncs; when the port fails it reports the loss and retries to reopen it.
"""

from __future__ import annotations

import contextlib
import os
import queue
import stat
import threading
import time as _time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import serial

from ..exceptions import CaptureError, InputError

__all__ = ["PortSettings", "open_port"]

#: Pause after the first byte of a read so that bursts are read at once (<< the 4 KiB tty buffer).
_GATHER_S = 0.002
_PARITY = {"N": serial.PARITY_NONE, "E": serial.PARITY_EVEN, "O": serial.PARITY_ODD}


_STOPBITS = {1: serial.STOPBITS_ONE, 2: serial.STOPBITS_TWO}
#: The pyserial URL schemes a port may use.
URL_SCHEMES = ("loop", "socket", "rfc2217")


#: Fastest serial line a port is opened at (USB-serial bridges reach 12 Mbit/s; a larger
#: number overflows the C long the system's termios takes).
MAX_BAUDRATE = 100_000_000


@dataclass(frozen=True, kw_only=True)
class PortSettings:
    """Where and how to open the port (8 data bits)."""

    port: str
    baudrate: int = 115200
    parity: str = "N"
    stopbits: int = 1
    rtscts: bool = False
    xonxoff: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.port, str) or not self.port.strip():
            raise InputError(
                f"port must name a device or a pyserial URL; got {self.port!r}", param="port"
            )
        if self.is_url and self.port.split("://", 1)[0].lower() not in URL_SCHEMES:
            # spy://, hwgrep://, alt://... open other ports or files (spy://...?file=X
            # truncates X); only the schemes the documentation names are taken
            raise InputError(
                f"port {self.port!r} is not a device or a URL of a supported scheme"
                f" ({', '.join(s + '://' for s in URL_SCHEMES)})",
                param="port",
            )
        b = self.baudrate
        if isinstance(b, bool) or not isinstance(b, int) or not 0 < b <= MAX_BAUDRATE:
            raise InputError(
                f"baudrate must be a whole number of bit/s from 1 to {MAX_BAUDRATE:,}, e.g."
                f" 115200; got {b!r}",
                param="baudrate",
            )
        if self.parity not in _PARITY:
            raise InputError(
                f"parity must be one of {', '.join(_PARITY)}; got {self.parity!r}", param="parity"
            )
        if self.stopbits not in _STOPBITS:
            raise InputError(f"stopbits must be 1 or 2; got {self.stopbits!r}", param="stopbits")

    @property
    def is_url(self) -> bool:
        return "://" in self.port

    def to_dict(self) -> dict[str, Any]:
        return {
            "port": self.port,
            "baudrate": self.baudrate,
            "bytesize": 8,
            "parity": self.parity,
            "stopbits": self.stopbits,
            "rtscts": self.rtscts,
            "xonxoff": self.xonxoff,
        }


def open_port(settings: PortSettings):
    """Open and configure the port; CaptureError with a fix-it message when that fails."""
    timeout = 0.02 if settings.is_url else 0.05
    if not settings.is_url:
        _check_device(settings.port)
    try:
        port = serial.serial_for_url(
            settings.port,
            baudrate=settings.baudrate,
            bytesize=serial.EIGHTBITS,
            parity=_PARITY[settings.parity],
            stopbits=_STOPBITS[settings.stopbits],
            rtscts=settings.rtscts,
            xonxoff=settings.xonxoff,
            timeout=timeout,
            do_not_open=True,
        )
    except ValueError as exc:
        raise CaptureError(f"cannot use port {settings.port!r}: {exc}") from None
    if not settings.is_url:
        port.exclusive = True  # a second capture on the same port would steal bytes from this one
    try:
        port.open()
    except (serial.SerialException, OSError, ValueError) as exc:
        msg = str(exc)
        errno_ = getattr(exc, "errno", None)
        if errno_ == 2 or "No such file" in msg:
            hint = (
                "check the device path (ls /dev/ttyUSB* /dev/ttyACM* /dev/serial/by-id/)"
                " or give a pyserial URL"
            )
        elif errno_ == 13 or "ermission" in msg:
            hint = (
                "add your user to the 'dialout' group (then log in again)"
                " or fix the device permissions"
            )
        elif "baud" in msg.lower() or isinstance(exc, ValueError):
            hint = (
                f"the port refused the settings (baud {settings.baudrate});"
                " use a rate the adapter supports"
            )
        elif "configure" in msg:
            hint = "it is not a serial port"
        elif "busy" in msg.lower() or "lock" in msg.lower():
            hint = "another program has it open"
        else:
            hint = "check the port name and that the device is connected"
        raise CaptureError(f"cannot open port {settings.port!r}: {msg}; {hint}") from None
    return port


def _check_device(port: str) -> None:
    """A device path that exists must be a character device (a tty), never a file to open.

    pyserial opens any path read-write; a regular file named as the port (a typo, a
    hostile ``--device`` file) would be written to.  A path that does not exist yet is left
    to the open (and its reconnect loop), which reports it.
    """
    try:
        mode = os.stat(port).st_mode
    except OSError:
        return
    if not stat.S_ISCHR(mode):
        kind = (
            "a directory"
            if stat.S_ISDIR(mode)
            else "a regular file"
            if stat.S_ISREG(mode)
            else "not a character device"
        )
        raise CaptureError(
            f"port {port!r} is {kind}, not a serial device: give a tty such as /dev/ttyUSB0"
            f" or a URL ({', '.join(s + '://' for s in URL_SCHEMES)})"
        )


class Reader(threading.Thread):
    """Read the port into a queue; on failure report it and try to reopen."""

    def __init__(
        self,
        port,
        reopen: Callable[[], Any] | None,
        out: queue.Queue,
        stop: threading.Event,
        reconnect_s: float,
    ):
        super().__init__(name="imu-model-port-reader", daemon=True)
        self.port = port
        self.reopen = reopen
        self.out = out
        self.stop = stop
        self.reconnect_s = reconnect_s

    def _read(self, port) -> bytes:
        if isinstance(port, serial.Serial) and hasattr(port, "fd"):
            # a real tty: wake on the first byte, let a few ms of data gather (one wake per
            # line at 2 kHz costs more CPU than the parsing), then take all that is buffered
            data = port.read(1)
            if data:
                _time.sleep(_GATHER_S)
                n = port.in_waiting
                if n:
                    data += port.read(n)
            return data
        return port.read(65536)  # URL handlers: in_waiting is not a byte count for sockets

    def run(self) -> None:
        port = self.port
        clock = _time.monotonic
        try:
            while not self.stop.is_set():
                try:
                    data = self._read(port)
                except (serial.SerialException, OSError, AttributeError, TypeError) as exc:
                    # AttributeError/TypeError: pyserial reading a port closed underneath it
                    lost = clock()
                    self.out.put(("lost", lost, str(exc) or type(exc).__name__))
                    with contextlib.suppress(Exception):  # the port is already gone
                        port.close()
                    port = self._reconnect(lost)
                    if port is None:
                        self.out.put(("gone", clock(), ""))
                        return
                    self.port = port
                    self.out.put(("back", clock(), ""))
                    continue
                if data:
                    self.out.put(("data", clock(), data))
        finally:
            if port is not None:
                with contextlib.suppress(Exception):  # a port that vanished fails to close
                    port.close()

    def _reconnect(self, since: float):
        if self.reopen is None or self.reconnect_s <= 0:
            return None
        deadline = since + self.reconnect_s
        while not self.stop.is_set() and _time.monotonic() < deadline:
            self.stop.wait(0.2)
            try:
                return self.reopen()
            except CaptureError:
                continue
        return None
