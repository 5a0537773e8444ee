"""The Nichols plots draw the data they are given: loop curve, template outlines, bounds."""

import control
import matplotlib.pyplot as plt
import numpy as np
import pytest

from qftlab import bounds as bd
from qftlab import plotting, specs
from qftlab.plant import ParametricPlant
from qftlab.templates import templates


def _new_lines(ax, n0):
    return ax.lines[n0:]


def test_plot_loop_draws_the_loop_nichols_coordinates():
    """The curve of L = 4/(s(s+1)^2) is phase -90 - 2 atan(w) deg (unwrapped through -180,
    down to -270) against 20 log10(4/(w(1 + w^2))) dB, and each mark sits on it at its
    frequency. Fails on a curve wrapped into (-180, 180] (a jump at -180), a dB factor, or a
    mark at the wrong frequency."""
    L = control.tf([4.0], [1.0, 2.0, 1.0, 0.0])
    w = np.logspace(-2, 2, 300)
    marks = np.array([0.1, 1.0, 10.0])
    fig, ax = plt.subplots()
    plotting.plot_loop(L, ax=ax, omega=w, marks=marks)
    curve = [ln for ln in ax.lines if ln.get_label() == "L0"]
    assert len(curve) == 1
    x, y = (np.asarray(v, float) for v in curve[0].get_data())
    ww = np.unique(np.r_[w, marks])
    np.testing.assert_allclose(x, -90.0 - 2 * np.degrees(np.arctan(ww)), atol=1e-9)
    np.testing.assert_allclose(y, 20 * np.log10(4.0 / (ww * (1 + ww**2))), atol=1e-9)
    dots = [ln for ln in ax.lines if ln.get_marker() == "o"]
    assert len(dots) == marks.size
    for wm, ln in zip(marks, dots, strict=True):
        px, py = (float(np.ravel(v)[0]) for v in ln.get_data())
        assert px == pytest.approx(-90.0 - 2 * np.degrees(np.arctan(wm)), abs=1e-9)
        assert py == pytest.approx(20 * np.log10(4.0 / (wm * (1 + wm**2))), abs=1e-9)
    plt.close(fig)


def test_plot_templates_draws_the_outline_and_the_nominal():
    """Each template is drawn as its closed outline at the analytic Nichols coordinates of the
    outline samples of a/(s(s+b)), the nominal as a square at its own point. Fails on an
    outline drawn in the wrong order or coordinates, or a nominal mark at another member."""
    plant = ParametricPlant(lambda s, a, b: a / (s * (s + b)), {"a": (0.6, 1.1), "b": (0.5, 8.0)},
                            nominal={"a": 0.6, "b": 8.0})
    tpl = templates(plant, [0.7, 10.0], plant.grid(5))
    fig, ax = plt.subplots()
    plotting.plot_templates(tpl, ax=ax, label=False)
    outlines = [ln for ln in ax.lines if ln.get_marker() in ("None", None, "")]
    squares = [ln for ln in ax.lines if ln.get_marker() == "s"]
    assert len(outlines) == len(squares) == 2
    for i, (ln, sq) in enumerate(zip(outlines, squares, strict=True)):
        w = tpl.omega[i]
        ring = np.append(tpl.outline_indices(i), tpl.outline_indices(i)[0])
        a, b = tpl.params["a"][ring], tpl.params["b"][ring]
        x, y = (np.asarray(v, float) for v in ln.get_data())
        np.testing.assert_allclose(x, -90 - np.degrees(np.arctan(w / b)), atol=1e-9)
        np.testing.assert_allclose(y, 20 * np.log10(a / (w * np.hypot(w, b))), atol=1e-9)
        sx, sy = (float(np.ravel(v)[0]) for v in sq.get_data())
        assert sx == pytest.approx(-90 - np.degrees(np.arctan(w / 8.0)), abs=1e-9)
        assert sy == pytest.approx(20 * np.log10(0.6 / (w * np.hypot(w, 8.0))), abs=1e-9)
    plt.close(fig)


