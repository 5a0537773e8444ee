"""Interactive loop shaping on the Nichols chart (ipywidgets, a live ipympl chart).

:func:`loop_shaper` returns a :class:`LoopShaper`: sliders for the PID of eq. 9 written as
``kd (s² + 2 ζ ωn s + ωn²)/s`` — ``kd`` (the high-frequency gain to minimise), the natural
frequency ``ωn`` and the damping ratio ``ζ`` of its two zeros (``ζ ≥ 1``: two real zeros, the
lag-lead limit of eq. 11 with ``K``, ``T1``, ``T2``; ``ζ < 1``: a complex pair, which eq. 11
cannot write) — and ``a`` (with a "PID limit" toggle: the lag-lead of eq. 10, real zeros
only), each with a box for typing an exact value; a live Nichols chart (zoom, pan, cursor
coordinates, sharp on HiDPI screens) with the bounds coloured per design frequency and a
legend, the M-contours (labelled only where no bound, loop or label is drawn) and the nominal
loop ``L0`` with its design-frequency points (violations ringed in red) and, switchable, the
templates placed there; and a readout: a summary line, the margin and the binding
specification at each design frequency, the controller in both forms, nominal and family-wide
stability and the worst ``|T|`` over the family on the save check's grid. A spec panel (the
current loop's robust-stability limit and a scale on its disturbance limits) recomputes the
bounds live; buttons start from the optimum or the published design, "reset" goes back to
the loop's starting point, "save" writes ``design.json`` after :func:`check_for_save` (which
is :func:`qftlab.verify.verify_design`), and "save relaxed" writes a design checked against
the panel's specs, marked as such.

**One source of truth.** The shaper's state is the design of every loop (its exact PID,
``a`` and the PID flag), the spec-panel values per loop, the loop shown and the chart
options. Every action — a slider or a typed value, a button, a spec edit, a joint switch —
goes through :meth:`LoopShaper.act`, which sets the whole state at once, then writes every
widget from it with their callbacks suppressed, so the widgets always show the last action,
however fast actions come. The sliders (:func:`parameter_slider`) send a value only on a
user's input (a key moves the exact value by one step, ``×10^±0.005``, i.e. 0.1 dB of gain
on ``kd``; a typed value is taken as typed), never an echo of a value set from Python; a
design is loaded exactly (the PID itself, not its slider coordinates).

Everything the readout shows comes from :meth:`ShaperProblem.state`, a pure function of the
controller. The readout is sent first, the chart after it. The chart is drawn in layers: the
grid (a full matplotlib draw, cached per view, i.e. per magnitude range, figure size and
DPI; the other loops' views are drawn when the kernel is idle, so a joint switch needs none),
the bounds and the M-contour labels on a cached copy of it (on a spec or joint change) and
the loop on a cached copy of both (every key press), blitted to the browser.

The module is longer than the package's usual size because the widget state, the chart's
layers and their label placement belong together; the pure parts (:class:`ShaperProblem`,
:func:`shaper_state`, :func:`check_for_save`) come first.
"""

from __future__ import annotations

import asyncio
import functools
import io as _io
import json
import math
import os
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from . import _validate as V
from . import bounds as _bounds
from . import io as qio
from . import plotting
from .analysis import stability_summary
from .controllers import PID, FilteredPID, LagLead, Prefilter
from .design import InfeasibleDesignError
from .document import design_document, loop_record
from .plant import ParameterSamples, check_frequencies
from .prefilter import design_prefilter
from .specs import Spec
from .templates import TemplateSet, family_members
from .verify import verify_design, verify_grid

__all__ = ["LoopShaper", "SaveCheck", "ShaperProblem", "check_for_save", "loop_shaper",
           "parameter_slider", "shaper_state"]

#: slider ranges, log10 of the value: kd (the plant's gain units times s), ωn (rad/s), ζ, a
RANGES = {"kd": (-2.0, 5.0), "wn": (-3.0, 4.0), "zeta": (-1.5, 3.0), "a": (0.3, 6.0)}
#: the sliders' labels (their accessible names) and units
LABELS = {"kd": "kd", "wn": "ωn", "zeta": "ζ", "a": "a"}
_UNITS = {"kd": "", "wn": "rad/s", "zeta": "", "a": ""}
#: one arrow key moves a parameter by this many decades (0.1 dB of gain for kd)
KEY_STEP = 0.005
#: the live |T| is evaluated on every LIVE_STRIDE-th point of the save check's grid and on
#: every point of it around the highest of those (the same peak as the save check)
LIVE_STRIDE = 8
#: closed-loop magnitude of the M-contours (dB)
M_LEVELS_DB = (-20.0, -12.0, -6.0, -3.0, -1.0, 0.0, 1.0, 1.58, 3.0, 6.0)
GREEN, RED, GREY = "#1a7f37", "#cf222e", "#57606a"


# ---------------------------------------------------------------------- the PID's coordinates
def _zero_pair(pid: PID) -> tuple[float, float, float]:
    """``(kd, ωn, ζ)`` of ``kd (s² + 2 ζ ωn s + ωn²)/s`` (a PID with kd, ki > 0)."""
    return pid.kd, math.sqrt(pid.ki / pid.kd), pid.kp / (2.0 * math.sqrt(pid.ki * pid.kd))


def _pid_of(kd: float, wn: float, zeta: float) -> PID:
    """The PID ``kd (s² + 2 ζ ωn s + ωn²)/s``."""
    return PID(2.0 * zeta * wn * kd, wn * wn * kd, kd)


def _shapeable(pid: PID, name: str) -> PID:
    if not (pid.kd > 0 and pid.ki > 0):
        raise ValueError(f"{name} must be a PID with kd > 0 and ki > 0 (the shaper's "
                         f"kd, ωn, ζ), got kp, ki, kd = {pid.kp:g}, {pid.ki:g}, {pid.kd:g}")
    return pid


def _start_of(design, name: str):
    """A start design as ``(PID, a)`` (``a = inf``: the PID itself), or None.

    Accepts a PID, a LagLead, or a design result whose ``.controller`` or ``.pid`` is an
    ideal PID (e.g. of :func:`qftlab.design.optimal_pid` or :func:`qftlab.mimo.design_loops`,
    real or complex zeros) or with ``.lag_lead``.
    """
    if design is None:
        return None
    if isinstance(design, PID):
        return _shapeable(design, name), math.inf
    if isinstance(design, LagLead):
        return _shapeable(design.pid_limit(), name), design.a
    ctrl = getattr(design, "controller", None)
    if type(ctrl) is PID:  # a Design of the ideal PID (e.g. from mimo.design_loops)
        return _shapeable(ctrl, name), math.inf
    pid = getattr(design, "pid", None)
    if isinstance(pid, PID) and not isinstance(ctrl, FilteredPID):
        return _shapeable(pid, name), math.inf
    ll = getattr(design, "lag_lead", None)
    if isinstance(ll, LagLead):
        return _shapeable(ll.pid_limit(), name), ll.a
    raise TypeError(f"{name} must be a PID, a LagLead or a design with an ideal .pid (e.g. "
                    f"design.optimal_pid(...)), got {type(design).__name__}")


def _spec_values(stability_margin, disturbance_scale) -> tuple[float, float]:
    mu = V.real(stability_margin, "stability_margin")
    k = V.real(disturbance_scale, "disturbance_scale")
    if not mu > 1:
        raise ValueError(f"stability_margin must be > 1 (|T| <= mu), got {mu!r}")
    if not k > 0:
        raise ValueError(f"disturbance_scale must be > 0, got {k!r}")
    return mu, k


