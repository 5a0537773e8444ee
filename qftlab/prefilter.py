"""The prefilter of a loop: ``|Tl| <= |F T_k| <= |Tu|`` for every member of the family.

With the loop ``L_k = G P_k`` fixed, ``|F T_k|`` (``T_k = L_k/(1 + L_k)``) must lie between
the tracking models ``|Tl|`` and ``|Tu|`` for every member: at each frequency ``20 log|F|``
must lie in ``[max_k(Tl_dB − T_k,dB), min_k(Tu_dB − T_k,dB)]``. :func:`design_prefilter`
tries prefilters of unit DC gain by increasing order — real poles and complex pairs, with or
without one real zero (structures of :mod:`qftlab.structures`) — each maximising the worst
margin to that band; the first order that reaches the required margin wins
(:class:`PrefilterDesign`). :func:`prefilter_margin` measures that margin for any given
prefilter (a published one, say).

Frequencies are in rad/s, magnitudes in dB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import optimize

from . import _validate as V
from ._gainsolve import evolve
from ._poly import polyval
from .analysis import family_response
from .controllers import Prefilter, as_controller
from .design import MARGIN_DB, Design, InfeasibleDesignError
from .plant import ParameterSamples, check_frequencies
from .structures import FixedStructure
from .templates import family_members

__all__ = ["MAX_PREFILTER_ORDER", "PrefilterDesign", "design_prefilter", "prefilter_margin"]

#: Highest prefilter order :func:`design_prefilter` tries by default.
MAX_PREFILTER_ORDER = 3


def _prefilter_structures(max_order: int):
    """Prefilter structures by increasing order: real poles and complex pairs, without a
    zero or, from order 2 on, with one real zero (a lead or lag inside the prefilter)."""
    out = []
    for n in range(1, max_order + 1):
        for zeros in (0, 1) if n > 1 else (0,):
            for c in range(0, n // 2 + 1):
                out.append(FixedStructure(
                    zeros=zeros, poles=n - 2 * c, complex_poles=c, zeta_range=(0.2, 1.0),
                    name=f"order {n}: {n - 2 * c} real pole(s), {c} complex pair(s), "
                         f"{zeros} zero(s)"))
    return out


@dataclass(frozen=True)
class PrefilterDesign:
    """Result of :func:`design_prefilter`.

    Attributes
    ----------
    prefilter : Prefilter
    worst_margin_db : float
        Smallest distance (dB) of ``|F T_k|`` to ``|Tl|`` or ``|Tu|`` over members and grid.
    worst_omega : float
        Where it occurs (rad/s).
    worst_side : str
        ``"lower"``, ``"upper"`` or ``"both"`` (the two margins tie within 1e-4 dB).
    omega : numpy.ndarray
        The grid used (rad/s).
    band_db : pandas.DataFrame
        Per grid frequency: the allowed band of ``|F|`` (``f_lo_db``, ``f_hi_db``) and ``F_db``.
    """

    prefilter: Prefilter
    worst_margin_db: float
    worst_omega: float
    worst_side: str
    omega: np.ndarray = field(repr=False)
    band_db: pd.DataFrame = field(repr=False)


def _band(family, controller, tu, tl, omega, samples=None):
    """The allowed band ``[f_lo, f_hi]`` (dB) of ``|F|`` per frequency."""
    G = as_controller(controller).freqresp(omega)
    V.siso_transfer_function(tu, "tu", "the upper tracking model")
    V.siso_transfer_function(tl, "tl", "the lower tracking model")
    L = G[:, None] * family_response(family, omega, samples)
    T_db = 20 * np.log10(np.abs(L / (1 + L)))
    tu_db = 20 * np.log10(np.abs(np.ravel(tu(1j * omega))))
    tl_db = 20 * np.log10(np.abs(np.ravel(tl(1j * omega))))
    return (tl_db[:, None] - T_db).max(axis=1), (tu_db[:, None] - T_db).min(axis=1)


def design_prefilter(family, controller, tu, tl, omega=None, p_range=None,
                     samples: ParameterSamples | None = None, *,
                     max_order: int = MAX_PREFILTER_ORDER, margin_db: float = MARGIN_DB,
                     seed: int = 0) -> PrefilterDesign:
    """The lowest-order prefilter that keeps ``|Tl| <= |F T_k| <= |Tu|`` with margin.

    Parameters
    ----------
    family : TemplateSet or ParametricPlant
        Templates made by :func:`qftlab.templates.templates` (their plant and samples), or a
        plant with ``samples``.
    controller : Design or any controller
        The loop's controller ``G`` (a :class:`~qftlab.design.Design` from
        :func:`~qftlab.design.optimal_controller`, of any structure, or a controller object,
        transfer function or callable).
    tu, tl : control.TransferFunction
        Upper and lower tracking models.
    omega : array_like, optional
        Frequencies (rad/s) where the band must hold; default 50 per decade over the span of
        the templates' design frequencies (a loop designed for tracking at only some of them
        may not meet the spread elsewhere: pass the range the tracking spec covers).
    p_range : (float, float), optional
        Pole frequencies searched (rad/s); default ``(omega[0]/10, 10·omega[-1])``.
    samples : ParameterSamples, optional
        The members; default the templates' samples.
    max_order : int
        Highest order (number of poles) tried: real poles and complex pairs, from order 2 on
        also with one real zero, unit gain at DC; orders are tried from 1 up and the first
        that reaches ``margin_db`` wins (among its kinds, the largest margin over the
        required one).
    margin_db : float
        Required margin (dB) to both edges of the band at every frequency where the band is at
        least ``4·margin_db`` wide; where it is narrower the prefilter need only lie inside.
    seed : int
        Differential-evolution seed.

    Returns
    -------
    PrefilterDesign
        ``prefilter`` is a :class:`~qftlab.controllers.Prefilter` (one or two real poles) or a
        :class:`~qftlab.controllers.Rational` with unit DC gain.

    Raises
    ------
    InfeasibleDesignError
        Where the family's spread of ``|T|`` exceeds ``|Tu|/|Tl|``, naming the frequency and
        by how many dB the loop must move (no prefilter helps there), or when no prefilter up
        to ``max_order`` reaches a non-negative margin (best margin and frequency given).
        Its ``shortfall_db`` and ``omega`` carry that excess or shortfall (dB, positive) and
        frequency (rad/s).
    """
    if isinstance(controller, Design):
        controller = controller.controller
    plant, smp = family_members(family, samples)
    if omega is None:
        w_t = getattr(family, "omega", None)
        if w_t is None or np.min(w_t) == np.max(w_t):
            raise ValueError("omega: give the frequencies (rad/s) where the band must hold "
                             "(the family has no span of design frequencies to default to)")
        lo, hi = float(np.min(w_t)), float(np.max(w_t))
        w = np.logspace(math.log10(lo), math.log10(hi), int(50 * math.log10(hi / lo)) + 1)
    else:
        w = check_frequencies(omega)
    if w.size < 2:
        raise ValueError("omega must hold at least two positive frequencies (rad/s)")
    max_order = V.integer(max_order, "max_order", minimum=1)
    margin_db = V.real(margin_db, "margin_db", nonnegative=True, unit="(dB)")
    seed = V.integer(seed, "seed", minimum=0)
    pr = ((float(w[0]) / 10.0, 10.0 * float(w[-1])) if p_range is None
          else V.interval(p_range, "p_range", positive=True, unit=" (rad/s)"))
    f_lo, f_hi = _band(plant, controller, tu, tl, w, smp)
    bad = f_lo > f_hi
    if bad.any():
        i = int(np.argmax(f_lo - f_hi))
        raise InfeasibleDesignError(
            f"tracking: the family's spread of |T| exceeds |Tu|/|Tl| by {f_lo[i] - f_hi[i]:.3g} "
            f"dB at omega={w[i]:.4g} rad/s (and at {int(bad.sum())} of {w.size} frequencies "
            "in all); no prefilter can fix it: the loop must reduce the spread there by that "
            "much", shortfall_db=float(f_lo[i] - f_hi[i]), omega=float(w[i]))
    s = 1j * w

    # the margin asked at each frequency: margin_db where the band is at least 4 margin_db
    # wide; where it is narrower (Tu/Tl -> 1 at low frequency) only to lie inside it
    target = np.where(f_hi - f_lo >= 4.0 * margin_db, margin_db, 0.0)

    def margin(struct, X):
        num, den = struct.coefficients(X)
        F = (den[:, -1] / num[:, -1])[:, None] * polyval(num, s) / polyval(den, s)
        F_db = 20 * np.log10(np.abs(F))
        return (np.minimum(F_db - f_lo, f_hi - F_db) - target).min(axis=1)

    best = None  # (margin, structure, x) of the best order tried so far
    for order in range(1, max_order + 1):
        for struct in [t for t in _prefilter_structures(max_order)
                       if t.poles + 2 * t.complex_poles == order]:
            box = struct.box(pr)
            de = evolve(lambda X, t=struct: -margin(t, X), box, seed, 60, 15,
                        strategy="best1bin")
            pol = optimize.minimize(lambda v, t=struct: -float(margin(t, v[None])[0]), de.x,
                                    method="Nelder-Mead", bounds=box,
                                    options={"xatol": 1e-7, "fatol": 1e-10, "maxiter": 600})
            x = np.asarray(pol.x if pol.fun < de.fun else de.x, float)
            m = float(margin(struct, x[None])[0])
            if best is None or m > best[0]:
                best = (m, struct, x)
        if best[0] >= 0:
            break
    m, struct, x = best
    if m < 0:
        num, den = struct.coefficients(x[None])
        F_db = 20 * np.log10(np.abs((den[0, -1] / num[0, -1])
                                    * polyval(num, s)[0] / polyval(den, s)[0]))
        short = np.minimum(F_db - f_lo, f_hi - F_db) - target
        i = int(np.argmin(short))
        raise InfeasibleDesignError(
            f"tracking: no prefilter up to order {max_order} keeps |F T| inside "
            f"[|Tl|, |Tu|] with {margin_db:g} dB margin (inside it where it is narrower than "
            f"{4 * margin_db:g} dB) on {w[0]:.3g}..{w[-1]:.3g} rad/s: the best falls {-m:.3g} dB "
            "short at "
            f"omega={w[i]:.4g} rad/s, where the band is {f_hi[i] - f_lo[i]:.3g} dB wide; the "
            "loop must reduce the family's spread of |T| there (more loop gain) or the "
            "tracking models must allow more", shortfall_db=-m, omega=float(w[i]))
    num, den = struct.coefficients(x[None])
    kc = float(den[0, -1] / num[0, -1])
    pre = struct.controller(x, kc)
    if not (pre.zeros or pre.complex_poles) and len(pre.poles) <= 2:
        p = sorted(pre.poles)
        pre = Prefilter(float(p[0]), float(p[1]) if len(p) > 1 else math.inf)
    F_db = 20 * np.log10(np.abs(pre.freqresp(w)))
    lower, upper = F_db - f_lo, f_hi - F_db
    k = int(np.argmin(np.minimum(lower, upper)))
    return PrefilterDesign(pre, float(min(lower[k], upper[k])), float(w[k]),
                           _side(lower[k], upper[k]), w,
                           pd.DataFrame({"omega": w, "f_lo_db": f_lo, "f_hi_db": f_hi,
                                         "F_db": F_db}))


def prefilter_margin(family, controller, prefilter, tu, tl, omega,
                     samples: ParameterSamples | None = None) -> dict:
    """Worst margin (dB) of ``|Tl| <= |F T_k| <= |Tu|`` over members on a grid (rad/s).

    Parameters
    ----------
    family : TemplateSet or ParametricPlant
        Templates made by :func:`qftlab.templates.templates` (their plant and samples), or a
        plant with ``samples``.
    controller, prefilter : PID, LagLead, Prefilter, SISO TransferFunction or callable f(s)
        ``G`` and ``F``.
    tu, tl : control.TransferFunction
        Upper and lower tracking models.
    omega : array_like
        The grid, rad/s.
    samples : ParameterSamples, optional
        The members; default the templates' samples (``plant.grid(11)`` for a plant).

    Returns
    -------
    dict
        ``worst_margin_db`` (negative: a member leaves the band), ``worst_omega`` (rad/s)
        and ``worst_side`` (``"lower"``, ``"upper"`` or ``"both"``).
    """
    w = check_frequencies(omega)
    F_resp = as_controller(prefilter, "prefilter").freqresp(w)
    f_lo, f_hi = _band(family, controller, tu, tl, w, samples)
    F = 20 * np.log10(np.abs(F_resp))
    lower, upper = F - f_lo, f_hi - F
    k = int(np.argmin(np.minimum(lower, upper)))
    return {"worst_margin_db": float(min(lower[k], upper[k])), "worst_omega": float(w[k]),
            "worst_side": _side(lower[k], upper[k])}


def _side(lower: float, upper: float) -> str:
    """Which edge of the band is nearest; ``"both"`` when they tie within 1e-4 dB (the
    optimum of :func:`design_prefilter` balances them)."""
    if abs(lower - upper) < 1e-4:
        return "both"
    return "lower" if lower < upper else "upper"
