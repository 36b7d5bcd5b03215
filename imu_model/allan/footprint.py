"""What the in-memory Allan engine holds, for the choice between memory and out of core.

Apart from :mod:`imu_model.allan.estimators` because a command makes that choice
before it reads the log, and importing the engine loads its compiled kernels
(numba, scipy: half a second): a light module here lets a command open, check and
refuse a log before any of that is loaded.

.. autosummary::
   in_memory_peak
   wants_out_of_core
"""

from __future__ import annotations

__all__ = ["in_memory_peak", "wants_out_of_core", "IN_MEMORY_BYTES_PER_SAMPLE"]

#: Bytes the in-memory engine holds per sample of the axis it works on (the column copy,
#: the phase, its lane copy of 1.5 phases, the noise identification's work).
IN_MEMORY_BYTES_PER_SAMPLE = 8 * 5


def in_memory_peak(n_samples: int, n_axes: int) -> int:
    """Bytes the in-memory analysis of a log holds at its peak (the log and one axis's work)."""
    return 8 * n_samples * n_axes + IN_MEMORY_BYTES_PER_SAMPLE * n_samples


def wants_out_of_core(log) -> bool:
    """Whether :func:`imu_model.allan.allan_curves` computes out of core by default: a log
    held out of core, or one axis's work above half the memory available."""
    if log.metadata.get("out_of_core"):
        return True
    from .._scratch import memory_available

    return IN_MEMORY_BYTES_PER_SAMPLE * log.n_samples > memory_available() // 2
