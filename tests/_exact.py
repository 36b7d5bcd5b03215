"""Exact references for the tests, in Python integers (not a test module)."""

from __future__ import annotations


def exact_sums(xi: list[int], m: int) -> tuple[int, int]:
    """The modified and the overlapping Allan sums of the integer phase ``xi`` at ``m``:
    sum over j of (sum of m second differences from j)^2, and sum of squared second
    differences, each exact."""
    n = len(xi)
    d2 = [xi[i + 2 * m] - 2 * xi[i + m] + xi[i] for i in range(n - 2 * m)]
    s = sum(d2[:m])
    mod = 0
    for j in range(n - 3 * m + 1):
        mod += s * s
        if j + m < len(d2):
            s += d2[j + m] - d2[j]
    return mod, sum(v * v for v in d2)
