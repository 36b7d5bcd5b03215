"""The text (CSV, csv.gz) reader behind :func:`imu_model.io.logs.read_log`.

Text is parsed by a compiled loop (:mod:`imu_model.io._csv_kernel`) straight into
one float64 array holding one contiguous row per selected column; the file is read
in 16 MB chunks and hashed (SHA-256) in a second thread while the next chunk is
parsed.  Values are bit-identical to a correctly rounded ``strtod``.

The names without an underscore are for the other readers of :mod:`imu_model.io`
(the ``.npz`` reader shares the column resolution and the :class:`Table`).
"""

from __future__ import annotations

import gzip
import hashlib
import io
import locale
import math
import os
import re
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._scratch import release
from ..exceptions import InputError, LogFormatError
from ..names import AXES
from .log_format import (
    CANONICAL_COLUMNS,
    IGNORED_CAPTURE_COLUMNS,
    LogFormat,
    check_rate,
)

_CHUNK = 16 << 20  # bytes per read; the header must fit in the first chunk


#: Occurrences (bad timestamps, dropped rows) quoted one by one in an error message or note.
MAX_LISTED = 5


# any value, so that check_rate refuses "nan" or "fast" instead of the line passing as a comment
_RATE_COMMENT = re.compile(r"^\s*#\s*sample_rate_hz\s*[:=]\s*(\S+)\s*$")


_NUMBER = re.compile(r"^[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?$")


_DELIMITERS = {",": 44, "\t": 9, ";": 59}


_DELIM_NAMES = {44: "comma", 9: "tab", 59: "semicolon", 32: "blanks"}


@dataclass(kw_only=True, eq=False)
class Table:
    """What a reader found, before rate, timestamps and units are settled."""

    data: np.ndarray  # (n_out, >= n) float64, one row per output column, source units
    n: int
    names: list[str]  # canonical name of each data row
    sources: dict[str, str | int]  # canonical -> source column actually used
    notes: list[str]
    sha256: str
    kind: str  # "csv", "csv.gz", "npz"
    header_rate_hz: float | None = None
    header_rate_text: str | None = None
    locate: Any = None  # row index array -> location strings ("line 12", "sample 12")
    extra: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)  # data-quality findings of the reader


class _HashingReader(io.RawIOBase):
    """A raw stream that hashes every byte read through it (the compressed bytes of a .gz)."""

    def __init__(self, raw, sha) -> None:
        super().__init__()
        self._raw, self._sha = raw, sha

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        n = self._raw.readinto(b)
        if n:
            self._sha.update(memoryview(b)[:n])
        return n


class _CutGzip(io.RawIOBase):
    """A .gz stream that ends where the file ends, also without its end-of-stream marker.

    A log compressed while it was written and cut off (a power cut, a full disk)
    has no gzip trailer: ``GzipFile`` raises EOFError after the last complete
    block.  Everything before the cut is good data; ``truncated`` records the cut.
    A damaged stream (a bad CRC or block) still raises.
    """

    def __init__(self, stream) -> None:
        super().__init__()
        self._stream = stream
        self.truncated = False

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        if self.truncated:
            return 0
        # one decompressed block at a time: a large read that meets the cut would lose the
        # blocks it had already decompressed together with the EOFError
        try:
            data = self._stream.read1(min(len(b), 1 << 20))
        except EOFError:
            self.truncated = True
            return 0
        n = len(data)
        memoryview(b)[:n] = data
        return n


class _ChunkHasher:
    """SHA-256 of plain-text chunks, computed in a second thread while the chunk is parsed.

    ``hashlib`` releases the GIL on large updates and the parser runs without
    it, so on two cores hashing costs almost no wall time.
    """

    def __init__(self, sha) -> None:
        self.sha = sha
        self._pool = ThreadPoolExecutor(max_workers=1)
        self._job = None

    def add(self, chunk: memoryview) -> None:
        self.wait()
        self._job = self._pool.submit(self.sha.update, chunk)

    def wait(self) -> None:
        """Block until the last chunk is hashed (before its bytes are overwritten)."""
        if self._job is not None:
            job, self._job = self._job, None
            job.result()

    def close(self) -> None:
        self._job = None
        self._pool.shutdown(wait=True)


