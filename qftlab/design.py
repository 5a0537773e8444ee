"""Automatic loop shaping: the optimal controller of any structure, verified; the prefilter.

**Optimal controller** (:func:`optimal_controller`; :func:`optimal_pid` is its PID case).
Horowitz's optimum is the loop with the smallest high-frequency gain that meets every bound.
Like is compared with like: for a controller of relative degree ``r`` the gain minimised is
``lim_{s→∞} s^r G(s)`` (``kd`` of an ideal PID, ``r = −1``; ``kp + kd/tau`` of a filtered
PID, ``r = 0``; ``kc`` of ``kc (s + z)/((s + p1)(s + p2))``, ``r = 1``), and ``|G(jω)|`` is
reported at a stated high frequency so that structures of different relative degree can be
compared too. The structures are those of :mod:`qftlab.structures`
(:class:`~qftlab.structures.PIDStructure`, :class:`~qftlab.structures.FixedStructure`).

The search is split in two. The *shape* (zero and pole frequencies, damping ratios, on a log
scale) is searched globally by seeded differential evolution, a whole population per call.
For a shape the *gain* is solved, not searched (:mod:`qftlab._gainsolve`): every constraint is
a set of forbidden gain intervals — the bounds at the shape's exact phase and the
robust-stability circle of every outline member on a dense grid — widened by ``margin_db``
so the design lies strictly inside every limit; the smallest allowed gain at which every
member is stable with a pole margin is taken. The best shape is polished, its gain solved
exactly, and the design **verified** by :func:`qftlab.verify.verify_design` over the whole
frequency axis (up to a hundred times past the highest crossover), at every bound's exact
phase and by every member's closed-loop poles. A design that fails is never returned: the
search grid is extended over the failing frequencies and the search runs again, or
:class:`InfeasibleDesignError` names the spec, the frequency and the amount.

**Prefilter** (:func:`design_prefilter`). With the loop fixed, ``|F T_k|`` must lie between
``|Tl|`` and ``|Tu|`` for every member: at each frequency ``20 log|F|`` must lie in
``[max_k(Tl_dB − T_k,dB), min_k(Tu_dB − T_k,dB)]``. Prefilters of unit DC gain are tried by
increasing order — real poles and complex pairs, with or without one real zero — each
maximising the worst margin to that band; the first order that reaches the required margin
wins.

**The design document** (``data/design.json``): :func:`loop_record` and
:func:`design_document` write it, one record per loop under ``"loops"``, and
:func:`read_design` reads the controllers and prefilters back.

Frequencies are in rad/s, magnitudes in dB, gains in the plant's units.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import optimize

from . import _validate as V
from ._gainsolve import (
    SEARCH_DENSITY,
    GainSearch,
    evolve,
    first_allowed,
    penetration_depth,
    rs_gain_intervals,
)
from ._poly import polyadd, polyval
from .analysis import (
    bounds_set,
    family_response,
    gain_margins,
    robust_stability_peak,
    stability_summary,
    step_envelopes,
    step_summary,
)
from .bounds import compute_all
from .controllers import (
    PID,
    FilteredPID,
    LagLead,
    Prefilter,
    Rational,
    as_controller,
)
from .plant import ParameterSamples, ParametricPlant, check_frequencies
from .structures import FixedStructure, PIDStructure
from .templates import TemplateSet, family_members
from .templates import templates as make_templates
from .verify import POLE_MARGIN, Verification, stability_limit, verify_design

__all__ = [
    "MARGIN_DB",
    "MAX_PREFILTER_ORDER",
    "Design",
    "InfeasibleDesignError",
    "PIDDesign",
    "PrefilterDesign",
    "StepChoice",
    "choose_by_steps",
    "assess",
    "design_document",
    "design_prefilter",
    "loop_record",
    "optimal_controller",
    "optimal_pid",
    "prefilter_margin",
    "read_design",
]

#: Members of the first search round (the outline thinned evenly to about this many).
SEARCH_MEMBERS = 96
#: Default gain margin (dB) kept to every bound and to the robust-stability circle of every
#: member: the design lies strictly inside, so a denser grid than the search's does not find
#: it on a limit.
MARGIN_DB = 0.1


class InfeasibleDesignError(ValueError):
    """No controller of the requested structure meets the specifications."""


def _range(value, name: str, positive: bool = False, unit: str = "") -> tuple[float, float]:
    """``(lo, hi)``, finite, ``lo < hi`` (and ``lo > 0`` if ``positive``)."""
    if not isinstance(value, (list, tuple, np.ndarray)) or (isinstance(value, np.ndarray)
                                                             and value.ndim == 0):
        raise TypeError(f"{name} must be a pair (lo, hi){unit}, got {type(value).__name__}")
    if len(value) != 2:
        raise ValueError(f"{name} must be a pair (lo, hi){unit}, got {len(value)} values")
    lo, hi = (V.real(v, name, unit=unit) for v in value)
    if not (lo < hi and (lo > 0 or not positive)):
        raise ValueError(f"{name} must be (lo, hi) with {'0 < ' if positive else ''}lo < hi"
                         f"{unit}, got {tuple(value)!r}")
    return lo, hi


# ---------------------------------------------------------------------- the optimiser
@dataclass(frozen=True)
class Design:
    """Result of :func:`optimal_controller` (and :func:`optimal_pid`).

    Attributes
    ----------
    controller : PID, FilteredPID or Rational
        The optimal controller of the structure.
    structure : FixedStructure
        The structure searched.
    high_frequency_gain : float
        ``lim_{s→∞} s^r G(s)`` for the relative degree ``r`` (``kd`` of an ideal PID, ``kc``
        of a rational controller): the quantity minimised, like with like within one
        relative degree.
    relative_degree : int
    omega_hf : float
        The stated high frequency (rad/s) of :attr:`gain_at_omega_hf`.
    gain_at_omega_hf : float
        ``|G(j omega_hf)|``: compares structures of different relative degree.
    margins : pandas.DataFrame
        Exact margins (dB) of the nominal loop per design frequency, combined and per spec.
    verification : Verification
        The independent check the design passed before it was returned.
    margin_db : float
        The margin kept to every bound and to the robust-stability circle in the search.
    info : dict
        Search details: seed, generations, evaluations, rounds (each round extends the
        dense grid where the verification found |T| too large), seconds, grid sizes.
    templates : TemplateSet or None
        The templates the design was verified on (with the design frequencies that a band
        spec added, if any).
    bounds : dict or None
        Their bounds (a :func:`qftlab.bounds.compute_all` result).
    """

    controller: object
    structure: object
    high_frequency_gain: float
    relative_degree: int
    omega_hf: float
    gain_at_omega_hf: float
    margins: pd.DataFrame = field(repr=False)
    verification: Verification = field(repr=False)
    margin_db: float = MARGIN_DB
    info: dict = field(default_factory=dict, repr=False)
    templates: TemplateSet | None = field(default=None, repr=False, compare=False)
    bounds: dict | None = field(default=None, repr=False, compare=False)

    @property
    def robust_stability_peak(self) -> float:
        """Worst ``|L_k/(1+L_k)|`` over the members on the verification's dense grid."""
        return self.verification.robust_stability_peak

    @property
    def max_pole_real(self) -> tuple[float, float]:
        """Largest closed-loop pole real part (1/s): (nominal loop, worst member)."""
        v = self.verification
        return v.nominal_max_pole_real, v.max_pole_real

    @property
    def on_bound(self) -> np.ndarray:
        """Design frequencies where the loop lies within 0.05 dB of its required margin."""
        m = self.margins
        return m["omega"].to_numpy()[np.abs(m["margin_db"].to_numpy() - self.margin_db) < 0.05]

    @property
    def pid(self) -> PID:
        """The controller as an ideal :class:`~qftlab.controllers.PID`.

        Raises
        ------
        TypeError
            The controller is not an ideal PID (a filtered PID or a rational controller):
            use :attr:`controller`.
        """
        if not isinstance(self.controller, PID):
            raise TypeError(f"the design is a {type(self.controller).__name__}, not an ideal "
                            "PID; use .controller")
        return self.controller


