"""Compiled tokenizer and exact decimal-to-float conversion for delimited text logs.

This is the inner loop of :func:`imu_model.io.logs.read_log` for CSV and
``.csv.gz`` logs.  It parses bytes straight into a preallocated float64
array, one output row per selected column, so that a 1.7 GB log is read
without intermediate Python objects (``np.loadtxt`` manages about 1 M
rows/s for 7 columns; this loop is several times faster, see
``benchmarks/bench_load.py``).

Exactness
---------
Values are exactly what a correctly rounded ``strtod`` returns:

* Fast path (Clinger 1990, "How to read floating point numbers
  accurately"): when the decimal significand ``m`` has at most 19 digits and
  ``m <= 2**53``, and the decimal exponent ``e`` has ``|e| <= 22``, both
  ``m`` and ``10**|e|`` are exact doubles, so the single IEEE operation
  ``m * 10**e`` or ``m / 10**-e`` *is* the correctly rounded result.
  Typical IMU logs (up to 15 significant digits) take this path.
* Long significands (``2**53 < m < 10**19``, i.e. the 16-19 digits of
  ``repr`` output) with ``-22 <= e <= 0``: a first guess ``fl(m) / 10**-e``
  is certified or moved to the nearest double by comparing ``m / 10**-e``
  with the midpoints between neighbouring doubles in double-double
  arithmetic (:func:`quotient`), which settles all but a few values in
  10**4 random ones (those close to a midpoint; ``repr`` output never is).
* Everything else (those few, more than 19 digits, larger exponents) calls the C
  library's ``strtod`` on the same bytes; glibc, macOS and the UCRT all
  round correctly.  The field has already been checked against the grammar
  below, so ``strtod`` never sees hex floats, ``nan`` or ``inf``.  If
  ``strtod`` does not stop where the grammar did (a process that switched
  ``LC_NUMERIC`` to a locale with a decimal comma), the field is handed back
  to Python (``float()``, also correctly rounded) instead of guessed.

Grammar of a number: ``[+-] digits [. digits] [(e|E) [+-] digits]`` with at
least one digit in the significand (``1.``, ``.5`` and ``-0`` are numbers;
``nan``, ``inf``, ``1e``, ``0x1p3``, ``1_000`` are not).  A value that
overflows to infinity is an error.

Line structure: fields are separated by one delimiter byte (``,``,
``\\t``, ``;``) with optional spaces around it, or by runs of spaces/tabs
(``delim == 32``).  ``\\r`` before ``\\n`` is ignored.  A line whose first
non-blank character is ``#`` is a comment and a blank line is skipped; both
are recorded (``skips``) so that row indices map back to file line numbers.
"""

from __future__ import annotations

import numpy as np
from numba import types
from numba.extending import intrinsic

from .._jit import njit

__all__ = [
    "ST_DONE",
    "ST_OUT_FULL",
    "ST_SKIPS_FULL",
    "ST_DEFERRED_FULL",
    "ERR_NOT_A_NUMBER",
    "ERR_EMPTY",
    "ERR_TOO_FEW",
    "ERR_TOO_MANY",
    "ERR_RANGE",
    "R_POS",
    "R_ROW",
    "R_LINE",
    "R_NSKIP",
    "R_NDEFER",
    "R_FIELD",
    "R_A",
    "R_B",
    "R_ENDP",
    "R_SIZE",
    "parse_lines",
    "quotient",
    "field_end",
    "last_newline",
]

# Status codes returned by parse_lines.
ST_DONE = 0  # reached ``stop``
ST_OUT_FULL = 1  # the output array is full: grow it and call again
ST_SKIPS_FULL = 2  # the skip record is full: grow it and call again
ST_DEFERRED_FULL = 3  # the deferred-field record is full: resolve and call again
ERR_NOT_A_NUMBER = 10
ERR_EMPTY = 11
ERR_TOO_FEW = 12
ERR_TOO_MANY = 13
ERR_RANGE = 14