class _LineMap:
    """Maps data-row indices to 1-based file line numbers."""

    def __init__(self, first_line: int, skips: np.ndarray) -> None:
        self.first_line = first_line  # line of row 0
        self.skips = skips  # for each comment/blank line after it: rows read before it

    def lines(self, rows) -> np.ndarray:
        rows = np.asarray(rows, dtype=np.int64)
        return self.first_line + rows + np.searchsorted(self.skips, rows, side="right")

    def __call__(self, rows) -> list[str]:
        return [f"line {int(x)}" for x in self.lines(rows)]


def sample_locations(rows) -> list[str]:
    return [f"sample {int(i)}" for i in np.asarray(rows)]


def _split_fields(line: str, delim: int) -> list[str]:
    parts = line.split() if delim == 32 else line.split(chr(delim))
    return [p.strip().strip('"').strip("'").strip() for p in parts]


def _detect_delimiter(line: str) -> int:
    counts = {code: line.count(ch) for ch, code in _DELIMITERS.items()}
    best = max(counts, key=lambda c: counts[c])  # ties: comma, then tab, then semicolon
    return best if counts[best] > 0 else 32


def _shorten(text: str, limit: int = 100) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(kw_only=True)
class _Preamble:
    data_start: int  # byte offset of the first line the compiled parser reads
    data_line: int  # its 1-based line number
    header: list[str] | None
    first_line: str  # the header or first data line, for messages
    delim: int
    n_fields: int
    rate_hz: float | None
    rate_text: str | None
    mean_line_bytes: float


def _preamble(buf: np.ndarray, end: int, path: str) -> _Preamble:
    """Comments, the header (or first data line) and the delimiter, from the first chunk."""
    text = buf[:end].tobytes()
    if b"\x00" in text:
        raise LogFormatError(
            f"{path!r} is not a text log (it contains NUL bytes): use .csv, .csv.gz or .npz"
        )
    pos = 3 if text.startswith(b"\xef\xbb\xbf") else 0  # a UTF-8 byte-order mark
    line_no = 0
    rate_hz = rate_text = None
    while True:
        nl = text.find(b"\n", pos)
        if nl < 0:
            if pos >= end:
                raise LogFormatError(
                    f"log file {path!r} has only comments or blank lines, no header and no data"
                )
            raise LogFormatError(
                f"{path!r}: no complete line in the first {_CHUNK >> 20} MB: this is not a"
                " line-oriented text log"
            )
        line_no += 1
        line = text[pos:nl].decode("utf-8", errors="replace").strip()
        if line and not line.startswith("#"):
            break
        m = _RATE_COMMENT.match(line)
        if m:
            rate_text = f"sample_rate_hz: {m.group(1)}"
            try:
                rate_hz = check_rate(m.group(1), f"{path!r} line {line_no}: sample_rate_hz")
            except InputError as exc:
                raise LogFormatError(str(exc)) from None
        pos = nl + 1
    delim = _detect_delimiter(line)
    tokens = _split_fields(line, delim)
    if all(_NUMBER.match(t) for t in tokens):
        header, data_start, data_line = None, pos, line_no
    else:
        header, data_start, data_line = tokens, nl + 1, line_no + 1
    n_lines = text.count(b"\n", data_start)
    mean = (end - data_start) / n_lines if n_lines else float(max(len(line), 8))
    return _Preamble(
        data_start=data_start,
        data_line=data_line,
        header=header,
        first_line=line,
        delim=delim,
        n_fields=len(tokens),
        rate_hz=rate_hz,
        rate_text=rate_text,
        mean_line_bytes=max(mean, 2.0),
    )


@dataclass(kw_only=True)
class _Layout:
    target: np.ndarray  # output row of each source field, -1 = ignored
    names: list[str]  # canonical name of each output row
    sources: dict[str, str | int]
    notes: list[str]
    field_names: list[str]  # how to call each source field in messages


