"""The Gauss-Markov kernels r(s) of many pairs of Allan filters at once, for any Tc.

A curve's covariance (:class:`~imu_model.theory.covariance.CurveCovariance`) needs
r_GM at the quadrature nodes of every pair of taus, for every correlation time the
identification tries.  Evaluated pair by pair (:meth:`~imu_model.theory._lattice.Pair.values`)
that is a few hundred thousand small array calls per fit.  Everything in it that does
not depend on Tc (the lags, which side is expanded, which nodes are near a kink) is fixed
by the geometry, and r is linear in a handful of functions of |t|/Tc:

* the Taylor remainders E_n(|t|/Tc) of the GM antiderivatives (docs/theory.md §2.4),
  times Tc^(n-1) and a weight that does not depend on Tc;
* the plain exponential exp(-|t|/Tc), times a weight that is a sum of powers of Tc
  (the high orders of the multipole expansion, the tails beyond the filters' support);
* on the sample lattice, Gamma_x(k tau0) = -Tc^2 E_3(|k| tau0/Tc), one table per Tc.

So :class:`GmPlan` records each evaluation once as "atoms" (argument, order, weight,
output slot) and evaluates all of them per Tc in a few vector operations and one
weighted bincount.  The terms are those of ``Pair.values("GM", ...)`` and
:func:`~imu_model.theory._lattice.r_lattice`; only the order of the additions differs
(rounding, ~1e-15 relative, tests/test_theory.py compares the two routes).
"""

from __future__ import annotations

import math

import numpy as np

from ._lattice import _TAYLOR_TERMS, Functional, Pair, expm_remainder

__all__ = ["GmPlan"]


