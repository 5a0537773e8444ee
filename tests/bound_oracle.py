"""Brute-force QFT bound oracle (test side only, never used by the package).

For every template point and every node of a dense Nichols grid of the nominal loop
``L0 = 10^(m/20)·e^{jφ}``, evaluate the closed-loop magnitude *directly* from its definition
(no quadratic algebra) and mark the node forbidden when the spec fails for any point (for
tracking: when the family's spread ``max|T|/min|T|`` exceeds the allowed ratio).
"""

from __future__ import annotations

import numpy as np


def _closed_loop_violation(kind, L, rel, P, P0, W):
    """Boolean violation of one spec; L (..., K) family loops, W scalar limit."""
    one_plus = 1.0 + L
    if kind == "stability":
        return np.any(np.abs(L) > W * np.abs(one_plus), axis=-1)
    if kind == "sensitivity":
        return np.any(1.0 > W * np.abs(one_plus), axis=-1)
    if kind == "input_disturbance":
        return np.any(np.abs(P) > W * np.abs(one_plus), axis=-1)
    if kind == "control_effort":
        # G = L0/P0 and L0 = L_k / (P_k/P0): |G| = |L_k| / (|rel_k| |P0|)
        G = np.abs(L[..., :1]) / (np.abs(rel[..., :1]) * np.abs(P0))
        return np.any(G > W * np.abs(one_plus), axis=-1)
    if kind == "tracking":
        T = np.abs(L) / np.abs(one_plus)
        return T.max(axis=-1) > W * T.min(axis=-1)
    raise ValueError(f"oracle does not know spec kind {kind!r}")


def oracle_forbidden(templates, spec, phases, mags, chunk=64) -> np.ndarray:
    """Forbidden mask ``(n_omega, n_phase, n_mag)`` on a Nichols grid, by brute force.

    Uses every sample of the templates, and only their raw complex responses and the spec's
    limit (itself checked against closed forms in ``test_specs``).
    """
    phases = np.asarray(phases, float)
    mags = np.asarray(mags, float)
    omega = templates.omega
    active = spec.active(omega)
    lim = spec.limit(omega)
    out = np.zeros((omega.size, phases.size, mags.size), bool)
    g = 10.0 ** (mags / 20.0)
    for i in np.nonzero(active)[0]:
        # from the raw responses, not TemplateSet.relative: a bug there must not move the
        # engine and the oracle together
        rel = templates.response[i] / templates.nominal[i]
        P = templates.response[i]
        P0 = templates.nominal[i]
        for j0 in range(0, phases.size, chunk):
            ph = phases[j0 : j0 + chunk]
            L0 = g[None, :, None] * np.exp(1j * np.radians(ph))[:, None, None]
            L = L0 * rel[None, None, :]
            out[i, j0 : j0 + chunk] = _closed_loop_violation(
                spec.kind, L, rel[None, None, :], P[None, None, :], P0, lim[i]
            )
    return out


def engine_mask(bounds, mags) -> np.ndarray:
    """The engine's forbidden set sampled on the same magnitude grid."""
    m = np.asarray(mags, float)[None, None, :, None]
    lo = bounds.lo[:, :, None, :]
    hi = bounds.hi[:, :, None, :]
    return np.any((m > lo) & (m < hi), axis=-1)


def disagreement_db(bounds, oracle, mags) -> float:
    """Largest dB distance from a grid node where engine and oracle disagree to the
    nearest edge of the engine's forbidden set at that (omega, phase); 0 if they agree."""
    mags = np.asarray(mags, float)
    mine = engine_mask(bounds, mags)
    bad = mine != oracle
    if not bad.any():
        return 0.0
    i, j, k = np.nonzero(bad)
    edges = np.concatenate([bounds.lo[i, j], bounds.hi[i, j]], axis=-1)
    edges = np.where(np.isfinite(edges), edges, np.nan)
    with np.errstate(invalid="ignore"):
        d = np.abs(edges - mags[k][:, None])
    d = np.where(np.isnan(d), np.inf, d).min(axis=1)
    return float(d.max())
