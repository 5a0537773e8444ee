"""The loop shaper without a browser: the one state, the readout, the honest save, the chart."""

import json
import math
import os
import stat

import control
import numpy as np
import pandas as pd
import pytest

from qftlab import bounds, interactive, specs, verify
from qftlab.controllers import PID, LagLead, Prefilter
from qftlab.document import loop_record, read_design
from qftlab.plant import ParametricPlant
from qftlab.templates import templates

W = [0.5, 2.0, 10.0, 50.0]
TU = control.tf([1.0 / 40, 1.0], [1 / 8.0**2, 2 * 0.7 / 8.0, 1])
TL = control.tf([1.0], np.polymul([1.0, 1], [1 / 8.0, 1]))
PAPER = PID(400.0, 40.0, 30.0)
_LL = PAPER.as_lag_lead()
#: meets every check of the toy problem (the published PID with 1.5x the gain)
GOOD = LagLead(1.5 * _LL.K, _LL.T1, _LL.T2).pid_limit()
#: a PID of eq. 9 with complex zeros (zeta = 0.6 at 3 rad/s): eq. 11 cannot write it
COMPLEX = PID(2 * 0.6 * 3.0 * 40.0, 9.0 * 40.0, 40.0)


def _problem(**kw):
    plant = ParametricPlant.rational(lambda k, a: ([k], [1, a, 0]),
                                     {"k": (1.0, 3.0), "a": (1.0, 3.0)}, nominal={"k": 1.0, "a": 1.0})
    tpl = templates(plant, W, plant.grid(9))

    def factory(mu, scale):
        return [specs.RobustStability(mu),
                specs.Sensitivity(specs.Limit.table(W, np.array([0.05, 0.3, 1.5, 2.0]) * scale),
                                  name="disturbance")]

    return interactive.ShaperProblem("toy", tpl, factory, tracking=(TU, TL),
                                     prefilter_omega=np.logspace(-0.5, 0.5, 30),
                                     paper=PAPER, **kw)


def _shown(sh):
    """As in a browser: the chart's view connects and asks for a full draw."""
    sh.canvas.draw()
    return sh


@pytest.fixture()
def shaper(tmp_path):
    return _shown(interactive.loop_shaper({1: _problem(optimum=GOOD)},
                                          save_path=tmp_path / "design.json"))


def _pid(sh):
    return sh.current_values()["pid"]


def test_slider_moves_follow_the_state_and_redraw_only_the_loop(shaper):
    """A kd value from the browser gives exactly ShaperProblem.state for that PID, moves the
    loop's line and redraws only the loop layer (the bounds' cached layer is reused); kd
    scales the whole controller (one key: 0.1 dB of loop gain at every frequency).

    Fails if a callback reads a stale value, if the chart is not updated, or if every key
    press redraws the bounds (the slow path)."""
    before_y = np.array(shaper._line.get_ydata(), float).copy()
    layer = shaper._layers["region"]
    shaper.sliders["kd"].value = 1.2 * shaper.sliders["kd"].value  # as the browser sends it
    pid = _pid(shaper)
    assert (pid.kp, pid.ki, pid.kd) == pytest.approx((1.2 * GOOD.kp, 1.2 * GOOD.ki,
                                                      1.2 * GOOD.kd), rel=1e-12)
    want = shaper.problem.state(pid)
    np.testing.assert_allclose(shaper.state["margins"]["margin_db"], want["margins"]["margin_db"])
    np.testing.assert_allclose(shaper._line.get_ydata(), want["curve"][1])
    assert not np.allclose(shaper._line.get_ydata(), before_y)
    assert shaper._layers["region"] is layer
    assert f"{want['kd']:.5g}" in shaper.readout.value
    ref = bounds.check_loop(shaper.problem.bounds["combined"],
                            pid.freqresp(W) * shaper.problem.templates.nominal)
    np.testing.assert_allclose(want["points"][1], ref["mag_db"], rtol=0, atol=1e-9)
    # shaper_state (the K, T1, T2 form) is the same state
    ll = pid.as_lag_lead()
    np.testing.assert_allclose(interactive.shaper_state(shaper.problem, ll.K, ll.T1, ll.T2)[
        "margins"]["margin_db"], want["margins"]["margin_db"], rtol=1e-12)


