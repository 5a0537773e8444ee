"""Nichols-chart drawings for QFT: M-contours, templates, bounds, loops, tracking models.

Frequency labels (of templates, bounds and the marks on a loop) are not placed when they are
drawn but when the figure is rendered, by one :class:`FrequencyLabels` artist per axes: each
label goes to the free spot nearest its preferred point (a bound's or template's highest
point) along its own curve, so that no two labels of the axes overlap, whatever the axis
limits set afterwards.
"""

from __future__ import annotations

from types import MappingProxyType

import control
import matplotlib as mpl
import numpy as np
from matplotlib import patheffects
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.text import Text
from matplotlib.transforms import IdentityTransform

from .. import _validate as V
from ..bounds import Bounds
from ..plant import check_frequencies
from ..templates import TemplateSet
from .style import subplots

__all__ = [
    "FrequencyLabels",
    "SPEC_STYLE",
    "bound_polyline",
    "frequency_labels",
    "nichols_grid",
    "plot_bounds",
    "plot_loop",
    "plot_templates",
    "plot_tracking_models",
]

_M_LEVELS_DB = (-20.0, -12.0, -6.0, -3.0, -1.0, 0.0, 1.0, 1.58, 3.0, 6.0)


def _fig_ax(ax, **kw):
    if ax is None:
        fig, ax = subplots(1, 1, **kw)
    else:
        V.instance(ax, Axes, "ax", "a matplotlib Axes or None")
        fig = ax.figure
    return fig, ax


class FrequencyLabels(Artist):
    """The frequency labels of one axes, placed at draw time so that none overlaps another.

    A label has candidate anchor points (data coordinates, e.g. every phase of a bound's top
    edge) and a preferred one. When the axes is drawn, labels with a single candidate
    (``fixed``) are placed first, then the others in the order they were added; each takes
    the candidate nearest its preferred point (in screen distance, a drop below the preferred
    height counting 3× a sideways shift) whose text box lies inside the axes and overlaps
    neither the legend nor a label placed before it. If every candidate collides, the
    preferred visible one is used; a label with no visible candidate is not drawn.

    Use :func:`frequency_labels` to get the artist of an axes.
    """

    def __init__(self, fontsize: float = 6.0):
        super().__init__()
        self.fontsize = fontsize
        self.items: list[dict] = []
        self.placed: list[tuple[str, float, float]] = []  # (text, x0, y0) display, last draw
        self.set_zorder(5)

    def add(self, text, xs, ys, pref, color="k", offset=(0.0, 2.0), ha="center",
            fixed=False):
        """Add a label.

        Parameters
        ----------
        text : str
        xs, ys : array_like
            Candidate anchor points in data coordinates (NaN entries are skipped).
        pref : int
            Index of the preferred candidate.
        color : color
        offset : (float, float)
            Offset of the text box from the anchor in points (x, y: box bottom).
        ha : {"center", "left"}
            Horizontal alignment of the box on the anchor.
        fixed : bool
            Only the preferred candidate is allowed (e.g. a mark on a loop).
        """
        xs = np.atleast_1d(np.asarray(xs, float))
        ys = np.atleast_1d(np.asarray(ys, float))
        if fixed:
            xs, ys, pref = xs[pref : pref + 1], ys[pref : pref + 1], 0
        self.items.append(dict(text=str(text), xs=xs, ys=ys, pref=int(pref), color=color,
                               offset=offset, ha=ha, fixed=bool(fixed)))
        self.stale = True

    def draw(self, renderer):
        if not self.get_visible() or not self.items or self.axes is None:
            return
        ax = self.axes
        box = ax.bbox
        # clear space between labels: a word space sideways, a hairline vertically
        padx, pady = renderer.points_to_pixels(3.0), renderer.points_to_pixels(1.0)
        taken = np.empty((0, 4))  # x0, y0, x1, y1 of the placed boxes (display)
        legend = ax.get_legend()
        if legend is not None and legend.get_visible():
            lb = legend.get_window_extent(renderer)
            taken = np.array([[lb.x0, lb.y0, lb.x1, lb.y1]])
        self.placed = []
        order = [k for k, it in enumerate(self.items) if it["fixed"]]
        order += [k for k, it in enumerate(self.items) if not it["fixed"]]
        for k in order:
            it = self.items[k]
            txt = Text(0.0, 0.0, it["text"], fontsize=self.fontsize, color=it["color"],
                       ha="left", va="bottom", transform=IdentityTransform(), clip_on=False)
            # a thin white halo keeps the digits readable where the label crosses a line
            txt.set_path_effects([patheffects.withStroke(linewidth=1.6, foreground="white")])
            txt.set_figure(ax.figure)
            ext = txt.get_window_extent(renderer)
            w, h = ext.width, ext.height
            pts = ax.transData.transform(np.column_stack([it["xs"], it["ys"]]))
            ox, oy = (renderer.points_to_pixels(v) for v in it["offset"])
            x0 = pts[:, 0] + ox - (0.5 * w if it["ha"] == "center" else 0.0)
            y0 = pts[:, 1] + oy
            x1, y1 = x0 + w, y0 + h
            ok = np.isfinite(x0) & np.isfinite(y0)
            with np.errstate(invalid="ignore"):
                ok &= (x0 >= box.x0) & (x1 <= box.x1) & (y0 >= box.y0) & (y1 <= box.y1)
            if not ok.any():
                continue
            pref = it["pref"] if ok[it["pref"]] else int(np.flatnonzero(ok)[
                np.argmin(np.abs(np.flatnonzero(ok) - it["pref"]))])
            px, py = pts[pref]
            with np.errstate(invalid="ignore"):
                score = 3.0 * np.maximum(py - pts[:, 1], 0.0) + np.abs(pts[:, 0] - px) + (
                    np.maximum(pts[:, 1] - py, 0.0))
            score = np.where(ok, score, np.inf)
            tx0, ty0, tx1, ty1 = (taken[None, :, c] for c in range(4))
            clash = (
                (x0[:, None] < tx1 + padx) & (x1[:, None] > tx0 - padx)
                & (y0[:, None] < ty1 + pady) & (y1[:, None] > ty0 - pady)
            ).any(axis=1)
            free = np.where(clash, np.inf, score)
            j = int(np.argmin(free)) if np.isfinite(free).any() else pref
            txt.set_position((x0[j], y0[j]))
            txt.draw(renderer)
            taken = np.vstack([taken, [x0[j], y0[j], x1[j], y1[j]]])
            self.placed.append((it["text"], float(x0[j]), float(y0[j])))
        self.stale = False


