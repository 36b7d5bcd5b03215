"""Scratch files for logs larger than memory: where they go, how they are written, and
how touched pages are given back.

A log analysed out of core lives in a scratch folder (one per session, created
inside the folder the user chose, by default the system's temporary folder,
and removed with everything in it when the session ends, on an error and on
Ctrl-C too).  Two kinds of file live there:

* **column files**, read through a read-only memory map (:func:`new_columns`,
  :class:`Scratch.columns`), so that an :class:`~imu_model.log.imu_log.ImuLog`
  can hold a log of any size;
* **raw files** written and read with ``pwrite``/``pread`` (:class:`RawFile`),
  which never enter the process's memory at all.

Why pages are given back (:func:`release`).  The resident set of a process
counts the pages of a file mapping it has touched, not only its own
allocations; reading a 2 GB column once through a map leaves 2 GB resident
until the map is closed, although the kernel could drop them at any time.
Code that scans a mapped column therefore hands each part back
(``madvise(MADV_DONTNEED)``) once it is done with it: for a shared file
mapping this only unmaps the pages (written data stay in the page cache and
reach the file), so the next access reads them again.

Space is reserved when a file is created (``posix_fallocate``), so a full disk
is an error there, before any work, and never a crash (``SIGBUS``) when a page
of a sparse map cannot be written later.
"""

from __future__ import annotations

import contextlib
import errno
import mmap
import os
import shutil
import tempfile
import weakref
from pathlib import Path

import numpy as np

from .exceptions import InputError

__all__ = [
    "Scratch",
    "RawFile",
    "release",
    "released_parts",
    "memory_available",
    "disk_free",
]

#: Prefix of every scratch folder (so that a left-over one is recognisable).
PREFIX = "imu_model-scratch-"


