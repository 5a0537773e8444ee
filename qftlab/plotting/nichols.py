"""Nichols-chart drawings for QFT: M-contours, templates, bounds, loops, tracking models."""

from __future__ import annotations

import control
import numpy as np

from .style import subplots

__all__ = [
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
        fig = ax.figure
    return fig, ax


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


def _colors(n):
    import matplotlib as mpl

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
    fig, ax = _fig_ax(ax)
    idx = range(len(tpl)) if omega is None else [tpl.index(w) for w in omega]
    idx = list(idx)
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
            ax.annotate(f"{t.omega:g}", (t.outline_phase_deg[j], t.outline_mag_db[j]),
                        textcoords="offset points", xytext=(2, 2), fontsize=6, color=c)
    ax.set_xlabel("phase (deg)")
    ax.set_ylabel("magnitude (dB)")
    return fig, ax


_SPEC_STYLE = {
    "stability": dict(ls="--", lw=0.8),
    "tracking": dict(ls=":", lw=1.0),
    "disturbance": dict(ls="-.", lw=0.8),
    "combined": dict(ls="-", lw=1.3),
}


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
        Write the frequency at the top edge's highest point.
    style : dict of str -> dict, optional
        Line style per spec name (default: stability dashed, tracking dotted, disturbance
        dash-dot, combined solid).
    legend : bool

    Returns
    -------
    fig, ax
    """
    new_axes = ax is None
    fig, ax = _fig_ax(ax)
    items = bounds.items() if isinstance(bounds, dict) else [(bounds.spec, bounds)]
    items = list(items)
    ref = items[0][1]
    idx = list(range(ref.omega.size)) if omega is None else [ref.index(w) for w in omega]
    cols = _colors(ref.omega.size) if color is None else list(color)
    sty = dict(_SPEC_STYLE)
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
            lo = b.lo[i][order]
            hi = b.hi[i][order]
            for edge in (hi, lo):
                for m in range(edge.shape[1]):
                    y = np.where(np.isfinite(edge[:, m]), edge[:, m], np.nan)
                    if np.all(np.isnan(y)):
                        continue
                    lab = name if (legend and name not in seen) else None
                    seen.add(name)
                    ax.plot(ph, y, color=c, label=lab, **st)
            if label and name == items[-1][0]:
                top = np.where(np.isfinite(hi), hi, -np.inf).max(axis=1)
                if np.any(np.isfinite(top)):
                    k = int(np.argmax(top))
                    ax.annotate(f"{b.omega[i]:g}", (ph[k], top[k]),
                                textcoords="offset points", xytext=(2, 2), fontsize=6, color=c)
    if new_axes:
        ax.set_xlim(-360, 0)
    ax.set_xlabel("open-loop phase (deg)")
    ax.set_ylabel("open-loop magnitude (dB)")
    if legend and seen:
        ax.legend(loc="lower right")
    return fig, ax


def _nichols_curve(L0, omega):
    resp = np.asarray(L0(1j * omega), dtype=complex).ravel()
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
    fig, ax = _fig_ax(ax)
    w = np.logspace(-3, 5, 800) if omega is None else np.asarray(omega, float)
    if marks is not None:
        w = np.unique(np.concatenate([w, np.asarray(marks, float)]))
    ph, mag = _nichols_curve(L0, w)
    ax.plot(ph, mag, color=color, lw=1.0, label=label)
    if marks is not None:
        for wm in np.asarray(marks, float):
            k = int(np.argmin(np.abs(w - wm)))
            ax.plot(ph[k], mag[k], "o", color=color, ms=2.5)
            ax.annotate(f"{wm:g}", (ph[k], mag[k]), textcoords="offset points",
                        xytext=(3, -7), fontsize=6, color=color)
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