def frequency_labels(ax) -> FrequencyLabels:
    """The :class:`FrequencyLabels` artist of ``ax`` (created and added on first use)."""
    V.instance(ax, Axes, "ax", "a matplotlib Axes")
    art = getattr(ax, "_qftlab_frequency_labels", None)
    if art is None or art.axes is not ax:
        art = FrequencyLabels()
        ax.add_artist(art)
        art.set_clip_on(False)
        ax._qftlab_frequency_labels = art
    return art


def nichols_grid(ax=None, phase_range=(-360.0, 0.0), mag_range=(-40.0, 40.0),
                 levels_db=_M_LEVELS_DB, color="0.75"):
    """Closed-loop M-contours ``20 log10 |L/(1+L)|`` on Nichols axes.

    Parameters
    ----------
    ax : matplotlib axes, optional
    phase_range : (float, float)
        Open-loop phase range in degrees.
    mag_range : (float, float)
        Open-loop magnitude range in dB.
    levels_db : sequence of float
        Contour levels of the closed-loop magnitude in dB.
    color : str

    Returns
    -------
    fig, ax
    """
    phase_range = _range(phase_range, "phase_range", "degrees")
    mag_range = _range(mag_range, "mag_range", "dB")
    levels_db = V.real_array(levels_db, "levels_db", ndim=1, what="contour levels in dB")
    fig, ax = _fig_ax(ax)
    ph = np.linspace(phase_range[0], phase_range[1], 721)
    mag = np.linspace(mag_range[0], mag_range[1], 601)
    P, M = np.meshgrid(ph, mag)
    L = 10 ** (M / 20) * np.exp(1j * np.radians(P))
    with np.errstate(divide="ignore"):
        T = 20 * np.log10(np.abs(L / (1 + L)))
    cs = ax.contour(P, M, T, levels=sorted(levels_db), colors=color, linewidths=0.4,
                    linestyles="-")
    ax.clabel(cs, fmt=lambda v: f"{v:g} dB", fontsize=5, inline=True)
    ax.plot([-180.0], [0.0], marker="+", color="k", ms=6, mew=0.8, ls="none")
    ax.set_xlim(*phase_range)
    ax.set_ylim(*mag_range)
    ax.set_xlabel("open-loop phase (deg)")
    ax.set_ylabel("open-loop magnitude (dB)")
    return fig, ax


