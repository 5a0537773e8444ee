"""Templates in Nichols coordinates."""

import numpy as np
import pytest

from qftlab.plant import ParametricPlant
from qftlab.templates import TemplateSet, templates, wrap_phase


def test_wrap_phase_range():
    np.testing.assert_allclose(wrap_phase([0.0, -360.0, 10.0, -370.0, 360.0, -180.0]),
                               [0.0, 0.0, -350.0, -10.0, 0.0, -180.0])


def test_paper_like_templates_coordinates_and_nominal():
    plant = ParametricPlant(lambda s, a, b: a / (s * (s + b)),
                            {"a": (0.62, 1.1), "b": (0.01, 30.0)},
                            nominal={"a": 0.62, "b": 30.0}, spacing={"b": "log"})
    w = [0.01, 0.7, 10.0, 1e4]
    tpl = templates(plant, w, plant.grid(9))
    P = tpl.response
    np.testing.assert_allclose(tpl.mag_db, 20 * np.log10(np.abs(P)))
    assert np.all((tpl.phase_deg > -360) & (tpl.phase_deg <= 0))
    # a/(s(s+b)) lies between -90 and -180 degrees
    assert np.all((tpl.phase_deg < -90) & (tpl.phase_deg > -180))
    np.testing.assert_allclose(np.exp(1j * np.radians(tpl.phase_deg)), P / np.abs(P), atol=1e-12)
    # nominal point is (a=0.62, b=30): lowest magnitude corner
    t0 = tpl[0]
    assert t0.nominal_mag_db == pytest.approx(20 * np.log10(0.62 / (0.01 * abs(0.01j + 30))))
    assert t0.outline_phase_deg[0] == t0.outline_phase_deg[-1]  # closed outline
    assert len(t0.outline_phase_deg) == 4 * 8 + 1
    s = tpl.summary()
    assert list(s["omega"]) == w
    assert s["height_db"].iloc[0] > 60 and s["width_deg"].iloc[-1] < 1
    df = tpl.to_dataframe()
    assert len(df) == 4 * 81 and {"a", "b", "phase_deg", "mag_db"} <= set(df.columns)


def test_template_across_the_180_cut_is_not_split():
    # phase runs from about -150 to -220 degrees: crosses -180
    plant = ParametricPlant(lambda s, k, tau: k * np.exp(-tau * s) / (s * (s + 1.0)),
                            {"k": (1.0, 3.0), "tau": (0.2, 1.4)}, nominal={"k": 1.0, "tau": 0.8})
    tpl = templates(plant, [1.0, 2.0], plant.grid(11))
    ph = tpl.phase_deg
    assert np.all((ph > -360) & (ph <= 0))
    assert np.all(ph.max(axis=1) - ph.min(axis=1) < 180)
    assert ph.min() < -180 < ph.max()  # the template straddles -180 in one piece
    # nominal sits inside its own template's phase range
    assert np.all((tpl.nominal_phase_deg >= ph.min(1) - 1e-9)
                  & (tpl.nominal_phase_deg <= ph.max(1) + 1e-9))


def test_random_sampling_gets_a_convex_hull_outline():
    plant = ParametricPlant(lambda s, a, b: a / (s + b), {"a": (1.0, 2.0), "b": (1.0, 3.0)})
    tpl = templates(plant, [1.0], plant.random(30, seed=1))
    assert tpl.boundary is None
    t = tpl[0]
    assert 3 <= len(t.outline_phase_deg) - 1 <= 30


def test_bad_inputs():
    plant = ParametricPlant(lambda s, a: a / (s + 1.0), {"a": (1.0, 2.0)})
    with pytest.raises(ValueError, match="increasing"):
        templates(plant, [2.0, 1.0], plant.grid(3))
    with pytest.raises(ValueError, match="positive"):
        templates(plant, [0.0, 1.0], plant.grid(3))
    empty = plant.points({"a": []})
    with pytest.raises(ValueError, match="empty template"):
        templates(plant, [1.0], empty)
    with pytest.raises(ValueError, match="empty template"):
        TemplateSet.from_response([1.0], np.zeros((1, 0), complex), [1.0 + 0j])
    with pytest.raises(ValueError, match="zero response"):
        TemplateSet.from_response([1.0], np.array([[0.0j, 1.0]]), [1.0 + 0j])
    with pytest.raises(ValueError, match="non-finite"):
        TemplateSet.from_response([1.0], np.array([[np.inf, 1.0]]), [1.0 + 0j])
    zero = ParametricPlant(lambda s, a: a * s / (s + 1.0), {"a": (0.0, 1.0)})
    with pytest.raises(ValueError, match="zero response"):
        templates(zero, [1.0], zero.grid(3))
    tpl = templates(plant, [1.0, 2.0], plant.grid(3))
    with pytest.raises(IndexError):
        tpl[5]
    with pytest.raises(ValueError, match="design frequency"):
        tpl.index(3.0)
