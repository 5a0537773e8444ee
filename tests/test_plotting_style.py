"""The figure writer: both formats, same bytes on every run, clear errors."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from qftlab import io, plotting


def draw():
    fig, ax = plotting.subplots(width="single")
    t = np.linspace(0, 1, 50)
    ax.plot(t, np.sin(6 * t))
    ax.set_xlabel("time (s)")
    return fig


def test_save_is_reproducible(tmp_path, monkeypatch):
    monkeypatch.setattr(io, "FIGURES_DIR", tmp_path)
    png, pdf = plotting.save(draw(), "demo")
    first = (png.read_bytes(), pdf.read_bytes())
    plotting.save(draw(), "demo")
    assert (png.read_bytes(), pdf.read_bytes()) == first
    assert first[0][:8] == b"\x89PNG\r\n\x1a\n" and first[1][:5] == b"%PDF-"
    assert b"CreationDate" not in first[1]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo.pdf", "demo.png"]
    plt.close("all")


def test_save_and_subplots_errors(tmp_path, monkeypatch):
    monkeypatch.setattr(io, "FIGURES_DIR", tmp_path)
    fig = draw()
    with pytest.raises(ValueError, match="bare file stem"):
        plotting.save(fig, "demo.png")
    with pytest.raises(ValueError, match="width"):
        plotting.subplots(width="wide")
    plt.close("all")
