"""Block means of the rate: the record the bias-model likelihood reads (docs/theory.md §5.6).

An Allan curve keeps a few dozen numbers per axis and so loses most of what a long log says
about a bias whose correlation time is a few percent of it: the longest taus of the curve
hold a handful of EDF.  The means of the rate over ``MAX_BLOCKS`` (or fewer) consecutive
blocks of equal length keep it: their periodogram carries the whole spectrum below the
block rate, and their likelihood (:mod:`imu_model.identify.spectral`) is nearly efficient.
They are computed in the same pass as the curves, in memory or chunk by chunk from a
memory-mapped column, and travel in :class:`~imu_model.allan.curves.AllanCurves`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._arrays import FloatArray, readonly
from .._scratch import released_parts
from ..exceptions import ConfigError

__all__ = ["BlockMeans", "MAX_BLOCKS", "block_means"]

#: Most block means kept per axis: 16384 blocks of a 100-Tc log are Tc/164 long, far
#: shorter than the correlation times the likelihood resolves, at 128 kB per axis.
MAX_BLOCKS = 1 << 14

#: Samples summed per pass of the chunked computation (a memory-mapped column is read once).
_CHUNK = 1 << 22


@dataclass(frozen=True, kw_only=True, eq=False)
class BlockMeans:
    """Means of one axis's rate over consecutive blocks of ``samples_per_block`` samples.

    Attributes
    ----------
    axis : str
        Canonical axis name.
    tau0 : float
        Sample period, s; a block lasts ``samples_per_block * tau0``.
    samples_per_block : int
    segments : tuple of ndarray
        The block means of each contiguous segment of the log, in order (a partial last
        block of a segment is left out), axis unit (SI).
    """

    axis: str
    tau0: float
    samples_per_block: int
    segments: tuple[FloatArray, ...]

    def __post_init__(self) -> None:
        if not (self.tau0 > 0 and self.samples_per_block >= 1):
            raise ConfigError(
                f"block means of {self.axis}: tau0 and samples_per_block must be positive"
            )
        segs = tuple(readonly(np.asarray(s, dtype=np.float64)) for s in self.segments)
        if not all(np.all(np.isfinite(s)) for s in segs):
            raise ConfigError(f"block means of {self.axis}: every value must be finite")
        object.__setattr__(self, "segments", segs)

    @property
    def block_s(self) -> float:
        """Duration of one block, s."""
        return self.samples_per_block * self.tau0

    @property
    def n_blocks(self) -> int:
        return int(sum(s.size for s in self.segments))

    def to_dict(self) -> dict[str, Any]:
        return {
            "samples_per_block": int(self.samples_per_block),
            "block_s": self.block_s,
            "segments": [[float(v) for v in s] for s in self.segments],
        }

    @classmethod
    def from_dict(cls, axis: str, tau0: float, d: Mapping[str, Any]) -> BlockMeans:
        try:
            return cls(
                axis=axis,
                tau0=float(tau0),
                samples_per_block=int(d["samples_per_block"]),
                segments=tuple(np.asarray(s, dtype=np.float64) for s in d["segments"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"block means of {axis}: malformed ({exc})") from None

    @staticmethod
    def combine(parts: Sequence[BlockMeans]) -> BlockMeans | None:
        """The block means of pooled runs: their segments side by side, when the runs share
        the block length (else None: the likelihood then is not available)."""
        first = parts[0]
        if any(
            p.samples_per_block != first.samples_per_block
            or not math.isclose(p.tau0, first.tau0, rel_tol=1e-9)
            for p in parts
        ):
            return None
        return BlockMeans(
            axis=first.axis,
            tau0=first.tau0,
            samples_per_block=first.samples_per_block,
            segments=tuple(s for p in parts for s in p.segments),
        )


def block_means(
    y, segments: Sequence[tuple[int, int]], *, tau0: float, axis: str, max_blocks: int = MAX_BLOCKS
) -> BlockMeans:
    """Block means of the column ``y`` (an array or a memory map) over its ``segments``.

    The block length is the same for every segment: the smallest whole number of samples
    that keeps the total at most ``max_blocks``."""
    total = sum(b - a for a, b in segments)
    spb = max(1, math.ceil(total / max_blocks))
    out = []
    for a, b in segments:
        nb = (b - a) // spb
        means = np.empty(nb)
        step = max(1, _CHUNK // spb)
        # a memory-mapped column gives back the pages it has read (nothing for an array),
        # so the block means of a log larger than memory keep it out of memory
        for start, view in released_parts(y[a : a + nb * spb], step * spb):
            k = start // spb
            part = np.asarray(view, dtype=np.float64)
            means[k : k + part.size // spb] = part.reshape(-1, spb).mean(axis=1)
        out.append(means)
    return BlockMeans(axis=axis, tau0=float(tau0), samples_per_block=spb, segments=tuple(out))
