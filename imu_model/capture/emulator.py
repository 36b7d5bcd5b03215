"""A virtual IMU on a pseudo-terminal: try the pipeline without hardware, test capture.

:class:`Emulator` opens a pty pair, offers the slave side as a serial
device (optionally through a stable symlink, as ``/dev/serial/by-id/`` does),
and streams simulated static samples at a fixed rate in a text or binary
protocol of :mod:`imu_model.capture.protocols`.  It behaves like a device that is
always running: samples are produced on schedule whether or not anyone
listens, and only written while a program has the port open.

For tests it can corrupt a fraction of the samples (every kind it uses is
detectable: broken syntax, a bad checksum, a flipped or truncated frame),
pull the cable (``vanish_after_s``: close the pty, come back on a new one
behind the same link ``vanish_for_s`` later), and keep a record of every
sample it wrote with the values a perfect receiver decodes.

Noise is generated in chunks with the state of every term carried across
chunk boundaries, so an emulation may run for days in constant memory.
White angle (Q), white rate (N), rate random walk (K), ramp (R) and
Gauss-Markov terms are the exact generators of :mod:`imu_model.sim.generators`
made incremental; flicker (B) is approximated by a bank of first-order
Gauss-Markov processes, two per decade of correlation time, whose one-sided
PSD sums to ``B^2 / (pi f)`` (docs/theory.md §1.2) between the shortest and
longest correlation times.

.. autosummary::
   Emulator
   StreamingNoise
   terms_from_model
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import select
import threading
import time as _time
import tty
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import scipy.signal

from .._random import as_generator
from ..defaults import MIN_RATE_HZ
from ..exceptions import ConfigError, InputError
from ..identify.coefficients import AxisCoefficients
from ..names import AXES
from ..theory.terms import NoiseTerms
from ..units import G0
from .frames import FrameFormat, FrameParser
from .protocols import TextFormat, TextParser

__all__ = ["Emulator", "StreamingNoise", "terms_from_model", "MODEL_SCHEMAS"]

MODEL_SCHEMAS = ("imu_model.coefficients/1", "imu_model.noise_model/1")


def terms_from_model(path: str | Path) -> tuple[dict[str, NoiseTerms], float | None]:
    """Noise terms per axis from the ``axes:`` block of a coefficients.yaml or noise.yaml.

    Null terms are zero; Gauss-Markov components are used when present.  A
    static IMU with z up is assumed: accel_z carries +1 g.  Returns the
    terms and the document's ``sample_rate_hz`` (or None).
    """
    from ..io.documents import read_yaml

    doc = read_yaml(path, what="noise model")
    if not isinstance(doc, Mapping) or doc.get("schema") not in MODEL_SCHEMAS:
        got = doc.get("schema") if isinstance(doc, Mapping) else type(doc).__name__
        raise ConfigError(
            f"{path}: schema is {got!r}; a noise model to emulate has one of"
            f" {', '.join(MODEL_SCHEMAS)}"
        )
    axes = doc.get("axes")
    if not isinstance(axes, Mapping) or not axes:
        raise ConfigError(f"{path}: no 'axes:' block with per-axis noise terms")
    terms = {}
    for axis in AXES:
        if axis not in axes:
            continue
        try:
            c = AxisCoefficients.from_dict(axis, axes[axis])
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None

        def v(e):
            return 0.0 if e is None else abs(e.value)

        terms[axis] = NoiseTerms(
            quantization=v(c.quantization),
            noise_density=v(c.noise_density),
            bias_instability=v(c.bias_instability),
            bias_random_walk=v(c.bias_random_walk),
            rate_ramp=0.0 if c.rate_ramp is None else c.rate_ramp.value,
            gauss_markov=tuple((abs(g.sigma.value), abs(g.tc.value)) for g in c.gauss_markov),
            offset=G0 if axis == "accel_z" else 0.0,
        )
    if not terms:
        raise ConfigError(f"{path}: the axes block names none of {', '.join(AXES)}")
    rate = doc.get("sample_rate_hz")
    return terms, (float(rate) if isinstance(rate, (int, float)) and rate > 0 else None)


class _Axis:
    """Carried state of one axis."""

    def __init__(self, terms: NoiseTerms, tau0: float, rng: np.random.Generator):
        self.t = terms
        self.tau0 = tau0
        self.rng = rng
        self.k = 0
        self.e_last = rng.standard_normal() * terms.quantization
        self.w_edge = 0.0
        gm = list(terms.gauss_markov)
        if terms.bias_instability > 0:
            # two per decade of tc from 10 tau0 to 1e5 s: sigma^2 rho = B^2/pi with
            # rho = 2/ln(10) processes per unit of ln(tc)
            n_dec = max(math.log10(1e5 / (10 * tau0)), 1.0)
            tcs = np.logspace(
                math.log10(10 * tau0), math.log10(10 * tau0) + n_dec, int(round(2 * n_dec)) + 1
            )
            sigma = terms.bias_instability * math.sqrt(math.log(10.0) / (2.0 * math.pi))
            gm += [(sigma, float(tc)) for tc in tcs]
        self.gm = []
        for sigma, tc in gm:
            # exact AR(1) at tau0 (docs/theory.md §6.4), started from the stationary law
            phi = math.exp(-tau0 / tc)
            q = sigma * math.sqrt(-math.expm1(-2.0 * tau0 / tc))
            state = np.array([phi * sigma * rng.standard_normal()])
            self.gm.append((phi, q, state))

    def next(self, n: int) -> np.ndarray:
        t, tau0, rng = self.t, self.tau0, self.rng
        y = np.full(n, float(t.offset))
        if t.quantization:
            e = np.empty(n + 1)
            e[0] = self.e_last
            e[1:] = rng.standard_normal(n) * t.quantization
            self.e_last = e[-1]
            y += np.diff(e) / tau0
        if t.noise_density:
            y += rng.standard_normal(n) * (t.noise_density / math.sqrt(tau0))
        if t.bias_random_walk:
            # tau0-average of a Wiener process (simulate.random_walk_rate, made incremental)
            step = t.bias_random_walk * math.sqrt(tau0)
            xi = rng.standard_normal(n)
            eta = rng.standard_normal(n)
            w = np.empty(n)
            w[0] = self.w_edge
            np.cumsum(xi[:-1] * step, out=w[1:])
            w[1:] += self.w_edge
            self.w_edge = w[-1] + xi[-1] * step
            y += w + step * (0.5 * xi + eta / math.sqrt(12.0))
        if t.rate_ramp:
            y += t.rate_ramp * tau0 * (np.arange(self.k, self.k + n, dtype=np.float64) + 0.5)
        for i, (phi, q, state) in enumerate(self.gm):
            out, zf = scipy.signal.lfilter([1.0], [1.0, -phi], rng.standard_normal(n) * q, zi=state)
            self.gm[i] = (phi, q, zf)
            y += out
        if t.lsb:
            y = np.round(y / t.lsb) * t.lsb
        self.k += n
        return y


class StreamingNoise:
    """Simulated static samples of several axes, generated chunk by chunk.

    Parameters
    ----------
    terms : mapping of axis name to NoiseTerms
    sample_rate_hz : float
    rng : Generator, int or None
    """

    def __init__(self, terms: Mapping[str, NoiseTerms], sample_rate_hz: float, *, rng=None):
        if not (sample_rate_hz > 0 and math.isfinite(sample_rate_hz)):
            raise InputError(
                f"sample_rate_hz must be a positive number of Hz; got {sample_rate_hz!r}",
                param="sample_rate_hz",
            )
        rng = as_generator(rng)
        self.sample_rate_hz = float(sample_rate_hz)
        self.axes = {a: _Axis(t, 1.0 / self.sample_rate_hz, rng) for a, t in terms.items()}

    def next(self, n: int) -> dict[str, np.ndarray]:
        """The next ``n`` samples of every axis, SI."""
        return {a: ax.next(n) for a, ax in self.axes.items()}


def _set_nonblocking(fd: int) -> None:
    import fcntl

    fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) | os.O_NONBLOCK)


#: Longest simulated cable pull or time before it (a day; the clock arithmetic of a longer one,
#: up to inf, overflows the platform's time_t).
MAX_VANISH_S = 86_400.0
#: Fastest rate the emulator streams: a text line per sample cannot be written faster, and at
#: 1e7 Hz it fell behind for good (it ignored --duration).
MAX_EMULATE_RATE_HZ = 1e5


class Emulator:
    """A simulated IMU streaming on a pseudo-terminal.

    Parameters
    ----------
    protocol : TextFormat or FrameFormat
        What to send (text fields, or a frame description).
    terms : mapping of axis name to NoiseTerms
        Noise of each axis; axes the protocol carries but ``terms`` lacks are zero.
    sample_rate_hz : float
    checksum : bool
        Text only: append NMEA ``*hh`` checksums.
    corrupt : float
        Fraction of samples sent corrupted (0 <= corrupt < 1).
    seed : int, optional
        Seeds the noise and the corruption.
    link : path, optional
        A symlink to the current pty, replaced when the port comes back.
    record : path, optional
        CSV of every sample written: ``seq,status,<columns>``; status ``ok``
        or ``corrupt:<kind>``; values as a perfect receiver decodes them.
    duration_s : float, optional
        Stop after this long.
    vanish_after_s, vanish_for_s : float, optional
        Close the pty after ``vanish_after_s`` of streaming and open a new one
        (behind ``link``) ``vanish_for_s`` later.
    temperature_c : float
        Temperature reported when the protocol has a temperature field.
    """

    def __init__(
        self,
        *,
        protocol: TextFormat | FrameFormat,
        terms: Mapping[str, NoiseTerms],
        sample_rate_hz: float,
        checksum: bool = False,
        corrupt: float = 0.0,
        seed: int | None = None,
        link: str | Path | None = None,
        record: str | Path | None = None,
        duration_s: float | None = None,
        vanish_after_s: float | None = None,
        vanish_for_s: float = 2.0,
        temperature_c: float = 25.0,
    ):
        if not (0.0 <= corrupt < 1.0):
            raise InputError(
                f"corrupt must be a fraction in [0, 1); got {corrupt!r}", param="corrupt"
            )
        if duration_s is not None and not duration_s > 0:
            raise InputError(f"duration_s must be positive; got {duration_s!r}", param="duration_s")
        if vanish_after_s is not None:
            if link is None:
                raise InputError(
                    "vanish_after_s needs a link: the port comes back on a new pty behind the link",
                    param="vanish_after_s",
                )
            if not 0 < vanish_after_s <= MAX_VANISH_S:
                raise InputError(
                    f"vanish_after_s must be positive, at most {MAX_VANISH_S:g} s; got"
                    f" {vanish_after_s!r}",
                    param="vanish_after_s",
                )
            if not 0 <= vanish_for_s <= MAX_VANISH_S:
                raise InputError(
                    f"vanish_for_s must be non-negative, at most {MAX_VANISH_S:g} s; got"
                    f" {vanish_for_s!r}",
                    param="vanish_for_s",
                )
        if isinstance(protocol, FrameFormat) and checksum:
            raise InputError(
                "checksum is for the text protocol; frames carry the checksum their file describes",
                param="checksum",
            )
        rate = float(sample_rate_hz)
        if not (math.isfinite(rate) and MIN_RATE_HZ <= rate <= MAX_EMULATE_RATE_HZ):
            raise InputError(
                f"sample_rate_hz must be between {MIN_RATE_HZ:g} and {MAX_EMULATE_RATE_HZ:g} Hz;"
                f" got {sample_rate_hz!r}",
                param="sample_rate_hz",
            )
        self.protocol = protocol
        self.rate = rate
        self.noise = StreamingNoise(terms, self.rate, rng=as_generator(seed, param="seed"))
        self.rng = np.random.default_rng(None if seed is None else seed + 1)
        self.checksum = checksum
        self.corrupt = float(corrupt)
        self.link = None if link is None else Path(link)
        self.record_path = None if record is None else Path(record)
        self.duration_s = duration_s
        self.vanish_after_s = vanish_after_s
        self.vanish_for_s = vanish_for_s
        self.temperature_c = temperature_c
        self.columns = protocol.columns
        if isinstance(protocol, TextFormat):
            self._decoder: Any = TextParser(protocol)
        else:
            self._decoder = FrameParser(protocol)
            self._decoder.feed(b"", 0.0)
        self._counter_mod = None
        if isinstance(protocol, FrameFormat) and "counter" in self.columns:
            self._counter_mod = int(protocol.field("counter").modulus)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.master: int | None = None
        self.path: str | None = None
        self.sent = 0
        self.sent_corrupt = 0
        self.unheard = 0
        self.clipped = 0
        self.vanished = 0
        self.generated = 0
        self._record_file = None
        self._poll = None
        self.error: BaseException | None = None

    # ----------------------------------------------------------- pty
    def _open_pty(self) -> str:
        master, slave = os.openpty()
        tty.setraw(slave)
        name = os.ttyname(slave)
        os.close(slave)  # the master sees POLLHUP until a client opens the slave
        _set_nonblocking(master)
        self.master = master
        self._poll = select.poll()
        self._poll.register(master, select.POLLOUT | select.POLLHUP)
        if self.link is not None:
            tmp = self.link.with_name(self.link.name + ".tmp")
            if tmp.is_symlink() or tmp.exists():
                tmp.unlink()
            os.symlink(name, tmp)
            os.replace(tmp, self.link)
        self.path = str(self.link) if self.link is not None else name
        return self.path

    def _close_pty(self) -> None:
        if self.master is not None:
            os.close(self.master)
            self.master = None
        if self.link is not None and self.link.is_symlink():
            self.link.unlink()

    def open(self) -> str:
        """Create the pty (and link); returns the device path to give to capture."""
        if self.master is None:
            self._open_pty()
        if self.record_path is not None and self._record_file is None:
            # kept open while streaming; run() closes it
            self._record_file = self.record_path.open("w", encoding="ascii")
            self._record_file.write(",".join(("seq", "status") + self.columns) + "\n")
        return self.path

    # ----------------------------------------------------------- samples
    def _values(self, noise: dict[str, np.ndarray], i: int, seq: int) -> dict[str, float]:
        v: dict[str, float] = {}
        for c in self.columns:
            if c in noise:
                v[c] = float(noise[c][i])
            elif c == "time":
                v[c] = seq / self.rate
            elif c == "counter":
                v[c] = seq if self._counter_mod is None else seq % self._counter_mod
            elif c == "temperature":
                v[c] = self.temperature_c
            else:
                v[c] = 0.0
        return v

    def _encode(self, values: dict[str, float]) -> tuple[bytes, bool]:
        if isinstance(self.protocol, TextFormat):
            return self.protocol.encode(values, checksum=self.checksum), False
        data, clipped = self.protocol.encode(values)
        return data, bool(clipped & set(AXES))

    def _decode(self, data: bytes) -> tuple:
        if isinstance(self.protocol, TextFormat):
            return self._decoder.parse_line(data.rstrip(b"\n"))
        recs = self._decoder.feed(data, 0.0)
        return recs[0][2]

    def _corrupt_text(self, line: bytes) -> tuple[bytes, str]:
        body = line.rstrip(b"\n")
        star = body.rfind(b"*") if self.checksum else -1
        core = body if star < 0 else body[:star]
        tail = b"" if star < 0 else body[star:]
        kinds = ["letter", "drop", "truncate"] + (["digit"] if self.checksum else [])
        kind = kinds[int(self.rng.integers(len(kinds)))]
        digits = [i for i, ch in enumerate(core) if 48 <= ch <= 57]
        seps = [i for i, ch in enumerate(core) if ch in b",;\t "]
        if kind == "letter" and digits:
            i = digits[int(self.rng.integers(len(digits)))]
            core = core[:i] + b"x" + core[i + 1 :]
        elif kind == "digit" and digits:
            i = digits[int(self.rng.integers(len(digits)))]
            core = (
                core[:i]
                + bytes((48 + (core[i] - 48 + 1 + int(self.rng.integers(9))) % 10,))
                + core[i + 1 :]
            )
        elif kind == "drop" and seps:
            # remove one field and its separator
            j = int(self.rng.integers(len(seps)))
            start = seps[j - 1] + 1 if j > 0 else 0
            core = core[:start] + core[seps[j] + 1 :]
        else:
            kind = "truncate"
            cut = int(self.rng.integers(1, seps[-1] + 1)) if seps else max(1, len(core) // 2)
            return core[:cut] + b"\n", kind
        return core + tail + b"\n", kind

    def _corrupt_frames(self, data: bytes) -> tuple[bytes, str]:
        fmt = self.protocol
        # locate the frames that carry data: corrupting a skipped frame loses no sample
        offs, o = [], 0
        for ft in fmt.frames:
            if ft.carries_data:
                offs.append((o, ft.size))
            o += ft.size
        start, size = offs[int(self.rng.integers(len(offs)))]
        frame = bytearray(data[start : start + size])
        if self.rng.random() < 0.5:
            kind = "flip"
            i = int(self.rng.integers(size))
            frame[i] ^= int(self.rng.integers(1, 256))
        else:
            # at most a quarter of the frame, so that two neighbours cut short still
            # leave round(gap / size) = 2 slots (FrameParser counting rule)
            kind = "truncate"
            del frame[size - int(self.rng.integers(1, max(1, size // 4) + 1)) :]
        return data[:start] + bytes(frame) + data[start + size :], kind

    # ----------------------------------------------------------- streaming
    def _connected(self) -> bool:
        return bool(self._poll) and not any(ev & select.POLLHUP for _fd, ev in self._poll.poll(0))

    def _write(self, data: bytes) -> int:
        """Write to the master; returns bytes written (less if the reader stalls for 1 s)."""
        view = memoryview(data)
        deadline = _time.monotonic() + 1.0
        done = 0
        while done < len(data):
            try:
                done += os.write(self.master, view[done:])
            except BlockingIOError:
                if _time.monotonic() > deadline or not self._connected():
                    break
                self._poll.poll(20)
            except OSError as exc:
                if exc.errno in (errno.EIO, errno.EBADF):
                    break
                raise
        return done

    def _send_batch(
        self, noise: dict[str, np.ndarray], first: int, seqs: range, *, heard: bool = True
    ) -> None:
        chunks: list[bytes] = []
        entries: list[tuple[int, str, tuple]] = []
        draws = self.rng.random(len(seqs)) if self.corrupt else None
        for j, seq in enumerate(seqs):
            values = self._values(noise, first + j, seq)
            data, clipped = self._encode(values)
            status = "ok"
            if draws is not None and draws[j] < self.corrupt:
                data, kind = (self._corrupt_text(data) if isinstance(self.protocol, TextFormat)
                              else self._corrupt_frames(data))  # fmt: skip
                status = f"corrupt:{kind}"
            elif clipped:
                self.clipped += 1
            chunks.append(data)
            if self._record_file is not None:
                entries.append((seq, status, self._decode(data) if status == "ok" else ()))
            elif status != "ok":
                entries.append((seq, status, ()))
        if not heard or not self._connected():
            self.unheard += len(seqs)
            return
        blob = b"".join(chunks)
        written = self._write(blob)
        n_ok = len(seqs)
        if written < len(blob):
            # count whole samples that made it; the rest is lost as by a real device
            acc = 0
            for j, c in enumerate(chunks):
                acc += len(c)
                if acc > written:
                    n_ok = j
                    break
        self.sent += n_ok
        self.unheard += len(seqs) - n_ok
        for seq, status, vals in entries:
            if seq - seqs.start >= n_ok:
                break
            if status != "ok":
                self.sent_corrupt += 1
            if self._record_file is not None:
                self._record_file.write(f"{seq},{status}," + ",".join(map(repr, vals)) + "\n")

    def run(self) -> None:
        """Stream until :meth:`stop`, the duration, or an error (blocking)."""
        try:
            self._run()
        except BaseException as exc:  # noqa: BLE001 - reported by stop()/the CLI
            self.error = exc
            raise
        finally:
            self._close_pty()
            if self._record_file is not None:
                self._record_file.close()
                self._record_file = None

    def _run(self) -> None:
        self.open()
        chunk_n = max(1, int(round(self.rate)))  # one second of samples per chunk
        noise = self.noise.next(chunk_n)
        pos = 0
        t0 = _time.monotonic()
        seq = 0
        total = None if self.duration_s is None else int(round(self.duration_s * self.rate))
        vanish_at = None if self.vanish_after_s is None else t0 + self.vanish_after_s
        heard = True
        while not self._stop.is_set():
            now = _time.monotonic()
            due = int((now - t0) * self.rate) + 1
            if total is not None:
                due = min(due, total)
            if vanish_at is not None and now >= vanish_at:
                vanish_at = None
                self._close_pty()
                self.vanished += 1
                self._stop.wait(self.vanish_for_s)
                self._open_pty()
                heard = False  # what was due while the cable was out is lost, as on a device
                continue
            n = due - seq
            if n <= 0:
                if total is not None and seq >= total:
                    break
                self._stop.wait(min(0.002, 1.0 / self.rate))
                continue
            while n > 0:
                take = min(n, chunk_n - pos)
                if self.master is None:
                    break
                self._send_batch(noise, pos, range(seq, seq + take), heard=heard)
                self.generated += take
                seq += take
                pos += take
                n -= take
                if pos == chunk_n:
                    noise = self.noise.next(chunk_n)
                    pos = 0
            heard = True

    def start(self) -> str:
        """Open the pty and stream in a background thread; returns the device path."""
        path = self.open()
        self._thread = threading.Thread(
            target=self._safe_run, name="imu-model-emulator", daemon=True
        )
        self._thread.start()
        return path

    def _safe_run(self) -> None:
        with contextlib.suppress(BaseException):  # run() keeps it in self.error
            self.run()

    def close(self) -> None:
        """Close the pty of an emulator that was opened but never run."""
        self._close_pty()

    def request_stop(self) -> None:
        """Ask :meth:`run` to return soon (safe from a signal handler)."""
        self._stop.set()

    def stop(self) -> None:
        """Stop streaming and close the pty (waits for the thread)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self.error is not None:
            raise self.error

    def summary(self) -> dict[str, Any]:
        return {
            "rate_hz": self.rate,
            "generated": self.generated,
            "sent": self.sent,
            "sent_corrupt": self.sent_corrupt,
            "unheard": self.unheard,
            "clipped": self.clipped,
            "vanished": self.vanished,
        }

    def __enter__(self) -> Emulator:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