def test_rapid_alternating_loads_end_exactly_on_the_last_design(shaper):
    """Thirty alternating "start from paper"/"start from optimum" end on the optimum exactly
    (kp, ki, kd to the last bit, no slider-step snapping), the sliders show it, and the
    readout is that design's.

    Fails if a load goes through per-parameter slider callbacks (the issue's mixed design:
    K and T1 of one, T2 of the other) or snaps a value to a slider step (T1 = 0.016218 for
    0.016127)."""
    calls = []
    orig = shaper.act
    shaper.act = lambda **kw: (calls.append(kw), orig(**kw))[1]
    for k in range(30):
        shaper.buttons["start from paper" if k % 2 == 0 else "start from optimum"].click()
    assert len(calls) == 30  # one action per click: writing the widgets triggers none
    assert _pid(shaper) == GOOD
    kd, wn, zeta = interactive._zero_pair(GOOD)
    assert [shaper.sliders[n].value for n in ("kd", "wn", "zeta")] == [kd, wn, zeta]
    want = shaper.problem.state(GOOD)
    np.testing.assert_array_equal(shaper.state["margins"]["margin_db"],
                                  want["margins"]["margin_db"])


def test_a_typed_value_is_taken_exactly_and_a_key_step_is_relative(shaper):
    """The slider's box sends the typed number (kept exactly); a key step multiplies by
    10**0.005 (0.1 dB of gain) from the exact value, not from a grid point.

    Fails if values are snapped to a grid (the issue's label 1.603e+4 for K = 15954)."""
    shaper.sliders["kd"].value = 45.125
    assert shaper.current_values()["kd"] == 45.125 and _pid(shaper).kd == 45.125
    assert "kd = 45.125" in shaper.readout.value
    shaper.sliders["kd"].value = 45.125 * 10 ** interactive.KEY_STEP  # what an arrow key sends
    assert 20 * math.log10(shaper.current_values()["kd"] / 45.125) == pytest.approx(0.1)
    wn = shaper.current_values()["wn"]
    shaper.sliders["wn"].value = 2.5
    v = shaper.current_values()
    assert v["wn"] == pytest.approx(2.5, rel=1e-15) and v["kd"] == pytest.approx(
        45.125 * 10 ** interactive.KEY_STEP, rel=1e-15) and wn != 2.5


def test_complex_zeros_load_exactly_and_zeta_crosses_into_real_zeros(tmp_path):
    """A PID with complex zeros (design.json's "K": null) starts exactly (kp, ki, kd to the
    bit), the sliders show its ζ < 1 and ωn, the readout names the complex pair and no
    K, T1, T2; ζ moved past 1 gives two real zeros and K, T1, T2 again. The lag-lead (PID
    limit off) is refused for complex zeros, the state unchanged and the refusal shown.

    Fails if the shaper can only hold eq. 11's real zeros (the lead's optimum would not
    load, or load rounded), or if ζ and the zeros disagree."""
    sh = _shown(interactive.loop_shaper({1: _problem(optimum=COMPLEX)},
                                        save_path=tmp_path / "design.json"))
    assert _pid(sh) == COMPLEX
    v = sh.current_values()
    assert v["zeta"] == pytest.approx(0.6, rel=1e-12) and v["wn"] == pytest.approx(3.0)
    assert v["K"] is None and sh.state["K"] is None
    assert sh.sliders["zeta"].value == pytest.approx(0.6, rel=1e-12)
    z = sh.state["zeros"]
    assert z[0].imag != 0 and abs(z[0]) == pytest.approx(3.0)
    assert "complex zeros at −1.8 ± 2.4j rad/s" in sh.readout.value
    assert "K, T1, T2: none" in sh.readout.value
    sh.pid_limit.value = False  # as the user clicks it
    assert sh.designs[1]["pid_limit"] and _pid(sh) == COMPLEX
    assert "real zeros only" in sh.status.value
    sh.sliders["zeta"].value = 2.0
    st = sh.state
    assert st["K"] is not None and all(x.imag == 0 for x in st["zeros"])
    assert st["zeros"][0].real * st["zeros"][1].real == pytest.approx(9.0)  # ωn² kept
    assert "K = " in sh.readout.value and "real zeros at" in sh.readout.value
    rec = loop_record(COMPLEX, Prefilter(5.0, 9.0),
                             sh.problem.state(COMPLEX)["margins"])
    assert rec["K"] is None
    assert interactive._start_of(COMPLEX, "optimum") == (COMPLEX, math.inf)