# Slots of the int64 state vector ``res`` (in and out).
R_POS = 0  # byte position in buf
R_ROW = 1  # rows written so far (next output column index)
R_LINE = 2  # lines consumed so far (file line number of the last complete line)
R_NSKIP = 3  # entries used in ``skips``
R_NDEFER = 4  # entries used in ``deferred``
R_FIELD = 5  # on error: 0-based field index
R_A = 6  # on error: start byte of the offending field (or line)
R_B = 7  # on error: end byte
R_ENDP = 8  # scratch: strtod's end pointer (a slot here, not an array of the kernel's own)
#: Length of ``res``.
R_SIZE = 9

_NL = 10
_CR = 13
_SP = 32
_TAB = 9
_HASH = 35
_PLUS = 43
_MINUS = 45
_DOT = 46
_ZERO = 48
_NINE = 57

_POW10 = np.array([10.0**k for k in range(23)])  # exact in binary64 (up to 10**22)
_TWO53 = np.uint64(2**53)
_U0 = np.uint64(0)
_U1 = np.uint64(1)
_U10 = np.uint64(10)


def _register_strtod() -> None:
    """Tell LLVM's JIT linker where the C library's ``strtod`` is.

    The compiled code (also when loaded from numba's cache) refers to the
    symbol by name; on Linux and macOS the process already exports it, on
    Windows it lives in the C runtime DLL.
    """
    import ctypes
    import sys

    from llvmlite import binding

    lib = ctypes.cdll.msvcrt if sys.platform == "win32" else ctypes.CDLL(None)
    binding.add_symbol("strtod", ctypes.cast(lib.strtod, ctypes.c_void_p).value)


_register_strtod()
_strtod = types.ExternalFunction("strtod", types.float64(types.voidptr, types.voidptr))


@njit(cache=True, nogil=True)
def _is_pad(c, delim):
    # Blanks that may surround a field (tabs only when they are not the delimiter).
    return c in (_SP, _CR) or (c == _TAB and delim != _TAB)


@njit(cache=True, nogil=True)
def _ends_field(c, delim):
    if c in (_NL, _CR):
        return True
    if delim == _SP:
        return c in (_SP, _TAB)
    return c in (delim, _SP, _TAB)


@intrinsic
def _f64_bits(typingctx, x):
    """The IEEE-754 bit pattern of a float64 as uint64 (an LLVM bitcast)."""
    if not (isinstance(x, types.Float) and x.bitwidth == 64):
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.uint64))

    return types.uint64(types.float64), codegen


@intrinsic
def _bits_f64(typingctx, x):
    """The float64 with the given IEEE-754 bit pattern."""
    if not (isinstance(x, types.Integer) and x.bitwidth == 64):
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.float64))

    return types.float64(types.uint64), codegen


_SPLIT = 134217729.0  # 2**27 + 1, Veltkamp's splitting constant
_MARGIN = 1.0 - 2.0**-30  # keeps the floating-point certificate far from its rounding errors


@njit(cache=True, nogil=True)
def _two_product(a, b):
    """``a * b = p + err`` exactly (Dekker 1971; binary64, round to nearest, no FMA needed)."""
    p = a * b
    t = _SPLIT * a
    ah = t - (t - a)
    al = a - ah
    t = _SPLIT * b
    bh = t - (t - b)
    bl = b - bh
    err = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, err


@njit(cache=True, nogil=True)
def quotient(m, k):
    """Correctly rounded ``m / 10**k`` for ``2**53 < m < 10**19``, ``0 <= k <= 22``, or -1.0.

    With ``m = mh + ml`` (``mh = fl(m)``, ``ml`` exact) and ``c p = ph + pl``
    exactly (:func:`_two_product`; ``p = 10**k`` is an exact double), the
    residual ``r = m - c p`` is known to about 2**-52 of its size, far better
    than needed to see that ``x = m / p`` lies strictly between the midpoints
    around ``c`` (then ``c`` is the nearest double) or beyond one of them (then
    step to the neighbour).  Near a midpoint it does not decide and returns
    -1.0, and the caller asks the correctly rounding ``strtod``: about 6 in
    10**4 random 16-19 digit significands, none of 37,874 ``repr`` outputs
    (the shortest decimal of a double lies far from the midpoints).
    """
    p = _POW10[k]
    mh = np.float64(m)
    ml = np.float64(np.int64(m - np.uint64(mh)))  # |ml| <= 2**10: exact
    c = mh / p
    for _ in range(3):
        ph, pl = _two_product(c, p)
        r = ((mh - ph) - pl) + ml  # mh - ph is exact (Sterbenz): ph is within 2 ulp of mh
        b = _f64_bits(c)  # positive, normal: neighbours are one bit pattern away
        up = _bits_f64(b + _U1)
        down = _bits_f64(b - _U1)
        half_up = 0.5 * (up - c) * p  # distance to the upper midpoint, times p
        half_down = 0.5 * (c - down) * p
        if -half_down * _MARGIN < r < half_up * _MARGIN:
            return c
        if r > half_up / _MARGIN:
            c = up
        elif r < -half_down / _MARGIN:
            c = down
        else:
            break  # near a midpoint
    return -1.0