def _range(value, name, unit):
    r = V.real_array(value, name, what=f"(low, high) in {unit}")
    if r.shape != (2,) or not r[0] < r[1]:
        raise ValueError(f"{name} must be (low, high) in {unit} with low < high, got {value!r}")
    return float(r[0]), float(r[1])


def _subset(obj, omega, name="omega"):
    """Indices of the requested design frequencies (all when ``omega`` is None)."""
    if omega is None:
        return list(range(obj.omega.size))
    w = V.real_array(omega, name, what="design frequencies in rad/s")
    return [obj.index(x) for x in np.atleast_1d(w)]


def _colors(n):
    cmap = mpl.colormaps["viridis"]
    return [cmap(x) for x in np.linspace(0.0, 0.9, max(n, 1))]


def plot_templates(tpl, ax=None, omega=None, points=False, label=True, color=None,
                   linestyle="-", name=None, nominal=True):
    """Template outlines of a :class:`qftlab.templates.TemplateSet`, nominal points marked.

    Parameters
    ----------
    tpl : TemplateSet
    ax : matplotlib axes, optional
    omega : sequence of float, optional
        Subset of design frequencies to draw; default all.
    points : bool
        Also draw every sample as a small dot.
    label : bool
        Write the frequency next to each template.
    color : color or sequence of colors, optional
        One colour per frequency (default a viridis ramp) or one for all.
    linestyle : str
    name : str, optional
        Legend label for this family.
    nominal : bool
        Mark the nominal plant (a square).

    Returns
    -------
    fig, ax
    """
    V.instance(tpl, TemplateSet, "tpl", "a qftlab.templates.TemplateSet")
    fig, ax = _fig_ax(ax)
    idx = _subset(tpl, omega)
    cols = _colors(len(idx)) if color is None else (
        list(color) if isinstance(color, (list, tuple)) and len(color) == len(idx)
        else [color] * len(idx)
    )
    for n, (i, c) in enumerate(zip(idx, cols, strict=True)):
        t = tpl[i]
        ax.plot(t.outline_phase_deg, t.outline_mag_db, color=c, ls=linestyle,
                label=name if (name and n == 0) else None)
        if points:
            ax.plot(t.phase_deg, t.mag_db, ".", color=c, ms=1.0)
        if nominal:
            ax.plot(t.nominal_phase_deg, t.nominal_mag_db, "s", color=c, ms=2.5, mfc="none")
        if label:
            j = int(np.argmax(t.outline_mag_db))
            frequency_labels(ax).add(f"{t.omega:g}", t.outline_phase_deg, t.outline_mag_db, j,
                                     color=c, offset=(2.0, 2.0), ha="left")
    ax.set_xlabel("phase (deg)")
    ax.set_ylabel("magnitude (dB)")
    return fig, ax


#: line style of each spec's bounds in :func:`plot_bounds` (matplotlib ``ls``, ``lw`` in pt);
#: other spec names are drawn solid, 0.8 pt
SPEC_STYLE = MappingProxyType({
    "stability": dict(ls="--", lw=0.8),
    "tracking": dict(ls=":", lw=1.0),
    "disturbance": dict(ls="-.", lw=0.8),
    "combined": dict(ls="-", lw=1.3),
})


def _edges(b, i, order):
    """Bound ``i``'s edges that exist somewhere (top edges, then bottom edges): each a
    magnitude array (dB) over the phases ``b.phases[order]``, NaN where it does not exist."""
    for edge in (b.hi[i][order], b.lo[i][order]):
        for m in range(edge.shape[1]):
            y = np.where(np.isfinite(edge[:, m]), edge[:, m], np.nan)
            if not np.all(np.isnan(y)):
                yield y


