"""Exact QFT bounds against the brute-force oracle, and the bound utilities."""

import numpy as np
import pandas as pd
import pytest
from bound_oracle import disagreement_db, engine_mask, oracle_forbidden
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qftlab import bounds as bd
from qftlab import specs
from qftlab.plant import ParametricPlant
from qftlab.templates import TemplateSet, templates

MAG_STEP = 0.1
MAGS = np.arange(-120.0, 160.0 + MAG_STEP / 2, MAG_STEP)

# plant forms: (response, parameter names)
FORMS = {
    "int_lag": (lambda s, a, b: a / (s * (s + b)), ("a", "b")),
    "lag": (lambda s, a, b: a / (s + b), ("a", "b")),
    "second_order": (lambda s, k, z: k * 4.0 / (s * s + 4.0 * z * s + 4.0), ("k", "z")),
    "delay_lag": (lambda s, k, tau: k * np.exp(-tau * s) / (s + 1.0), ("k", "tau")),
    "three": (lambda s, k, a, b: k / ((s + a) * (s + b)), ("k", "a", "b")),
}


@st.composite
def plant_and_templates(draw):
    form = draw(st.sampled_from(sorted(FORMS)))
    f, names = FORMS[form]
    params = {}
    for k in names:
        lo = draw(st.floats(0.2, 3.0))
        width = draw(st.floats(0.0, 3.0))
        params[k] = (lo, lo + width)
    if form == "delay_lag":
        params["tau"] = (params["tau"][0] / 10, params["tau"][1] / 10)
    nominal = {
        k: lo + draw(st.floats(0.0, 1.0)) * (hi - lo) for k, (lo, hi) in params.items()
    }
    plant = ParametricPlant(f, params, nominal=nominal)
    n = draw(st.integers(2, 4))
    if draw(st.booleans()):
        samples = plant.grid(n)
    else:
        samples = plant.random(draw(st.integers(1, 8)), seed=draw(st.integers(0, 99)))
    w = np.sort(draw(st.lists(st.floats(0.05, 20.0), min_size=1, max_size=2, unique=True)))
    if w.size == 2 and w[1] / w[0] < 1.001:
        w = w[:1]
    return templates(plant, w, samples)


@st.composite
def a_spec(draw):
    kind = draw(st.sampled_from(["stability", "sensitivity", "input", "effort", "tracking"]))
    if kind == "stability":
        return specs.RobustStability(draw(st.floats(0.5, 3.0)))
    if kind == "sensitivity":
        return specs.Sensitivity(draw(st.floats(0.05, 3.0)))
    if kind == "input":
        return specs.InputDisturbance(draw(st.floats(0.05, 3.0)))
    if kind == "effort":
        return specs.ControlEffort(draw(st.floats(0.05, 5.0)))
    # lambda = 1 exactly is degenerate (any two distinct points violate it, and whether two
    # points one ulp apart are "distinct" is a matter of rounding): keep away from it
    return specs.Tracking(draw(st.floats(1.001, 4.0)))


phase_sets = st.lists(st.sampled_from(list(bd.phase_grid(1.0))), min_size=1, max_size=6)


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(plant_and_templates(), a_spec(), phase_sets)
def test_exact_bounds_agree_with_brute_force(tpl, spec, phases):
    phases = np.unique(phases)
    b = bd.compute_bounds(tpl, spec, phases=phases, method="points", on_infeasible="flag")
    oracle = oracle_forbidden(tpl, spec, phases, MAGS)
    assert disagreement_db(b, oracle, MAGS) <= MAG_STEP


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(plant_and_templates(), st.lists(a_spec(), min_size=2, max_size=3), phase_sets)
def test_combined_bounds_are_the_union_of_forbidden_sets(tpl, spec_list, phases):
    phases = np.unique(phases)
    parts = [
        bd.compute_bounds(tpl, s, phases=phases, method="points", on_infeasible="flag")
        for s in spec_list
    ]
    both = bd.combine(*parts, on_infeasible="flag")
    union = np.any([engine_mask(p, MAGS) for p in parts], axis=0)
    assert disagreement_db(both, union, MAGS) <= 1e-9
    # intervals come out sorted and disjoint
    lo, hi = both.lo, both.hi
    ok = ~np.isnan(lo)
    assert np.all(hi[ok] > lo[ok])
    nxt = lo[..., 1:]
    assert np.all(~(ok[..., 1:]) | (nxt > hi[..., :-1]))