# ---------------------------------------------------------------------- the problem
@dataclass
class ShaperProblem:
    """One loop to shape: templates, specs (and their bounds), the sampled family.

    Parameters
    ----------
    name : str
        Label (e.g. ``"joint 1"``).
    templates : TemplateSet
        Templates at the design frequencies.
    spec_factory : callable
        ``spec_factory(stability_margin, disturbance_scale) -> list of Spec``: the specs, with
        the robust-stability limit and a factor on the disturbance limits as parameters (the
        spec panel's two controls).
    samples : ParameterSamples, optional
        The members checked for stability and the dense ``|T|``; default the templates'
        samples (the templates must come from a rational plant,
        :meth:`qftlab.plant.ParametricPlant.rational`).
    tracking : tuple (Tu, Tl), optional
        Tracking models, for the prefilter written by "save".
    prefilter_omega : array_like, optional
        Grid of the prefilter fit (rad/s).
    paper : PID, optional
        The published controller ("start from paper").
    optimum : PID, LagLead or a design result (``.controller``, ``.pid``), optional
        The automatic optimum ("start from optimum"), loaded exactly; its zeros may be
        complex.
    stability_margin, disturbance_scale : float
        The workbook's specs (what "save" checks against) and the initial spec-panel values.
    dense_omega : array_like, optional
        Grid of the family's worst ``|T|`` (rad/s); default the save check's grid
        (:func:`qftlab.verify.verify_grid` up to a hundred times the highest design
        frequency). The live readout evaluates it on every :data:`LIVE_STRIDE`-th point and
        on every point around the highest of those, so it finds the same peak as the save
        check whenever every member's loop crosses over below the highest design frequency
        (the readout says when one does not).
    curve_omega : array_like, optional
        Frequencies of the drawn loop (default 500 points, 1e-3 below to 10× above the
        design frequencies).
    bounds : dict, optional
        Precomputed bounds of the workbook's specs (``compute_all`` on ``templates``).
    defer_bounds : bool
        Without ``bounds``: compute them when first needed (:meth:`state`,
        :meth:`recompute_bounds`) rather than now, so that a shaper of several loops computes
        only the shown loop's before it is displayed.
    """

    name: str
    templates: TemplateSet
    spec_factory: Callable[[float, float], list]
    samples: ParameterSamples | None = None
    tracking: tuple | None = None
    prefilter_omega: np.ndarray | None = None
    paper: PID | None = None
    optimum: object = None
    stability_margin: float = 1.2
    disturbance_scale: float = 1.0
    dense_omega: np.ndarray | None = None
    curve_omega: np.ndarray | None = None
    bounds: dict = field(default_factory=dict, repr=False)
    defer_bounds: bool = False
    _cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        V.string(self.name, "name")
        V.instance(self.templates, TemplateSet, "templates", "a qftlab.templates.TemplateSet")
        V.callable_arg(self.spec_factory, "spec_factory",
                       "spec_factory(stability_margin, disturbance_scale) -> list of Spec")
        plant, self.samples = family_members(self.templates, self.samples, "templates")
        plant.nominal_coefficients()  # a plant without coefficients fails here, naming the fix
        if self.tracking is not None and not (
                isinstance(self.tracking, tuple) and len(self.tracking) == 2
                and all(hasattr(m, "ninputs") and callable(m) for m in self.tracking)):
            raise TypeError("tracking must be a pair (Tu, Tl) of control.TransferFunction")
        if self.prefilter_omega is not None:
            self.prefilter_omega = check_frequencies(self.prefilter_omega,
                                                     name="prefilter_omega")
        if self.paper is not None:
            V.instance(self.paper, PID, "paper", "a qftlab.controllers.PID")
        _start_of(self.optimum, "optimum")
        self.stability_margin, self.disturbance_scale = _spec_values(self.stability_margin,
                                                                     self.disturbance_scale)
        self.workbook_specs = (self.stability_margin, self.disturbance_scale)
        for nm in ("dense_omega", "curve_omega"):
            if getattr(self, nm) is not None:
                setattr(self, nm, check_frequencies(getattr(self, nm), name=nm))
        w = self.templates.omega
        if self.dense_omega is None:
            self.dense_omega = verify_grid(w, float(w.max()))
        if self.curve_omega is None:
            self.curve_omega = np.logspace(np.log10(w[0]) - 1, np.log10(w[-1]) + 1, 500)
        self.curve_omega = np.unique(np.concatenate([np.asarray(self.curve_omega, float), w]))
        try:
            self._cache["P0_curve"] = plant.nominal_response(self.curve_omega)
        except ValueError as exc:
            raise ValueError(f"curve_omega reaches frequencies where the plant's response is "
                             f"not finite ({exc}); give a grid in a sensible range") from None
        dense = np.asarray(self.dense_omega, float)
        coarse = np.unique(np.append(np.arange(0, dense.size, LIVE_STRIDE), dense.size - 1))
        try:
            # every member on the coarse grid, once, as real arrays: |T|² per member is then
            # q|g|²/(1 + 2 Re(gP) + q|g|²) with q = |P|², no complex division per key press
            P = plant.freqresp(dense[coarse], self.samples)
        except ValueError as exc:
            raise ValueError(f"dense_omega reaches frequencies where the plant's response is "
                             f"not finite ({exc}); give a grid in a sensible range") from None
        self._cache["dense_coarse"] = coarse
        self._cache["P_coarse"] = (P.real.copy(), P.imag.copy(), (P.real ** 2 + P.imag ** 2))
        self._cache["P_fine"] = OrderedDict()  # full-grid rows near the peak, computed once
        self._cache["mark_index"] = np.searchsorted(self.curve_omega, w)
        rel_ph, rel_mag = self.templates.relative_phase_deg, self.templates.relative_mag_db
        outlines = []
        for i in range(w.size):
            idx = self.templates.outline_indices(i)
            idx = np.append(idx, idx[0])
            outlines.append((rel_ph[i, idx], rel_mag[i, idx]))
        self._cache["outlines"] = outlines
        V.instance(self.defer_bounds, (bool, np.bool_), "defer_bounds", "True or False")
        if self.bounds:
            V.mapping(self.bounds, "bounds", "a dict of Bounds (compute_all on templates)")
            self._cache["bound_sets"] = {self.workbook_specs: dict(self.bounds)}
        if self.bounds or not self.defer_bounds:
            self.recompute_bounds(self.stability_margin, self.disturbance_scale)
        else:
            self.bounds = {}

    def bounds_for(self, stability_margin: float, disturbance_scale: float) -> dict:
        """The bounds (per spec and ``"combined"``) for spec-panel values, memoised.

        A spec whose description did not change keeps its bounds, so a change of the
        stability limit or of δ does not recompute tracking, the costly one.
        """
        key = _spec_values(stability_margin, disturbance_scale)
        sets = self._cache.setdefault("bound_sets", {})
        if key in sets:
            return sets[key]
        specs = self.spec_factory(*key)
        if not isinstance(specs, (list, tuple)) or not all(isinstance(s, Spec) for s in specs):
            raise TypeError("spec_factory must return a list of qftlab.specs.Spec")
        names = [s.name for s in specs]
        if len(set(names)) != len(names) or "combined" in names:
            raise ValueError(f"spec names must be unique and not 'combined', got {names}")
        memo = self._cache.setdefault("spec_bounds", {})
        out = {}
        for spec in specs:
            k = json.dumps(spec.describe(), sort_keys=True, default=str)
            if k not in memo:
                if len(memo) > 64:
                    memo.clear()
                memo[k] = _bounds.compute_bounds(self.templates, spec, on_infeasible="flag")
            out[spec.name] = memo[k]
        out["combined"] = _bounds.combine(*out.values(), on_infeasible="flag")
        if len(sets) > 32:
            sets.clear()
        sets[key] = out
        return out

    def recompute_bounds(self, stability_margin: float, disturbance_scale: float) -> dict:
        """Make the bounds for new spec-panel values the current ones (:meth:`bounds_for`)."""
        self.bounds = self.bounds_for(stability_margin, disturbance_scale)
        self.stability_margin, self.disturbance_scale = _spec_values(stability_margin,
                                                                     disturbance_scale)
        return self.bounds

    def start_design(self, which: str) -> PID | LagLead | None:
        """``"optimum"``, ``"paper"`` or ``"start"`` (the optimum, else the published PID):
        the PID (or a lag-lead with finite ``a``) exactly as given, or None."""
        V.choice(which, "which", ("optimum", "paper", "start"))
        opt = _start_of(self.optimum, "optimum")
        pub = (self.paper, math.inf) if self.paper is not None else None
        got = {"optimum": opt, "paper": pub, "start": opt if opt is not None else pub}[which]
        if got is None:
            return None
        pid, a = got
        return pid if math.isinf(a) else pid.as_lag_lead(a)

    # ------------------------------------------------------------------ the live |T|
    def _fine_rows(self, idx: np.ndarray) -> np.ndarray:
        """Responses of every member at full-grid indices ``idx`` (memoised rows)."""
        memo = self._cache["P_fine"]
        missing = [int(i) for i in idx if int(i) not in memo]
        if missing:
            plant, smp = family_members(self.templates, self.samples, "templates")
            P = plant.freqresp(np.asarray(self.dense_omega)[missing], smp)
            for i, row in zip(missing, P, strict=True):
                memo[i] = row
            while len(memo) > 400:
                memo.popitem(last=False)
        return np.stack([memo[int(i)] for i in idx])

    def _dense_peak(self, ctrl) -> tuple[float, float, bool]:
        """Worst ``|L_k/(1+L_k)|`` over every member on the dense grid, where, and whether
        some member's loop gain is still >= 1 at the grid's top."""
        dense = np.asarray(self.dense_omega, float)
        coarse = self._cache["dense_coarse"]
        re, im, q = self._cache["P_coarse"]
        g = ctrl.freqresp(dense[coarse])
        g2 = (g.real ** 2 + g.imag ** 2)[:, None]
        num = g2 * q
        t2 = num / (num + 2.0 * (g.real[:, None] * re - g.imag[:, None] * im) + 1.0)
        per_w = t2.max(axis=1)
        top_open = bool(num[-1].max() >= 1.0)
        # every full-grid point between the neighbours of the three highest local maxima
        interior = np.flatnonzero((per_w[1:-1] >= per_w[:-2]) & (per_w[1:-1] >= per_w[2:])) + 1
        cand = np.concatenate([interior, [0, per_w.size - 1]])
        cand = cand[np.argsort(per_w[cand])[::-1][:3]]
        windows = [np.arange(coarse[max(c - 1, 0)], coarse[min(c + 1, coarse.size - 1)] + 1)
                   for c in cand]
        fine = np.setdiff1d(np.unique(np.concatenate(windows)), coarse)
        best, best_w = float(per_w.max()), float(dense[coarse[int(np.argmax(per_w))]])
        if fine.size:
            Pf = self._fine_rows(fine)
            L = ctrl.freqresp(dense[fine])[:, None] * Pf
            Tf = np.abs(L / (1.0 + L)).max(axis=1)
            i = int(np.argmax(Tf))
            if Tf[i] ** 2 > best:
                best, best_w = float(Tf[i]) ** 2, float(dense[fine[i]])
        return math.sqrt(best), best_w, top_open

    def state(self, controller) -> dict:
        """Everything the shaper shows, for one controller (pure; no widgets).

        Parameters
        ----------
        controller : PID or LagLead
            The loop's controller (a PID's zeros may be complex).

        Returns
        -------
        dict
            ``controller``, ``pid`` (the ideal PID: the controller or its eq. 11 limit),
            ``kp, ki, kd``, ``wn`` and ``zeta`` of ``kd (s² + 2 ζ ωn s + ωn²)/s`` (rad/s,
            dimensionless; None for a PI or PD), ``zeros`` (complex, rad/s), ``K, T1, T2`` of
            eq. 11 (None when the zeros are complex), ``high_frequency_gain`` (``kd`` for a
            PID, ``K a`` for a lag-lead), ``margins`` (DataFrame per design frequency:
            ``omega``, ``margin_db`` to the combined bound at the loop's exact phase,
            ``margin_<spec>`` and ``met``), ``binding`` (per design frequency, the spec of
            the nearest bound), ``worst_margin_db``, ``summary`` (``"all 9 met"`` or the
            violations), ``nominal_stable``, ``family_stable`` (the closed loop of the
            nominal and of every member, the fast path of
            :func:`qftlab.analysis.stability_summary`), ``max_T`` and ``max_T_omega`` (worst
            ``|L_k/(1+L_k)|`` over every member on the dense grid, and where),
            ``crossover_beyond_grid`` (some member's loop gain is still >= 1 at the grid's
            top), ``stability_margin`` (the current limit), ``curve`` (phase, magnitude
            arrays of ``L0`` on the curve grid) and ``points`` (at the design frequencies).
        """
        V.instance(controller, (PID, LagLead), "controller", "a PID or LagLead")
        pid = controller if isinstance(controller, PID) else controller.pid_limit()
        if not self.bounds:  # deferred (defer_bounds): computed now
            self.recompute_bounds(self.stability_margin, self.disturbance_scale)
        c = self._cache
        w = self.templates.omega
        L_curve = controller.freqresp(self.curve_omega) * c["P0_curve"]
        ph = np.degrees(np.unwrap(np.angle(L_curve)))
        ph = ph - 360.0 * np.ceil(np.max(ph) / 360.0)
        mag = 20 * np.log10(np.abs(L_curve))
        L0 = L_curve[c["mark_index"]]
        if not np.all(np.isfinite(L0)):
            raise ValueError(f"the controller {controller!r} overflows the loop")
        bset = self.bounds
        names = [n for n in bset if n != "combined"]
        cols = {"omega": w,
                "margin_db": _bounds.loop_margins(bset["combined"], L0, exact=True)[2]}
        for name in names:
            cols[f"margin_{name}"] = _bounds.loop_margins(bset[name], L0, exact=True)[2]
        binding = _binding(cols, names)
        cols["met"] = cols["margin_db"] >= -1e-9
        margins = pd.DataFrame(cols)
        stability = stability_summary(self.templates, controller, self.samples, poles=False)
        peak, peak_w, beyond = self._dense_peak(controller)
        wn = zeta = None
        if pid.kd > 0 and pid.ki > 0:
            _, wn, zeta = _zero_pair(pid)
        coef = np.trim_zeros(np.array([pid.kd, pid.kp, pid.ki]), "f")
        if coef.size > 1 and not np.all(np.isfinite(coef / coef[0])):
            raise ValueError(f"the controller {controller!r} has zeros that overflow (the "
                             "ratio of its gains is out of floating-point range)")
        zeros = tuple(complex(z) for z in np.roots(coef)) if coef.size > 1 else ()
        try:
            ll = controller if isinstance(controller, LagLead) else pid.as_lag_lead()
            K, T1, T2 = ll.K, ll.T1, ll.T2
        except ValueError:  # complex zeros: eq. 11 has real zeros only
            K = T1 = T2 = None
        return {
            "controller": controller,
            "pid": pid,
            "kp": pid.kp, "ki": pid.ki, "kd": pid.kd, "wn": wn, "zeta": zeta, "zeros": zeros,
            "K": K, "T1": T1, "T2": T2,
            "high_frequency_gain": controller.high_frequency_gain,
            "margins": margins,
            "worst_margin_db": float(margins["margin_db"].min()),
            "binding": binding,
            "summary": _summary_line(margins, binding),
            "nominal_stable": stability["nominal_stable"],
            "family_stable": stability["stable"],
            "max_T": peak,
            "max_T_omega": peak_w,
            "crossover_beyond_grid": beyond,
            "stability_margin": self.stability_margin,
            "curve": (ph, mag),
            "points": (ph[c["mark_index"]], mag[c["mark_index"]]),
        }


