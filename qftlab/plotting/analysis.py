"""Plots of a design's linear analysis over the family (tables of :mod:`qftlab.analysis`)."""

from __future__ import annotations

import numpy as np

from .style import subplots

__all__ = ["plot_worst_case"]


def plot_worst_case(tables, ax=None, limit=None, marks=None, ylabel="worst case", db=True):
    """Worst-case closed-loop magnitude over the family against frequency.

    Parameters
    ----------
    tables : dict of str -> pandas.DataFrame
        Label -> a :func:`qftlab.analysis.worst_case` table (columns ``omega``, ``worst``).
    ax : matplotlib axes, optional
    limit : float, optional
        A constant limit drawn as a dashed line.
    marks : sequence of float, optional
        Frequencies (rad/s) marked by thin vertical lines, e.g. the design frequencies.
    ylabel : str
    db : bool
        Draw magnitudes in dB (default) or absolute.

    Returns
    -------
    fig, ax
    """
    if not isinstance(tables, dict) or not tables:
        raise TypeError("tables must be a non-empty dict of label -> worst_case DataFrame")
    for label, t in tables.items():
        if not {"omega", "worst"} <= set(getattr(t, "columns", ())):
            raise ValueError(f"table {label!r} needs the columns 'omega' and 'worst'")
    if ax is None:
        fig, ax = subplots(1, 1, width="single")
    else:
        fig = ax.figure

    def scale(v):
        v = np.asarray(v, dtype=float)
        return 20.0 * np.log10(v) if db else v

    for label, t in tables.items():
        ax.semilogx(t["omega"], scale(t["worst"]), label=label)
    if limit is not None:
        ax.axhline(float(scale(limit)), color="0.3", ls="--", lw=0.8,
                   label=f"limit {float(limit):g}")
    for w in [] if marks is None else np.atleast_1d(marks):
        ax.axvline(float(w), color="0.75", lw=0.5, zorder=0)
    ax.set_xlabel("frequency (rad/s)")
    ax.set_ylabel(f"{ylabel} (dB)" if db else ylabel)
    return fig, ax