def _paper_like(n=41):
    plant = ParametricPlant(
        lambda s, a, b: a / (s * (s + b)),
        {"a": (0.62, 1.1), "b": (0.01, 30.0)},
        nominal={"a": 0.62, "b": 0.01},
        spacing={"b": "log"},
    )
    return plant, templates(plant, [0.7, 2.0, 10.0, 100.0], plant.grid(n))


@pytest.mark.parametrize("which", ["stability", "tracking", "disturbance"])
def test_outline_reduction_matches_all_points_on_the_paper_plant(which):
    _, tpl = _paper_like(15)
    tu, tl = specs.tracking_models()
    spec = {
        "stability": specs.RobustStability(1.2),
        "tracking": specs.Tracking.from_models(tu, tl),
        "disturbance": specs.Sensitivity(0.2),
    }[which]
    ph = bd.phase_grid(5.0)
    a = bd.compute_bounds(tpl, spec, phases=ph, method="outline")
    b = bd.compute_bounds(tpl, spec, phases=ph, method="points")
    assert a.method == "outline" and b.method == "points"
    up_a = np.nan_to_num(a.upper_db, nan=-1e9)
    up_b = np.nan_to_num(b.upper_db, nan=-1e9)
    np.testing.assert_allclose(up_a, up_b, atol=1e-6)


def test_outline_mode_forbids_the_critical_point_inside_the_template():
    # a square template (±30°, ±10 dB around the nominal) known only by its boundary:
    # with L0 = -1 (phase -180°, 0 dB) the continuum family contains L = -1 itself
    th = np.radians(np.r_[np.linspace(-30, 30, 7), np.full(5, 30.0), np.linspace(30, -30, 7),
                          np.full(5, -30.0)])
    mag = np.r_[np.full(7, -10.0), np.linspace(-10, 10, 7)[1:-1], np.full(7, 10.0),
                np.linspace(10, -10, 7)[1:-1]]
    rel = 10 ** (mag / 20) * np.exp(1j * th)
    tpl = TemplateSet.from_response([1.0], rel[None, :], [1.0 + 0j], boundary=np.arange(24))
    spec = specs.Tracking(1e6)  # huge allowed spread: only loops at -1 fail
    ph = np.array([-180.0])
    outline = bd.compute_bounds(tpl, spec, phases=ph, method="outline")
    points = bd.compute_bounds(tpl, spec, phases=ph, method="points")
    # vertical section of the template at relative phase 0 is [-10, 10] dB -> forbidden g
    assert outline.forbidden(0, -180.0, np.array([-9.0, 0.0, 9.0])).all()
    assert not outline.forbidden(0, -180.0, np.array([-11.0, 11.0])).any()
    assert not points.forbidden(0, -180.0, np.array([0.0])).any()


def test_quadratic_cases_and_degenerate_leading_coefficient():
    A = np.array([1.0, 1.0, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0])
    B = np.array([-3.0, 3.0, 3.0, 0.0, 1.0, -1.0, 0.0, 0.0])
    C = np.array([2.0, 2.0, -2.0, -1.0, -2.0, 2.0, -1.0, 1.0])
    lo1, hi1, lo2, hi2 = bd._quadratic_forbidden(A, B / 2, C)  # takes half the linear term
    # g^2 - 3g + 2 < 0 on (1, 2)
    assert (lo1[0], hi1[0]) == pytest.approx((1.0, 2.0))
    # the fast path (A > 0 everywhere) agrees
    f_lo, f_hi, none, _ = bd._quadratic_forbidden(A[:2], B[:2] / 2, C[:2])
    assert none is None and (f_lo[0], f_hi[0]) == pytest.approx((1.0, 2.0))
    assert not f_lo[1] < f_hi[1]  # roots -1, -2: empty
    # roots negative: nothing
    assert np.isnan(lo1[1]) and np.isnan(lo2[1])
    # -g^2 + 3g - 2 < 0 outside (1, 2)
    assert (lo1[2], hi1[2], lo2[2], hi2[2]) == pytest.approx((0.0, 1.0, 2.0, np.inf))
    # -g^2 - 1 < 0 everywhere
    assert (lo1[3], hi1[3]) == (0.0, np.inf)
    # linear g - 2 < 0 on (0, 2); -g + 2 < 0 on (2, inf)
    assert (lo1[4], hi1[4]) == pytest.approx((0.0, 2.0))
    assert (lo2[5], hi2[5]) == pytest.approx((2.0, np.inf))
    # constants
    assert (lo1[6], hi1[6]) == (0.0, np.inf)
    assert np.isnan(lo1[7]) and np.isnan(lo2[7])