def _sources(search: GainSearch, bset: dict, X, k: float) -> list[str]:
    """Specs and frequencies whose forbidden gain intervals (widened by the margin) contain
    ``k`` (dB) for the shape ``X`` (one row)."""
    num, den, C_w, C_d = search.shapes(X)
    L = C_w[0] * search.P0
    ph = np.degrees(np.angle(L))
    mag = 20 * np.log10(np.abs(L))
    out = []
    for name, b in bset.items():
        if name == "combined":
            continue
        lo, hi = b.intervals_at(ph)
        lo, hi = lo - mag[:, None] - search.margin_db, hi - mag[:, None] + search.margin_db
        with np.errstate(invalid="ignore"):
            hit = ((lo < k) & (k < hi)).any(axis=1)
        for i in np.flatnonzero(hit):
            out.append(f"{name} at omega={b.omega[i]:g} rad/s")
    rlo, rhi = rs_gain_intervals(C_d[0][:, None] * search.P_dense, search.mu)
    with np.errstate(invalid="ignore"):
        hit = (((rlo - search.margin_db) < k) & (k < (rhi + search.margin_db))).any(axis=1)
    if hit.any():
        w = search.dense[hit]
        out.append(f"|L/(1+L)| <= {search.mu:g} at omega={w[0]:.4g}"
                   + (f"..{w[-1]:.4g}" if w.size > 1 else "") + " rad/s")
    return out


def _diagnose(search: GainSearch, bset: dict, x) -> str:
    """Why the best shape found meets no spec set: which spec, where, and by how much."""
    X = np.atleast_2d(x)
    num, den, C_w, C_d = search.shapes(X)
    lo, hi = search.intervals(C_w, C_d, hull=True)
    k_lo, k_hi = search.k_range
    k_need = float(first_allowed(lo, hi, k_lo, k_hi)[0])
    A, B = search.characteristics(num, den)
    grid = np.arange(k_lo, k_hi + 0.5, 0.5)
    stable = search.robust_grid(A, B, grid[None])[0]
    if np.isfinite(k_need):
        # the bounds allow a gain, but no allowed gain is stable for every member; walk the
        # chain of forbidden intervals from the bottom of the range to name what pushes the
        # gain up first (the root) and last
        chain, k = [], k_lo
        while k < k_need:
            inside = (lo[0] < k) & (k < hi[0])
            if not inside.any():
                break
            chain.append(_sources(search, bset, X, k + 1e-3))
            k = float(hi[0][inside].max())
        why = [*chain[0], *chain[-1]] if chain else []
        why = list(dict.fromkeys(why))
        if stable.any():
            top, bottom = float(grid[stable].max()), float(grid[stable].min())
            rng = (f"every sampled member is stable only for 20log10 kc in "
                   f"[{bottom:.1f}, {top:.1f}] dB")
        else:
            rng = "no gain in the search range makes every sampled member stable"
        return (f"{', '.join(why[:4]) or 'the bounds'} need 20log10 kc >= {k_need:.1f} dB, "
                f"and {rng} (poles left of -{search.sigma:.3g} 1/s): short by "
                f"{k_need - (float(grid[stable].max()) if stable.any() else k_lo):.3g} dB")
    depth = penetration_depth(lo, hi, grid[None])[0]
    k = float(grid[int(np.argmin(depth))])
    why = _sources(search, bset, X, k)
    return (f"no gain meets the bounds together: the least violating one "
            f"(20log10 kc = {k:.1f} dB) still lies {float(depth.min()):.3g} dB inside "
            f"{', '.join(why[:4]) or 'the combined bound'}")