def test_readout_names_the_binding_spec_and_sums_up_violations(shaper):
    """Per design frequency the readout names the spec whose bound is nearest, and the
    summary line says "all 4 met" or lists each violated frequency with its spec and margin.

    Fails if the summary counts wrongly or names another spec than the smallest margin."""
    m = shaper.state["margins"]
    assert shaper.state["summary"] == "all 4 met" and "all 4 met" in shaper.readout.value
    for r, spec in zip(m.itertuples(), shaper.state["binding"], strict=True):
        per = {n: getattr(r, f"margin_{n}") for n in ("stability", "disturbance")}
        if np.isfinite(min(per.values())):
            assert spec == min(per, key=per.get)
    # the margins table stays numeric (notebook 05 adds 0.0 to it)
    assert all(m[c].dtype.kind in "fb" for c in m.columns)
    shaper.set_values(K=0.8 * _LL.K, T1=0.5 * _LL.T1, T2=_LL.T2)  # eq. 11's form
    m = shaper.state["margins"]
    bad = m[~m["met"]]
    assert len(bad) >= 1
    assert shaper.state["summary"].startswith(f"{len(bad)} violated: 10 rad/s stability −")
    assert "violated" in shaper.readout.value


def test_spec_change_is_per_loop_and_redraws_the_bounds(shaper):
    """A tighter |T| limit recomputes the bounds of the loop shown (its bounds layer is
    redrawn) and changes the margins; the panel's values stay with that loop.

    Fails if the spec panel is not wired or the chart keeps the old bounds."""
    m_before = shaper.state["margins"]["margin_stability"].to_numpy().copy()
    b_before = shaper.problem.bounds["combined"]
    layer = shaper._layers["region"]
    shaper.mu.value = 1.05
    assert shaper.problem.bounds["combined"] is not b_before
    assert shaper._layers["region"] is not layer
    assert not np.allclose(shaper.state["margins"]["margin_stability"], m_before)
    assert shaper.specs[1] == (1.05, 1.0)
    assert "specifications of toy" in shaper.spec_title.value


def test_save_writes_the_contract_and_keeps_the_mode(shaper, tmp_path):
    """'save' of a design that meets the workbook's specs writes design.json readable back to
    the same PID, with the specs it was checked against and "relaxed": false, and keeps the
    file's mode (0644 stays 0644).

    Fails if the writer's temporary file mode (0600) replaces the file's, or if the file does
    not say what it was checked against."""
    path = tmp_path / "design.json"
    path.write_text("{}")
    os.chmod(path, 0o644)
    shaper.start_from("optimum")
    assert shaper.save() == path, shaper.status.value
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    doc = json.loads(path.read_text())
    assert doc["relaxed"] is False and doc["family"] == "paper"
    rec = doc["loops"]["1"]
    assert rec["specs"] == {"stability_margin": 1.2, "disturbance_scale": 1.0}
    assert set(rec["margins_db"]) == {f"{w:g}" for w in W}
    pid, pf = read_design(doc)[1]
    assert pid.kd == pytest.approx(shaper.state["kd"], rel=1e-12)
    assert pf.p1 > 0
    assert "saved design.json" in shaper.status.value
    shaper.set_values(kd=1.01 * GOOD.kd)
    assert "saved" not in shaper.status.value  # no "saved" after a later edit