def resolve_columns(
    available: list[str] | None,
    n_fields: int,
    fmt: LogFormat,
    path: str,
    what: str,
    first_line: str,
) -> tuple[dict[str, int], list[str]]:
    """Canonical name -> source field index, and notes on ignored columns.

    ``available`` is the header (or the npz array names); None for a
    header-less file, whose columns can only be chosen by index.
    """
    index: dict[str, int] = {}
    duplicated: set[str] = set()
    for i, name in enumerate(available or []):
        if name in index:
            duplicated.add(name)
        else:
            index[name] = i
    listing = _shorten(", ".join(repr(a) for a in available), 300) if available is not None else ""
    resolved: dict[str, int] = {}
    for canon, src in fmt.columns.items():
        if isinstance(src, int):
            if src >= n_fields:
                raise LogFormatError(
                    f"columns {canon}={src}: {path!r} has only {n_fields} {what}s "
                    f"(0-based indices 0..{n_fields - 1})" + (f": {listing}" if listing else ""),
                    param="columns",
                )
            resolved[canon] = src
            continue
        if available is None:
            raise LogFormatError(
                f"columns {canon}={src!r} names a column, but {path!r} has no header row "
                f"(its first line is data: {_shorten(first_line)!r}); select columns by 0-based "
                f"index instead, e.g. {canon}=0",
                param="columns",
            )
        if src not in index:
            raise LogFormatError(
                f"columns {canon}={src!r}: {path!r} has no {what} {src!r};"
                f" its {what}s are: {listing}",
                param="columns",
            )
        if src in duplicated:
            raise LogFormatError(
                f"columns {canon}={src!r}: {path!r} has two {what}s named {src!r}",
                param="columns",
            )
        resolved[canon] = index[src]
    used = set(resolved.values())
    for i, name in enumerate(available or []):
        if name in CANONICAL_COLUMNS and name not in resolved and i not in used:
            if name in duplicated:
                raise LogFormatError(
                    f"{path!r} has two {what}s named {name!r}; which one is meant?"
                )
            resolved[name] = i
            used.add(i)
    if not any(a in resolved for a in AXES):
        canon = ", ".join(AXES)
        if available is None:
            raise LogFormatError(
                f"columns must select the axes of {path!r} by 0-based index: it has no header row"
                f" (its first line is data: {_shorten(first_line)!r}), e.g."
                " gyro_x=0,gyro_y=1,gyro_z=2",
                param="columns",
            )
        raise LogFormatError(
            f"columns must map the axes of {path!r}: it has no axis {what}; its {what}s are:"
            f" {listing}. Name them {canon} or map them, e.g. gyro_x=SRC,...",
            param="columns",
        )
    notes = []
    ignored = [i for i in range(n_fields) if i not in used]
    if available is not None:
        extra = [available[i] for i in ignored if available[i] not in IGNORED_CAPTURE_COLUMNS]
        if extra:
            notes.append(
                f"ignored {what}s not mapped to a canonical name: {', '.join(map(repr, extra))}"
            )
    elif ignored:
        notes.append(
            f"ignored columns {', '.join(map(str, ignored))} (0-based) not mapped to a canonical"
            " name"
        )
    return resolved, notes


def output_names(resolved: dict[str, int]) -> list[str]:
    return [c for c in CANONICAL_COLUMNS if c in resolved]


def _layout(pre: _Preamble, fmt: LogFormat, path: str) -> _Layout:
    resolved, notes = resolve_columns(pre.header, pre.n_fields, fmt, path, "column", pre.first_line)
    names = output_names(resolved)
    target = np.full(pre.n_fields, -1, dtype=np.int64)
    for row, name in enumerate(names):
        target[resolved[name]] = row
    by_field = {i: c for c, i in resolved.items()}
    field_names = []
    for i in range(pre.n_fields):
        label = f"column {pre.header[i]!r}" if pre.header is not None else f"column {i}"
        canon = by_field.get(i)
        if canon is not None and (pre.header is None or pre.header[i] != canon):
            label += f" ({canon})"
        field_names.append(label)
    sources: dict[str, str | int] = {
        c: (pre.header[i] if pre.header is not None else i) for c, i in resolved.items()
    }
    return _Layout(
        target=target, names=names, sources=sources, notes=notes, field_names=field_names
    )


