"""Frequency labels on Nichols charts: every label readable, none on top of another."""

import matplotlib.pyplot as plt
import numpy as np

from qftlab import bounds, plotting, specs
from qftlab.plant import ParametricPlant
from qftlab.templates import templates


def _boxes(fig, ax):
    fig.canvas.draw()
    art = plotting.frequency_labels(ax)
    renderer = fig.canvas.get_renderer()
    out = []
    for text, x0, y0 in art.placed:
        t = plt.Text(0, 0, text, fontsize=art.fontsize)
        t.set_figure(fig)
        e = t.get_window_extent(renderer)
        out.append((text, x0, y0, x0 + e.width, y0 + e.height))
    return out


def test_labels_of_coinciding_bounds_do_not_overlap():
    """At high frequency the stability bounds of a plant coincide (the template shrinks to a
    point), so labels put at each bound's highest point land on one spot ("1000" printed over
    "10000"). Fails if the labels are placed without avoiding each other, or if a label is
    dropped or leaves the axes."""
    plant = ParametricPlant(lambda s, k, a: k / (s * (s + a)), {"k": (1.0, 2.0), "a": (1.0, 2.0)})
    omega = np.array([100.0, 1000.0, 10000.0, 100000.0])
    b = bounds.compute_bounds(templates(plant, omega, plant.grid(5)), specs.RobustStability(1.2))
    fig, ax = plt.subplots(figsize=(3.5, 2.6), dpi=100)
    plotting.plot_bounds(b, ax=ax, legend=False)
    ax.set_xlim(-360, 0)
    ax.set_ylim(-30, 30)  # limits set after drawing: placement must use the final ones
    boxes = _boxes(fig, ax)
    assert sorted(t for t, *_ in boxes) == sorted(f"{w:g}" for w in omega)
    inner = ax.bbox
    for i, (_, x0, y0, x1, y1) in enumerate(boxes):
        assert inner.x0 <= x0 and x1 <= inner.x1 and inner.y0 <= y0 and y1 <= inner.y1
        for _, u0, v0, u1, v1 in boxes[i + 1 :]:
            assert x1 <= u0 or u1 <= x0 or y1 <= v0 or v1 <= y0, "two labels overlap"
    plt.close(fig)


def test_loop_marks_stay_at_their_points_and_bound_labels_avoid_them():
    """Marks on a loop are fixed to their design-frequency point; a bound label that would
    sit on a mark's label moves. Fails if fixed marks are moved or not treated as obstacles."""
    import control

    plant = ParametricPlant(lambda s, k: k / (s * (s + 1.0)), {"k": (1.0, 2.0)})
    omega = np.array([1.0, 10.0])
    b = bounds.compute_bounds(templates(plant, omega, plant.grid(3)), specs.RobustStability(1.2))
    fig, ax = plt.subplots(figsize=(3.5, 2.6), dpi=100)
    plotting.plot_bounds(b, ax=ax, legend=False)
    L0 = control.tf([2.0], [1.0, 1.0, 0.0])
    plotting.plot_loop(L0, ax=ax, marks=omega)
    boxes = _boxes(fig, ax)
    assert len(boxes) == 4
    # the two marks (placed first) sit 3 pt right of and 7 pt below their points
    resp = np.asarray(L0(1j * omega)).ravel()
    pts = ax.transData.transform(np.column_stack([
        np.degrees(np.angle(resp)) - 360.0 * np.ceil(np.degrees(np.angle(resp)).max() / 360.0),
        20 * np.log10(np.abs(resp))]))
    for (_, x0, y0, *_), (px, py) in zip(boxes[:2], pts, strict=True):
        assert np.isclose(x0, px + 3.0 * 100 / 72, atol=0.6)
        assert np.isclose(y0, py - 7.0 * 100 / 72, atol=0.6)
    for i, (_, x0, y0, x1, y1) in enumerate(boxes):
        for _, u0, v0, u1, v1 in boxes[i + 1 :]:
            assert x1 <= u0 or u1 <= x0 or y1 <= v0 or v1 <= y0
    plt.close(fig)