@pytest.mark.parametrize("shuffle", [False, True], ids=["sorted", "shuffled_grid"])
def test_plot_bounds_draws_each_edge_at_its_phase(shuffle):
    """A hand-made bound, forbidden (-inf, top) at -190/-180/0 deg and (lo, hi) = (-5, 8) dB
    at -90 deg, at one of two frequencies: the top edges and the one bottom edge are drawn
    at exactly those phases and magnitudes (NaN elsewhere), phases ascending whatever the
    grid order, and the inactive frequency draws nothing. Fails on an edge drawn against the
    unsorted grid, a lower edge left out or a top edge drawn at the bottom, and a bound
    drawn for an inactive frequency."""
    phases = bd.phase_grid(10.0)
    if shuffle:
        phases = np.random.default_rng(2).permutation(phases)
    lo = np.full((2, phases.size, 1), np.nan)
    hi = np.full_like(lo, np.nan)
    tops = {-190.0: 6.0, -180.0: 5.0, 0.0: 3.0}
    for ph, t in tops.items():
        j = int(np.argmin(np.abs(phases - ph)))
        lo[0, j, 0], hi[0, j, 0] = -np.inf, t
    j90 = int(np.argmin(np.abs(phases + 90.0)))
    lo[0, j90, 0], hi[0, j90, 0] = -5.0, 8.0
    lo[1] = -np.inf
    hi[1] = 1.0
    b = bd.Bounds("stability", np.array([1.0, 2.0]), phases, lo, hi, np.array([True, False]),
                  np.array([False, False]), ("stability",))
    fig, ax = plt.subplots()
    n0 = len(ax.lines)
    plotting.plot_bounds(b, ax=ax, label=False, legend=False)
    drawn = _new_lines(ax, n0)
    assert len(drawn) == 2  # top edges and bottom edges of frequency 0 only
    grid = np.sort(phases)
    want_top = np.full(grid.size, np.nan)
    for ph, t in {**tops, -90.0: 8.0}.items():
        want_top[np.argmin(np.abs(grid - ph))] = t
    want_low = np.full(grid.size, np.nan)
    want_low[np.argmin(np.abs(grid + 90.0))] = -5.0
    got = [tuple(np.asarray(v, float) for v in ln.get_data()) for ln in drawn]
    for x, _ in got:
        np.testing.assert_array_equal(x, grid)
    ys = sorted((y for _, y in got), key=lambda y: np.nansum(y))
    np.testing.assert_array_equal(ys[0], want_low)
    np.testing.assert_array_equal(ys[1], want_top)
    plt.close(fig)


def test_bound_polyline_holds_every_edge_plot_bounds_draws_in_order_split_by_nan():
    """On real stability bounds of a/(s(s+b)) at three frequencies (one of them with two
    forbidden intervals at some phases, so four edges), each frequency's single polyline
    is exactly the lines :func:`plot_bounds` draws for it, joined in their order with one
    NaN point between them, and an inactive frequency gives an empty polyline. Fails on a
    dropped edge (the live shaper would hide part of a bound), edges joined without a NaN
    (a false line across the chart) or against the unsorted phase grid."""
    plant = ParametricPlant(lambda s, a, b: a / (s * (s + b)), {"a": (0.6, 1.1), "b": (0.5, 8.0)})
    tpl = templates(plant, [0.5, 3.0, 30.0], plant.grid(7))
    b = bd.compute_bounds(tpl, specs.RobustStability(1.2))
    colours = ["r", "g", "b"]
    fig, ax = plt.subplots()
    plotting.plot_bounds(b, ax=ax, label=False, legend=False, color=colours)
    n_edges = 0
    for i, c in enumerate(colours):
        mine = [ln for ln in ax.lines if ln.get_color() == c]
        x, y = plotting.bound_polyline(b, i)
        gaps = np.flatnonzero(np.isnan(x))
        assert gaps.size == len(mine) - 1
        np.testing.assert_array_equal(np.isnan(y[gaps]), True)
        xs, ys = np.split(x, gaps), np.split(y, gaps)
        xs = [xs[0]] + [p[1:] for p in xs[1:]]
        ys = [ys[0]] + [p[1:] for p in ys[1:]]
        for ln, px, py in zip(mine, xs, ys, strict=True):
            lx, ly = (np.asarray(v, float) for v in ln.get_data())
            np.testing.assert_array_equal(px, lx)
            np.testing.assert_array_equal(py, ly)
        n_edges += len(mine)
    assert n_edges > len(colours)  # some frequency has more than one edge
    b.active[1] = False
    x, y = plotting.bound_polyline(b, 1)
    assert x.size == y.size == 0
    with pytest.raises(ValueError, match="index of b.omega"):
        plotting.bound_polyline(b, 3)
    plt.close(fig)