def optimal_controller(templates: TemplateSet, bounds, plant, structure, *,
                       margin_db: float = MARGIN_DB, stability_margin: float | None = None,
                       omega_hf: float | None = None, zero_range=None,
                       gain_range_db=(-100.0, 250.0), min_gain_reduction_db=None,
                       pole_margin: float | None = None, dense_omega=None, seed: int = 0,
                       maxiter: int = 40, popsize: int = 12, polish: bool = True,
                       rounds: int = 3) -> Design:
    """The controller of a structure with the smallest high-frequency gain meeting the specs.

    Parameters
    ----------
    templates : TemplateSet
        Templates at the design frequencies, made from ``plant`` (their samples are the
        family's members).
    bounds : dict of str -> Bounds
        A :func:`qftlab.bounds.compute_all` result of these templates (exact bounds: they
        keep their source).
    plant : ParametricPlant
        The rational plant (:meth:`~qftlab.plant.ParametricPlant.rational`) the templates
        were made from: its coefficients give every member's closed-loop poles.
    structure : FixedStructure or PIDStructure
        The controller structure, e.g. ``PIDStructure()`` (eq. 9, real or complex zeros),
        ``PIDStructure(zeros="real")`` (eq. 11), ``PIDStructure(derivative_filter="free")``,
        ``FixedStructure(zeros=1, poles=2)``, ``FixedStructure.lead()``.
    margin_db : float
        Gain margin (dB) kept to every bound and to the robust-stability circle of every
        member (default :data:`MARGIN_DB`): the design is strictly inside, so it still passes
        on a denser grid than it was designed on.
    stability_margin : float, optional
        ``μ > 1`` of ``|L/(1+L)| <= μ`` at all frequencies; default from the robust-stability
        bound in ``bounds``.
    omega_hf : float, optional
        Frequency (rad/s) at which ``|G(jω)|`` is reported; default ten times the highest
        design frequency.
    zero_range : (float, float), optional
        Range of the zero and pole frequencies searched (rad/s), every root of the
        controller's factors inside it; default a tenth of the lowest to a hundred times the
        highest design frequency.
    gain_range_db : (float, float)
        Range of ``20 log10 kc`` searched.
    min_gain_reduction_db : float, optional
        Require stability also for every gain down to this many dB below the design's
        (excludes conditionally stable loops); default none.
    pole_margin : float, optional
        Closed-loop poles must lie left of ``-pole_margin`` (1/s); default
        :data:`~qftlab.verify.POLE_MARGIN` times the lowest design frequency.
    dense_omega : array_like, optional
        Frequencies (rad/s) added to the search's robust-stability grid (which by default
        has :data:`~qftlab._gainsolve.SEARCH_DENSITY` points per decade from a tenth of the
        lowest to ten times the highest design frequency).
    seed, maxiter, popsize : int
        Differential evolution (seeded, so reproducible).
    polish : bool
        Nelder–Mead polish of the best shape.
    rounds : int
        Searches at most; after a round whose design fails the verification on the dense
        grid, the search grid is extended to cover the failing frequencies.

    Returns
    -------
    Design
        A design that passed :func:`verify_design`.

    Raises
    ------
    InfeasibleDesignError
        No controller of the structure meets the specs: the message names the spec, the
        frequency and by how much.

    Notes
    -----
    The shape (zeros, poles, damping ratios; log-scaled) is searched globally by seeded
    differential evolution, its whole population evaluated at once. For each shape the gain
    is solved, not searched: the loop's phase at each frequency does not depend on ``kc``,
    so every constraint is a set of forbidden intervals of ``20 log10 kc``: the bounds at
    the shape's exact phase (:meth:`~qftlab.bounds.Bounds.intervals_at`), the
    robust-stability circle of every outline member on a dense grid (hull over members in
    the search; exact at the end), both widened by ``margin_db``. The smallest allowed gain
    is found by merging the intervals; if some member is unstable there (Routh test of the
    characteristic polynomials shifted by the pole margin) the gain is raised to the
    stability boundary (scan, bisection) and past the intervals again. The best shape is
    polished by Nelder–Mead, its gain solved exactly, and the design verified
    (:func:`verify_design`) before it is returned.
    """
    t_start = time.perf_counter()
    struct = _structure_arg(structure)
    if isinstance(struct, PIDStructure) and struct.kind == "pid" and struct.zero_kind == "any":
        # eq. 9's PID: its two zeros are real or a complex pair. Each kind is searched in
        # its own well-scaled coordinates (two zero frequencies; frequency and damping
        # below 1) and the better design is kept.
        kw = dict(margin_db=margin_db, stability_margin=stability_margin, omega_hf=omega_hf,
                  zero_range=zero_range, gain_range_db=gain_range_db,
                  min_gain_reduction_db=min_gain_reduction_db, pole_margin=pole_margin,
                  dense_omega=dense_omega, seed=seed, maxiter=maxiter, popsize=popsize,
                  polish=polish, rounds=rounds)
        found, errors = [], []
        for kind in ("real", "complex"):
            try:
                found.append(optimal_controller(
                    templates, bounds, plant,
                    PIDStructure("pid", zeros=kind, derivative_filter=struct.derivative_filter),
                    **kw))
                # the second kind starts from the design frequencies the first one added
                templates, bounds = found[-1].templates, found[-1].bounds
            except InfeasibleDesignError as exc:
                errors.append(f"{kind} zeros: {exc}")
        if not found:
            raise InfeasibleDesignError("; ".join(errors))
        best = min(found, key=lambda d: d.high_frequency_gain)
        info = dict(best.info, structure=struct.describe(), zeros=(
            "real" if best.structure.zero_kind == "real" else "complex"),
            alternatives={d.structure.zero_kind: d.high_frequency_gain for d in found},
            alternative_designs={d.structure.zero_kind: d for d in found},
            seconds=time.perf_counter() - t_start)
        return dataclasses.replace(best, structure=struct, info=info)
    V.instance(templates, TemplateSet, "templates", "a qftlab.templates.TemplateSet")
    bset = bounds_set(bounds)
    comb = bset["combined"]
    if comb.omega.shape != templates.omega.shape or not np.allclose(comb.omega, templates.omega):
        raise ValueError("bounds and templates must share the design frequencies")
    if not getattr(comb, "exact", False):
        raise ValueError("bounds must keep their source (computed by compute_all here, not "
                         "read from a file): the gain solve evaluates them at exact phases")
    margin_db = V.real(margin_db, "margin_db", nonnegative=True, unit="(dB)")
    if margin_db > 60:
        raise ValueError(f"margin_db must be at most 60 dB, got {margin_db!r}")
    gain_range_db = _range(gain_range_db, "gain_range_db", unit=" (dB)")
    if gain_range_db[0] < -400 or gain_range_db[1] > 400:
        raise ValueError(f"gain_range_db must lie within ±400 dB, got {gain_range_db}")
    seed = V.integer(seed, "seed", minimum=0)
    maxiter = V.integer(maxiter, "maxiter", minimum=1)
    popsize = V.integer(popsize, "popsize", minimum=2)
    rounds = V.integer(rounds, "rounds", minimum=1)
    if maxiter > 10**5 or popsize > 10**3 or rounds > 20:
        raise ValueError(f"maxiter (<= 1e5), popsize (<= 1000) or rounds (<= 20) too large: "
                         f"{maxiter}, {popsize}, {rounds}")
    if min_gain_reduction_db is not None:
        min_gain_reduction_db = V.real(min_gain_reduction_db, "min_gain_reduction_db",
                                       positive=True, unit="(dB)")
    for name, b in bset.items():
        if name != "combined" and b.infeasible.any():
            raise InfeasibleDesignError(
                f"spec {name!r} cannot be met at omega = "
                f"{', '.join(f'{w:g}' for w in b.infeasible_omega)} rad/s by any loop")
    if comb.infeasible.any():
        raise InfeasibleDesignError(
            f"the specs {list(comb.specs)} together cannot be met at omega = "
            f"{', '.join(f'{w:g}' for w in comb.infeasible_omega)} rad/s by any loop")
    mu = stability_limit(bset) if stability_margin is None else V.real(
        stability_margin, "stability_margin")
    if not mu > 1:
        raise ValueError(f"stability_margin must be > 1, got {mu}")
    fam_plant, smp = family_members(templates)
    plant = _plant_arg(plant, fam_plant, templates)
    w = templates.omega
    sigma = POLE_MARGIN * float(w.min()) if pole_margin is None else V.real(
        pole_margin, "pole_margin", nonnegative=True, unit="(1/s)")
    omega_hf = 10.0 * float(w.max()) if omega_hf is None else V.real(
        omega_hf, "omega_hf", positive=True, unit="(rad/s)")
    zr = ((float(w.min()) / 10.0, 100.0 * float(w.max())) if zero_range is None
          else _range(zero_range, "zero_range", True, " (rad/s)"))
    if zr[0] < 1e-9 or zr[1] > 1e9:
        origin = ("" if zero_range is not None else
                  " (the default, a tenth of the lowest to a hundred times the highest design "
                  "frequency omega of the templates: give zero_range or design frequencies "
                  "within 1e-8..1e7 rad/s)")
        raise ValueError(f"zero_range must lie within [1e-9, 1e9] rad/s, got {zr}{origin}")
    # the members of the search: the outline when the sampling traces one (the closed-loop
    # magnitudes of a template region peak on its outline), else every sample; the first
    # round thins them to about SEARCH_MEMBERS (the verification checks every sample)
    if templates.boundary is not None:
        outline = np.asarray(templates.boundary)
    else:
        # a sampled cloud: the members on the convex hull of some template (the extremes of
        # every closed-loop magnitude that the hull reaches), with the nominal
        outline = np.unique(np.concatenate(
            [templates.outline_indices(i) for i in range(len(templates))]))
    num, den = plant.coefficients(smp)
    n0, d0 = plant.nominal_coefficients()
    dense = np.logspace(math.log10(w.min() / 10.0), math.log10(10.0 * w.max()),
                        int(SEARCH_DENSITY * math.log10(100.0 * w.max() / w.min())) + 1)
    if dense_omega is not None:
        extra = check_frequencies(dense_omega, name="dense_omega")
        if extra.min() < 1e-9 or extra.max() > 1e9:
            raise ValueError("dense_omega must lie within [1e-9, 1e9] rad/s")
        dense = np.union1d(dense, extra)
    V.instance(polish, (bool, np.bool_), "polish", "True or False")
    box = struct.box(zr)
    nfev = 0
    history = []
    added = []
    x_prev = None
    stride = max(1, math.ceil(outline.size / SEARCH_MEMBERS))
    members = outline[::stride]
    generations = 0
    for round_ in range(1, rounds + 1):
        stab_num = np.vstack([polyadd(n0[None], 0 * num[:1]),
                              polyadd(num[members], 0 * n0[None])])
        stab_den = np.vstack([polyadd(d0[None], 0 * den[:1]),
                              polyadd(den[members], 0 * d0[None])])
        sub = ParameterSamples({k: v[members] for k, v in smp.values.items()}, "points")
        search = GainSearch(struct, comb, templates.nominal, plant.freqresp(dense, sub), dense,
                            stab_num, stab_den, mu, margin_db, sigma,
                            (float(gain_range_db[0]), float(gain_range_db[1])),
                            min_gain_reduction_db, zr)
        fx = np.inf
        if x_prev is not None:
            # a later round starts where the last one ended: the refined grid moves the
            # optimum a little, not to another region
            x = x_prev
            fx = float(search.objective(x[None])[0])
        if fx >= 1e3:
            de = evolve(search.objective, box, seed, maxiter, popsize, x_prev)
            nfev += int(de.nfev) * popsize * len(box)
            generations += int(de.nit)
            x, fx = np.asarray(de.x, float), float(de.fun)
        if fx >= 1e3:
            raise InfeasibleDesignError(
                f"no {struct.label} controller meets every spec: "
                f"{_diagnose(search, bset, x)}")
        if polish:
            pol = optimize.minimize(lambda v, g=search: float(g.objective(v[None])[0]), x,
                                    method="Nelder-Mead", bounds=box,
                                    options={"xatol": 1e-5, "fatol": 1e-8, "maxiter": 200})
            nfev += int(pol.nfev)
            if pol.fun < fx:
                x = np.asarray(pol.x, float)
        k, hf, _ = search.solve(x[None], hull=False)
        if not np.isfinite(k[0]):
            k, hf, _ = search.solve(x[None], hull=True)
        kc = float(10.0 ** (k[0] / 20.0) * hf[0])
        ctrl = struct.controller(x, kc)
        x_prev = x
        check = verify_design(ctrl, templates, bset, stability_margin=mu,
                              margin_db=margin_db, pole_margin=sigma,
                              rs_margin_db=margin_db / 2)
        history.append({"round": round_, "high_frequency_gain": kc,
                        "dense_points": int(dense.size), "passed": check.passed,
                        "failures": check.message()})
        if check.passed:
            G = as_controller(ctrl)
            kind = PIDDesign if isinstance(ctrl, (PID, FilteredPID)) else Design
            return kind(
                controller=ctrl, structure=struct, high_frequency_gain=kc,
                relative_degree=struct.relative_degree, omega_hf=omega_hf,
                gain_at_omega_hf=float(np.abs(G.freqresp(np.array([omega_hf])))[0]),
                margins=check.margins, verification=check, margin_db=margin_db,
                templates=templates, bounds=bset,
                info={"seed": seed, "generations": generations, "evaluations": nfev,
                      "rounds": history, "seconds": time.perf_counter() - t_start,
                      "search_members": int(members.size), "members": int(len(smp)),
                      "search_dense_points": int(dense.size), "stability_margin": mu,
                      "added_design_frequencies": sorted(added),
                      "pole_margin": sigma, "structure": struct.describe()})
        # search again where the verification found a violation: |T| too large between the
        # search's grid points -> a denser and wider grid, refined around those frequencies,
        # and the worst member among the search's members (the thinned outline may miss
        # it); a band spec violated between the design frequencies -> those frequencies
        # become design frequencies (templates and bounds computed there too)
        rs_bad = [f["omega"] for f in check.failures if f["spec"].startswith("stability")
                  and np.isfinite(f["omega"])]
        worst_members = [f["member"] for f in check.failures if f.get("member") is not None]
        members = np.union1d(members, np.asarray(worst_members, dtype=int))
        band_bad = [f["omega"] for f in check.failures if f["spec"].endswith("(dense)")
                    and not f["spec"].startswith("stability")]
        if not rs_bad and not band_bad:
            raise InfeasibleDesignError(
                f"the best {struct.label} found fails its verification: {check.message()}")
        if rs_bad:
            # wider up to ten times the failures and the crossover, at the same density,
            # and 200 points per decade within 30 % of each failure
            lo = min(float(dense[0]), min(rs_bad) / 10.0)
            hi = max(float(dense[-1]), 10.0 * max(rs_bad), 10.0 * check.crossover)
            dense = np.union1d(dense, np.logspace(
                math.log10(lo), math.log10(hi), int(SEARCH_DENSITY * math.log10(hi / lo)) + 1))
            dense = np.union1d(dense, np.concatenate(
                [np.geomspace(wb / 1.3, wb * 1.3, 47) for wb in rs_bad]))
        if band_bad:
            templates, bset, comb = _add_design_frequencies(templates, bset, plant, smp,
                                                            band_bad)
            w = templates.omega
            added.extend(band_bad)
    raise InfeasibleDesignError(
        f"no {struct.label} controller passes the verification after {rounds} rounds: "
        f"{history[-1]['failures']}")