def _binding(cols: dict, names: list) -> list:
    """Per design frequency, the spec whose bound is nearest (smallest margin)."""
    if not names:
        return []
    m = np.column_stack([cols[f"margin_{n}"] for n in names])
    out = []
    for row in m:
        finite = np.isfinite(row)
        out.append(names[int(np.argmin(np.where(finite, row, np.inf)))] if finite.any()
                   else "")
    return out


#: Violations the summary line lists one by one; beyond that it names the worst ones (the
#: table lists every frequency), so the line stays short enough for a narrow readout.
SUMMARY_ITEMS = 3


def _summary_line(margins: pd.DataFrame, binding: list) -> str:
    """``"all 9 met"``, ``"2 violated: 200 rad/s tracking −0.11 dB, …"`` (by frequency) or,
    beyond :data:`SUMMARY_ITEMS` violations, ``"8 violated, worst: …, and 5 more"``."""
    bad = np.flatnonzero(~margins["met"].to_numpy())
    if not bad.size:
        return f"all {len(margins)} met"
    w, m = margins["omega"].to_numpy(), margins["margin_db"].to_numpy()

    def item(i):
        return f"{w[i]:g} rad/s {binding[i]} {m[i]:+.2f} dB".replace("-", "−")

    if bad.size <= SUMMARY_ITEMS:
        return f"{bad.size} violated: " + ", ".join(item(i) for i in bad)
    worst = bad[np.argsort(m[bad], kind="stable")[:SUMMARY_ITEMS]]
    return (f"{bad.size} violated, worst: " + ", ".join(item(i) for i in worst)
            + f", and {bad.size - SUMMARY_ITEMS} more")


def shaper_state(problem: ShaperProblem, K: float, T1: float, T2: float, a: float = 1e3,
                 pid_limit: bool = True) -> dict:
    """:meth:`ShaperProblem.state` of the lag-lead of eq. 10 (or its PID limit, eq. 11).

    Parameters
    ----------
    problem : ShaperProblem
    K, T1, T2, a : float
        Lag-lead parameters of eq. 10 (the plant's gain units, s, s, dimensionless).
    pid_limit : bool
        Use the ``a → ∞`` PID of eq. 11 (``a`` ignored).

    Returns
    -------
    dict
        See :meth:`ShaperProblem.state`.
    """
    V.instance(problem, ShaperProblem, "problem", "a ShaperProblem")
    V.instance(pid_limit, (bool, np.bool_), "pid_limit", "True or False")
    try:
        ctrl = LagLead(K, T1, T2, math.inf if pid_limit else a)
        pid = ctrl.pid_limit()
    except ValueError as exc:
        raise ValueError(f"K, T1, T2, a = {K!r}, {T1!r}, {T2!r}, {a!r} give no finite "
                         f"controller ({exc})") from None
    for name, v in (("T1", T1), ("T2", T2)):
        if v != 0 and not math.isfinite(1.0 / v):
            raise ValueError(f"{name} = {v!r} s puts a zero at infinity (1/{name} overflows); "
                             "use a time constant above 1e-300 s")
    return problem.state(pid if pid_limit else ctrl)


# ---------------------------------------------------------------------- the save check
@dataclass(frozen=True)
class SaveCheck:
    """Result of :func:`check_for_save`.

    Attributes
    ----------
    passed : bool
        Every check of :func:`qftlab.verify.verify_design` met.
    failures : tuple of dict
        ``check`` (``"bound"``, ``"robust stability"``, ``"poles"`` or ``"spec"``),
        ``spec``, ``omega`` (rad/s, NaN for the poles), ``value`` and ``limit``, and
        ``text`` (one clause naming the frequency and the spec).
    margins : pandas.DataFrame
        Exact margins (dB) at the design frequencies to the bounds checked against: combined
        ``margin_db`` and ``margin_<spec>``.
    robust_stability_peak, peak_omega : float
        Worst ``|L_k/(1+L_k)|`` over every member on the dense grid, and where (rad/s).
    dense_omega : numpy.ndarray
        That grid (rad/s); it reaches a hundred times past the highest crossover of the
        members' loops.
    max_pole_real : float
        Largest real part of the closed-loop poles over the nominal and every member (1/s).
    pole_margin : float
        Poles must lie left of ``-pole_margin`` (1/s).
    specs : dict
        What was checked: ``stability_margin`` (``|T|`` limit) and ``disturbance_scale``.
    verification : qftlab.verify.Verification
        The verification itself.
    """

    passed: bool
    failures: tuple
    margins: pd.DataFrame = field(repr=False)
    robust_stability_peak: float
    peak_omega: float
    dense_omega: np.ndarray = field(repr=False)
    max_pole_real: float
    pole_margin: float
    specs: dict
    verification: object = field(repr=False)

    def message(self) -> str:
        """The failures, one clause each (empty when passed)."""
        return "; ".join(f["text"] for f in self.failures)


#: a bound is met when the exact margin is at least this (dB; verify_design's tolerance)
_BOUND_TOL_DB = 1e-6


def _clauses(res, margins: pd.DataFrame, mu: float) -> list:
    """The verification's failures as clauses naming the spec and the frequency (every
    design frequency of a missed bound, not only the worst)."""
    out = []
    w = margins["omega"].to_numpy()
    for col in margins.columns:
        if not col.startswith("margin_") or col == "margin_db":  # margin_db: the combined
            continue
        spec = col[len("margin_"):]
        m = margins[col].to_numpy()
        for j in np.flatnonzero(m < -_BOUND_TOL_DB):
            out.append({"check": "bound", "spec": spec, "omega": float(w[j]),
                        "value": float(m[j]), "limit": 0.0,
                        "text": f"{spec} bound at {w[j]:g} rad/s missed by {-m[j]:.3g} dB"})
    for f in res.failures:
        name = f["spec"]
        if name.startswith("bound "):
            continue  # listed above, per frequency
        if name.startswith("stability |L/(1+L)|"):
            out.append({"check": "robust stability", "spec": "stability", "omega": f["omega"],
                        "value": f["value"], "limit": mu,
                        "text": f"max |T| over the family {f['value']:.6g} > {mu:g} at "
                                f"{f['omega']:.4g} rad/s"})
        elif name == "closed-loop poles":
            out.append({"check": "poles", "spec": "stability", "omega": math.nan,
                        "value": f["value"], "limit": f["limit"],
                        "text": f"a closed-loop pole at real part {f['value']:.3g} 1/s (every "
                                f"member's must be < {f['limit']:.3g})"})
        else:  # a spec on the template points, or a band spec on the dense grid
            out.append({"check": "spec", "spec": name, "omega": f["omega"],
                        "value": f["value"], "limit": f["limit"],
                        "text": f"{name} at {f['omega']:g} rad/s: {f['value']:.4g} against "
                                f"{f['limit']:.4g}"})
    return out


def check_for_save(problem: ShaperProblem, controller, stability_margin: float | None = None,
                   disturbance_scale: float | None = None,
                   pole_margin: float | None = None) -> SaveCheck:
    """Check a loop before it is saved, by :func:`qftlab.verify.verify_design`.

    Parameters
    ----------
    problem : ShaperProblem
    controller : PID or LagLead
        The loop's controller.
    stability_margin, disturbance_scale : float, optional
        The specs to check against; default the workbook's
        (``problem.workbook_specs``, what the problem was built with).
    pole_margin : float, optional
        Every closed-loop pole must lie left of ``-pole_margin`` (1/s); default
        :data:`qftlab.verify.POLE_MARGIN` times the lowest design frequency.

    Returns
    -------
    SaveCheck
        The verification's three checks against the bounds of those specs: the exact margin
        at the loop's own phase to every spec's bound at every design frequency (and each
        spec on the template points); ``|L_k/(1+L_k)|`` of every member on a dense grid
        reaching a hundred times past the family's highest crossover, against the ``|T|``
        limit; the closed-loop poles of every member against the pole margin. Each failure
        is one clause naming the spec and the frequency.
    """
    V.instance(problem, ShaperProblem, "problem", "a ShaperProblem")
    V.instance(controller, (LagLead, PID), "controller", "a LagLead or PID")
    mu0, k0 = problem.workbook_specs
    mu, k = _spec_values(mu0 if stability_margin is None else stability_margin,
                         k0 if disturbance_scale is None else disturbance_scale)
    if pole_margin is not None:
        pole_margin = V.real(pole_margin, "pole_margin", nonnegative=True, unit="(1/s)")
    bset = problem.bounds_for(mu, k)
    res = verify_design(controller, problem.templates, bset, stability_margin=mu,
                        margin_db=0.0, pole_margin=pole_margin, samples=problem.samples)
    margins = res.margins.drop(columns=[c for c in ("phase_deg", "mag_db")
                                        if c in res.margins.columns])
    failures = _clauses(res, margins, mu)
    return SaveCheck(passed=res.passed, failures=tuple(failures), margins=margins,
                     robust_stability_peak=res.robust_stability_peak,
                     peak_omega=res.peak_omega, dense_omega=res.dense_omega,
                     max_pole_real=max(res.max_pole_real, res.nominal_max_pole_real),
                     pole_margin=res.pole_margin,
                     specs={"stability_margin": mu, "disturbance_scale": k},
                     verification=res)