def memory_available() -> int:
    """Memory the system can give this process without swapping, bytes (Linux MemAvailable).

    Elsewhere, or when /proc is not readable: the physical memory, or 4 GiB.
    """
    with contextlib.suppress(OSError, ValueError), open("/proc/meminfo", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    with contextlib.suppress(AttributeError, ValueError, OSError):
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    return 4 << 30


def disk_free(path: str | os.PathLike) -> int:
    """Free bytes on the file system of ``path`` for an unprivileged user."""
    st = os.statvfs(path)
    return int(st.f_bavail * st.f_frsize)


def _gb(n: float) -> str:
    return f"{n / 1e9:.2f} GB"


class Scratch:
    """One scratch folder: created on entry, removed with its contents on exit.

    Parameters
    ----------
    scratch_dir : path-like, optional
        Where the folder is created; the system's temporary folder by default.

    Raises
    ------
    InputError
        ``scratch_dir`` does not exist, is not a folder or cannot be written.
    """

    def __init__(self, scratch_dir: str | os.PathLike | None = None) -> None:
        base = Path(scratch_dir) if scratch_dir is not None else Path(tempfile.gettempdir())
        if not base.is_dir():
            raise InputError(
                f"scratch_dir {str(base)!r} does not exist or is not a folder", param="scratch_dir"
            )
        try:
            self.path = Path(tempfile.mkdtemp(prefix=PREFIX, dir=base))
        except OSError as exc:
            raise InputError(
                f"scratch_dir {str(base)!r} cannot be written: {exc.strerror or exc}",
                param="scratch_dir",
            ) from None
        self._count = 0
        # removed at interpreter exit too if the owner forgot (or an exception escaped a thread)
        self._finalizer = weakref.finalize(self, shutil.rmtree, str(self.path), True)

    def __enter__(self) -> Scratch:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Remove the folder and everything in it (open maps stay valid until dropped)."""
        self._finalizer()

    def _name(self, what: str) -> Path:
        self._count += 1
        return self.path / f"{self._count:03d}-{what}"

    def reserve(self, fd: int, nbytes: int, what: str) -> None:
        """Reserve ``nbytes`` for the file ``fd``, or raise InputError naming the folder."""
        if nbytes <= 0:
            return
        try:
            os.posix_fallocate(fd, 0, nbytes)
        except OSError as exc:
            if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
                free = disk_free(self.path)
                raise InputError(
                    f"scratch_dir {str(self.path.parent)!r} is full: {what} needs"
                    f" {_gb(nbytes)}, {_gb(free)} are free there"
                    " (choose a folder on a larger disk)",
                    param="scratch_dir",
                ) from None
            if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                raise InputError(
                    f"scratch_dir {str(self.path.parent)!r}: cannot write {what}:"
                    f" {exc.strerror or exc}",
                    param="scratch_dir",
                ) from None
            # a file system without fallocate: check the free space instead
            if disk_free(self.path) < nbytes:
                raise InputError(
                    f"scratch_dir {str(self.path.parent)!r} is full: {what} needs {_gb(nbytes)}",
                    param="scratch_dir",
                ) from None
            os.ftruncate(fd, nbytes)

    def columns(self, n_columns: int, n: int, what: str = "columns") -> np.memmap:
        """A writable shared map of ``n_columns`` float64 columns of ``n`` rows, shape (cols, n).

        Each column is contiguous.  Scan it in parts and :func:`release` each part.
        """
        path = self._name(what)
        nbytes = 8 * n_columns * max(n, 1)
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            self.reserve(fd, nbytes, what)
        finally:
            os.close(fd)
        return np.memmap(path, dtype=np.float64, mode="r+", shape=(n_columns, max(n, 1)))

    def raw(self, n: int, what: str) -> RawFile:
        """A file of ``n`` float64, read and written by offset (no map, no resident pages)."""
        return RawFile(self, self._name(what), n, what)


class RawFile:
    """``n`` float64 values in a scratch file, accessed with ``pread``/``pwrite`` only."""

    def __init__(self, scratch: Scratch, path: Path, n: int, what: str) -> None:
        self.path = path
        self.n = int(n)
        self.fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            scratch.reserve(self.fd, 8 * self.n, what)
        except BaseException:
            os.close(self.fd)
            raise
        self._closer = weakref.finalize(self, os.close, self.fd)

    def close(self) -> None:
        self._closer()

    def write(self, start: int, values: np.ndarray) -> None:
        """values into elements [start, start + len(values))."""
        buf = memoryview(np.ascontiguousarray(values, dtype=np.float64)).cast("B")
        off = 8 * int(start)
        while buf:
            done = os.pwrite(self.fd, buf, off)
            buf = buf[done:]
            off += done

    def read(self, start: int, out: np.ndarray) -> np.ndarray:
        """Elements [start, start + len(out)) into ``out`` (zeros past the end); returns out."""
        start = int(start)
        k = max(0, min(out.shape[0], self.n - start))
        view = memoryview(out).cast("B")[: 8 * k]
        off = 8 * start
        while view:
            done = os.preadv(self.fd, [view], off)
            if done == 0:
                raise OSError(errno.EIO, f"scratch file {self.path} ends early")
            view = view[done:]
            off += done
        out[k:] = 0.0
        return out


def _mapping_of(a: np.ndarray) -> mmap.mmap | None:
    base = a
    while base is not None:
        if isinstance(base, mmap.mmap):
            return base
        base = getattr(base, "base", None)
    return None


_ADDRESSES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _address(mm: mmap.mmap) -> int:
    try:
        return _ADDRESSES[mm]
    except (KeyError, TypeError):
        pass
    probe = np.frombuffer(mm, dtype=np.uint8, count=1)  # a buffer export, released at once
    addr = int(probe.ctypes.data)
    del probe
    with contextlib.suppress(TypeError):
        _ADDRESSES[mm] = addr
    return addr


def release(a: np.ndarray) -> None:
    """Give back the resident pages under ``a`` if it views a shared file map (else nothing).

    The data stay in the file and are read again on the next access.
    """
    mm = _mapping_of(a)
    if mm is None or a.size == 0 or not hasattr(mm, "madvise"):
        return
    start = _address(mm)
    page = mmap.PAGESIZE
    low, high = _byte_bounds(a)
    lo = low - start
    lo = max(0, lo - lo % page)
    hi = min(len(mm), high - start)
    if hi > lo:
        with contextlib.suppress(OSError, ValueError):
            mm.madvise(mmap.MADV_DONTNEED, lo, hi - lo)


def released_parts(y: np.ndarray, size: int):
    """``(start, view)`` of consecutive parts of ``size`` rows of ``y`` (the last may be
    shorter), each given back (:func:`release`) when the caller asks for the next: a
    memory-mapped array is read once with one part resident at a time."""
    for a in range(0, y.shape[0], size):
        view = y[a : a + size]
        yield a, view
        release(view)


def _byte_bounds(a: np.ndarray) -> tuple[int, int]:
    try:
        from numpy.lib.array_utils import byte_bounds
    except ImportError:  # numpy < 2
        byte_bounds = np.byte_bounds
    return byte_bounds(a)