def read_text(
    fh, size: int, path: str, fmt: LogFormat, progress, *, gz: bool, scratch=None
) -> Table:
    sha = hashlib.sha256()
    hasher = None
    if gz:
        stream = _CutGzip(gzip.GzipFile(fileobj=_HashingReader(fh, sha), mode="rb"))
    else:
        stream = fh
        hasher = _ChunkHasher(sha)
    try:
        return _parse_stream(stream, fh, size, path, fmt, progress, gz, sha, hasher, scratch)
    except (OSError, EOFError, zlib.error) as exc:
        if gz:
            raise LogFormatError(
                f"cannot decompress {path!r} (a damaged or truncated .gz file?): {exc}"
            ) from None
        raise LogFormatError(
            f"cannot read log file {path!r}: {getattr(exc, 'strerror', None) or exc}"
        ) from None
    finally:
        if hasher is not None:
            hasher.close()


def _strtod_usable() -> bool:
    """Whether C ``strtod`` reads ``.`` as the decimal point (the C locale's LC_NUMERIC).

    A program that switched LC_NUMERIC to, e.g., de_DE would make strtod stop
    at the ``.``; the slow-path fields then go to Python's float() instead.
    """
    return locale.localeconv().get("decimal_point", ".") == "."


def _fill(stream, view: memoryview, start: int, stop: int) -> int:
    """Read into ``view[start:stop]`` until it is full or the file ends; bytes read."""
    got = 0
    while start + got < stop:
        n = stream.readinto(view[start + got : stop])
        if not n:
            break
        got += n
    return got


def _gz_size_hint(fh, size: int) -> int:
    """Uncompressed size of a .gz from its trailer (ISIZE, modulo 2**32), for preallocation."""
    try:
        fh.seek(max(size - 4, 0))
        isize = int.from_bytes(fh.read(4), "little")
        fh.seek(0)
    except OSError:
        return 8 * size
    while isize < size:  # wrapped (> 4 GiB): text compresses at least 1:1
        isize += 1 << 32
    return isize


