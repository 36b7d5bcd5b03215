"""The 8-lane kernel for every averaging factor (imu_model.allan._lanes.lane_sums).

Short m read their own lane's rows of the padded copy; long m (beyond L/6) read
the neighbouring lanes of the same copy, and the lanes past the last term drop
out.  On an integer phase every partial sum is an exact double, so the kernel
must return the exact sums whatever the lane layout: computed here with Python
integers, for m on both sides of L/6 and up to the largest m with a term.
"""

from __future__ import annotations

import numpy as np
import pytest

from ._exact import exact_sums


@pytest.mark.parametrize("n", [12_001, 4_099])
def test_every_m_in_the_lanes_gives_the_exact_integer_sums(n):
    from imu_model.allan._lanes import (
        interleave,
        lane_length,
        lane_rows,
        lanes_usable,
        modified_sums_lanes,
    )

    rng = np.random.default_rng(n)
    x = rng.integers(-100, 100, n).astype(np.float64)
    lc = lane_length(n)
    # around L/6 (the padding's end), L/3, L, 2L, 3L, the grid's end M/4 and the last m, N/3
    ms = np.unique(
        np.array(
            [1, 2, 5, lc // 6, lc // 6 + 1, lc // 3, lc - 1, lc, lc + 1, 2 * lc + 3, 3 * lc - 1]
            + [n // 4, n // 3 - 1, n // 3],
            dtype=np.int64,
        )
    )
    ms = ms[ms <= n // 3]  # the m with a modified term
    assert lanes_usable(n, ms).all() and (6 * ms > lc).sum() >= 7
    xi = x.astype(np.int64).tolist()
    want = [exact_sums(xi, m) for m in ms.tolist()]
    # all together (the copy padded for the short ones), and the long ones alone (no padding)
    for sel in (np.ones(ms.size, bool), 6 * ms > lc):
        part = ms[sel]
        mod, ovl = modified_sums_lanes(x, interleave(x, lane_rows(n, part)), part)
        exact = [w for w, s in zip(want, sel, strict=True) if s]
        assert mod.tolist() == [float(a) for a, _ in exact]
        assert ovl.tolist() == [float(b) for _, b in exact]


def test_the_long_m_agree_with_the_scalar_kernel_to_rounding():
    """A random-walk phase (no exact sums): the lanes and the four-chain kernel differ
    only by where the recursion restarts, ~1e-13 relative here (1e5 steps per lane)."""
    from imu_model.allan._kernels import modified_sums
    from imu_model.allan._lanes import interleave, lane_length, lane_rows, modified_sums_lanes

    rng = np.random.default_rng(3)
    n = 800_001
    x = np.cumsum(rng.standard_normal(n) + 0.3)
    x -= x.mean()
    lc = lane_length(n)
    ms = np.unique(np.geomspace(lc // 6 + 1, n // 3, 12).astype(np.int64))
    lanes = modified_sums_lanes(x, interleave(x, lane_rows(n, ms)), ms)
    scalar = modified_sums(x, ms)
    for a, b in zip(lanes, scalar, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-11, atol=0)
