"""Load the Allan engine's kernels in a thread while the caller reads its log.

A command's first call of a compiled kernel costs more than the kernel: numba
imports its implementation registries (and through them ``scipy.linalg``, for
BLAS), builds its CPU target and loads the kernel's cache entry, about half a
second of CPU before any sample is touched; the first run after an install
compiles the kernels on top.  Reading and screening a long log leave a core
free meanwhile (file reads, hashing and numpy's loops release the GIL), so
:func:`prepare_kernels` does that work on a thread of its own, with tiny arrays of
exactly the types of the real calls: the real calls then find every kernel
ready and no type is compiled that the analysis would not use.

It is only an early start: the work is the same, the results are the same
doubles, and a failure here is left for the real call to report.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Sequence

__all__ = ["prepare_kernels"]


def _load(estimators: tuple[str, ...]) -> None:
    import numpy as np

    from . import _kernels, _lanes

    # the types of the real calls (estimators.phase, _sums, noise_id.alphas_from_phase):
    # a read-only C-contiguous rate column, a writable phase, an aligned lane copy, int64 ms
    y = np.zeros(64)
    y.flags.writeable = False
    x = np.empty(y.shape[0] + 1)
    _kernels.phase_into(y, 0.0, 1.0, x)
    ms = np.ones(1, dtype=np.int64)
    _kernels.block_lag1_moments(x, ms)
    if "modified" in estimators:
        # (the scalar modified_sums serves only records too short for the lanes)
        xt = _lanes.interleave(x, _lanes.lane_rows(x.shape[0], ms))
        _lanes.modified_sums_lanes(x, xt, ms)
    elif "overlapping" in estimators:  # with "modified", only for taus beyond its reach
        _lanes.overlapping_sums_lanes(x, ms)
    if "standard" in estimators:
        _kernels.standard_sums(x, ms)
    # last, as the sums may already run: scipy.special, for the intervals
    from . import edf  # noqa: F401


def _run(estimators: tuple[str, ...]) -> None:
    # a failure is the real call's to report (it meets the same error)
    with contextlib.suppress(Exception):
        _load(estimators)


def prepare_kernels(
    estimators: Sequence[str] | str = ("overlapping", "modified"),
) -> threading.Thread:
    """Start loading (or compiling) the kernels :func:`allan_curves` will use; returns the thread.

    ``estimators`` as for :func:`imu_model.allan.allan_curves`.  The thread is a
    daemon: a process that ends early (bad input) does not wait for it.  Joining
    it is never needed; numba serialises the loading of one kernel.
    """
    if isinstance(estimators, str):
        estimators = [e.strip() for e in estimators.split(",")]
    thread = threading.Thread(
        target=_run, args=(tuple(estimators),), name="imu_model-kernels", daemon=True
    )
    thread.start()
    return thread