def test_save_check_is_verify_design_and_the_readout_shows_its_peak(shaper, tmp_path):
    """The published PID meets every bound at the design frequencies (all green) but its
    worst |T| over the family between them is 1.214 > 1.2: "save" refuses and names the
    spec and the frequency; nothing is written. The check is qftlab.verify.verify_design's
    (same verdict and peak), and the live readout shows that peak, in red, to 1e-5.

    Fails if save checks only the margins at the design frequencies (the issue's saved loop
    with max |T| = 1.213), if the shaper keeps its own copy of the checks, or if the readout
    is green where save refuses."""
    shaper.start_from("paper")
    assert shaper.state["margins"]["met"].all() and shaper.state["max_T"] > 1.2
    assert shaper.save() is None
    assert not (tmp_path / "design.json").exists()
    text = shaper.status.value
    assert "max |T|" in text and "> 1.2 at" in text and "rad/s" in text and "not saved" in text
    res = interactive.check_for_save(shaper.problem, PAPER)
    assert not res.passed and res.failures[0]["check"] == "robust stability"
    ver = verify.verify_design(PAPER, shaper.problem.templates, shaper.problem.bounds,
                               stability_margin=1.2, samples=shaper.problem.samples)
    assert isinstance(res.verification, verify.Verification) and not ver.passed
    assert res.robust_stability_peak == ver.robust_stability_peak
    assert shaper.state["max_T"] == pytest.approx(res.robust_stability_peak, rel=1e-5)
    assert "#cf222e'>1.2139" in shaper.readout.value
    assert res.dense_omega[-1] >= 100 * ver.crossover  # the grid reaches past the crossover
    good = interactive.check_for_save(shaper.problem, GOOD)
    assert good.passed and shaper.problem.state(GOOD)["max_T"] == pytest.approx(
        good.robust_stability_peak, rel=1e-5)


def test_save_names_the_missed_bound(shaper, tmp_path):
    shaper.set_values(K=0.8 * _LL.K, T1=0.5 * _LL.T1, T2=_LL.T2)
    assert shaper.save() is None
    assert not (tmp_path / "design.json").exists()
    assert "stability bound at 10 rad/s missed by" in shaper.status.value
    assert "toy:" in shaper.status.value


def test_relaxed_specs_save_only_as_relaxed_and_record_what_was_checked(shaper, tmp_path):
    """With the panel relaxed (|T| <= 1.3, δ × 2) the published PID meets the panel's specs:
    "save" still refuses (it checks the workbook's) and says "save relaxed" would write it;
    "save relaxed" writes "relaxed": true, the |T| limit and δ scale it was checked against,
    the workbook's specs beside them, and margins measured against those bounds.

    Fails if relaxed specs let a design pass as a normal one, or if the file keeps
    "stability_margin": 1.2 and no δ (the issue's relaxed G2)."""
    path = tmp_path / "design.json"
    shaper.start_from("paper")
    shaper.set_specs(1.3, 2.0)
    assert shaper.save() is None and not path.exists()
    assert "save relaxed" in shaper.status.value
    assert shaper.save(relaxed=True) == path, shaper.status.value
    doc = json.loads(path.read_text())
    assert doc["relaxed"] is True
    assert doc["stability_margin"] == 1.3 and doc["disturbance_scale"] == 2.0
    assert doc["workbook_specs"] == {"stability_margin": 1.2, "disturbance_scale": 1.0}
    assert doc["loops"]["1"]["specs"] == {"stability_margin": 1.3, "disturbance_scale": 2.0}
    want = interactive.check_for_save(shaper.problem, PAPER, 1.3, 2.0).margins
    for w, m in zip(want["omega"], want["margin_db"], strict=True):
        saved = doc["loops"]["1"]["margins_db"][f"{w:g}"]
        assert saved is None if math.isinf(m) else saved == pytest.approx(m, abs=1e-6)
    assert "relaxed" in shaper.status.value


def test_relaxed_save_of_a_design_meeting_the_workbook_specs_is_a_normal_save(shaper, tmp_path):
    shaper.start_from("optimum")
    shaper.set_specs(1.5, 3.0)
    assert shaper.save(relaxed=True) is not None
    doc = json.loads((tmp_path / "design.json").read_text())
    assert doc["relaxed"] is False and "workbook_specs" not in doc
    assert doc["loops"]["1"]["specs"] == {"stability_margin": 1.2, "disturbance_scale": 1.0}


def test_check_for_save_refuses_an_unstable_family_by_its_poles():
    """A loop with every member unstable fails the pole check, even where the margins and
    the dense peak could not tell; each clause names its spec and frequency."""
    p = _problem()
    res = interactive.check_for_save(p, LagLead(1e-3, 1e-3, 10.0))
    assert not res.passed
    assert any(f["check"] == "poles" and "closed-loop pole" in f["text"] for f in res.failures)
    assert any(f["check"] == "bound" and f["text"].startswith("disturbance bound at 0.5 rad/s")
               for f in res.failures)
    assert res.max_pole_real >= -res.pole_margin