def _add_design_frequencies(templates: TemplateSet, bset: dict, plant, samples, omega):
    """Templates and bounds of the same specs with frequencies ``omega`` (rad/s) added."""
    specs = [b.source.spec for name, b in bset.items()
             if name != "combined" and b.source is not None]
    if len(specs) != len(bset) - 1:
        raise InfeasibleDesignError("a band spec fails between the design frequencies, and "
                                    "the bounds keep no source to recompute them there")
    w = np.union1d(templates.omega, np.asarray(omega, dtype=float))
    tpl = make_templates(plant, w, samples)
    new = compute_all(tpl, specs)
    return tpl, new, new["combined"]


def _structure_arg(structure, name: str = "structure"):
    if isinstance(structure, str):
        V.choice(structure, name, ("pid", "pi", "pd"))
        return PIDStructure(structure)
    return V.instance(structure, FixedStructure, name,
                      "a FixedStructure or PIDStructure (qftlab.structures), or 'pid', "
                      "'pi', 'pd'")


def _plant_arg(plant, fam_plant, templates):
    V.instance(plant, ParametricPlant, "plant", "a qftlab.plant.ParametricPlant")
    if not plant.has_coefficients:
        raise ValueError("plant must know its coefficients for the closed-loop poles: build "
                         "it with ParametricPlant.rational(builder, parameters)")
    if plant is not fam_plant:
        check = plant.nominal_response(templates.omega)
        if not np.allclose(check, templates.nominal, rtol=1e-9, atol=0):
            raise ValueError("plant is not the plant of templates (its nominal response "
                             "differs); pass the plant the templates were made from")
    return plant