class GmPlan:
    """r_GM of a list of (pair, lags) evaluations, computed together for each Tc."""

    def __init__(self, tau0: float):
        self.tau0 = float(tau0)
        self.size = 0  # output slots
        # remainder atoms, value w Tc^(n-1) E_n(t / Tc): per order n, lists of (t, w, slot)
        self._rem: dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
        # exponential atoms, value exp(-t / Tc) (we A[g] + wo B[g]): lists of (t, we, wo, slot, g)
        self._exp: list[tuple[np.ndarray, ...]] = []
        # groups g: a tail (pair, right side) or a multipole sum whose orders (g, j, w) give
        # A = sum of -w Tc^(2+j) over even j, B = sum of w Tc^(2+j) over odd j
        self._groups: list[tuple[Pair, bool] | None] = []
        self._orders: list[tuple[int, int, float]] = []
        self._lattice: list[tuple[int, np.ndarray, np.ndarray, int]] = []
        self._kmax = 0
        self._frozen: dict | None = None

    # -- recording --------------------------------------------------------------
    def _slots(self, n: int) -> np.ndarray:
        self._frozen = None
        out = np.arange(self.size, self.size + n)
        self.size += n
        return out

    def add(self, pair: Pair, s) -> np.ndarray:
        """Record ``pair.values("GM", s, tc)``; returns its output slots."""
        s = np.asarray(s, dtype=np.float64).ravel()
        slots = self._slots(s.size)
        inside = (s > pair.lo) & (s < pair.hi)
        if inside.any():
            self._add_split(pair, s[inside], slots[inside])
        for right in (True, False):
            # Pair._gm_tail: beyond the support r = const(Tc) exp(-distance tau0 / Tc)
            sel = ~inside & ((s >= pair.hi) if right else (s <= pair.lo))
            if sel.any():
                d = (s[sel] - pair.hi) if right else (pair.lo - s[sel])
                self._groups.append((pair, right))
                one = np.ones(d.shape)
                g = np.full(d.shape, len(self._groups) - 1)
                self._exp.append((d * self.tau0, one, 0.0 * one, slots[sel], g))
        return slots

    def add_lattice(self, f1: Functional, f2: Functional, k0: int, k1: int) -> np.ndarray:
        """Record the exact lattice r(k), k0 <= k <= k1 (:func:`r_lattice` for "GM")."""
        c1, c2 = f1.dense(), f2.dense()
        cc = np.correlate(c2, c1, mode="full")
        lmin = -(len(c1) - 1)
        lags = np.abs(np.arange(k0 + lmin, k1 + lmin + len(cc)))
        self._kmax = max(self._kmax, int(lags.max()))
        slots = self._slots(k1 - k0 + 1)
        self._lattice.append((int(slots[0]), lags, cc[::-1].copy(), k1 - k0 + 1))
        return slots

    def _add_split(self, pair: Pair, s: np.ndarray, slots: np.ndarray) -> None:
        # Pair._split for GM: the inner side by its multipole expansion where far, directly near
        tau0, nb = self.tau0, pair.nb
        if pair.r1.radius <= pair.r2.radius:
            inner, outer, si, so = pair.r1, pair.r2, -1.0, 1.0
        else:
            inner, outer, si, so = pair.r2, pair.r1, 1.0, -1.0
        y = s[None, :] + so * outer.pos[:, None] + si * inner.center
        w_out = np.broadcast_to((outer.coef / tau0**nb)[:, None], y.shape)
        slot = np.broadcast_to(slots[None, :], y.shape)
        far = np.abs(y) > 3.0 * inner.radius if inner.radius > 0 else np.ones(y.shape, bool)
        if far.any():
            yf = y[far] * tau0
            a, sg, wf, sf = np.abs(yf), np.sign(yf), w_out[far], slot[far]
            scale = inner.radius * tau0
            group = None
            for p in range(inner.vanishing, inner.vanishing + _TAYLOR_TERMS):
                mu = inner.mom[p]
                if mu == 0.0:
                    continue
                j = nb - p
                wp = (si**p) * mu * scale**p / math.factorial(p)
                if 3 + j > 0:
                    # -(Tc^2) (-Tc)^j = -(-1)^j Tc^(2+j) = -(-1)^j Tc^(n-1), n = 3 + j
                    w = wf * (wp * (-1.0 if j % 2 == 0 else 1.0))
                    self._rem.setdefault(3 + j, []).append((a, w * sg if j % 2 else w, sf))
                else:
                    if group is None:
                        self._groups.append(None)
                        group = len(self._groups) - 1
                    self._orders.append((group, j, wp))
            if group is not None:
                self._exp.append((a, wf, wf * sg, sf, np.full(a.shape, group)))
        near = ~far
        if near.any():
            args = (y[near][:, None] + si * inner.delta[None, :]) * tau0
            w = w_out[near][:, None] * (inner.coef * (-1.0 if nb % 2 == 0 else 1.0))[None, :]
            if nb % 2:
                w = w * np.sign(args)
            sl = np.broadcast_to(slot[near][:, None], args.shape)
            self._rem.setdefault(3 + nb, []).append((np.abs(args), w, sl))

    # -- evaluation ---------------------------------------------------------------
    def _freeze(self) -> dict:
        if self._frozen is None:

            def cat(parts, i):
                return np.concatenate([np.ravel(p[i]) for p in parts])

            f: dict = {
                "rem": {n: tuple(cat(parts, i) for i in range(3)) for n, parts in self._rem.items()}
            }
            f["exp"] = tuple(cat(self._exp, i) for i in range(5)) if self._exp else None
            if self._orders:
                rows = np.array(self._orders, dtype=np.float64)
                f["orders"] = (rows[:, 0].astype(np.int64), rows[:, 1], rows[:, 2])
            # the recorded pieces are the frozen arrays from now on (one copy in memory; a
            # later add() appends to them and freezes again)
            self._rem = {n: [v] for n, v in f["rem"].items()}
            self._exp = [f["exp"]] if f["exp"] is not None else []
            self._frozen = f
        return self._frozen

    def evaluate(self, tc: float) -> np.ndarray:
        """r_GM(tc) at every recorded slot."""
        f = self._freeze()
        tc = float(tc)
        out = np.zeros(self.size)
        for n, (t, w, slot) in f["rem"].items():
            vals = expm_remainder(t / tc, n) * (w * tc ** (n - 1))
            out += np.bincount(slot, weights=vals, minlength=self.size)
        if f["exp"] is not None:
            ng = len(self._groups)
            coef_a, coef_b = np.zeros(ng), np.zeros(ng)
            x = self.tau0 / tc
            for g, tail in enumerate(self._groups):
                if tail is None:
                    continue
                pair, right = tail
                nb = pair.nb
                scale = -(tc**2) * (-tc) ** nb / self.tau0**nb
                if right:
                    coef_a[g] = scale * pair.r2.exp_sum(False, x) * pair.r1.exp_sum(True, x)
                else:
                    coef_a[g] = (
                        scale * (-1.0) ** nb * pair.r2.exp_sum(True, x) * pair.r1.exp_sum(False, x)
                    )
            if "orders" in f:
                gid, j, w = f["orders"]
                term = w * (-(tc**2) * np.power(-tc, j))
                odd = np.fmod(j, 2.0) != 0.0
                coef_a += np.bincount(gid[~odd], weights=term[~odd], minlength=ng)
                coef_b += np.bincount(gid[odd], weights=term[odd], minlength=ng)
            t, we, wo, slot, gid = f["exp"]
            vals = np.exp(-t / tc) * (we * coef_a[gid] + wo * coef_b[gid])
            out += np.bincount(slot, weights=vals, minlength=self.size)
        if self._lattice:
            k = np.arange(self._kmax + 1, dtype=np.float64) * self.tau0
            gamma = -(tc**2) * expm_remainder(k / tc, 3)
            for start, lags, kernel, count in self._lattice:
                out[start : start + count] = np.convolve(gamma[lags], kernel, mode="valid")
        return out
