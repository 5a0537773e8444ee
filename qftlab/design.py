"""Automatic loop shaping: the optimal controller of any structure, verified.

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

:class:`PIDDesign` adds the PID views of a PID design and checks a PID that was not designed
here (:meth:`PIDDesign.from_controller`); :func:`assess` is one row of a comparison of PIDs
(gains, worst margin per spec, stability, dense ``|T|``).

What follows a design lives beside it: the prefilter in :mod:`qftlab.prefilter`, the choice
among designs by their family's step responses in :mod:`qftlab.step_choice`, and the design
document ``data/design.json`` in :mod:`qftlab.document`.

Frequencies are in rad/s, magnitudes in dB, gains in the plant's units.
"""

from __future__ import annotations

import dataclasses
import math
import time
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
from ._poly import polyadd
from .analysis import bounds_set, gain_margins, robust_stability_peak, stability_summary
from .bounds import compute_all
from .controllers import PID, FilteredPID, LagLead, as_controller
from .plant import ParameterSamples, ParametricPlant, check_frequencies
from .structures import FixedStructure, PIDStructure
from .templates import TemplateSet, family_members
from .templates import templates as make_templates
from .verify import POLE_MARGIN, Verification, stability_limit, verify_design

__all__ = [
    "MARGIN_DB",
    "Design",
    "InfeasibleDesignError",
    "PIDDesign",
    "assess",
    "optimal_controller",
    "optimal_pid",
]

SEARCH_MEMBERS = 96
#: Default gain margin (dB) kept to every bound and to the robust-stability circle of every
#: member: the design lies strictly inside, so a denser grid than the search's does not find
#: it on a limit.
MARGIN_DB = 0.1


class InfeasibleDesignError(ValueError):
    """No controller of the requested structure meets the specifications.

    The message names the frequency and the spec. Where the search measured by how much it
    misses, the error also carries it.

    Attributes
    ----------
    shortfall_db : float or None
        By how much the best candidate misses (dB), e.g. a prefilter's margin to the band
        short of the required one; None where not measured.
    omega : float or None
        Where it misses most (rad/s); None where not measured.
    """

    def __init__(self, message: str, *, shortfall_db: float | None = None,
                 omega: float | None = None):
        super().__init__(message)
        self.shortfall_db = shortfall_db
        self.omega = omega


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
    gain_range_db = V.interval(gain_range_db, "gain_range_db", unit=" (dB)")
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
          else V.interval(zero_range, "zero_range", positive=True, unit=" (rad/s)"))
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


# ---------------------------------------------------------------------- a comparison row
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