# ---------------------------------------------------------------------- the slider widget
_SLIDER_ESM = r"""
function fmt(v) {
  if (!isFinite(v)) return String(v);
  return String(Number(v.toPrecision(6)));
}
function render({ model, el }) {
  const id = "qftlab-p-" + Math.random().toString(36).slice(2);
  el.classList.add("qftlab-param");
  const label = document.createElement("label");
  label.htmlFor = id;
  const range = document.createElement("input");
  range.type = "range"; range.id = id; range.step = "any";
  const box = document.createElement("input");
  box.type = "number"; box.step = "any"; box.className = "qftlab-param-box";
  const unit = document.createElement("span");
  unit.className = "qftlab-param-unit";
  el.append(label, range, box, unit);
  let pending = null, frame = 0;
  function sync() {
    const v = model.get("value"), name = model.get("label");
    label.textContent = name;
    range.min = model.get("lo"); range.max = model.get("hi");
    range.value = Math.log10(v);
    range.setAttribute("aria-label", name);
    const u = model.get("unit");
    range.setAttribute("aria-valuetext", fmt(v) + (u ? " " + u : ""));
    box.setAttribute("aria-label", name + " value");
    if (document.activeElement !== box) box.value = fmt(v);
    unit.textContent = model.get("unit");
    range.disabled = box.disabled = model.get("disabled");
  }
  function clamp(v) {
    return Math.min(Math.max(v, Math.pow(10, model.get("lo"))), Math.pow(10, model.get("hi")));
  }
  function send(v) {
    model.set("value", clamp(v));
    model.save_changes();
  }
  range.addEventListener("keydown", (e) => {
    const step = model.get("step");
    const keys = {ArrowUp: 1, ArrowRight: 1, ArrowDown: -1, ArrowLeft: -1,
                  PageUp: 10, PageDown: -10};
    let v = null;
    if (e.key in keys) v = model.get("value") * Math.pow(10, keys[e.key] * step);
    else if (e.key === "Home") v = Math.pow(10, model.get("lo"));
    else if (e.key === "End") v = Math.pow(10, model.get("hi"));
    if (v === null) return;
    e.preventDefault();
    send(v);
  });
  // a drag sends at most one value per frame (the last one)
  range.addEventListener("input", () => {
    pending = Math.pow(10, parseFloat(range.value));
    if (!frame) frame = requestAnimationFrame(() => { frame = 0; send(pending); });
  });
  box.addEventListener("change", () => {
    const v = parseFloat(box.value);
    if (isFinite(v) && v > 0) send(v); else sync();
  });
  box.addEventListener("blur", sync);
  model.on("change", sync);
  sync();
  return () => model.off("change", sync);
}
export default { render };
"""

_SLIDER_CSS = """
.qftlab-param { display: flex; align-items: center; gap: 6px; margin: 2px 0; }
.qftlab-param label { width: 52px; text-align: right; font-size: 13px; }
.qftlab-param input[type=range] { flex: 1 1 150px; min-width: 120px; }
.qftlab-param-box { width: 88px; font-size: 13px; }
.qftlab-param-unit { width: 34px; font-size: 12px; color: #57606a; }
"""


@functools.cache
def _slider_class():
    # optional (the notebooks extra): only the live UI needs anywidget and traitlets
    import anywidget
    import traitlets

    class ParameterSlider(anywidget.AnyWidget):
        """A log-scale slider with a box for an exact value (see :func:`parameter_slider`)."""

        _esm = _SLIDER_ESM
        _css = _SLIDER_CSS
        value = traitlets.Float(1.0).tag(sync=True)
        lo = traitlets.Float(0.0).tag(sync=True)
        hi = traitlets.Float(1.0).tag(sync=True)
        step = traitlets.Float(KEY_STEP).tag(sync=True)
        label = traitlets.Unicode("").tag(sync=True)
        unit = traitlets.Unicode("").tag(sync=True)
        disabled = traitlets.Bool(False).tag(sync=True)

    return ParameterSlider


def parameter_slider(label: str, value: float, lo: float, hi: float, step: float = KEY_STEP,
                     unit: str = ""):
    """A slider on ``log10(value)`` with a box for typing an exact value.

    The slider's accessible name is ``label`` and the box's is ``"<label> value"``. An arrow
    key multiplies the value by ``10**±step`` (PageUp/PageDown ten steps, Home/End the ends);
    a drag sets ``10**position``; a typed value is taken as typed (clamped to the range). The
    browser sends a value only on such input, never back after a value set from Python.

    Parameters
    ----------
    label : str
    value : float
        Initial value, inside ``[10**lo, 10**hi]``.
    lo, hi : float
        Range, log10 of the value.
    step : float
        Decades per arrow key.
    unit : str
        Shown after the box.

    Returns
    -------
    anywidget.AnyWidget
        With the trait ``value`` (float).
    """
    V.string(label, "label")
    lo = V.real(lo, "lo")
    hi = V.real(hi, "hi")
    if not -300 < lo < hi < 300:
        raise ValueError(f"lo, hi must be log10 of the range's ends, lo < hi within "
                         f"(-300, 300), got {lo}, {hi}")
    value = V.real(value, "value", positive=True)
    if not 10 ** lo <= value <= 10 ** hi:
        raise ValueError(f"value {value!r} is outside the range [10**lo, 10**hi] = "
                         f"[{10 ** lo:g}, {10 ** hi:g}]; widen lo, hi or give a value inside")
    step = V.real(step, "step", positive=True, unit="(decades)")
    V.string(unit, "unit", empty=True)
    return _slider_class()(value=value, lo=lo, hi=hi, step=step, label=label, unit=unit)


# ---------------------------------------------------------------------- the readout
def _fmt(x: float) -> str:
    return "inf" if np.isinf(x) else f"{x:+.2f}"


def _zeros_text(state: dict) -> str:
    z = state["zeros"]
    if len(z) == 2 and z[0].imag != 0:
        return f"complex zeros at −{-z[0].real:.5g} ± {abs(z[0].imag):.5g}j rad/s"
    return "real zeros at " + ", ".join(f"{x.real:.5g}".replace("-", "−") for x in z) + " rad/s"


def _readout_html(state: dict) -> str:
    m = state["margins"]
    ok = bool(m["met"].all())
    rows = []
    for r, spec in zip(m.itertuples(), state["binding"], strict=True):
        colour = GREEN if r.met else RED
        rows.append(f"<tr><td>{r.omega:g}</td><td style='color:{colour}'>{_fmt(r.margin_db)}"
                    f"</td><td>{spec}</td></tr>")

    def yes(flag):
        return (f"<span style='color:{GREEN}'>yes</span>" if flag
                else f"<span style='color:{RED}'>no</span>")

    mu = state["stability_margin"]
    rs_ok = state["max_T"] <= mu * (1 + 1e-12)
    if state["wn"] is not None:
        pair = (f"kd = {state['kd']:.5g}, ωn = {state['wn']:.5g} rad/s, "
                f"ζ = {state['zeta']:.5g}: {_zeros_text(state)}")
    else:
        pair = f"kd = {state['kd']:.5g}: {_zeros_text(state)}"
    eq11 = (f"K = {state['K']:.5g}, T1 = {state['T1']:.5g} s, T2 = {state['T2']:.5g} s "
            f"(eq. 11)" if state["K"] is not None else "K, T1, T2: none (complex zeros)")
    beyond = (f" <span style='color:{RED}'>(a member's loop gain is still ≥ 1 at "
              f"{state['max_T_omega']:.3g} rad/s: 'save' checks further)</span>"
              if state["crossover_beyond_grid"] else "")
    # the verdict first (summary, then stability and the dense peak), then the margins and
    # the coefficients; table rows at line-height 1.15 so that the whole readout fits a
    # 1024 x 800 window with eleven frequencies and a three-line summary
    return (
        "<div class='qftlab-readout' style='font-size:12px;line-height:1.35'>"
        f"<div class='qftlab-summary' style='font-weight:600;color:{GREEN if ok else RED}'>"
        f"{state['summary']}</div>"
        f"<div>nominal stable: {yes(state['nominal_stable'])}, family stable: "
        f"{yes(state['family_stable'])}; max |T| over family (dense) = "
        f"<span style='color:{GREEN if rs_ok else RED}'>{state['max_T']:.4f}</span>"
        f" at {state['max_T_omega']:.3g} rad/s (limit {mu:g}){beyond}</div>"
        "<table style='font-size:12px;line-height:1.15;border-collapse:collapse'><tr>"
        "<th style='text-align:left'>ω (rad/s)</th>"
        "<th style='text-align:left;padding:0 10px'>margin (dB)</th>"
        "<th style='text-align:left'>binding spec</th></tr>"
        + "".join(rows) + "</table>"
        f"<div>{pair}</div><div>{eq11}</div>"
        f"<div>kp = {state['kp']:.5g}, ki = {state['ki']:.5g}, kd = {state['kd']:.5g}; "
        f"high-frequency gain = {state['high_frequency_gain']:.5g}</div></div>"
    )


def _status_html(text: str, kind: str = "info") -> str:
    colour = {"info": GREY, "ok": GREEN, "error": RED}[kind]
    return f"<span class='qftlab-status' style='color:{colour}'>{text}</span>" if text else ""


def _frequency_colours(n: int) -> list:
    cmap = mpl.colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(i % cmap.N) for i in range(n)]


# ---------------------------------------------------------------------- chart geometry
def _m_contours(levels_db) -> list:
    """The M-contours ``|L/(1+L)| = M`` on the Nichols plane, exactly: in the L-plane each is
    a circle (the line ``Re L = −1/2`` for 0 dB). ``(level, phase, magnitude)`` per level,
    phase in (−360, 0] degrees, magnitude in dB, NaN where the phase wraps."""
    out = []
    for level in levels_db:
        m = 10.0 ** (level / 20.0)
        if abs(m - 1.0) < 1e-9:
            y = np.logspace(-4.0, 12.0, 800)
            L = -0.5 + 1j * np.concatenate([-y[::-1], y])
        else:
            centre, radius = -m * m / (m * m - 1.0), m / abs(m * m - 1.0)
            L = centre + radius * np.exp(1j * np.linspace(0.0, 2.0 * np.pi, 1441))
        ph = np.degrees(np.angle(L))
        ph = np.where(ph > 0, ph - 360.0, ph)
        mag = 20.0 * np.log10(np.abs(L))
        jump = np.flatnonzero(np.abs(np.diff(ph)) > 180.0) + 1
        out.append((float(level), np.insert(ph, jump, np.nan), np.insert(mag, jump, np.nan)))
    return out


def _clip_segments(p0, p1, box):
    """The parts of segments p0→p1 (display px) inside ``box = (x0, y0, x1, y1)``."""
    d = p1 - p0
    t0, t1 = np.zeros(len(p0)), np.ones(len(p0))
    for k, (lo, hi) in enumerate(((box[0], box[2]), (box[1], box[3]))):
        dk, pk = d[:, k], p0[:, k]
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (lo - pk) / dk, (hi - pk) / dk
        flat = dk == 0
        inside = (pk >= lo) & (pk <= hi)
        tmin = np.where(flat, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb))
        tmax = np.where(flat, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb))
        t0, t1 = np.maximum(t0, tmin), np.minimum(t1, tmax)
    keep = t0 <= t1
    return p0[keep] + t0[keep, None] * d[keep], p0[keep] + t1[keep, None] * d[keep]