def _parse_stream(
    stream, fh, size: int, path: str, fmt: LogFormat, progress, gz: bool, sha, hasher, scratch
) -> Table:
    # the compiled parser (and numba) is imported only when text is read, so reading an
    # .npz needs neither
    from . import _csv_kernel as _k

    label = f"reading {os.path.basename(path)}"
    total_text = _gz_size_hint(fh, size) if gz else size
    buf = np.empty(_CHUNK + _CHUNK // 4 + 1, dtype=np.uint8)
    view = memoryview(buf)
    end = _fill(stream, view, 0, _CHUNK)
    if hasher is not None:
        hasher.add(view[:end])
    eof = end < _CHUNK
    if end == 0:
        raise LogFormatError(f"log file {path!r} is empty")
    # start of a last line without its newline (-1: none): a log cut off mid-line
    open_last = -1
    if eof and buf[end - 1] != 10:
        open_last = _k.last_newline(buf, end) + 1
        buf[end] = 10  # a last line without its newline
        end += 1
    pre = _preamble(buf, end, path)
    layout = _layout(pre, fmt, path)
    target, delim = layout.target, pre.delim
    n_fields = len(target)
    # Rows <= lines: preallocate from the first chunk's line length.  Pages of
    # np.empty that are never written cost no memory, so a generous estimate is free.
    cap = int(total_text / pre.mean_line_bytes * 1.05) + 1024
    out = _new_out(scratch, len(layout.names), cap)
    released = 0  # rows of a scratch map already given back
    skips = np.empty(1024, dtype=np.int64)
    deferred = np.empty((64 * n_fields, 3), dtype=np.int64)
    use_strtod = _strtod_usable()
    res = np.zeros(_k.R_SIZE, dtype=np.int64)
    res[_k.R_POS] = pre.data_start
    res[_k.R_LINE] = pre.data_line - 1
    carry_limit = _CHUNK // 4
    warnings: list[str] = []
    while True:
        stop = _k.last_newline(buf, end) + 1
        while True:
            status = _k.parse_lines(
                buf, stop, delim, n_fields, target, out, skips, deferred, use_strtod, res
            )
            if res[_k.R_NDEFER]:
                _resolve_deferred(
                    buf,
                    deferred,
                    int(res[_k.R_NDEFER]),
                    out,
                    delim,
                    layout,
                    path,
                    _LineMap(pre.data_line, skips[: int(res[_k.R_NSKIP])]),
                )
                res[_k.R_NDEFER] = 0
            if status == _k.ST_DONE:
                break
            if status == _k.ST_OUT_FULL:
                done = fh.tell() if not gz else max(fh.tell() * total_text // max(size, 1), 1)
                out = _grow(out, int(res[_k.R_ROW]), total_text / max(done, 1), scratch)
                released = 0
            elif status == _k.ST_SKIPS_FULL:
                skips = np.concatenate([skips, np.empty_like(skips)])
            elif status != _k.ST_DEFERRED_FULL:  # deferred fields were just resolved
                if 0 <= open_last <= int(res[_k.R_POS]):
                    # the incomplete last line: drop it, keep every complete one
                    warnings.append(_cut_line_warning(status, buf, res, layout, pre, path))
                    break
                raise LogFormatError(_parse_error(status, buf, res, layout, pre, path))
        if scratch is not None:
            # the rows parsed so far are final: give their pages back (they stay in the file)
            rows = int(res[_k.R_ROW])
            for i in range(out.shape[0]):
                release(out[i, released:rows])
            released = rows
        if progress is not None and size:
            progress(label, min(fh.tell() / size, 1.0))
        if eof:
            break
        tail = end - stop
        if tail > carry_limit:
            raise LogFormatError(
                f"{path!r} line {int(res[_k.R_LINE]) + 1} is longer than {carry_limit >> 20} MB: "
                "this is not a line-oriented text log"
            )
        if hasher is not None:
            hasher.wait()  # the chunk's bytes are about to be overwritten
        buf[:tail] = buf[stop:end]
        res[_k.R_POS] = 0
        got = _fill(stream, view, tail, tail + _CHUNK)
        if hasher is not None:
            hasher.add(view[tail : tail + got])
        end = tail + got
        eof = got < _CHUNK
        if eof and end > 0 and buf[end - 1] != 10:
            open_last = _k.last_newline(buf, end) + 1
            buf[end] = 10
            end += 1
    if hasher is not None:
        hasher.wait()
    if getattr(stream, "truncated", False):
        warnings.insert(
            0,
            f"{path!r} ends without the gzip end-of-stream marker (a file cut off while it was"
            " written): read up to the cut",
        )
    n = int(res[_k.R_ROW])
    if n == 0:
        what = "a header but no data rows" if pre.header is not None else "no data rows"
        raise LogFormatError(f"log file {path!r} has {what}")
    return Table(
        data=out,
        n=n,
        names=layout.names,
        sources=layout.sources,
        notes=layout.notes,
        sha256=sha.hexdigest(),
        kind="csv.gz" if gz else "csv",
        header_rate_hz=pre.rate_hz,
        header_rate_text=pre.rate_text,
        locate=_LineMap(pre.data_line, skips[: int(res[_k.R_NSKIP])].copy()),
        extra={"delimiter": _DELIM_NAMES[delim], "header": pre.header is not None},
        warnings=warnings,
    )


def _new_out(scratch, n_columns: int, cap: int) -> np.ndarray:
    # np.empty pages that are never written cost nothing; a scratch file reserves its
    # space (a full disk is an error now, not a crash later)
    if scratch is None:
        return np.empty((n_columns, cap))
    return np.asarray(scratch.columns(n_columns, cap, "log"))


def _grow(out: np.ndarray, rows: int, scale: float, scratch=None) -> np.ndarray:
    """A larger output array holding the first ``rows`` columns of ``out``."""
    cap = max(int(rows * scale * 1.05) + 1024, int(out.shape[1] * 1.5))
    new = _new_out(scratch, out.shape[0], cap)
    step = 1 << 21
    for a in range(0, rows, step):  # in parts, each given back (out may be a scratch map)
        b = min(a + step, rows)
        new[:, a:b] = out[:, a:b]
        for i in range(out.shape[0]):
            release(out[i, a:b])
            release(new[i, a:b])
    return new


def _number_problem(text: str) -> str:
    """Why ``text`` is not accepted as a number (for messages)."""
    if _NUMBER.match(text):
        return f"{text!r} is outside the float64 range (magnitude above 1.8e308)"
    try:
        value = float(text)
    except ValueError:
        return f"{text!r} is not a number"
    if not math.isfinite(value):
        return (
            f"{text!r} is not a finite number (NaN and infinity are refused: they would "
            "poison every statistic; repair or remove the line)"
        )
    return f"{text!r} is not a plain decimal number"


def _parse_error(
    status: int, buf: np.ndarray, res: np.ndarray, layout: _Layout, pre: _Preamble, path: str
) -> str:
    from . import _csv_kernel as _k

    line = int(res[_k.R_LINE])
    f = int(res[_k.R_FIELD])
    a, b = int(res[_k.R_A]), int(res[_k.R_B])
    where = f"{path!r} line {line}"
    if status in (_k.ERR_TOO_FEW, _k.ERR_TOO_MANY):
        nl = _k.last_newline(buf, a) + 1  # (a is the line start)
        stop = a
        while buf[stop] != 10:
            stop += 1
        text = buf[max(a, nl) : stop].tobytes().decode("utf-8", errors="replace").strip()
        ref = "the header has" if pre.header is not None else "the first line has"
        found = (
            f"{f} field{'' if f == 1 else 's'}"
            if status == _k.ERR_TOO_FEW
            else f"more than {len(layout.target)} fields"
        )
        return f"{where} has {found} but {ref} {len(layout.target)}: {_shorten(text)!r}"
    text = buf[a:b].tobytes().decode("utf-8", errors="replace").strip()
    col = layout.field_names[f] if 0 <= f < len(layout.field_names) else f"field {f}"
    if status == _k.ERR_EMPTY:
        return f"{where}, {col}: empty field (a missing value; repair or remove the line)"
    return f"{where}, {col}: {_number_problem(text)}"


def _cut_line_warning(
    status: int, buf: np.ndarray, res: np.ndarray, layout: _Layout, pre: _Preamble, path: str
) -> str:
    """The warning for a last line that ends without its newline and does not parse."""
    from . import _csv_kernel as _k

    problem = _parse_error(status, buf, res, layout, pre, path)
    where = f"{path!r} line {int(res[_k.R_LINE])}"
    problem = problem[len(where) :].lstrip(" ,:") if problem.startswith(where) else problem
    if problem.startswith("has "):
        problem = "it " + problem
    return (
        f"{where}, the last line, is incomplete (no newline at the end of the file; {problem}):"
        " dropped, as a log cut off while it was written (a power cut) ends"
    )


def _resolve_deferred(
    buf, deferred, k: int, out, delim: int, layout: _Layout, path: str, locate
) -> None:
    """Convert the fields the compiled parser handed back, with Python's float()."""
    from . import _csv_kernel as _k

    for t, row, a in deferred[:k]:
        e = _k.field_end(buf, int(a), delim)
        text = buf[int(a) : e].tobytes().decode("ascii", errors="replace").strip()
        value = float(text)  # the grammar was checked: this cannot fail
        if not math.isfinite(value):
            name = layout.names[int(t)]
            raise LogFormatError(
                f"{path!r} {locate([row])[0]}, column {name}: {_number_problem(text)}"
            )
        out[int(t), int(row)] = value