@njit(cache=True, nogil=True)
def field_end(buf, i, delim):
    """End of the field text starting at ``i``: the next delimiter or end of line.

    With blank-separated fields (``delim == 32``) a field ends at the next blank.
    Trailing blanks before a delimiter are included; callers strip them.
    """
    if delim == _SP:
        while not _ends_field(buf[i], delim):
            i += 1
    else:
        while buf[i] != delim and buf[i] != _NL:
            i += 1
    return i


@njit(cache=True, nogil=True)
def parse_lines(buf, stop, delim, n_fields, target, out, skips, deferred, use_strtod, res):
    """Parse complete lines of ``buf[res[R_POS]:stop]`` into ``out``.

    Parameters
    ----------
    buf : uint8 array
        Text bytes.  ``stop`` must sit just after a ``\\n`` (the caller appends
        one to a last line that lacks it) so no field runs past ``stop``.
    stop : int
        End of the bytes to parse.
    delim : int
        Delimiter byte (44 ``,``, 9 tab, 59 ``;``) or 32 for runs of blanks.
    n_fields : int
        Fields every data line must have.
    target : int64 array (n_fields,)
        Output row of each field, or -1 to skip the field unparsed.
    out : float64 array (n_out, capacity)
        Result; row ``target[f]``, column ``res[R_ROW]``.
    skips : int64 array
        For each comment/blank line, the number of rows written before it.
    deferred : int64 array (k, 3)
        Fields for Python to convert: (output row, output column, byte start);
        the field ends at the next field end.
    use_strtod : bool
        Whether the C ``strtod`` may be called for slow-path fields.
    res : int64 array (R_SIZE,)
        State in and out (``R_*`` slots).

    Returns
    -------
    int
        ``ST_*`` status or ``ERR_*`` code (details in ``res``).
    """
    i = res[R_POS]
    row = res[R_ROW]
    line = res[R_LINE]
    nskip = res[R_NSKIP]
    ndefer = res[R_NDEFER]
    cap = out.shape[1]
    skip_cap = skips.shape[0]
    defer_cap = deferred.shape[0]
    base = buf.ctypes.data
    status = ST_DONE
    while i < stop:
        if row >= cap:
            status = ST_OUT_FULL
            break
        if nskip >= skip_cap:
            status = ST_SKIPS_FULL
            break
        if ndefer + n_fields > defer_cap:
            status = ST_DEFERRED_FULL
            break
        line_start = i
        # Blank or comment line?
        j = i
        while j < stop and (buf[j] == _SP or buf[j] == _TAB or buf[j] == _CR):
            j += 1
        if buf[j] == _NL or buf[j] == _HASH:
            while buf[j] != _NL:
                j += 1
            i = j + 1
            line += 1
            skips[nskip] = row
            nskip += 1
            continue
        if delim == _SP:
            i = j  # leading blanks separate nothing
        err = 0
        f = 0
        while True:
            # Skip blanks before the field.
            while _is_pad(buf[i], delim):
                i += 1
            a = i
            c = buf[i]
            t = target[f]
            if t < 0:  # an ignored column: skip it unparsed (it may even be empty)
                if delim == _SP:
                    while not _ends_field(buf[i], delim):
                        i += 1
                else:  # free text up to the delimiter (dates with blanks...)
                    i = field_end(buf, i, delim)
            elif c == _NL or (delim != _SP and c == delim):
                err = ERR_EMPTY
                break
            else:
                neg = False
                if c == _MINUS:
                    neg = True
                    i += 1
                elif c == _PLUS:
                    i += 1
                m = _U0
                nd = 0
                dexp = 0
                exact = True
                any_digit = False
                c = buf[i]
                while _ZERO <= c <= _NINE:
                    any_digit = True
                    d = c - _ZERO
                    if nd < 19:
                        if m != _U0 or d != 0:
                            m = m * _U10 + np.uint64(d)
                            nd += 1
                    else:
                        dexp += 1
                        if d != 0:
                            exact = False
                    i += 1
                    c = buf[i]
                if c == _DOT:
                    i += 1
                    c = buf[i]
                    while _ZERO <= c <= _NINE:
                        any_digit = True
                        d = c - _ZERO
                        if nd < 19:
                            if m != _U0 or d != 0:
                                m = m * _U10 + np.uint64(d)
                                nd += 1
                            dexp -= 1
                        elif d != 0:
                            exact = False
                        i += 1
                        c = buf[i]
                if not any_digit:
                    err = ERR_NOT_A_NUMBER
                elif c == 101 or c == 69:  # e E
                    i += 1
                    c = buf[i]
                    eneg = False
                    if c == _MINUS:
                        eneg = True
                        i += 1
                    elif c == _PLUS:
                        i += 1
                    c = buf[i]
                    if not (_ZERO <= c <= _NINE):
                        err = ERR_NOT_A_NUMBER
                    e10 = 0
                    while _ZERO <= c <= _NINE:
                        if e10 < 100000:
                            e10 = e10 * 10 + (c - _ZERO)
                        i += 1
                        c = buf[i]
                    dexp += -e10 if eneg else e10
                if err == 0 and not _ends_field(buf[i], delim):
                    err = ERR_NOT_A_NUMBER
                if err != 0:
                    i = field_end(buf, i, delim)
                    break
                if m == _U0 and exact:
                    v = -0.0 if neg else 0.0
                elif exact and m <= _TWO53 and -22 <= dexp <= 22:
                    # Clinger's fast path: one correctly rounded IEEE operation.
                    fm = np.float64(m)
                    v = fm * _POW10[dexp] if dexp >= 0 else fm / _POW10[-dexp]
                    if neg:
                        v = -v
                else:
                    ok = False
                    if exact and m > _TWO53 and -22 <= dexp <= 0:
                        # 16-19 digit significands (repr output): a certified quotient.
                        v = quotient(m, -dexp)
                        ok = v >= 0.0
                        if ok and neg:
                            v = -v
                    if not ok and use_strtod:
                        v = _strtod(base + a, res.ctypes.data + 8 * R_ENDP)
                        ok = res[R_ENDP] == base + i
                    if not ok:
                        deferred[ndefer, 0] = t
                        deferred[ndefer, 1] = row
                        deferred[ndefer, 2] = a
                        ndefer += 1
                        v = 0.0
                    elif not np.isfinite(v):
                        err = ERR_RANGE
                        break
                out[t, row] = v
            f += 1
            # After the field: blanks, then the delimiter or the end of the line.
            while _is_pad(buf[i], delim):
                i += 1
            c = buf[i]
            if c == _NL:
                if f < n_fields:
                    err = ERR_TOO_FEW
                break
            if delim != _SP and c != delim:  # "1.5 2": blanks inside a number field
                i = field_end(buf, i, delim)
                f -= 1
                err = ERR_NOT_A_NUMBER
                break
            if f >= n_fields:
                err = ERR_TOO_MANY
                break
            if delim != _SP:
                i += 1
        if err != 0:
            res[R_FIELD] = f
            res[R_A] = a if err != ERR_TOO_FEW and err != ERR_TOO_MANY else line_start
            res[R_B] = i
            res[R_LINE] = line + 1  # the line with the error
            res[R_POS] = line_start
            res[R_ROW] = row
            res[R_NSKIP] = nskip
            res[R_NDEFER] = ndefer
            return err
        i += 1  # past the newline
        line += 1
        row += 1
    res[R_POS] = i
    res[R_ROW] = row
    res[R_LINE] = line
    res[R_NSKIP] = nskip
    res[R_NDEFER] = ndefer
    return status


@njit(cache=True, nogil=True)
def last_newline(buf, end):
    """Index of the last ``\\n`` in ``buf[:end]``, or -1."""
    i = end - 1
    while i >= 0 and buf[i] != _NL:
        i -= 1
    return i