def test_merge_unions_overlapping_touching_and_open_intervals():
    lo = np.array([[0.0, 1.0, 5.0, np.nan, 2.0, -np.inf]])
    hi = np.array([[1.0, 2.0, 6.0, np.nan, 3.0, -5.0]])
    mlo, mhi = bd._merge(lo, hi)
    assert mlo.shape == (1, 3)
    np.testing.assert_array_equal(mlo[0], [-np.inf, 0.0, 5.0])
    np.testing.assert_array_equal(mhi[0], [-5.0, 3.0, 6.0])


def test_infeasible_spec_is_reported_with_its_frequency():
    plant = ParametricPlant(lambda s, a: a / (s + 1.0), {"a": (1.0, 2.0)})
    tpl = templates(plant, [1.0, 3.0], plant.grid(5))
    spec = specs.Tracking(0.5, name="impossible")  # spread must be < 1: never possible
    with pytest.raises(bd.InfeasibleSpecError, match=r"impossible.*omega = 1, 3 rad/s"):
        bd.compute_bounds(tpl, spec, phases=bd.phase_grid(10.0))
    b = bd.compute_bounds(tpl, spec, phases=bd.phase_grid(10.0), on_infeasible="flag")
    assert not b.feasible
    np.testing.assert_allclose(b.infeasible_omega, [1.0, 3.0])
    assert not np.isnan(b.lo).all()
    with pytest.warns(UserWarning, match="cannot be met"):
        bd.compute_bounds(tpl, spec, phases=bd.phase_grid(10.0), on_infeasible="warn")
    ok = bd.compute_bounds(tpl, specs.RobustStability(1.2), phases=bd.phase_grid(10.0))
    assert ok.feasible
    with pytest.raises(bd.InfeasibleSpecError):
        bd.combine(ok, b)


def test_inactive_frequencies_have_no_bound_and_no_rows():
    _, tpl = _paper_like(5)
    lim = specs.Limit.table(tpl.omega, [np.nan, 0.01, 0.1, np.nan])
    b = bd.compute_bounds(tpl, specs.Sensitivity(lim, name="disturbance"),
                          phases=bd.phase_grid(30.0))
    np.testing.assert_array_equal(b.active, [False, True, True, False])
    assert np.isnan(b.lo[[0, 3]]).all()
    df = b.to_dataframe(joint=2)
    assert list(df.columns) == ["joint", "spec", "omega", "phase_deg", "forbidden_lo_db",
                                "forbidden_hi_db"]
    assert set(df["omega"]) == {2.0, 10.0}
    assert (df["spec"] == "disturbance").all() and (df["joint"] == 2).all()
    # sensitivity with delta < 1 is an open bound from below
    assert np.isneginf(df["forbidden_lo_db"]).all()


def test_dataframe_round_trip():
    _, tpl = _paper_like(7)
    b = bd.compute_bounds(tpl, specs.RobustStability(1.2), phases=bd.phase_grid(5.0))
    df = b.to_dataframe()
    back = bd.Bounds.from_dataframe(df, b.omega, b.phases)
    np.testing.assert_array_equal(engine_mask(back, MAGS), engine_mask(b, MAGS))
    assert isinstance(df, pd.DataFrame) and len(df) == np.count_nonzero(~np.isnan(b.lo))


