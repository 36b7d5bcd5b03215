"""The one way a stochastic function turns its ``rng`` argument into a numpy Generator.

``numpy.random.default_rng`` accepts a Generator, a BitGenerator, a SeedSequence,
None (fresh entropy) or a non-negative integer (or a sequence of them); anything
else it refuses with a bare ``ValueError``/``TypeError`` ("expected non-negative
integer") that names no parameter.  Checked here, the refusal is an
:class:`~imu_model.exceptions.InputError` with ``param=``, so a command shows its
own option (``--seed``) and exits 2.
"""

from __future__ import annotations

import numpy as np

from .exceptions import InputError

__all__ = ["as_generator"]

_AS_IS = (np.random.Generator, np.random.BitGenerator, np.random.SeedSequence)


def as_generator(rng=None, *, param: str = "rng") -> np.random.Generator:
    """``rng`` as a :class:`numpy.random.Generator` (a Generator is returned as is).

    Parameters
    ----------
    rng : Generator, BitGenerator, SeedSequence, int, sequence of int or None
        A seed must be a non-negative integer (numpy's SeedSequence takes no sign).
    param : str
        The name of the argument in the caller, for the error.

    Raises
    ------
    InputError
        A negative, non-integer or boolean seed.
    """
    if rng is None or isinstance(rng, _AS_IS):
        return np.random.default_rng(rng)
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, (bool, np.bool_)):
        if rng < 0:
            raise InputError(
                f"{param} must be a non-negative integer seed; got {int(rng)}", param=param
            )
        return np.random.default_rng(int(rng))
    if not isinstance(rng, (str, bytes, bool, np.bool_, float)):
        try:  # a sequence of seeds (numpy's own check of each entry)
            return np.random.default_rng(rng)
        except (TypeError, ValueError):
            pass
    raise InputError(
        f"{param} must be a non-negative integer seed, a numpy Generator or None; got {rng!r}",
        param=param,
    )