def test_pid_limit_toggle_and_a(shaper):
    """With the PID limit off, ``a`` enters the loop (finite lag-lead), the a slider is
    enabled and the readout's high-frequency gain becomes K·a; save refuses it."""
    shaper.pid_limit.value = False
    shaper.sliders["a"].value = 20.0
    st = shaper.state
    assert not st["controller"].is_pid
    assert st["high_frequency_gain"] == pytest.approx(shaper.current_values()["K"] * 20.0)
    assert not shaper.sliders["a"].disabled
    assert shaper.save() is None and "PID limit" in shaper.status.value


def test_out_of_range_values_are_refused(shaper):
    lo, hi = interactive.RANGES["kd"]
    with pytest.raises(ValueError, match="outside the slider range"):
        shaper.set_values(kd=10 ** (hi + 1))
    with pytest.raises(ValueError, match="unknown slider"):
        shaper.set_values(Kp=1.0)
    with pytest.raises(ValueError, match="not both"):
        shaper.set_values(kd=1.0, K=1.0)
    with pytest.raises(ValueError, match="stability_margin must be > 1"):
        shaper.set_specs(0.9, 1.0)
    with pytest.raises(ValueError, match="outside"):
        interactive.parameter_slider("kd", 1e9, 0.0, 7.0)
    with pytest.raises(TypeError, match="optimum"):
        _problem(optimum="the optimum")
    with pytest.raises(ValueError, match="kd > 0 and ki > 0"):
        _problem(optimum=PID(1.0, 1.0, 0.0))


def test_reset_returns_to_the_start(shaper):
    """'reset' puts the loop back on its starting design (its optimum) exactly."""
    shaper.set_values(kd=1.0)
    shaper.buttons["reset"].click()
    assert _pid(shaper) == GOOD


def test_snapshot_draws_the_loop_and_keeps_the_live_layers(shaper):
    """The static picture holds the loop (animated artists drawn) and the live chart still
    blits afterwards."""
    png = shaper.snapshot().data
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    shaper.set_values(kd=1.1 * GOOD.kd)
    assert shaper._layers is not None and "region" in shaper._layers


def _boxes(sh, texts):
    r = sh.canvas.get_renderer()
    return [t.get_window_extent(r).extents for t in texts if t.get_visible() and t.get_text()]


def _hits(box, xy, pad=0.5):
    x0, y0, x1, y1 = box
    return bool(((xy[:, 0] > x0 + pad) & (xy[:, 0] < x1 - pad) & (xy[:, 1] > y0 + pad)
                 & (xy[:, 1] < y1 - pad)).any())


def _dense_px(sh, xy_data):
    """Points every 0.5 px along a polyline given in data coordinates."""
    xy = sh.ax.transData.transform(np.asarray(xy_data, float))
    out = []
    for a, b in zip(xy[:-1], xy[1:], strict=True):
        if np.isfinite(a).all() and np.isfinite(b).all():
            n = int(min(np.hypot(*(b - a)) / 0.5, 4000)) + 2
            out.append(a + np.linspace(0, 1, n)[:, None] * (b - a))
    return np.concatenate(out) if out else np.zeros((0, 2))