def bound_polyline(b, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Every edge of one frequency's bound as a single polyline, for one line artist.

    The edges :func:`plot_bounds` draws one line each, joined in the same order with a NaN
    point between them, so a live chart updates one artist per frequency instead of
    creating one per edge.

    Parameters
    ----------
    b : Bounds
    i : int
        Index of the design frequency in ``b.omega``.

    Returns
    -------
    phase, magnitude : numpy.ndarray
        Degrees and dB, equal length; NaN separates the edges. Both empty when the bound is
        inactive or has no finite edge.
    """
    V.instance(b, Bounds, "b", "a qftlab.bounds.Bounds")
    n = b.omega.size
    if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < n:
        raise ValueError(f"i must be an index of b.omega (an int in 0..{n - 1}), got {i!r}")
    if not b.active[i]:
        return np.empty(0), np.empty(0)
    order = np.argsort(b.phases)
    ph = b.phases[order]
    gap = np.array([np.nan])
    xs, ys = [], []
    for y in _edges(b, i, order):
        xs += [ph, gap]
        ys += [y, gap]
    if not ys:
        return np.empty(0), np.empty(0)
    return np.concatenate(xs[:-1]), np.concatenate(ys[:-1])


def plot_bounds(bounds, ax=None, omega=None, color=None, label=True, style=None,
                legend=True):
    """Bounds on the nominal loop on Nichols axes.

    Each forbidden interval's finite edges are drawn against phase: the top edge (the loop
    must stay above it) and the bottom edge (the loop must stay below it) with the same
    line, the forbidden side lying between them.

    Parameters
    ----------
    bounds : Bounds or dict of str -> Bounds
        One bound or several (e.g. the output of :func:`qftlab.bounds.compute_all`).
    ax : matplotlib axes, optional
    omega : sequence of float, optional
        Subset of design frequencies; default all active ones.
    color : sequence of colors, optional
        One per design frequency.
    label : bool
        Write each frequency on its bound's top edge: at the highest point, or the nearest
        free spot along the edge when another label is there (see :class:`FrequencyLabels`).
    style : dict of str -> dict, optional
        Line style per spec name (default: stability dashed, tracking dotted, disturbance
        dash-dot, combined solid).
    legend : bool

    Returns
    -------
    fig, ax
    """
    if isinstance(bounds, dict):
        if not bounds:
            raise ValueError("bounds must hold at least one Bounds")
        for k, b in bounds.items():
            V.instance(b, Bounds, f"bounds[{k!r}]", "a qftlab.bounds.Bounds")
        items = list(bounds.items())
    else:
        V.instance(bounds, Bounds, "bounds", "a qftlab.bounds.Bounds or a dict of them")
        items = [(bounds.spec, bounds)]
    new_axes = ax is None
    fig, ax = _fig_ax(ax)
    ref = items[0][1]
    idx = _subset(ref, omega)
    cols = _colors(ref.omega.size) if color is None else list(color)
    sty = dict(SPEC_STYLE)
    if style:
        sty.update(style)
    seen = set()
    for name, b in items:
        st = sty.get(name, dict(ls="-", lw=0.8))
        order = np.argsort(b.phases)
        ph = b.phases[order]
        for i in idx:
            if not b.active[i]:
                continue
            c = cols[i] if len(cols) > i else cols[0]
            hi = b.hi[i][order]
            for y in _edges(b, i, order):
                lab = name if (legend and name not in seen) else None
                seen.add(name)
                ax.plot(ph, y, color=c, label=lab, **st)
            if label and name == items[-1][0]:
                top = np.where(np.isfinite(hi), hi, -np.inf).max(axis=1)
                if np.any(np.isfinite(top)):
                    k = int(np.argmax(top))
                    top = np.where(np.isfinite(top), top, np.nan)
                    frequency_labels(ax).add(f"{b.omega[i]:g}", ph, top, k, color=c)
    if new_axes:
        ax.set_xlim(-360, 0)
    ax.set_xlabel("open-loop phase (deg)")
    ax.set_ylabel("open-loop magnitude (dB)")
    if legend and seen:
        ax.legend(loc="lower right")
    return fig, ax


def _nichols_curve(L0, omega):
    resp = V.as_array(L0(1j * omega), "L0", complex, "a loop whose response is complex")
    resp = resp.ravel()
    if resp.shape != omega.shape:
        raise ValueError(f"L0 must give one value per frequency, got shape {resp.shape}")
    ph = np.degrees(np.unwrap(np.angle(resp)))
    # one consistent shift so the curve lies in (-360, 0] where possible
    ph = ph - 360.0 * np.ceil(np.max(ph) / 360.0)
    return ph, 20 * np.log10(np.abs(resp))


def plot_loop(L0, ax=None, omega=None, marks=None, color="k", label="L0"):
    """Nichols curve of a loop ``L0`` with its design-frequency points marked.

    Parameters
    ----------
    L0 : control.TransferFunction or callable of s
    ax : matplotlib axes, optional
    omega : array_like, optional
        Frequencies of the curve (rad/s); default ``logspace(-3, 5, 800)``.
    marks : array_like, optional
        Design frequencies to mark and label.
    color : color
    label : str

    Returns
    -------
    fig, ax
    """
    if not (isinstance(L0, control.LTI) or callable(L0)):
        raise TypeError(
            f"L0 must be a control.TransferFunction or callable, got {type(L0).__name__}"
        )
    if isinstance(L0, control.LTI) and (L0.ninputs != 1 or L0.noutputs != 1):
        raise ValueError("L0 must be a SISO system")
    w = np.logspace(-3, 5, 800) if omega is None else check_frequencies(omega)
    if marks is not None:
        marks = check_frequencies(marks, name="marks")
        w = np.unique(np.concatenate([w, marks]))
    fig, ax = _fig_ax(ax)
    ph, mag = _nichols_curve(L0, w)
    ax.plot(ph, mag, color=color, lw=1.0, label=label)
    if marks is not None:
        for wm in np.asarray(marks, float):
            k = int(np.argmin(np.abs(w - wm)))
            ax.plot(ph[k], mag[k], "o", color=color, ms=2.5)
            frequency_labels(ax).add(f"{wm:g}", ph, mag, k, color=color, offset=(3.0, -7.0),
                                     ha="left", fixed=True)
    return fig, ax


def plot_tracking_models(upper, lower, t_end=0.2, ax=None, n=2001, settling_band=0.02,
                         settling_time=None, overshoot=None):
    """Step responses of the tracking models: the acceptable output bounds.

    Parameters
    ----------
    upper, lower : control.TransferFunction
        ``Tu`` and ``Tl``.
    t_end : float
        Final time (s).
    ax : matplotlib axes, optional
    n : int
        Number of time samples.
    settling_band : float
        Band drawn around the final value after ``settling_time``.
    settling_time, overshoot : float, optional
        Specification marks (s; fraction) drawn as thin lines.

    Returns
    -------
    fig, ax
    """
    for label, tf in (("upper", upper), ("lower", lower)):
        if not isinstance(tf, control.TransferFunction) or tf.ninputs != 1 or tf.noutputs != 1:
            raise TypeError(f"{label} must be a SISO control.TransferFunction")
    t_end = V.real(t_end, "t_end", positive=True, unit="(s)")
    n = V.integer(n, "n", minimum=2)
    if n > 10**6:
        raise ValueError(f"n must be at most 1e6 time samples, got {n}")
    settling_band = V.real(settling_band, "settling_band", positive=True)
    if settling_time is not None:
        settling_time = V.real(settling_time, "settling_time", positive=True, unit="(s)")
    if overshoot is not None:
        overshoot = V.real(overshoot, "overshoot", nonnegative=True)
    fig, ax = _fig_ax(ax)
    t = np.linspace(0.0, t_end, n)
    _, yu = control.step_response(upper, t)
    _, yl = control.step_response(lower, t)
    yu, yl = np.asarray(yu).ravel(), np.asarray(yl).ravel()
    ax.fill_between(t, yl, yu, color="0.88", lw=0, label="acceptable outputs")
    ax.plot(t, yu, color="tab:red", label="upper model $T_U$")
    ax.plot(t, yl, color="tab:blue", label="lower model $T_L$")
    if overshoot is not None:
        ax.axhline(1.0 + overshoot, color="0.4", lw=0.5, ls="--")
    if settling_time is not None:
        ax.axvline(settling_time, color="0.4", lw=0.5, ls="--")
        ax.fill_between([settling_time, t_end], 1 - settling_band, 1 + settling_band,
                        color="0.6", alpha=0.25, lw=0)
    ax.set_xlim(0.0, t_end)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("step response")
    ax.legend(loc="lower right")
    return fig, ax