def test_check_loop_margins_signs_and_interpolation():
    _, tpl = _paper_like(9)
    ph = bd.phase_grid(1.0)
    b = bd.compute_bounds(tpl, specs.Sensitivity(0.2), phases=ph)
    # sensitivity bound is open below: the top edge at the loop's phase decides
    i = 1
    j = int(np.argmin(np.abs(ph - (-150.0))))
    top = b.upper_db[i, j]
    L_vals = []
    for off in (5.0, -5.0):
        L_vals.append(10 ** ((top + off) / 20) * np.exp(1j * np.radians(-150.0)))
    for off, L in zip((5.0, -5.0), L_vals, strict=True):
        Lw = np.full(tpl.omega.size, L)
        m = bd.check_loop(b, Lw)
        assert m["margin_db"].iloc[i] == pytest.approx(off, abs=1e-9)
        assert bool(m["met"].iloc[i]) is (off > 0)
    # between grid phases the margin is interpolated linearly
    Lh = np.full(tpl.omega.size, 10 ** ((top + 5) / 20) * np.exp(1j * np.radians(-149.5)))
    m = bd.check_loop(b, Lh)["margin_db"].iloc[i]
    expect = 0.5 * (top + 5 - b.upper_db[i, j]) + 0.5 * (top + 5 - b.upper_db[i, j + 1])
    assert m == pytest.approx(expect, abs=1e-9)


def test_check_loop_rejects_a_family_member_at_the_critical_point():
    plant = ParametricPlant(lambda s, a: a / (s + 1.0), {"a": (1.0, 2.0)}, nominal={"a": 1.0})
    tpl = templates(plant, [1.0], plant.grid(3))
    b = bd.compute_bounds(tpl, specs.RobustStability(1.2), phases=bd.phase_grid(10.0))
    P2 = 1.5 / (1j + 1.0)  # the sample a = 1.5
    L0 = -1.0 / P2 * (1.0 / (1j + 1.0))  # G * P0 with G = -1/P2
    with pytest.raises(ValueError, match="critical point"):
        bd.check_loop(b, np.array([L0]), templates=tpl)


def test_bad_inputs_raise_clear_errors():
    _, tpl = _paper_like(5)
    with pytest.raises(ValueError, match="phase step"):
        bd.phase_grid(7.0)
    with pytest.raises(ValueError, match="method"):
        bd.compute_bounds(tpl, specs.RobustStability(1.2), method="fast")
    with pytest.raises(TypeError, match="TemplateSet"):
        bd.compute_bounds("tpl", specs.RobustStability(1.2))
    with pytest.raises(ValueError, match="on_infeasible"):
        bd.compute_bounds(tpl, specs.RobustStability(1.2), on_infeasible="ignore")
    a = bd.compute_bounds(tpl, specs.RobustStability(1.2), phases=bd.phase_grid(10.0))
    c = bd.compute_bounds(tpl, specs.RobustStability(1.2), phases=bd.phase_grid(5.0))
    with pytest.raises(ValueError, match="phase grids"):
        bd.combine(a, c)
    with pytest.raises(ValueError, match="one value per design frequency"):
        bd.check_loop(a, np.ones(2))


@st.composite
def gridded_templates(draw):
    form = draw(st.sampled_from(["int_lag", "lag", "second_order", "delay_lag"]))
    f, names = FORMS[form]
    params = {}
    for k in names:
        lo = draw(st.floats(0.2, 3.0))
        params[k] = (lo, lo + draw(st.floats(0.2, 3.0)))
    if form == "delay_lag":
        params["tau"] = (params["tau"][0] / 5, params["tau"][1] / 5)
    nominal = {k: lo + draw(st.floats(0.0, 1.0)) * (hi - lo) for k, (lo, hi) in params.items()}
    plant = ParametricPlant(f, params, nominal=nominal)
    w = [draw(st.floats(0.1, 10.0))]
    return templates(plant, w, plant.grid(draw(st.integers(3, 6))))


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(gridded_templates(), a_spec(), st.lists(st.sampled_from(list(bd.phase_grid(1.0))),
                                               min_size=1, max_size=4))