class _Mask:
    """Pixels of a display-coordinate box covered by lines or boxes (for label placement)."""

    def __init__(self, box):
        self.x0, self.y0 = math.floor(box[0]), math.floor(box[1])
        self.w = max(math.ceil(box[2]) - self.x0 + 1, 1)
        self.h = max(math.ceil(box[3]) - self.y0 + 1, 1)
        self.box = (self.x0, self.y0, self.x0 + self.w - 1, self.y0 + self.h - 1)
        self.grid = np.zeros((self.h, self.w), bool)
        self._sat = None

    def lines(self, xys, pad: int = 1):
        """Mark polylines (N × 2 display-px arrays, NaN rows break them), ``pad`` px wide."""
        xys = [np.asarray(xy, float) for xy in xys if len(xy) >= 2]
        if xys:
            # one pass over every segment: the polylines joined by a NaN row
            gap = np.full((1, 2), np.nan)
            xy = np.concatenate([part for a in xys for part in (a, gap)])
            p0, p1 = xy[:-1], xy[1:]
            ok = np.isfinite(p0).all(axis=1) & np.isfinite(p1).all(axis=1)
            p0, p1 = _clip_segments(p0[ok], p1[ok], self.box)
        if xys and len(p0):
            n = np.ceil(np.hypot(*(p1 - p0).T) / 0.7).astype(int) + 1
            seg = np.repeat(np.arange(n.size), n)
            t = (np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n)) / np.maximum(n - 1, 1)[seg]
            p = p0[seg] + t[:, None] * (p1 - p0)[seg]
            ix = np.clip((p[:, 0] - self.x0).astype(int), 0, self.w - 1)
            iy = np.clip((p[:, 1] - self.y0).astype(int), 0, self.h - 1)
            hit = np.zeros_like(self.grid)
            hit[iy, ix] = True
            for _ in range(pad):
                hit[1:] |= hit[:-1].copy()
                hit[:-1] |= hit[1:].copy()
                hit[:, 1:] |= hit[:, :-1].copy()
                hit[:, :-1] |= hit[:, 1:].copy()
            self.grid |= hit
        self._sat = None
        return self

    def boxes(self, boxes):
        """Mark rectangles ``(x0, y0, x1, y1)`` (display px)."""
        for b in boxes:
            i0, j0, i1, j1 = self._index(b)
            if i1 >= i0 and j1 >= j0:
                self.grid[j0:j1 + 1, i0:i1 + 1] = True
        self._sat = None
        return self

    def _index(self, b):
        return (max(int(math.floor(b[0])) - self.x0, 0), max(int(math.floor(b[1])) - self.y0, 0),
                min(int(math.ceil(b[2])) - self.x0, self.w - 1),
                min(int(math.ceil(b[3])) - self.y0, self.h - 1))

    def count_many(self, b: np.ndarray) -> np.ndarray:
        """:meth:`count` for rows ``(x0, y0, x1, y1)`` of ``b`` at once."""
        if self._sat is None:
            self._sat = np.pad(self.grid.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
        i0 = np.clip(np.floor(b[:, 0]).astype(int) - self.x0, 0, self.w - 1)
        j0 = np.clip(np.floor(b[:, 1]).astype(int) - self.y0, 0, self.h - 1)
        i1 = np.clip(np.ceil(b[:, 2]).astype(int) - self.x0, 0, self.w - 1)
        j1 = np.clip(np.ceil(b[:, 3]).astype(int) - self.y0, 0, self.h - 1)
        s = self._sat
        return s[j1 + 1, i1 + 1] - s[j0, i1 + 1] - s[j1 + 1, i0] + s[j0, i0]

    def count(self, b) -> int:
        """How many marked pixels lie in box ``b`` (display px)."""
        if self._sat is None:
            self._sat = np.pad(self.grid.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
        i0, j0, i1, j1 = self._index(b)
        if i1 < i0 or j1 < j0:
            return 0
        s = self._sat
        return int(s[j1 + 1, i1 + 1] - s[j0, i1 + 1] - s[j1 + 1, i0] + s[j0, i0])


def _overlap(a, b) -> bool:
    return a[0] < b[2] and a[2] > b[0] and a[1] < b[3] and a[3] > b[1]


def _wanted_range(state: dict, bound) -> tuple[float, float]:
    """Magnitude range holding the loop's points and the shown bounds, in 20 dB steps."""
    _, pm = state["points"]
    ph, mag = state["curve"]
    inside = (ph >= -360) & (ph <= 0)
    vals = [pm, mag[inside]] if inside.any() else [pm]
    for arr in (bound.lo, bound.hi):
        a = arr[np.isfinite(arr)]
        if a.size:
            vals.append(np.clip(a, -120, 200))
    allv = np.concatenate([np.ravel(v) for v in vals])
    lo = 20 * math.floor((float(np.min(allv)) - 5) / 20)
    hi = 20 * math.ceil((float(np.max(allv)) + 5) / 20)
    return float(max(lo, -120)), float(min(max(hi, lo + 40), 220))


def _idle_loop():
    """The running event loop (the kernel's), or None (e.g. in a plain script)."""
    try:
        return asyncio.get_running_loop()
    except RuntimeError:
        return None


# ---------------------------------------------------------------------- the widget
class LoopShaper:
    """The loop-shaping UI. Build it with :func:`loop_shaper`; display ``.ui`` (or the object).

    Attributes
    ----------
    ui : ipywidgets.Widget
        The whole interface.
    sliders : dict of str -> ParameterSlider
        ``kd``, ``wn``, ``zeta``, ``a`` (:func:`parameter_slider`; labelled kd, ωn, ζ, a).
    state : dict
        The last :meth:`ShaperProblem.state` of the loop shown.
    designs : dict
        Per loop key, the design (``pid``: the exact PID, ``a``, ``pid_limit``): the source
        of truth.
    figure : matplotlib.figure.Figure
        The chart (an ipympl canvas; see :meth:`snapshot` for a static picture).
    """

    def __init__(self, problems: Mapping, save_path=None, family_label="paper",
                 extra_document=None, width=6.0, height=4.3):
        import ipywidgets as wd  # optional (the notebooks extra); only the UI needs it

        V.mapping(problems, "problems", "a mapping key -> ShaperProblem")
        if not problems:
            raise ValueError("problems must hold at least one ShaperProblem")
        V.string(family_label, "family_label")
        if extra_document is not None:
            V.mapping(extra_document, "extra_document")
        if save_path is not None and not isinstance(save_path, (str, Path)):
            raise TypeError(f"save_path must be a path (str or pathlib.Path), got "
                            f"{type(save_path).__name__}")
        width = V.real(width, "width", positive=True, unit="(inches)")
        height = V.real(height, "height", positive=True, unit="(inches)")
        self.problems = dict(problems)
        for key, p in self.problems.items():
            if not isinstance(p, ShaperProblem):
                raise TypeError(f"problems[{key!r}] must be a ShaperProblem")
        self.save_path = Path(save_path) if save_path is not None else qio.data_path("design.json")
        self.family_label = family_label
        self.extra_document = dict(extra_document or {})
        keys = list(self.problems)
        # the state: one entry per loop, written only by act()
        self.designs = {}
        self.specs = {k: (p.stability_margin, p.disturbance_scale)
                      for k, p in self.problems.items()}
        self.key = keys[0]
        self.show_name = "combined"
        self.show_templates = True
        self._quiet = 0
        self._status = ("", "info")
        self._states = {}
        self.loop = wd.ToggleButtons(options=[(self.problems[k].name, k) for k in keys],
                                     value=keys[0], description="loop",
                                     style={"button_width": "90px"})
        self.sliders = {name: parameter_slider(LABELS[name], 10 ** np.mean(r), *r,
                                               unit=_UNITS[name])
                        for name, r in RANGES.items()}
        self.pid_limit = wd.Checkbox(value=True, description="PID limit (a → ∞)",
                                     indent=False, layout=wd.Layout(width="auto"))
        self.templates = wd.Checkbox(value=True, description="templates at L0", indent=False,
                                     layout=wd.Layout(width="auto"))
        self.show = wd.Dropdown(options=["combined"], value="combined", description="bounds",
                                layout=wd.Layout(width="230px"))
        self.mu = wd.BoundedFloatText(value=1.2, min=1.01, max=5.0, step=0.05,
                                      description="|T| ≤", layout=wd.Layout(width="160px"))
        self.dscale = parameter_slider("δ scale", 1.0, -1.0, 1.0, step=0.01)
        bl = wd.Layout(width="auto", min_width="120px", flex="1 1 auto")
        self.buttons = {label: wd.Button(description=label, tooltip=tip, layout=bl)
                        for label, tip in (
                            ("start from optimum", "load the automatic optimum"),
                            ("start from paper", "load the published PID"),
                            ("reset", "back to this loop's starting design"),
                            ("save", "check every loop against the workbook's specs and "
                                     "write design.json"),
                            ("save relaxed", "check against the spec panel's specs and "
                                             "write design.json marked relaxed"))}
        self.chart_mode = wd.ToggleButtons(options=["inspect", "zoom", "pan"], value="inspect",
                                           style={"button_width": "64px"})
        self.view_reset = wd.Button(description="reset view", tooltip="back to the full chart",
                                    layout=wd.Layout(width="100px"))
        self.readout = wd.HTML()
        self.status = wd.HTML()
        self.info = wd.HTML()
        self.spec_title = wd.HTML()
        self._build_figure(width, height)

        for name, s in self.sliders.items():
            s.observe(functools.partial(self._on_parameter, name), names="value")
        self.pid_limit.observe(lambda ch: self._user(design={"pid_limit": bool(ch["new"])}),
                               names="value")
        self.templates.observe(lambda ch: self._user(templates=bool(ch["new"])), names="value")
        self.loop.observe(lambda ch: self._user(loop=ch["new"]), names="value")
        self.show.observe(lambda ch: self._user(show=ch["new"]), names="value")
        self.mu.observe(lambda ch: self._user(spec=(ch["new"], self.specs[self.key][1])),
                        names="value")
        self.dscale.observe(lambda ch: self._user(spec=(self.specs[self.key][0], ch["new"])),
                            names="value")
        self.buttons["start from optimum"].on_click(lambda _: self.start_from("optimum"))
        self.buttons["start from paper"].on_click(lambda _: self.start_from("paper"))
        self.buttons["reset"].on_click(lambda _: self.reset())
        self.buttons["save"].on_click(lambda _: self.save())
        self.buttons["save relaxed"].on_click(lambda _: self.save(relaxed=True))
        self.chart_mode.observe(self._on_chart_mode, names="value")
        self.view_reset.on_click(lambda _: self._reset_view())

        b = self.buttons
        controls = wd.VBox([
            self.loop, *[self.sliders[n] for n in RANGES],
            wd.HBox([self.pid_limit, self.templates]),
            wd.HBox([b["start from optimum"], b["start from paper"], b["reset"]],
                    layout=wd.Layout(flex_flow="row wrap")),
            wd.HBox([b["save"], b["save relaxed"]], layout=wd.Layout(flex_flow="row wrap")),
            self.status, self.readout,
        ], layout=wd.Layout(flex="1 1 360px", min_width="340px", max_width="600px"))
        spec_panel = wd.VBox([self.spec_title, wd.HBox([self.mu, self.show]), self.dscale],
                             layout=wd.Layout(width="100%"))
        # no wider than the chart (the spec panel's title wraps), so that at 1024 px the
        # controls still fit beside it
        left = wd.VBox([wd.HBox([self.chart_mode, self.view_reset]), self.canvas, spec_panel,
                        self.info], layout=wd.Layout(flex="0 0 auto", margin="0 12px 0 0",
                                                     max_width=f"{round(width * 100) + 20}px"))
        self.ui = wd.HBox([left, controls], layout=wd.Layout(flex_flow="row wrap",
                                                             align_items="flex-start"))
        for k in keys:
            self.designs[k] = self._design_of(self.problems[k].start_design("start"))
        self.act(loop=self.key)

    # ------------------------------------------------------------------ the one update
    def act(self, *, loop=None, design=None, spec=None, show=None, templates=None,
            status=None):
        """Apply one action to the state, write every widget from it, recompute and draw.

        Parameters
        ----------
        loop : key, optional
            Switch to this loop.
        design : dict, optional
            New values for the current loop's design, the others kept: ``pid`` (a PID,
            loaded exactly), any of ``kd, wn, zeta`` (the sliders' coordinates) or of
            ``K, T1, T2`` (eq. 11, real zeros), ``a``, ``pid_limit``; each slider value
            inside its slider's range.
        spec : (float, float), optional
            The current loop's ``|T|`` limit and disturbance scale.
        show : str, optional
            Which bounds the chart shows (``"combined"`` or a spec name).
        templates : bool, optional
            Draw the templates at the loop's points.
        status : (str, kind), optional
            The status line after the action (default: cleared, so that no "saved" or
            refusal outlives a change).
        """
        if loop is not None and loop not in self.problems:
            raise ValueError(f"loop {loop!r} is not one of {list(self.problems)}")
        key = self.key if loop is None else loop
        p = self.problems[key]
        new_design = (self._updated(self.designs[key], design) if design is not None
                      else None)
        new_spec = _spec_values(*spec) if spec is not None else None
        if show is not None:
            V.string(show, "show")
        # every argument is valid: the state changes as a whole
        self.key = key
        if new_design is not None:
            self.designs[key] = new_design
        if new_spec is not None:
            self.specs[key] = new_spec
        if (p.stability_margin, p.disturbance_scale) != self.specs[key] or not p.bounds:
            p.recompute_bounds(*self.specs[key])
        if show is not None:
            self.show_name = show
        if self.show_name not in p.bounds:
            self.show_name = "combined"
        if templates is not None:
            self.show_templates = bool(templates)
        self._status = status if status is not None else ("", "info")
        self.state = p.state(self._controller(self.designs[key]))
        self._states[key] = self.state
        # the readout first (it is what a key press is for), the chart after it
        self._write_widgets()
        self._draw()

    def _write_widgets(self):
        """Every widget from the state, with the widgets' callbacks suppressed."""
        p = self.problems[self.key]
        v = self.designs[self.key]
        mu, k = self.specs[self.key]
        kd, wn, zeta = _zero_pair(v["pid"])
        values = {"kd": kd, "wn": wn, "zeta": zeta, "a": v["a"]}
        self._quiet += 1
        try:
            self.readout.value = self._readout_text(p)
            self.status.value = _status_html(*self._status)
            for name, s in self.sliders.items():
                with s.hold_sync():
                    s.value = values[name]
                    s.disabled = name == "a" and v["pid_limit"]
            self.loop.value = self.key
            self.pid_limit.value = v["pid_limit"]
            self.templates.value = self.show_templates
            opts = list(p.bounds)
            with self.show.hold_sync():
                if list(self.show.options) != opts:
                    self.show.options = opts
                self.show.value = self.show_name
            self.mu.value = mu
            self.dscale.value = k
            self.spec_title.value = (f"<b>specifications of {p.name}</b> "
                                     f"<span style='color:{GREY}'>(each loop has its own; "
                                     f"'save' checks the workbook's: |T|&nbsp;≤&nbsp;"
                                     f"{p.workbook_specs[0]:g}, δ&nbsp;scale&nbsp;"
                                     f"{p.workbook_specs[1]:g})</span>")
        finally:
            self._quiet -= 1

    def _readout_text(self, p: ShaperProblem) -> str:
        infeasible = [f"{w:g}" for w in p.bounds["combined"].infeasible_omega]
        warn = (f"<div style='color:{RED}'>bounds infeasible at ω = "
                f"{', '.join(infeasible)} rad/s</div>" if infeasible else "")
        return warn + _readout_html(self.state)

    def _user(self, **action):
        """A widget's change made by the user (ignored while the widgets are written); a
        refused change leaves the state as it was and says why in the status line."""
        if self._quiet:
            return
        try:
            self.act(**action)
        except ValueError as exc:
            self.act(status=(str(exc), "error"))

    def _on_parameter(self, name, change):
        self._user(design={name: float(change["new"])})

    @staticmethod
    def _in_range(name: str, x) -> float:
        x = V.real(x, name)
        lo, hi = RANGES[name]
        if not 10 ** lo * (1 - 1e-12) <= x <= 10 ** hi * (1 + 1e-12):
            raise ValueError(f"{name} = {x!r} is outside the slider range "
                             f"[{10 ** lo:g}, {10 ** hi:g}]")
        return x

    def _updated(self, old: dict, change) -> dict:
        """The design ``old`` with ``change`` applied (see :meth:`act`), checked."""
        V.mapping(change, "design")
        change = dict(change)
        pid = change.pop("pid", old["pid"])
        V.instance(pid, PID, "design['pid']", "a qftlab.controllers.PID")
        eq11 = {k: change.pop(k) for k in ("K", "T1", "T2") if k in change}
        coords = {k: change.pop(k) for k in ("kd", "wn", "zeta") if k in change}
        a_new = "a" in change
        a = self._in_range("a", change.pop("a")) if a_new else old["a"]
        pid_limit = change.pop("pid_limit", old["pid_limit"])
        V.instance(pid_limit, (bool, np.bool_), "pid_limit", "True or False")
        if change:
            raise ValueError(f"unknown slider {sorted(change)[0]!r}; use one of "
                             f"{sorted(RANGES)} (or K, T1, T2 of eq. 11)")
        if eq11 and coords:
            raise ValueError("give kd, wn, zeta or K, T1, T2 (eq. 11), not both")
        if coords:
            cur = dict(zip(("kd", "wn", "zeta"), _zero_pair(_shapeable(pid, "the design")),
                           strict=True))
            for name, x in coords.items():
                cur[name] = self._in_range(name, x)
            pid = _pid_of(cur["kd"], cur["wn"], cur["zeta"])
        if eq11:
            try:
                ll = pid.as_lag_lead()
                base = {"K": ll.K, "T1": ll.T1, "T2": ll.T2}
            except ValueError:  # complex zeros: no K, T1, T2 to keep
                base = {}
            base.update({k: V.real(x, k) for k, x in eq11.items()})
            missing = sorted({"K", "T1", "T2"} - set(base))
            if missing:
                raise ValueError(f"the design's zeros are complex (no K, T1, T2): give K, T1 "
                                 f"and T2 together (missing {', '.join(missing)})")
            pid = LagLead(base["K"], base["T1"], base["T2"]).pid_limit()
        _shapeable(pid, "the design")
        if not pid_limit:
            try:
                pid.as_lag_lead(a)
            except ValueError:
                raise ValueError("the lag-lead of eq. 10 has real zeros only (ζ ≥ 1): switch "
                                 "on the PID limit for complex zeros") from None
        return {"pid": pid, "a": float(a), "pid_limit": bool(pid_limit)}

    @staticmethod
    def _controller(d: dict):
        return d["pid"] if d["pid_limit"] else d["pid"].as_lag_lead(d["a"])

    @staticmethod
    def _design_of(ctrl) -> dict:
        """A start design (PID, lag-lead or None) as a design, exactly."""
        if ctrl is None:
            mid = {name: float(10 ** np.mean(r)) for name, r in RANGES.items()}
            return {"pid": _pid_of(mid["kd"], mid["wn"], mid["zeta"]), "a": mid["a"],
                    "pid_limit": True}
        if isinstance(ctrl, LagLead):
            return {"pid": ctrl.pid_limit(), "a": ctrl.a, "pid_limit": False}
        return {"pid": ctrl, "a": float(10 ** np.mean(RANGES["a"])), "pid_limit": True}

    # ------------------------------------------------------------------ public actions
    @property
    def problem(self) -> ShaperProblem:
        return self.problems[self.key]

    def current_values(self) -> dict:
        """The current loop's design: the sliders' ``kd, wn, zeta, a``, ``pid_limit``, the
        ``pid`` and its ``kp, ki``, and ``K, T1, T2`` of eq. 11 (None for complex zeros)."""
        v = self.designs[self.key]
        kd, wn, zeta = _zero_pair(v["pid"])
        try:
            ll = v["pid"].as_lag_lead()
            eq11 = {"K": ll.K, "T1": ll.T1, "T2": ll.T2}
        except ValueError:
            eq11 = {"K": None, "T1": None, "T2": None}
        return {"kd": kd, "wn": wn, "zeta": zeta, "a": v["a"], "pid_limit": v["pid_limit"],
                "pid": v["pid"], "kp": v["pid"].kp, "ki": v["pid"].ki, **eq11}

    def set_values(self, **values):
        """Set parameters of the current loop exactly: ``kd, wn, zeta`` (or ``K, T1, T2`` of
        eq. 11), ``a``, ``pid_limit`` (ValueError outside a slider's range)."""
        self.act(design=values)

    def start_from(self, which: str):
        """Load the optimum (``"optimum"``) or the published controller (``"paper"``)."""
        V.choice(which, "which", ("optimum", "paper"))
        ctrl = self.problem.start_design(which)
        if ctrl is None:
            self.act(status=(f"no {which} design for {self.problem.name}", "error"))
            return
        self.act(design=self._design_of(ctrl))

    def reset(self):
        """Back to the current loop's starting point (its optimum, else the published PID)."""
        self.act(design=self._design_of(self.problem.start_design("start")))

    def select_loop(self, key):
        """Show another loop (as a click on its button)."""
        self.act(loop=key)

    def set_specs(self, stability_margin: float, disturbance_scale: float):
        """The current loop's spec-panel values (as typed into the panel)."""
        self.act(spec=(stability_margin, disturbance_scale))

    # ------------------------------------------------------------------ save
    def save(self, relaxed: bool = False) -> Path | None:
        """Check every loop and write ``design.json`` (atomically, keeping the file's mode).

        Parameters
        ----------
        relaxed : bool
            ``False``: check every loop against the workbook's specs
            (``problem.workbook_specs``). ``True``: check each loop against its spec panel's
            specs; a design that meets only those is written with ``"relaxed": true``, the
            specs it was checked against (``stability_margin``, ``disturbance_scale``, and
            per loop ``specs``) and the workbook's (``workbook_specs``); a design that meets
            the workbook's specs too is written as a normal one.

        Returns
        -------
        pathlib.Path or None
            The file written, or None when refused (the status line says why, naming the
            loop, the frequency and the spec).
        """
        V.instance(relaxed, (bool, np.bool_), "relaxed", "True or False")
        loops, checked, is_relaxed = {}, {}, False
        for key, p in self.problems.items():
            v = self.designs[key]
            if not v["pid_limit"]:
                return self._refuse(f"{p.name}: switch on the PID limit before saving")
            pid = v["pid"]
            res = check_for_save(p, pid)
            if not res.passed and relaxed and self.specs[key] != p.workbook_specs:
                panel = check_for_save(p, pid, *self.specs[key])
                if panel.passed:
                    res, is_relaxed = panel, True
            if not res.passed:
                hint = ""
                if not relaxed and self.specs[key] != p.workbook_specs and check_for_save(
                        p, pid, *self.specs[key]).passed:
                    hint = " (it meets the spec panel's relaxed specs: 'save relaxed' writes it " \
                           "marked as relaxed)"
                return self._refuse(f"{p.name}: {res.message()}; not saved{hint}")
            pf = Prefilter(1e6, 1e6)
            if p.tracking is not None and p.prefilter_omega is not None:
                try:
                    pf = design_prefilter(p.templates, pid, *p.tracking, p.prefilter_omega,
                                          samples=p.samples).prefilter
                except InfeasibleDesignError as exc:
                    return self._refuse(f"{p.name}: {exc}; not saved")
            rec = loop_record(pid, pf, res.margins)
            rec["specs"] = dict(res.specs)
            loops[key] = rec
            checked[key] = res.specs
        extra = dict(self.extra_document)
        extra.pop("relaxed", None)
        if is_relaxed:
            per_loop = {str(k): {"stability_margin": p.workbook_specs[0],
                                 "disturbance_scale": p.workbook_specs[1]}
                        for k, p in self.problems.items()}
            same = len({tuple(s.values()) for s in per_loop.values()}) == 1
            extra["workbook_specs"] = next(iter(per_loop.values())) if same else per_loop
            extra["stability_margin"] = max(s["stability_margin"] for s in checked.values())
            extra["disturbance_scale"] = max(s["disturbance_scale"] for s in checked.values())
        else:
            extra.pop("workbook_specs", None)
        # the document's family is kept as it was read (the label; its sampling is a key of
        # its own, family_sampling, kept with the other keys)
        family = extra.pop("family", self.family_label)
        doc = design_document(loops, family=self.family_label, **extra)
        doc["family"] = family
        doc["relaxed"] = is_relaxed
        text = json.dumps(doc, indent=2, sort_keys=True) + "\n"
        path = self.save_path
        mode = path.stat().st_mode & 0o7777 if path.exists() else None
        if mode is None:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        qio.atomic_write_bytes(path, text.encode("utf-8"))
        os.chmod(path, mode)  # the temporary file's 0600 is not the file's mode
        what = "relaxed design (|T| and δ as checked, recorded in the file)" if is_relaxed \
            else "design"
        self.act(status=(f"saved {path.name}: {what}", "ok"))
        return path

    def _refuse(self, text: str):
        self.act(status=(text, "error"))
        return None

    # ------------------------------------------------------------------ the chart
    def _build_figure(self, width, height):
        # optional (the notebooks extra): the live chart needs ipympl and ipywidgets
        from ipympl.backend_nbagg import Canvas, FigureManager

        self.figure = Figure(figsize=(width, height), dpi=100)
        self.canvas = Canvas(self.figure)
        FigureManager(self.canvas, 0)
        self.canvas.header_visible = False
        self.canvas.toolbar_visible = False
        self.canvas.resizable = False
        self.canvas.footer_visible = True
        # no picture in the widget's state: the browser asks for one when its view is ready
        # (a kept picture is written without its data-URL prefix by ipympl when no view has
        # connected yet, e.g. in a preheated kernel, and the view then fails to draw it)
        self.canvas.syncing_data_url = False
        self.ax = ax = self.figure.add_axes((0.1, 0.11, 0.74, 0.83))
        self._layers = None  # the bounds layer shown: {"region", "bkey", "m_boxes", ...}
        self._grid_cache = OrderedDict()  # view -> picture of the grid (full draw)
        self._bounds_cache = OrderedDict()  # (loop, specs, shown, view) -> bounds layer
        self._contour_px = {}  # view -> M-contours in display px and their masks
        self._bound_artists = []
        self._bounds_for = None
        self._auto_view = True
        self._snapshot = False
        self._offscreen = False
        self._prerender_pending = False
        self._view_ready = False  # a full draw has happened (a view asked for the chart)
        self._label_boxes = []
        self._legend_shown = None
        n = max(p.templates.omega.size for p in self.problems.values())
        self._colours = _frequency_colours(n)
        ax.format_coord = lambda x, y: f"phase {x:.1f}°, |L| {y:.2f} dB"
        self._contours = _m_contours(M_LEVELS_DB)
        for _, ph, mag in self._contours:
            ax.plot(ph, mag, color="0.75", lw=0.4, zorder=1)
        ax.plot([-180.0], [0.0], marker="+", color="k", ms=6, mew=0.8, ls="none", zorder=2)
        ax.set_xlim(-360, 0)
        ax.set_ylim(-60, 60)
        ax.set_xticks(np.arange(-360, 1, 45))
        ax.set_xlabel("open-loop phase (deg)", fontsize=8)
        ax.set_ylabel("open-loop magnitude (dB)", fontsize=8)
        ax.tick_params(labelsize=7)
        anim = dict(animated=True)
        ident = mpl.transforms.IdentityTransform()
        self._m_texts = [ax.text(0, 0, f"{level:g} dB".replace("-", "−"), fontsize=6.5,
                                 color="0.35", ha="center", va="center", zorder=7,
                                 transform=ident, visible=False,
                                 bbox=dict(boxstyle="square,pad=0.12", fc="white", ec="none"),
                                 **anim)
                         for level, _, _ in self._contours]
        (self._line,) = ax.plot([], [], color="k", lw=1.3, zorder=6, **anim)
        self._marks = ax.scatter([], [], s=26, zorder=8, edgecolors="k", linewidths=0.6, **anim)
        (self._bad,) = ax.plot([], [], "o", ms=11, mfc="none", mec=RED, mew=1.8, zorder=9,
                               **anim)
        self._labels = [ax.text(0, 0, "", fontsize=7, zorder=9, transform=ident, **anim)
                        for _ in range(n)]
        self._outlines = [ax.plot([], [], color=c, lw=0.7, alpha=0.9, zorder=5, **anim)[0]
                          for c in self._colours]
        # one line per frequency holds all of its bound's edges (NaN-separated): a spec
        # edit updates 11 lines instead of building one per edge (53 on the paper's q11)
        self._bound_lines = [ax.plot([], [], color=c, **anim)[0] for c in self._colours]
        self._title = ax.set_title("", fontsize=9)
        self._title.set_animated(True)
        self._legends = {}
        for p in self.problems.values():
            w = tuple(float(x) for x in p.templates.omega)
            if w not in self._legends:
                handles = [Line2D([], [], color=c, marker="o", ms=4, lw=1.4)
                           for c in self._colours[:len(w)]]
                self._legends[w] = self.figure.legend(
                    handles, [f"{x:g}" for x in w], title="ω (rad/s)", fontsize=7,
                    title_fontsize=7, loc="center left", bbox_to_anchor=(0.855, 0.55),
                    frameon=False, handlelength=1.6)
        self.figure.text(0.855, 0.16, "red ring:\nbound violated", fontsize=6.5, color=RED)
        self.canvas.mpl_connect("draw_event", self._on_full_draw)

    def _legend_key(self):
        return tuple(float(x) for x in self.problem.templates.omega)

    def _show_legend(self, key):
        for k, leg in self._legends.items():
            leg.set_visible(k == key)
        self._legend_shown = key

    def _view_key(self):
        return (tuple(self.ax.get_xlim()), tuple(self.ax.get_ylim()), float(self.figure.dpi),
                tuple(self.figure.bbox.size), self._legend_shown)

    def _remember(self, cache: OrderedDict, key, value, size: int):
        cache[key] = value
        cache.move_to_end(key)
        while len(cache) > size:
            cache.popitem(last=False)

    def _on_full_draw(self, event):
        """A full draw (ours, a zoom, pan, resize, DPI change): cache the grid and draw the
        layers on it (the picture sent to the browser then holds them)."""
        if self._snapshot:
            return
        self._view_ready = True
        vkey = self._view_key()
        self._remember(self._grid_cache, vkey, self.canvas.copy_from_bbox(self.figure.bbox), 8)
        if self._offscreen:
            return
        self._compose(vkey, full=True)
        self._schedule_prerender()

    def _draw(self):
        p = self.problem
        bfor = (self.key, self.specs[self.key], self.show_name)
        if bfor != self._bounds_for:
            self._replace_bounds()
        self._show_legend(self._legend_key())
        if self._auto_view:
            want = _wanted_range(self.state, p.bounds[self.show_name])
            if (tuple(self.ax.get_xlim()), tuple(self.ax.get_ylim())) != ((-360.0, 0.0), want):
                self.ax.set_xlim(-360, 0)
                self.ax.set_ylim(*want)
        if not self._view_ready:
            # nothing shows the chart yet: its view asks for a full draw when it connects
            # (drawing now would only delay the page)
            return
        vkey = self._view_key()
        if vkey not in self._grid_cache:
            self.canvas.draw()  # the draw event caches the grid and draws every layer
            return
        self._grid_cache.move_to_end(vkey)
        self._compose(vkey, full=False)

    def _compose(self, vkey, full: bool):
        """Draw the bounds layer (cached per loop, specs, bounds shown and view, re-placed
        when the loop would cross an M-contour label) and the loop layer on the grid."""
        bkey = (self.key, self.specs[self.key], self.show_name, vkey)
        entry = None
        if not full:
            entry = (self._layers if self._layers is not None and self._layers["bkey"] == bkey
                     else self._bounds_cache.get(bkey))
        static = entry["static"] if entry is not None else self._static_masks(vkey)
        m_boxes = entry["m_boxes"] if entry is not None else []
        self._update_loop_artists(m_boxes, static["all"])
        loop_mask = self._loop_mask()
        if entry is not None and not any(loop_mask.count(b) for b in m_boxes):
            if entry is not self._layers:
                for t, (vis, pos) in zip(self._m_texts, entry["layout"], strict=True):
                    t.set_visible(vis)
                    t.set_position(pos)
            self.canvas.restore_region(entry["region"])
        else:
            if not full:
                self.canvas.restore_region(self._grid_cache[vkey])
            layout, m_boxes = self._place_m_labels(static, loop_mask)
            for art in (*self._bound_artists, self._title, *self._m_texts):
                self.figure.draw_artist(art)
            entry = {"region": self.canvas.copy_from_bbox(self.figure.bbox), "bkey": bkey,
                     "m_boxes": m_boxes, "layout": layout, "static": static}
            self._remember(self._bounds_cache, bkey, entry, 12)
        self._layers = entry
        for art in (*self._outlines, self._line, self._marks, self._bad, *self._labels):
            self.figure.draw_artist(art)
        if not full:
            self.canvas.blit(self.figure.bbox)

    def _replace_bounds(self):
        p = self.problem
        shown = self.show_name if self.show_name in p.bounds else "combined"
        b = p.bounds[shown]
        style = plotting.SPEC_STYLE.get(shown, dict(ls="-", lw=0.8))
        empty = (np.empty(0), np.empty(0))
        for i, ln in enumerate(self._bound_lines):
            x, y = plotting.bound_polyline(b, i) if i < b.omega.size else empty
            ln.set_data(x, y)
            ln.set_linestyle(style["ls"])
            ln.set_linewidth(style["lw"])
            ln.set_visible(x.size > 0)
        self._bound_artists = [ln for ln in self._bound_lines if ln.get_visible()]
        self._title.set_text(f"{p.name}: {shown} bounds and L0")
        self._bounds_for = (self.key, self.specs[self.key], self.show_name)

    # ------------------------------------------------------------------ label placement
    def _axes_box(self, inset: float = 0.0):
        x0, y0, x1, y1 = self.ax.bbox.extents
        return (x0 + inset, y0 + inset, x1 - inset, y1 - inset)

    def _static_masks(self, vkey) -> dict:
        """Pixels of the shown bounds and of each M-contour (for the labels)."""
        box = self._axes_box()
        to_px = self.ax.transData.transform
        if vkey not in self._contour_px:
            paths = [to_px(np.column_stack([ph, mag])) for _, ph, mag in self._contours]
            masks = [_Mask(box).lines([xy]) for xy in paths]
            self._remember_plain(self._contour_px, vkey, (paths, masks))
        paths, masks = self._contour_px[vkey]
        bmask = _Mask(box).lines([to_px(ln.get_xydata()) for ln in self._bound_artists])
        union = _Mask(box)
        union.grid = bmask.grid.copy()
        for m in masks:
            union.grid |= m.grid
        return {"bounds": bmask, "contours": masks, "paths": paths, "all": union}

    def _remember_plain(self, cache: dict, key, value, size: int = 8):
        cache[key] = value
        while len(cache) > size:
            cache.pop(next(iter(cache)))

    def _marker_boxes(self):
        pp, pm = self.state["points"]
        met = self.state["margins"]["met"].to_numpy()
        pts = self.ax.transData.transform(np.column_stack([pp, pm]))
        scale = self.figure.dpi / 72.0
        r = np.where(met, 3.2, 6.5) * scale
        return [(x - ri, y - ri, x + ri, y + ri) for (x, y), ri in zip(pts, r, strict=True)]

    def _loop_mask(self) -> _Mask:
        """Pixels of the loop layer: curve, templates, points, rings, frequency labels."""
        to_px = self.ax.transData.transform
        lines = [to_px(np.column_stack(self.state["curve"]))]
        lines += [to_px(ln.get_xydata()) for ln in self._outlines if ln.get_visible()
                  and len(ln.get_xdata())]
        mask = _Mask(self._axes_box()).lines(lines)
        return mask.boxes(self._marker_boxes() + self._label_boxes)

    def _place_m_labels(self, static: dict, loop_mask: _Mask):
        """Each M-contour's label on its contour, horizontal, where no bound, loop, other
        contour or label is drawn (preferring flat stretches, then the right-hand side);
        hidden where there is no such place. Returns the layout and the label boxes."""
        renderer = self.canvas.get_renderer()
        inner = self._axes_box(inset=2.0)
        taken = list(self._marker_boxes()) + list(self._label_boxes)
        crit = self.ax.transData.transform([(-180.0, 0.0)])[0]
        r = 5.0 * self.figure.dpi / 72.0
        taken.append((crit[0] - r, crit[1] - r, crit[0] + r, crit[1] + r))
        layout, boxes = [], []
        for t, xy, own in zip(self._m_texts, static["paths"], static["contours"], strict=True):
            t.set_visible(True)
            t.set_position((0.0, 0.0))
            ext = t.get_window_extent(renderer)
            hw, hh = ext.width / 2 + 2.0, ext.height / 2 + 1.5
            ok = np.isfinite(xy).all(axis=1)
            c = xy[ok]
            placed = None
            if len(c) > 2:
                tangent = np.gradient(c, axis=0)
                slope = np.degrees(np.abs(np.arctan2(tangent[:, 1], np.abs(tangent[:, 0]))))
                cand = np.column_stack([c[:, 0] - hw, c[:, 1] - hh, c[:, 0] + hw, c[:, 1] + hh])
                inside = ((cand[:, 0] >= inner[0]) & (cand[:, 2] <= inner[2])
                          & (cand[:, 1] >= inner[1]) & (cand[:, 3] <= inner[3]))
                free = inside & (static["bounds"].count_many(cand) == 0) & (
                    loop_mask.count_many(cand) == 0)
                idx = np.flatnonzero(free)
                if idx.size:
                    other = sum(m.count_many(cand[idx]) for m in static["contours"]
                                if m is not own)
                    idx = idx[other == 0]
                order = idx[np.lexsort((-c[idx, 0], np.round(slope[idx] / 10.0)))]
                for k in order:
                    b = tuple(cand[k])
                    if not any(_overlap(b, o) for o in taken):
                        placed = b
                        break
            if placed is None:
                t.set_visible(False)
                layout.append((False, (0.0, 0.0)))
                continue
            pos = ((placed[0] + placed[2]) / 2, (placed[1] + placed[3]) / 2)
            t.set_position(pos)
            taken.append(placed)
            boxes.append(placed)
            layout.append((True, pos))
        return layout, boxes

    def _update_loop_artists(self, m_boxes, static: _Mask):
        p = self.problem
        ph, mag = self.state["curve"]
        pp, pm = self.state["points"]
        n = pp.size
        self._line.set_data(ph, mag)
        self._marks.set_offsets(np.column_stack([pp, pm]))
        self._marks.set_facecolors(self._colours[:n])
        met = self.state["margins"]["met"].to_numpy()
        self._bad.set_data(pp[~met], pm[~met])
        for line, (rph, rmag), x, y in zip(self._outlines, p._cache["outlines"], pp, pm,
                                            strict=False):
            line.set_data(x + rph, y + rmag)
            line.set_visible(self.show_templates)
        for line in self._outlines[n:]:
            line.set_visible(False)
        self._place_labels(pp, pm, ph, mag, p.templates.omega, m_boxes, static)

    def _place_labels(self, pp, pm, ph, mag, omega, m_boxes, static: _Mask):
        """Frequency labels beside the loop's points: never over another label, a point, the
        curve or an M-contour label; over no bound or contour line where there is room."""
        to_px = self.ax.transData.transform
        pts = to_px(np.column_stack([pp, pm]))
        curve = to_px(np.column_stack([ph, mag]))
        scale = self.figure.dpi / 72.0
        h = 8.0 * scale
        markers = self._marker_boxes()
        box = self._axes_box()
        dirs = [(1, -1), (1, 1), (-1, -1), (-1, 1), (1, 0), (-1, 0), (0, 1), (0, -1)]
        taken = list(m_boxes)
        self._label_boxes = []
        for k, (lab, (x, y), w) in enumerate(zip(self._labels, pts, omega, strict=False)):
            text = f"{w:g}"
            width = 4.4 * scale * len(text)
            r = markers[k][2] - x + 1.0 * scale
            cands = []
            for dx, dy in dirs:
                x0 = x + (r if dx > 0 else -r - width if dx < 0 else -width / 2)
                y0 = y + (r * 0.6 if dy > 0 else -r * 0.6 - h if dy < 0 else -h / 2)
                cands.append((x0, y0, x0 + width, y0 + h))
            placed = None
            for strict in (True, False):
                for b in cands:
                    if b[0] < box[0] or b[2] > box[2] or b[1] < box[1] or b[3] > box[3]:
                        continue
                    if any(_overlap(b, o) for o in taken) or any(
                            _overlap(b, o) for j, o in enumerate(markers) if j != k):
                        continue
                    if ((curve[:, 0] > b[0]) & (curve[:, 0] < b[2]) & (curve[:, 1] > b[1])
                            & (curve[:, 1] < b[3])).any():
                        continue
                    if strict and static.count(b):
                        continue
                    placed = b
                    break
                if placed is not None:
                    break
            if placed is None:
                lab.set_visible(False)
                continue
            taken.append(placed)
            self._label_boxes.append(placed)
            lab.set_visible(True)
            lab.set_text(text)
            lab.set_position((placed[0], placed[1] + 0.15 * h))
        for lab in self._labels[len(pts):]:
            lab.set_visible(False)

    # ------------------------------------------------------------------ idle work
    def _schedule_prerender(self):
        loop = _idle_loop()
        if loop is None or self._prerender_pending or len(self.problems) < 2:
            return
        self._prerender_pending = True
        loop.call_later(0.3, self._prerender)

    def _prerender(self):
        """Draw the grid of every other loop's view now, while the kernel is idle, so that a
        switch to it needs no full draw."""
        self._prerender_pending = False
        if not self._auto_view or self._layers is None:
            return
        ylim, legend = self.ax.get_ylim(), self._legend_key()
        todo = []
        for k, p in self.problems.items():
            if k == self.key:
                continue
            st = self._states.get(k)
            if st is None:
                st = self._states[k] = p.state(self._controller(self.designs[k]))
            shown = self.show_name if self.show_name in p.bounds else "combined"
            want = _wanted_range(st, p.bounds[shown])
            lk = tuple(float(x) for x in p.templates.omega)
            vkey = ((-360.0, 0.0), want, float(self.figure.dpi), tuple(self.figure.bbox.size),
                    lk)
            if vkey not in self._grid_cache and (want, lk) not in todo:
                todo.append((want, lk))
        if not todo:
            return
        try:
            self._offscreen = True
            for want, lk in todo:
                self.ax.set_xlim(-360, 0)
                self.ax.set_ylim(*want)
                self._show_legend(lk)
                # renders into the canvas without sending it (the draw event caches the grid)
                FigureCanvasAgg.draw(self.canvas)
        finally:
            self._offscreen = False
            self.ax.set_ylim(*ylim)
            self._show_legend(legend)
        # the canvas again holds the picture the browser shows
        self.canvas.restore_region(self._layers["region"])
        for art in (*self._outlines, self._line, self._marks, self._bad, *self._labels):
            self.figure.draw_artist(art)

    # ------------------------------------------------------------------ chart modes
    def _on_chart_mode(self, change):
        tb = self.canvas.toolbar
        mode = str(getattr(tb.mode, "name", tb.mode)).lower()
        want = change["new"]
        if want == "zoom" and "zoom" not in mode:
            tb.zoom()
        elif want == "pan" and "pan" not in mode:
            tb.pan()
        elif want == "inspect":
            if "zoom" in mode:
                tb.zoom()
            elif "pan" in mode:
                tb.pan()
        if want != "inspect":
            self._auto_view = False

    def _reset_view(self):
        self._auto_view = True
        self.act()

    def snapshot(self):
        """The chart as it is now, as a static PNG for the notebook (``IPython`` Image)."""
        from IPython.display import Image  # optional: only inside a notebook

        arts = (*self._bound_artists, self._title, *self._m_texts, *self._outlines,
                self._line, self._marks, self._bad, *self._labels)
        self._snapshot = True
        try:
            for a in arts:
                a.set_animated(False)
            buf = _io.BytesIO()
            self.figure.savefig(buf, format="png", dpi=self.figure.dpi)
        finally:
            for a in arts:
                a.set_animated(True)
            self._snapshot = False
        self._layers = None  # the canvas now holds the snapshot: every layer is restored
        self.act()
        return Image(data=buf.getvalue(), format="png")

    def _ipython_display_(self):
        from IPython.display import display  # optional: only inside a notebook

        display(self.ui)


def loop_shaper(problems: Mapping, save_path=None, **kw) -> LoopShaper:
    """Build the loop-shaping UI for one or more loops.

    Parameters
    ----------
    problems : mapping of key -> ShaperProblem
        E.g. ``{1: ShaperProblem(...), 2: ShaperProblem(...)}`` (keys become the loop
        selector's values and the ``loops`` keys of the saved document).
    save_path : path, optional
        Where "save" writes (default ``data/design.json``).
    **kw
        ``family_label``, ``extra_document`` (more entries of the saved document),
        ``width``, ``height`` (figure size, inches).

    Returns
    -------
    LoopShaper
    """
    return LoopShaper(problems, save_path=save_path, **kw)