class PIDDesign(Design):
    """A :class:`Design` whose controller is a PID (ideal or filtered).

    Adds the PID views of the controller: :attr:`pid` (the ideal PID) and :attr:`lag_lead`
    (its eq. 11 form ``K T1 (s + 1/T1)(s + 1/T2)/s``, when its zeros are real).
    """

    @property
    def lag_lead(self) -> LagLead:
        """The eq. 11 form of an ideal PID with real zeros (``a = inf``).

        Raises
        ------
        ValueError
            Complex zeros (the PID of eq. 9 that eq. 11 cannot write) or a filtered PID.
        """
        return self.pid.as_lag_lead()

    @classmethod
    def from_controller(cls, controller, templates: TemplateSet, bounds, *,
                        stability_margin: float | None = None, margin_db: float = 0.0,
                        samples: ParameterSamples | None = None, info=None) -> PIDDesign:
        """A PID that was not designed here (read from a file, typed in), verified.

        Parameters
        ----------
        controller : PID, FilteredPID or LagLead
        templates, bounds, stability_margin, samples
            As for :func:`qftlab.verify.verify_design`.
        margin_db : float
            The margin required (dB) to call the bounds met.
        info : dict, optional
            Where the controller came from (stored in :attr:`Design.info`).

        Returns
        -------
        PIDDesign
            With the :class:`~qftlab.verify.Verification` of the controller, passed or not.
        """
        if isinstance(controller, LagLead):
            controller = controller.pid_limit()
        V.instance(controller, (PID, FilteredPID), "controller", "a PID, FilteredPID or LagLead")
        info = {} if info is None else dict(V.mapping(info, "info", "a dict or None"))
        check = verify_design(controller, templates, bounds, stability_margin=stability_margin,
                              margin_db=margin_db, samples=samples)
        w_hf = 10.0 * float(templates.omega.max())
        rd = -1 if isinstance(controller, PID) and controller.kd > 0 else 0
        hf = controller.kd if rd == -1 else (
            controller.high_frequency_gain if isinstance(controller, FilteredPID)
            else controller.kp)
        return cls(controller=controller, structure=None, high_frequency_gain=float(hf),
                   relative_degree=rd, omega_hf=w_hf,
                   gain_at_omega_hf=float(np.abs(controller.freqresp(np.array([w_hf])))[0]),
                   margins=check.margins, verification=check, margin_db=margin_db,
                   info=info, templates=templates, bounds=bounds)