def test_outline_method_is_the_outline_points_plus_the_enclosed_critical_point(tpl, spec, phases):
    """Outline bounds = brute force on the outline samples, plus exactly the (phase, gain)
    where the outline polygon of L0·P/P0 encloses -1 (checked with matplotlib's Path)."""
    from matplotlib.path import Path

    phases = np.unique(np.r_[phases, -180.0])  # -180: -1/L0 crosses the nominal's column
    b = bd.compute_bounds(tpl, spec, phases=phases, method="outline", on_infeasible="flag")
    edge = TemplateSet(tpl.omega, tpl.response[:, tpl.boundary], tpl.nominal)
    oracle = oracle_forbidden(edge, spec, phases, MAGS)
    mine = engine_mask(b, MAGS)
    # nothing the outline samples forbid is missed
    missed = oracle & ~mine
    if missed.any():
        i, j, k = np.nonzero(missed)
        edges = np.concatenate([b.lo[i, j], b.hi[i, j]], axis=-1)
        assert np.all(np.nanmin(np.abs(edges - MAGS[k][:, None]), axis=1) <= MAG_STEP)
    # every extra forbidden node has -1 inside the polygon (or within a grid step of it)
    extra = mine & ~oracle
    if not extra.any():
        return
    th = tpl.relative_phase_deg[0, tpl.boundary]
    R = tpl.relative_mag_db[0, tpl.boundary]
    ring = np.column_stack([th, R])
    poly = Path(np.vstack([ring, ring[:1]]), closed=True)
    _, j, k = np.nonzero(extra)
    target = th.min() + np.mod(-180.0 - phases[j] - th.min(), 360.0)
    inside = np.zeros(j.size, bool)
    # points on the outline itself count as enclosed (the family contains them)
    for dm in (-MAG_STEP, 0.0, MAG_STEP):
        for dth in (-1e-6, 0.0, 1e-6):
            inside |= poly.contains_points(np.column_stack([target + dth, -(MAGS[k] + dm)]))
    assert inside.all()


def test_compute_all_and_summary():
    _, tpl = _paper_like(7)
    ph = bd.phase_grid(10.0)
    sp = [specs.RobustStability(1.2), specs.Sensitivity(0.3, name="disturbance")]
    out = bd.compute_all(tpl, sp, phases=ph)
    assert list(out) == ["stability", "disturbance", "combined"]
    union = engine_mask(out["stability"], MAGS) | engine_mask(out["disturbance"], MAGS)
    assert disagreement_db(out["combined"], union, MAGS) <= 1e-9
    s = out["combined"].summary()
    assert list(s.columns[:5]) == ["omega", "active", "feasible", "phases_bounded", "top_max_db"]
    assert s["feasible"].all() and (s["phases_bounded"] > 0).all()
    with pytest.raises(ValueError, match="unique"):
        bd.compute_all(tpl, [sp[0], sp[0]], phases=ph)


def test_nichols_plots_draw_the_bounds_templates_and_loop():
    import control
    import matplotlib.pyplot as plt

    from qftlab import plotting

    _, tpl = _paper_like(5)
    b = bd.compute_bounds(tpl, specs.RobustStability(1.2), phases=bd.phase_grid(5.0))
    fig, ax = plotting.nichols_grid(mag_range=(-60, 60))
    n0 = len(ax.lines)
    plotting.plot_bounds({"stability": b}, ax=ax)
    drawn = [ln for ln in ax.lines[n0:]]
    assert drawn
    ys = np.concatenate([np.asarray(ln.get_ydata(), float) for ln in drawn])
    edges = np.r_[b.lo.ravel(), b.hi.ravel()]
    edges = edges[np.isfinite(edges)]
    assert np.allclose(np.sort(ys[np.isfinite(ys)]), np.sort(edges))
    plotting.plot_templates(tpl, ax=ax, points=True, name="family")
    plotting.plot_loop(control.tf([10.0], [1.0, 1.0, 0.0]), ax=ax, marks=tpl.omega)
    fig2, ax2 = plotting.plot_tracking_models(*specs.tracking_models(), settling_time=0.08,
                                              overshoot=0.05)
    assert len(ax2.lines) >= 2
    plt.close(fig)
    plt.close(fig2)