@pytest.mark.parametrize("start", ["optimum", "paper", "low gain"])
def test_no_m_contour_label_collides_with_a_bound_the_loop_or_a_label(shaper, start):
    """Every M-contour label shown sits where no bound line, no part of the loop (curve,
    points, templates), no other M-contour, no frequency label and no other M-contour label
    is drawn, for the optimum, the published PID and a loop dragged down onto the bounds;
    some are shown; the frequency labels overlap neither each other nor an M label.

    Fails on the issue's chart: "−1 dB", "−6 dB" printed over the bounds and points near
    200–1000 rad/s."""
    if start == "low gain":
        shaper.set_values(kd=0.3 * GOOD.kd)
    else:
        shaper.start_from(start)
    m_boxes = _boxes(shaper, shaper._m_texts)
    f_boxes = _boxes(shaper, shaper._labels)
    assert m_boxes, "no M-contour label shown"
    ax_box = shaper.ax.bbox.extents
    lines = [ln.get_xydata() for ln in shaper._bound_artists]
    lines.append(np.column_stack(shaper.state["curve"]))
    lines += [ln.get_xydata() for ln in shaper._outlines if ln.get_visible()]
    obstacles = np.concatenate([_dense_px(shaper, xy) for xy in lines if len(xy) > 1])
    pts = shaper.ax.transData.transform(np.column_stack(shaper.state["points"]))
    for k, b in enumerate(m_boxes):
        assert ax_box[0] <= b[0] and b[2] <= ax_box[2] and ax_box[1] <= b[1] and b[3] <= ax_box[3]
        assert not _hits(b, obstacles), f"M label {k} over a bound or the loop"
        assert not _hits(b, pts, pad=-4), f"M label {k} over a point"
        own = [t for t in shaper._m_texts if t.get_visible()][k]
        for level, ph, mag in shaper._contours:
            if f"{level:g} dB".replace("-", "−") != own.get_text():
                assert not _hits(b, _dense_px(shaper, np.column_stack([ph, mag]))), \
                    f"M label {own.get_text()} over the {level:g} dB contour"
        for other in m_boxes[k + 1:] + f_boxes:
            assert not (b[0] < other[2] and b[2] > other[0] and b[1] < other[3]
                        and b[3] > other[1]), "two labels overlap"
    for k, b in enumerate(f_boxes):
        for other in f_boxes[k + 1:]:
            assert not (b[0] < other[2] - 0.5 and b[2] > other[0] + 0.5
                        and b[1] < other[3] - 0.5 and b[3] > other[1] + 0.5)


def test_two_loops_switch_without_a_full_draw_after_the_idle_prerender(tmp_path, monkeypatch):
    """With two loops, only the shown loop's bounds are computed before the chart is shown
    (defer_bounds); once the kernel's idle work has drawn the other loop's grid, a switch
    to it blits cached layers: no full matplotlib draw.

    Fails if a joint switch redraws the whole figure (the 311 ms switch of the issue) or if
    both loops' bounds delay the first page."""
    p1 = _problem(optimum=GOOD, defer_bounds=True)
    p2 = _problem(optimum=PAPER, defer_bounds=True, stability_margin=1.4)
    assert p1.bounds == {} and p2.bounds == {}
    sh = _shown(interactive.loop_shaper({1: p1, 2: p2}, save_path=tmp_path / "design.json"))
    assert p1.bounds and not p2.bounds
    sh._prerender()  # what the kernel runs when idle after a full draw
    assert p2.bounds
    full = []
    monkeypatch.setattr(sh.canvas, "draw", lambda: full.append(1))
    sh.select_loop(2)
    assert full == [] and sh.state["pid"] == PAPER and sh._layers["bkey"][0] == 2
    sh.select_loop(1)
    assert full == [] and sh.state["pid"] == GOOD


def test_a_long_list_of_violations_names_the_worst_and_counts_the_rest():
    """Up to three violations are listed by frequency; beyond, the three worst (most negative
    margin first) and how many more, so the line fits a narrow readout. Fails if the worst
    are taken by frequency, the count of the rest is off, or a met frequency is listed."""
    w = np.array([0.01, 0.7, 2.0, 10.0, 100.0, 200.0])
    m = np.array([-11.38, -3.0, 0.5, -8.44, -0.40, -1.04])
    margins = pd.DataFrame({"omega": w, "margin_db": m, "met": m >= 0})
    binding = ["tracking"] * 4 + ["stability", "tracking"]
    assert interactive._summary_line(margins, binding) == (
        "5 violated, worst: 0.01 rad/s tracking −11.38 dB, 10 rad/s tracking −8.44 dB, "
        "0.7 rad/s tracking −3.00 dB, and 2 more")
    few = margins.assign(met=m >= -1.5)
    assert interactive._summary_line(few, binding) == (
        "3 violated: 0.01 rad/s tracking −11.38 dB, 0.7 rad/s tracking −3.00 dB, "
        "10 rad/s tracking −8.44 dB")
    assert interactive._summary_line(margins.assign(met=True), binding) == "all 6 met"