def optimal_pid(templates: TemplateSet, bounds, plant=None, *, structure="pid",
                zeros: str = "real", derivative_filter=None, samples=None, **kw) -> PIDDesign:
    """The PID (PI, PD) with the smallest high-frequency gain that meets the specs.

    The PID case of :func:`optimal_controller`.

    Parameters
    ----------
    templates : TemplateSet
        Made by :func:`qftlab.templates.templates` from a rational plant.
    bounds : dict of str -> Bounds
        A :func:`qftlab.bounds.compute_all` result on ``templates``.
    plant : ParametricPlant, optional
        Default the templates' plant.
    structure : {"pid", "pi", "pd"} or PIDStructure
        The controller structure.
    zeros : {"real", "any", "complex"}
        For ``"pid"``: two real zeros (eq. 11; default, the paper's form), real or complex
        (eq. 9's general PID), or a complex pair.
    derivative_filter : None, "free" or float
        As for :class:`~qftlab.structures.PIDStructure`.
    samples : None
        Not used: the members are the templates' samples (kept so that old calls fail
        clearly when they pass other samples).
    **kw
        Passed to :func:`optimal_controller` (``margin_db``, ``stability_margin``, ``seed``,
        ``maxiter``, ``popsize``, ...).

    Returns
    -------
    PIDDesign
    """
    if samples is not None:
        raise ValueError("samples: the members of the design are the templates' samples; "
                         "build the templates on the samples you want")
    if isinstance(structure, str):
        V.choice(structure, "structure", ("pid", "pi", "pd"))
        structure = PIDStructure(structure, zeros=zeros if structure == "pid" else "real",
                                 derivative_filter=derivative_filter)
    V.instance(structure, PIDStructure, "structure", "'pid', 'pi', 'pd' or a PIDStructure")
    fam_plant, _ = family_members(templates, None, "templates")
    d = optimal_controller(templates, bounds, fam_plant if plant is None else plant,
                           structure, **kw)
    return PIDDesign(**{f: getattr(d, f) for f in d.__dataclass_fields__})


# ---------------------------------------------------------------------- prefilter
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
        The loop's controller ``G`` (a :class:`Design` from :func:`optimal_controller`, of
        any structure, or a controller object, transfer function or callable).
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
          else _range(p_range, "p_range", True, " (rad/s)"))
    f_lo, f_hi = _band(plant, controller, tu, tl, w, smp)
    bad = f_lo > f_hi
    if bad.any():
        i = int(np.argmax(f_lo - f_hi))
        raise InfeasibleDesignError(
            f"tracking: the family's spread of |T| exceeds |Tu|/|Tl| by {f_lo[i] - f_hi[i]:.3g} "
            f"dB at omega={w[i]:.4g} rad/s (and at {int(bad.sum())} of {w.size} frequencies "
            "in all); no prefilter can fix it: the loop must reduce the spread there by that "
            "much")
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
            "tracking models must allow more")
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


# ---------------------------------------------------------------------- data/design.json
@dataclass(frozen=True)
class StepChoice:
    """Result of :func:`choose_by_steps`.

    Attributes
    ----------
    design : Design
        The first candidate (smallest high-frequency gain) whose family steps meet the
        time-domain spec.
    prefilter : PrefilterDesign
        Its prefilter.
    steps : pandas.DataFrame
        Its step envelopes (:func:`qftlab.analysis.step_envelopes`).
    table : pandas.DataFrame
        One row per candidate tried: ``high_frequency_gain``, ``overshoot``,
        ``worst_after_settling``, ``met`` and ``reason`` (why it was not taken).
    index : int
        Position of :attr:`design` among the candidates (sorted by gain).
    """

    design: Design
    prefilter: PrefilterDesign
    steps: pd.DataFrame = field(repr=False)
    table: pd.DataFrame = field(repr=False)
    index: int


