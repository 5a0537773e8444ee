"""The gain solve of the optimiser: forbidden gain intervals, their merge, the Routh tests.

For a controller shape (zeros, poles, damping ratios; unit gain) the loop's phase at every
frequency does not depend on the gain ``kc``, so every constraint of the design becomes a set
of forbidden intervals of ``20 log10 kc``: the bounds at the shape's exact phase, and the
robust-stability circle ``|L/(1+L)| <= μ`` of every member on a dense grid. The smallest
allowed gain is found by merging them (:func:`first_allowed`); family-wide stability, with a
pole margin, is a vectorised Routh test of the characteristic polynomials shifted by that
margin (:func:`taylor_shift`). :class:`GainSearch` does all of it for a whole population of
candidate shapes at once; :mod:`qftlab.design` searches the shapes and verifies the result.

Gains in dB (``20 log10``), frequencies in rad/s, pole margins in 1/s.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from . import bounds as _bounds
from ._poly import polyadd, polymul, polyval, routh_hurwitz

__all__ = ["SEARCH_DENSITY", "GainSearch", "evolve", "first_allowed", "penetration_depth",
           "rs_gain_intervals", "rs_intervals", "taylor_shift"]

#: Points per decade of the search's dense robust-stability grid.
SEARCH_DENSITY = 40


def first_allowed(lo, hi, k0, k_max):
    """Smallest ``k >= k0`` outside every open interval ``(lo, hi)``, per row.

    ``lo, hi`` (..., n) with ``NaN`` for unused slots and ``±inf`` open ends; ``k0``,
    ``k_max`` broadcast to (...). Returns the smallest allowed value (``k0`` or an interval's
    upper end), ``inf`` if none up to ``k_max``.

    The intervals of a row are sorted by their lower ends; the running maximum of the upper
    ends closes a run of overlapping intervals wherever the next lower end lies at or above
    it, so the allowed set is the union of the gaps between runs (open intervals leave their
    end points allowed) and the first gap reaching ``k0`` gives the answer: ``O(n log n)``
    per row, no loop over intervals.
    """
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    unused = np.isnan(lo) | np.isnan(hi) | ~(hi > lo)
    lo = np.where(unused, np.inf, lo)
    hi = np.where(unused, -np.inf, hi)
    order = np.argsort(lo, axis=-1, kind="stable")
    lo = np.take_along_axis(lo, order, axis=-1)
    run_hi = np.maximum.accumulate(np.take_along_axis(hi, order, axis=-1), axis=-1)
    edge = lo.shape[:-1] + (1,)
    a = np.concatenate([np.full(edge, -np.inf), run_hi], axis=-1)
    b = np.concatenate([lo, np.full(edge, np.inf)], axis=-1)
    k0 = np.asarray(k0, float)[..., None]
    start = np.maximum(a, k0)
    out = np.where(b >= start, start, np.inf).min(axis=-1)
    return np.where(out <= np.asarray(k_max, float), out, np.inf)


def penetration_depth(lo, hi, k):
    """Deepest penetration (dB) of the gains ``k`` (..., G) into the intervals (..., n)."""
    d = np.minimum(k[..., :, None] - lo[..., None, :], hi[..., None, :] - k[..., :, None])
    return np.nan_to_num(np.where(d > 0, d, 0.0), nan=0.0).max(axis=-1)


def rs_intervals(L_shape: np.ndarray, mu: float, hull: bool):
    """Forbidden ``20 log10 K`` of ``|L/(1+L)| <= mu`` for loops ``K·L_shape``.

    ``L_shape`` (..., F, M): the shape's loop with every member at F frequencies. With
    ``x = K |L_shape|`` and ``c = cos ∠L_shape`` the spec fails where
    ``(1 − mu²) x² − 2 mu² c x − mu² > 0``: for ``mu > 1`` the interval between two positive
    roots, which exist when ``c < −sqrt(1 − 1/mu²)``. ``hull=True`` returns per frequency the
    hull over members (..., F), a superset of their union (the search's cheap form: the
    extremes are taken before the logarithm, which is monotone); otherwise every member's
    interval (..., F·M), ``NaN`` where a member forbids nothing.
    """
    r2 = L_shape.real ** 2 + L_shape.imag ** 2
    mu2 = mu * mu
    a = 1.0 - mu2
    with np.errstate(divide="ignore", invalid="ignore"):
        # in units of |L_shape|: roots x/r = (mu² cr ± mu sqrt(mu² cr² + (1 − mu²) r²))/(a r²)
        cr = L_shape.real          # c·r
        disc = mu2 * cr * cr + a * r2
        ok = (cr < -math.sqrt(1.0 - 1.0 / mu2) * np.sqrt(r2)) & (disc > 0)
        sq = mu * np.sqrt(np.where(ok, disc, 0.0))
        x_lo = np.where(ok, (mu2 * cr + sq) / (a * r2), np.nan)
        x_hi = np.where(ok, (mu2 * cr - sq) / (a * r2), np.nan)
        if hull:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN frequencies
                return (20 * np.log10(np.nanmin(x_lo, axis=-1)),
                        20 * np.log10(np.nanmax(x_hi, axis=-1)))
        lo, hi = 20 * np.log10(x_lo), 20 * np.log10(x_hi)
    return lo.reshape(lo.shape[:-2] + (-1,)), hi.reshape(hi.shape[:-2] + (-1,))


def rs_gain_intervals(L_shape: np.ndarray, mu: float):
    """Per frequency and member, the forbidden ``20 log10 K`` of ``|L/(1+L)| <= mu``.

    ``L_shape`` (F, M) → ``lo, hi`` (F, M), ``NaN`` where the member forbids nothing (for
    messages: which frequencies a gain violates)."""
    lo, hi = rs_intervals(L_shape[None], mu, hull=False)
    return lo.reshape(L_shape.shape), hi.reshape(L_shape.shape)


def taylor_shift(c: np.ndarray, sigma: float) -> np.ndarray:
    """Coefficients of ``p(s − sigma)`` for rows ``c`` (..., k) of ``p(s)`` (highest first).

    ``p(s)`` has every root left of ``−sigma`` exactly when ``p(s − sigma)`` is Hurwitz, so
    the Routh test of the shifted polynomial is the pole-margin test. Repeated synthetic
    division (Horner), vectorised over the rows.
    """
    c = np.array(c, dtype=float)
    n = c.shape[-1]
    for i in range(n - 1):
        for j in range(1, n - i):
            c[..., j] -= sigma * c[..., j - 1]
    return c


@dataclass
class GainSearch:
    """The gain solve of one structure on one problem, vectorised over candidate shapes."""

    structure: object
    bound: _bounds.Bounds
    P0: np.ndarray          # nominal plant at the design frequencies (F,)
    P_dense: np.ndarray     # members at the dense frequencies (Fd, M)
    dense: np.ndarray       # dense frequencies (Fd,)
    A_num: np.ndarray       # members' numerators (M_s, k) for the stability test
    A_den: np.ndarray
    mu: float
    margin_db: float
    sigma: float            # pole margin, 1/s
    k_range: tuple[float, float]
    min_gain_reduction_db: float | None = None
    omega_range: tuple[float, float] | None = None  # where every root must lie (rad/s)

    def shapes(self, X):
        num, den = self.structure.coefficients(X)
        s_w = 1j * self.bound.omega
        C_w = polyval(num, s_w) / polyval(den, s_w)                     # (S, F)
        C_d = polyval(num, 1j * self.dense) / polyval(den, 1j * self.dense)   # (S, Fd)
        return num, den, C_w, C_d

    def intervals(self, C_w, C_d, hull=True):
        """Forbidden K (dB) of the bounds and of robust stability, widened by the margin."""
        L = C_w * self.P0                                                 # (S, F)
        ph = np.degrees(np.angle(L)).T                                    # (F, S)
        blo, bhi = self.bound.intervals_at(ph)                            # (F, S, w)
        mag = 20 * np.log10(np.abs(L)).T[:, :, None]
        blo = np.moveaxis(blo - mag, 1, 0).reshape(L.shape[0], -1)
        bhi = np.moveaxis(bhi - mag, 1, 0).reshape(L.shape[0], -1)
        rlo, rhi = rs_intervals(C_d[:, :, None] * self.P_dense[None], self.mu, hull)
        m = self.margin_db
        return (np.concatenate([blo, rlo], axis=1) - m, np.concatenate([bhi, rhi], axis=1) + m)

    def characteristics(self, num, den):
        """``(A, B)`` with every member's characteristic polynomial ``A + K B``, shifted by
        the pole margin (rows: candidates × members)."""
        A = polymul(den[:, None, :], self.A_den[None])
        B = polymul(num[:, None, :], self.A_num[None])
        A, B = polyadd(A, 0 * B), polyadd(B, 0 * A)
        return taylor_shift(A, self.sigma), taylor_shift(B, self.sigma)

    def stable(self, A, B, k_db):
        """Every member stable with the pole margin at gains ``k_db`` (S,) (or (S, G))."""
        K = 10.0 ** (np.asarray(k_db, float) / 20.0)
        # a candidate without any allowed gain has k_db = inf: inf × 0 coefficients give NaN
        # rows, which the Routh test counts as not stable (NaN > 0 is False)
        with np.errstate(invalid="ignore"):
            if K.ndim == 1:
                return routh_hurwitz(A + K[:, None, None] * B).all(axis=-1)
            return routh_hurwitz(A[:, None] + K[:, :, None, None] * B[:, None]).all(axis=-1)

    def robust(self, A, B, k_db):
        """Stable at ``k_db`` and, with a gain-reduction margin, at gains down to
        ``k_db − min_gain_reduction_db`` (no conditionally stable loops)."""
        ok = self.stable(A, B, k_db) if A.shape[1] <= 16 else self._stable_probed(A, B, k_db)
        if self.min_gain_reduction_db:
            steps = np.linspace(-self.min_gain_reduction_db, 0.0, 25)
            grid = np.asarray(k_db)[:, None] + steps[None]
            ok &= self.stable(A, B, np.where(np.isfinite(grid), grid, 0.0)).all(axis=1)
        return ok

    def solve(self, X, hull=True):
        """Smallest allowed, stabilising gain (dB) of every candidate (S,), inf if none; and
        the shapes' high-frequency coefficients."""
        num, den, C_w, C_d = self.shapes(X)
        lo, hi = self.intervals(C_w, C_d, hull)
        k_lo, k_hi = self.k_range
        k = first_allowed(lo, hi, k_lo, k_hi)
        A, B = self.characteristics(num, den)
        todo = np.isfinite(k)
        for _ in range(8):
            if not todo.any():
                break
            ok = np.zeros_like(todo)
            ok[todo] = self.robust(A[todo], B[todo], k[todo])
            bad = todo & ~ok
            if not bad.any():
                break
            k[bad] = self._next_stable(A[bad], B[bad], k[bad], k_hi)
            fin = bad & np.isfinite(k)
            k[fin] = first_allowed(lo[fin], hi[fin], k[fin], k_hi)
            todo = fin
        else:
            k[todo] = np.inf
        return k, num[:, 0] / den[:, 0], (lo, hi, A, B)

    def _next_stable(self, A, B, k, k_hi):
        """Smallest gain above ``k`` (dB, per candidate) where the loop is (robustly) stable.

        A 3 dB scan on a subset of the members (:attr:`probe`), bisection to 5e-5 dB on the
        same subset, all vectorised over the candidates, the margin added, then a check with
        every member;
        a candidate that fails it is scanned again with every member (rare). ``inf`` where
        nothing below ``k_hi`` is stable.
        """
        out = np.full(k.shape, np.inf)
        grid = k[:, None] + np.arange(0.0, max(k_hi - float(np.min(k)), 0.0) + 3.0, 3.0)
        sub = self.probe
        ok = self.robust_grid(A[:, sub], B[:, sub], grid) & (grid <= k_hi)
        has = ok.any(axis=1)
        j = np.argmax(ok, axis=1)
        hi_k = np.take_along_axis(grid, j[:, None], 1)[:, 0]
        lo_k = np.where(j > 0, hi_k - 3.0, hi_k)
        for _ in range(16):  # 3 dB / 2**16: 5e-5 dB
            mid = 0.5 * (lo_k + hi_k)
            good = self.robust(A[:, sub], B[:, sub], mid)
            hi_k = np.where(good, mid, hi_k)
            lo_k = np.where(good, lo_k, mid)
        # keep the design's margin to the stability boundary too, not only to the bounds
        out[has] = hi_k[has] + self.margin_db
        fin = np.isfinite(out)
        confirm = np.zeros_like(fin)
        confirm[fin] = self.robust(A[fin], B[fin], out[fin])
        for i in np.flatnonzero(fin & ~confirm):
            g = np.arange(out[i], k_hi + 1.0, 1.0)[None]
            okf = self.robust_grid(A[i:i + 1], B[i:i + 1], g)[0]
            out[i] = g[0, int(np.argmax(okf))] if okf.any() else np.inf
        return out

    def _stable_probed(self, A, B, k_db):
        """:meth:`stable` for every member, testing the probe members first: most unstable
        candidates already fail there."""
        sub = self.probe
        ok = self.stable(A[:, sub], B[:, sub], k_db)
        if ok.any():
            ok[ok] = self.stable(A[ok], B[ok], np.asarray(k_db)[ok])
        return ok

    def robust_grid(self, A, B, grid):
        """:meth:`robust` on a grid of gains per candidate, (S, G) -> (S, G)."""
        S, G = grid.shape
        ok = self.robust(np.repeat(A, G, 0), np.repeat(B, G, 0), grid.ravel())
        return ok.reshape(S, G)

    def objective(self, X):
        """log10 of the high-frequency gain per candidate; infeasible shapes get
        ``1e3`` plus a measure of how far they are from feasible (for the search to climb)."""
        X = np.atleast_2d(X)
        k, hf, (lo, hi, A, B) = self.solve(X)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = k / 20.0 + np.log10(np.abs(hf))
        if self.omega_range is not None:
            # a quadratic factor whose real roots leave the searched range is infeasible
            excess = self.structure.root_excess(X, self.omega_range)
            f = np.where(excess > 0, 1e3 + 10.0 * excess, f)
        bad = ~np.isfinite(f)
        if bad.any():
            # on a 2 dB scan of the gain: how deep it lies inside the forbidden set, plus
            # (on every fifth gain, interpolated) the share of probe members that are
            # unstable there; the least of their sum measures how far the shape is from
            # feasible, so the search can climb towards it
            grid = np.arange(self.k_range[0], self.k_range[1] + 2.0, 2.0)
            n_bad = int(bad.sum())
            depth = penetration_depth(lo[bad], hi[bad], np.broadcast_to(grid, (n_bad,
                                                                           grid.size)))
            coarse = grid[::5]
            sub = self.probe
            K = 10.0 ** (coarse / 20.0)
            ok = routh_hurwitz(A[bad][:, None, sub] + K[None, :, None, None] * B[bad][:, None, sub])
            share = 1.0 - ok.mean(axis=-1)  # (n_bad, coarse)
            share = np.stack([np.interp(grid, coarse, row) for row in share])
            f[bad] = 1e3 + (depth + 50.0 * share).min(axis=1)
        return f

    @property
    def probe(self) -> np.ndarray:
        """About 16 members spread over those of the stability test (scans and penalty)."""
        m = self.A_num.shape[0]
        return np.unique(np.linspace(0, m - 1, min(m, 16)).round().astype(int))


def evolve(objective, box, seed, maxiter, popsize, x0=None, strategy="rand1bin"):
    """Seeded differential evolution over ``box`` with a vectorised objective (the whole
    population is evaluated in one call), Sobol initial population (with ``x0`` in it when
    given), no polish; stops when the population's objective spread falls below 1e-5 of its
    mean (log10 of the gain: 0.002 %).

    The default mutation is ``rand1bin`` (differences added to a random member), not scipy's
    ``best1bin`` (added to the best member). On the textbook problem of
    ``tests/test_textbook.py`` best1bin pulled the whole population into the first basin
    its best member found: seed 2, or popsize 24 instead of 12, ended in a PID with kd 4.673
    instead of 3.548 (a larger budget gave a worse design). rand1bin keeps the population
    spread out and found kd 3.548 for every seed and budget tried.
    """
    return optimize.differential_evolution(
        lambda X: objective(np.asarray(X).T), box, seed=seed, maxiter=maxiter, popsize=popsize,
        tol=1e-5, atol=0.0, polish=False, init="sobol", vectorized=True, updating="deferred",
        x0=x0, strategy=strategy)