def choose_by_steps(candidates, tu, tl, t, *, overshoot: float, settling_time: float,
                    band: float = 0.02, prefilter_omega=None) -> StepChoice:
    """The design of least high-frequency gain whose family meets a step-response spec.

    A loop that meets its tracking bounds keeps the family's spread of ``|T|`` within
    ``|Tu|/|Tl|`` in frequency; that the prefiltered steps then meet an overshoot and a
    settling time is the premise of QFT's tracking models, not a consequence of the
    bounds (phase is free inside the band). This function checks it: each candidate, from
    the smallest gain up, gets its prefilter (:func:`design_prefilter`) and the step of
    ``F L_k/(1 + L_k)`` of every member of its templates; the first that meets the spec
    is returned.

    Parameters
    ----------
    candidates : sequence of Design
        Verified designs (each carrying its templates, e.g. the real- and complex-zero
        optima in ``Design.info["alternative_designs"]`` of eq. 9's PID), ranked by
        ``high_frequency_gain`` (by ``gain_at_omega_hf`` when their relative degrees
        differ).
    tu, tl : control.TransferFunction
        Tracking models.
    t : array_like
        Uniform time grid from 0 (s) of the steps.
    overshoot : float
        Largest overshoot allowed (fraction of the step).
    settling_time : float
        From then on (s) every step must stay within ``band`` of 1.
    band : float
        Settling band (fraction).
    prefilter_omega : array_like, optional
        Frequencies (rad/s) of the prefilter's band (see :func:`design_prefilter`).

    Returns
    -------
    StepChoice

    Raises
    ------
    InfeasibleDesignError
        No candidate meets the spec: the message gives each one's worst overshoot and
        deviation after the settling time (or its prefilter's error).
    """
    if isinstance(candidates, Design) or not isinstance(candidates, (list, tuple)) \
            or not candidates:
        raise TypeError("candidates must be a non-empty list of Design (from "
                        "optimal_controller)")
    for k, d in enumerate(candidates):
        V.instance(d, Design, f"candidates[{k}]", "a Design from optimal_controller")
        if d.templates is None:
            raise ValueError(f"candidates[{k}] carries no templates (a Design from "
                             "optimal_controller does)")
    overshoot = V.real(overshoot, "overshoot", nonnegative=True)
    settling_time = V.real(settling_time, "settling_time", positive=True, unit="(s)")
    band = V.real(band, "band", positive=True)
    if len({d.relative_degree for d in candidates}) == 1:
        key = [d.high_frequency_gain for d in candidates]
    elif len({d.omega_hf for d in candidates}) == 1:
        key = [d.gain_at_omega_hf for d in candidates]  # unlike degrees: |G| at omega_hf
    else:
        raise ValueError("candidates of different relative degree must share omega_hf (their "
                         "|G(j omega_hf)| ranks them); pass omega_hf to optimal_controller")
    order = sorted(range(len(candidates)), key=lambda k: key[k])
    rows = []
    for rank, k in enumerate(order):
        d = candidates[k]
        row = {"candidate": k, "structure": getattr(d.structure, "label", str(d.structure)),
            "high_frequency_gain": d.high_frequency_gain, "overshoot": np.nan,
            "worst_after_settling": np.nan, "met": False, "reason": ""}
        try:
            f = design_prefilter(d.templates, d, tu, tl, prefilter_omega)
        except InfeasibleDesignError as exc:
            rows.append({**row, "reason": f"prefilter: {exc}"})
            continue
        env = step_envelopes(d.templates, d.controller, f.prefilter, tu, tl, t)
        summ = step_summary(env, settling_time, band)
        met = summ["overshoot"] <= overshoot and summ["worst_after_settling"] <= band
        reason = "" if met else "; ".join(
            [f"overshoot {summ['overshoot']:.4g} > {overshoot:g}"] * (summ["overshoot"]
                                                                     > overshoot)
            + [f"|y - 1| {summ['worst_after_settling']:.4g} > {band:g} after "
               f"{settling_time:g} s"] * (summ["worst_after_settling"] > band))
        rows.append({**row, "overshoot": summ["overshoot"],
                     "worst_after_settling": summ["worst_after_settling"], "met": met,
                     "reason": reason})
        if met:
            return StepChoice(design=d, prefilter=f, steps=env, table=pd.DataFrame(rows),
                              index=rank)
    raise InfeasibleDesignError(
        "no candidate meets the step spec: " + "; ".join(
            f"gain {r['high_frequency_gain']:.4g}: {r['reason']}" for r in rows))


def _json_margin(v: float):
    return None if not np.isfinite(v) else round(float(v), 6)


def _prefilter_record(prefilter) -> dict:
    if isinstance(prefilter, Prefilter):
        return {"prefilter_poles": [prefilter.p1,
                                    None if math.isinf(prefilter.p2) else prefilter.p2]}
    V.instance(prefilter, Rational, "prefilter", "a Prefilter or a Rational (unit DC gain)")
    if not np.isclose(prefilter.dc_gain, 1.0, rtol=1e-9):
        raise ValueError(f"prefilter must have unit gain at DC (F(0) = 1), got "
                         f"{prefilter.dc_gain:.6g}")
    return {"prefilter": {"num": prefilter.num.tolist(), "den": prefilter.den.tolist()}}


def loop_record(controller, prefilter, margins: pd.DataFrame) -> dict:
    """One loop's entry of ``data/design.json`` (see :func:`design_document`).

    Parameters
    ----------
    controller : PID, FilteredPID or LagLead
        The loop's controller (a LagLead must be the PID limit, ``a = inf``).
    prefilter : Prefilter or Rational
        Two real poles (``prefilter_poles``) or any prefilter of unit DC gain (written as
        ``"prefilter": {"num": [...], "den": [...]}``, highest power first).
    margins : pandas.DataFrame
        ``omega`` and ``margin_db`` (to the combined bound) per design frequency, e.g.
        :attr:`Design.margins`; ``inf`` (nothing forbidden at the loop's phase) is written
        as ``null``.

    Returns
    -------
    dict
        ``kp, ki, kd`` (and ``tau`` for a filtered PID), ``K, T1, T2`` of eq. 11 when the
        zeros are real (``null`` otherwise), the prefilter, ``high_frequency_gain`` and
        ``margins_db`` per design frequency (JSON-ready: ``None`` for an infinite value).
    """
    V.instance(controller, (PID, LagLead, FilteredPID), "controller",
               "a PID, FilteredPID or LagLead")
    V.instance(margins, pd.DataFrame, "margins", "a DataFrame with omega and margin_db")
    if not {"omega", "margin_db"} <= set(margins.columns):
        raise ValueError(f"margins needs the columns omega and margin_db, has "
                         f"{list(margins.columns)}")
    if isinstance(controller, LagLead):
        if not controller.is_pid:
            raise ValueError("design.json holds PID controllers; give the a = inf limit")
        controller = controller.pid_limit()
    rec = {"kp": controller.kp, "ki": controller.ki, "kd": controller.kd}
    if isinstance(controller, FilteredPID):
        rec["tau"] = controller.tau
        rec.update(K=None, T1=None, T2=None, high_frequency_gain=controller.high_frequency_gain)
    else:
        try:
            ll = controller.as_lag_lead()
            rec.update(K=ll.K, T1=ll.T1, T2=None if math.isinf(ll.T2) else ll.T2)
        except ValueError:  # complex zeros: eq. 11 cannot write this PID
            rec.update(K=None, T1=None, T2=None)
        rec["high_frequency_gain"] = controller.kd
    rec.update(_prefilter_record(prefilter))
    rec["margins_db"] = {f"{w:g}": _json_margin(m)
                         for w, m in zip(margins["omega"], margins["margin_db"], strict=True)}
    return rec


def design_document(loops: Mapping, family: str = "paper", **extra) -> dict:
    """The ``data/design.json`` document: ``{"family", "loops": {"1": ..., "2": ...}, ...}``.

    Parameters
    ----------
    loops : mapping loop -> dict
        One :func:`loop_record` per loop; the keys (e.g. ``1`` and ``2``) are written as
        strings.
    family : str
        Which family the design was made on (e.g. ``"paper"``).
    **extra
        Stored alongside (e.g. design and tracking frequencies, the specs, notes).
    """
    V.mapping(loops, "loops", "a mapping loop -> loop_record(...)")
    V.string(family, "family")
    return {"family": family, "loops": {str(j): rec for j, rec in loops.items()}, **extra}


def read_design(doc: dict) -> dict:
    """Controllers and prefilters back from a ``data/design.json`` document.

    Parameters
    ----------
    doc : dict
        A :func:`design_document` (e.g. ``qftlab.io.read_json("design.json")``).

    Returns
    -------
    dict
        Loop -> ``(controller, prefilter)``: a :class:`~qftlab.controllers.PID` (or
        :class:`~qftlab.controllers.FilteredPID` when the record has ``tau``) and a
        :class:`~qftlab.controllers.Prefilter` (``prefilter_poles``) or a
        :class:`~qftlab.controllers.Rational` (``prefilter`` num/den). A loop named by an
        integer (``"1"``) gets an ``int`` key.
    """
    if not isinstance(doc, dict) or "loops" not in doc:
        keys = f"; it has {sorted(doc)}" if isinstance(doc, dict) else ""
        raise ValueError(f"doc must be a design.json document with a 'loops' entry (as "
                         f"design_document writes){keys}")
    out = {}
    V.mapping(doc["loops"], "doc['loops']")
    for j, rec in doc["loops"].items():
        key = int(j) if isinstance(j, str) and j.isdigit() else j
        try:
            if rec.get("tau") is not None:
                ctrl = FilteredPID(rec["kp"], rec["ki"], rec["kd"], rec["tau"])
            else:
                ctrl = PID(rec["kp"], rec["ki"], rec["kd"])
            if "prefilter" in rec:
                pre = Rational.from_coefficients(rec["prefilter"]["num"],
                                                 rec["prefilter"]["den"])
            else:
                p1, p2 = rec["prefilter_poles"]
                pre = Prefilter(p1, math.inf if p2 is None else p2)
            out[key] = (ctrl, pre)
        except (AttributeError, KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"doc['loops'][{j!r}] is not a loop record (kp, ki, kd, and "
                             f"prefilter_poles or prefilter num/den): {exc!r}") from None
    return out


def assess(controller, templates: TemplateSet, bounds, dense_omega,
           samples: ParameterSamples | None = None) -> dict:
    """One row of a design comparison: gains, worst margin per spec, stability, dense |T|.

    Parameters
    ----------
    controller : PID or LagLead
    templates : TemplateSet
        Made by :func:`qftlab.templates.templates` from a rational plant: the nominal plant at
        the design frequencies, and the family (plant and samples).
    bounds : dict of str -> Bounds
        A :func:`qftlab.bounds.compute_all` result.
    dense_omega : array_like
        Grid (rad/s) of the robust-stability peak, over every member.
    samples : ParameterSamples, optional
        Other members of the templates' plant; default the templates' samples.

    Returns
    -------
    dict
        ``kp, ki, kd``, ``high_frequency_gain`` (kd), ``worst_margin_<spec>_db`` (over the
        design frequencies, per spec and combined), ``family_stable`` (every member's and
        the nominal's closed-loop poles, by eigenvalues, in the open left half-plane),
        ``max_pole_real`` (1/s) and ``max_T`` (worst ``|L_k/(1+L_k)|`` on the dense grid).
    """
    V.instance(controller, (PID, LagLead), "controller", "a PID or LagLead")
    V.instance(templates, TemplateSet, "templates", "a qftlab.templates.TemplateSet")
    plant, samples = family_members(templates, samples, "templates")
    dense_omega = check_frequencies(dense_omega, name="dense_omega")
    pid = controller.pid_limit() if isinstance(controller, LagLead) else controller
    m = gain_margins(bounds, pid.freqresp(templates.omega) * templates.nominal)
    st = stability_summary(plant, pid, samples)
    nominal, worst = st["nominal_max_real_part"], st["max_real_part"]
    out = {"kp": pid.kp, "ki": pid.ki, "kd": pid.kd, "high_frequency_gain": pid.kd}
    for col in m.columns:
        if col.startswith("margin_") and col != "margin_db":
            out[f"worst_{col}_db"] = float(m[col].min())
    out["worst_margin_combined_db"] = float(m["margin_db"].min())
    out["family_stable"] = bool(nominal < 0 and worst < 0)
    out["max_pole_real"] = worst
    out["max_T"] = robust_stability_peak(plant, pid, dense_omega, samples=samples)
    return out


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
