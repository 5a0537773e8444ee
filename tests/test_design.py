"""Automatic loop shaping: optimal PID and prefilter (qftlab.design)."""

import control
import numpy as np
import pytest

from qftlab import analysis, bounds, design, specs
from qftlab._gainsolve import GainSearch, first_allowed, rs_intervals, taylor_shift
from qftlab._poly import routh_hurwitz
from qftlab.controllers import (
    PID,
    LagLead,
    Prefilter,
)
from qftlab.document import design_document, loop_record, read_design
from qftlab.plant import ParametricPlant
from qftlab.prefilter import design_prefilter
from qftlab.structures import PIDStructure
from qftlab.templates import templates

MANUAL_POINTS = [(1, 1), (2.5, 1), (6, 1), (10, 1), (10, 1.5), (10, 3), (10, 6), (10, 10),
                 (6, 10), (2.5, 10), (1, 10), (1, 6), (1, 3), (1, 1.5)]
LIT_OMEGA = [0.1, 0.5, 1.0, 2.0, 10.0, 15.0, 100.0]
DENSE = np.logspace(-1, 2, 300)


@pytest.fixture(scope="module")
def lit():
    """The QFT toolbox manual's tracking example (notebook 04), PID structure."""
    plant = ParametricPlant.rational(lambda k, a: ([k * a], [1, a, 0]),
                                     {"k": (1.0, 10.0), "a": (1.0, 10.0)},
                                     nominal={"k": 1.0, "a": 1.0})
    smp = plant.points({"k": [k for k, _ in MANUAL_POINTS], "a": [a for _, a in MANUAL_POINTS]},
                       boundary=range(14))
    tpl = templates(plant, LIT_OMEGA, smp)
    sp = [specs.RobustStability(1.2),
          specs.Tracking.from_models(control.tf([0.6584, 0.6584 * 30], [1, 4, 19.752]),
                                     control.tf([120.0], [1, 17, 82, 120]), omega=LIT_OMEGA[:5])]
    b = bounds.compute_all(tpl, sp)
    d = design.optimal_pid(tpl, b, seed=0, dense_omega=DENSE, maxiter=25, popsize=10)
    return tpl, b, tpl, d


def _feasible(tpl, b, fam, pid, exact=None):
    """Independent check of a PID: check_loop margins, direct |T| peak, eigenvalue poles.

    ``exact=False`` judges the margins on the 1° grid interpolated as the gain solve of
    design.py still does (design._design_intervals); the default at the loop's own phase."""
    L0 = pid.freqresp(tpl.omega) * tpl.nominal
    if (bounds.check_loop(b["combined"], L0, exact=exact)["margin_db"] < -1e-9).any():
        return False
    L = pid.freqresp(DENSE)[:, None] * fam.plant.freqresp(DENSE, fam.samples)
    if np.abs(L / (1 + L)).max() > 1.2 + 1e-9:
        return False
    st = analysis.stability_summary(fam, pid)
    return st["nominal_stable"] and st["stable"]


def test_hurwitz_matches_roots():
    """The Routh test agrees with numpy's roots on random polynomials of degree 1–6.

    Fails on a Routh row formed with the wrong sign, or on checking too few rows."""
    rng = np.random.default_rng(3)
    for deg in range(1, 7):
        c = rng.uniform(0.05, 3.0, size=(400, deg + 1)) * rng.choice([1, 1, 1, -1],
                                                                    size=(400, deg + 1))
        want = np.array([np.roots(row).real.max() < 0 for row in c])
        got = routh_hurwitz(c)
        assert np.array_equal(got, want), deg
        assert want.any() or deg > 4  # the sample really contains stable polynomials
    assert routh_hurwitz(np.array([[1.0, 0.0, 1.0]])).tolist() == [False]  # ±j: not stable


def test_robust_stability_intervals_brute_force():
    """The forbidden gain intervals of |L/(1+L)| <= μ match a brute-force gain sweep.

    Fails on roots taken from the wrong quadratic (e.g. μ in place of μ²)."""
    rng = np.random.default_rng(0)
    C = rng.normal(size=40) + 1j * rng.normal(size=40)
    P = (rng.normal(size=(40, 3)) + 1j * rng.normal(size=(40, 3)))
    lo, hi = rs_intervals((C[:, None] * P)[None], 1.3, hull=False)
    lo, hi = lo[0], hi[0]
    k_db = np.linspace(-40, 40, 4001)
    L = (10 ** (k_db / 20))[:, None] * (C[:, None] * P).ravel()[None, :]
    bad = (np.abs(L / (1 + L)) > 1.3).any(axis=1)
    with np.errstate(invalid="ignore"):
        in_any = ((k_db[:, None] > lo[None]) & (k_db[:, None] < hi[None])).any(axis=1)
    assert bad.any()
    assert np.array_equal(bad, in_any)
    # the hull per frequency (the search's cheap form) contains every member's interval
    hlo, hhi = rs_intervals((C[:, None] * P)[None], 1.3, hull=True)
    with np.errstate(invalid="ignore"):
        inside = ((lo.reshape(40, 3) >= hlo[0][:, None] - 1e-9)
                  | np.isnan(lo.reshape(40, 3))).all()
    assert inside


def test_first_allowed_against_a_scan():
    """The smallest gain outside every open interval, against a fine scan, for random sets
    of overlapping, nested, open-ended and unused intervals.

    Fails on a merge that ends a run of intervals at the last interval's upper end instead
    of the running maximum (a nested interval), or on open ends taken as closed."""
    rng = np.random.default_rng(4)
    for _ in range(200):
        n = int(rng.integers(1, 8))
        lo = np.sort(rng.uniform(-30, 30, n))
        hi = lo + rng.uniform(0.0, 20.0, n)
        lo[rng.random(n) < 0.1] = -np.inf
        hi[rng.random(n) < 0.1] = np.inf
        lo[rng.random(n) < 0.1] = np.nan
        k0 = float(rng.uniform(-40, 20))
        got = float(first_allowed(lo, hi, k0, 100.0))
        grid = np.concatenate([[k0], np.sort(hi[np.isfinite(hi) & (hi >= k0)])])
        with np.errstate(invalid="ignore"):
            free = [not ((lo < g) & (g < hi)).any() for g in grid]
        want = float(grid[int(np.argmax(free))]) if any(free) else np.inf
        assert got == want


def test_taylor_shift_moves_the_roots():
    """p(s − σ) has the roots of p(s) shifted by σ: the pole-margin test of the gain solve.

    Fails on a shift with the wrong sign (the margin would favour poles near the axis)."""
    rng = np.random.default_rng(5)
    c = rng.uniform(0.5, 3.0, size=(20, 5))
    shifted = taylor_shift(c, 0.3)
    for row, srow in zip(c, shifted, strict=True):
        np.testing.assert_allclose(np.sort_complex(np.roots(srow)),
                                   np.sort_complex(np.roots(row) + 0.3), atol=1e-8)


def test_optimal_pid_meets_everything_on_the_literature_case(lit):
    """Every bound met (margins >= 0), |T| <= 1.2 on the dense grid, all members stable —
    each verified by code independent of the optimiser; and it touches its bounds.

    Fails if the gain solve ignores the robust-stability circles between design
    frequencies or the phase interpolation of the bounds."""
    tpl, b, fam, d = lit
    assert _feasible(tpl, b, fam, d.pid)
    assert (d.margins["margin_db"] >= d.margin_db - 1e-6).all()
    assert d.robust_stability_peak <= 1.2 + 1e-9
    # optimal: the loop lies at its margin from a bound, from the dense robust-stability
    # limit or from the stability boundary
    assert d.margins["margin_db"].min() < d.margin_db + 0.05 or d.robust_stability_peak > 1.19
    assert d.high_frequency_gain == pytest.approx(d.pid.kd)
    assert d.verification.passed and d.info["rounds"][-1]["passed"]


def test_gain_is_minimal_for_its_shape(lit):
    """0.15 dB less gain with the same zeros breaks a bound, |T| <= 1.2 or stability.

    Fails if the solve returns the top of an allowed interval instead of its bottom."""
    tpl, b, fam, d = lit
    ll = d.lag_lead
    # the design keeps 0.1 dB to its binding limit: 0.15 dB less gain is past it
    lower = LagLead(ll.K * 10 ** (-0.15 / 20), ll.T1, ll.T2).pid_limit()
    assert not _feasible(tpl, b, fam, lower)


def test_beats_hand_picked_pids(lit):
    """No PID found by hand (zeros on a coarse grid and a few picks near the optimum's double
    zero, the least feasible gain of each by bisection with independent checks) has a
    smaller kd than the optimum, allowing for the optimum's 0.1 dB margin.

    Fails if the search stops early in a poor region or optimises the wrong quantity."""
    tpl, b, fam, d = lit
    best = np.inf
    zs = np.logspace(-1, 2, 25)
    picks = [(z1, z2) for z1 in zs[::4] for z2 in zs[::4] if z2 <= z1]
    picks += [(1.3, 1.25), (1.5, 1.1), (2.0, 0.9), (1.2, 1.2)]
    for z1, z2 in picks:
        shape = LagLead(1.0, 1 / z1, 1 / z2)
        hi = 1e4
        if not _feasible(tpl, b, fam, LagLead(hi, shape.T1, shape.T2).pid_limit()):
            continue
        lo = 1e-3
        for _ in range(40):
            mid = np.sqrt(lo * hi)
            ok = _feasible(tpl, b, fam, LagLead(mid, shape.T1, shape.T2).pid_limit())
            lo, hi = (lo, mid) if ok else (mid, hi)
        best = min(best, hi * shape.T1)
    assert np.isfinite(best)
    assert d.pid.kd <= best * 10 ** (d.margin_db / 20) * (1 + 1e-3)


def test_same_seed_same_design(lit):
    tpl, b, fam, d = lit
    again = design.optimal_pid(tpl, b, seed=0, dense_omega=DENSE, maxiter=25, popsize=10)
    assert again.pid == d.pid


def test_infeasible_spec_names_spec_and_frequency():
    """Strong disturbance rejection at 0.1 rad/s with a tight control-effort limit at
    100 rad/s: no gain meets both; the error says which specs and where.

    Fails if the optimiser returns its best effort instead of raising."""
    plant = ParametricPlant.rational(lambda k, a: ([k], [1, a, 0]),
                                     {"k": (1.0, 2.0), "a": (1.0, 2.0)}, nominal={"k": 1.0, "a": 1.0})
    w = [0.1, 1.0, 100.0]
    tpl = templates(plant, w, plant.edges(6))
    sp = [specs.RobustStability(1.2),
          specs.Sensitivity(specs.Limit.table(w, [1e-3, np.nan, np.nan]), name="disturbance"),
          specs.ControlEffort(specs.Limit.table(w, [np.nan, np.nan, 1e-2]), name="effort")]
    b = bounds.compute_all(tpl, sp)
    with pytest.raises(design.InfeasibleDesignError, match=r"disturbance at omega=0\.1 rad/s.*effort at omega=100 rad/s"):
        design.optimal_pid(tpl, b, maxiter=5, popsize=5)


def test_design_needs_the_family_coefficients(lit):
    """Templates of a response-function plant serve the bounds, but the design needs every
    member's polynomials: it refuses them and names the fix (one plant object, written once:
    there is no second description of the family that could disagree with the first)."""
    tpl, b = lit[0], lit[1]
    plant = ParametricPlant(lambda s, k, a: k * a / (s * (s + a)),
                            {"k": (1.0, 10.0), "a": (1.0, 10.0)}, nominal={"k": 1.0, "a": 1.0})
    response_only = templates(plant, LIT_OMEGA, tpl.samples)
    np.testing.assert_allclose(response_only.response, tpl.response, rtol=1e-12)
    with pytest.raises(ValueError, match=r"ParametricPlant\.rational"):
        design.optimal_pid(response_only, b, maxiter=1, popsize=2)


def test_design_prefilter_fits_the_band():
    """The prefilter keeps |F T_k| inside [|Tl|, |Tu|] on the grid, with the reported margin.

    Fails if the band's edges are swapped (max/min over members)."""
    plant = ParametricPlant.rational(lambda k, a: ([k], [1, a, 0]),
                                     {"k": (1.0, 1.5), "a": (1.0, 1.5)}, nominal={"k": 1.0, "a": 1.0})
    fam = templates(plant, [1.0, 10.0], plant.grid(5))
    pid = PID(100.0, 10.0, 20.0)
    tu = control.tf([1.0 / 20, 1.0], [1 / 10**2, 2 * 0.6 / 10, 1])
    tl = control.tf([1.0], np.polymul([1 / 3, 1], [1 / 6, 1]))
    w = np.logspace(-1, 1, 80)
    res = design_prefilter(fam, pid, tu, tl, w)
    P = plant.freqresp(w, fam.samples)
    T = np.abs(pid.freqresp(w)[:, None] * P / (1 + pid.freqresp(w)[:, None] * P))
    FT = np.abs(res.prefilter.freqresp(w))[:, None] * T
    assert res.worst_margin_db >= 0
    assert (FT <= np.abs(np.ravel(tu(1j * w)))[:, None] * (1 + 1e-9)).all()
    assert (FT >= np.abs(np.ravel(tl(1j * w)))[:, None] * (1 - 1e-9)).all()
    lo = 20 * np.log10(FT.min(axis=1) / np.abs(np.ravel(tl(1j * w))))
    hi = 20 * np.log10(np.abs(np.ravel(tu(1j * w))) / FT.max(axis=1))
    assert np.minimum(lo, hi).min() == pytest.approx(res.worst_margin_db, abs=1e-9)
    # a spread wider than Tu/Tl allows: no prefilter can help, and it says where
    with pytest.raises(design.InfeasibleDesignError, match="omega="):
        design_prefilter(fam, PID(0.5, 0.0, 0.1), tu, tl, w)


def test_step_envelopes_shapes():
    plant = ParametricPlant.rational(lambda k, a: ([k], [1, a, 0]),
                                     {"k": (1.0, 1.5), "a": (1.0, 1.5)}, nominal={"k": 1.0, "a": 1.0})
    fam = templates(plant, [1.0], plant.grid(3))
    tu = control.tf([1.0], [1 / 10**2, 2 * 0.6 / 10, 1])
    env = analysis.step_envelopes(fam, PID(100.0, 0.0, 20.0), Prefilter(5.0, 50.0), tu, tu,
                                  np.linspace(0, 2, 50))
    assert list(env.columns) == ["t", "y_min", "y_max", "lower", "upper", "excess"]
    assert env["y_max"].iloc[-1] == pytest.approx(1.0, abs=0.05)
    assert env["excess"].max() > 0  # a zero-width band is left by any other response


def test_batched_step_matches_control():
    """The batched exact-discretisation step equals python-control's step response.

    Fails on a companion matrix with the wrong sign or an off-by-one output sample."""
    num = np.array([[0.0, 2.0, 5.0], [0.0, 0.0, 3.0]])
    den = np.array([[1.0, 3.0, 4.0, 5.0], [2.0, 6.0, 8.0, 6.0]])
    t = np.linspace(0, 5, 501)
    y = analysis._step_batch(num, den, t)
    for k in range(2):
        ref = control.step_response(control.tf(num[k], den[k]), t).outputs
        np.testing.assert_allclose(y[k], ref, atol=1e-7)


def test_loop_margins_equal_check_loop(lit):
    """The numpy-only margins used live equal check_loop's, including loops whose phase
    wraps below −180° and frequencies without a bound.

    Fails on a dropped phase wrap or a different interpolation."""
    tpl, b, _, _ = lit
    rng = np.random.default_rng(1)
    for _ in range(20):
        L0 = 10 ** rng.uniform(-2, 3, tpl.omega.size) * np.exp(1j * rng.uniform(-2 * np.pi, 0,
                                                                               tpl.omega.size))
        for bb in b.values():
            np.testing.assert_array_equal(analysis.loop_margins(bb, L0),
                                          bounds.check_loop(bb, L0)["margin_db"].to_numpy())


def test_gain_solve_lands_on_the_bound_between_grid_phases(lit):
    """For fixed shapes, no dense stability circles (μ huge) and no margin, the solved gain
    puts the loop exactly on the combined bound at its binding frequency (check_loop margin
    0 to 1e-6 dB), although the loop's phases fall between the 1° grid phases.

    Fails if the bound edges are taken at a grid phase instead of at the loop's own phase
    as check_loop does (the margin is then off by the bound's slope × the phase offset)."""
    tpl, b, fam, _ = lit
    struct = PIDStructure(zeros="real")
    num, den = tpl.plant.coefficients(tpl.samples)
    search = GainSearch(struct, b["combined"], tpl.nominal,
                        tpl.plant.freqresp(DENSE, tpl.samples), DENSE, num, den, 1e6, 0.0, 0.0,
                        (-100.0, 200.0))
    X = np.log10([[3.0, 0.7], [10.0, 0.3], [1.7, 1.1]])
    k_db, hf, _ = search.solve(X, hull=False)
    for x, k in zip(X, k_db, strict=True):
        pid = struct.controller(x, 10 ** (k / 20))
        m = bounds.check_loop(b["combined"], pid.freqresp(tpl.omega) * tpl.nominal)["margin_db"]
        assert -1e-9 <= m.min() <= 1e-6


def test_stability_is_enforced_beyond_the_bounds():
    """An open-loop unstable family k/(s(s−1)) with only a robust-stability spec: the bounds
    allow tiny gains, which do not stabilise; the design must still have every member's
    closed-loop poles in the left half-plane (eigenvalues, independent of the Routh test).

    Fails if the gain solve stops at the smallest gain the bounds allow."""
    plant = ParametricPlant.rational(lambda k: ([k], [1.0, -1.0, 0.0]), {"k": (1.0, 2.0)},
                                     nominal={"k": 1.0})
    w = [0.1, 1.0, 10.0]
    tpl = templates(plant, w, plant.edges(8))
    b = bounds.compute_all(tpl, [specs.RobustStability(1.5)])
    d = design.optimal_pid(tpl, b, maxiter=10, popsize=6)
    st = analysis.stability_summary(tpl, d.pid)
    assert st["nominal_max_real_part"] < 0 and st["max_real_part"] < 0
    assert d.robust_stability_peak <= 1.5 + 1e-9


def test_design_document_round_trip():
    """loop_record → JSON → read_design gives the same PID and prefilter; inf margins are
    written as null (JSON has no inf).

    Fails if the prefilter poles or gains are written in another order."""
    import json

    import pandas as pd

    pid = PID(1.2e4, 3.0e3, 250.0)
    rec = loop_record(pid, Prefilter(60.0, 200.0),
                              pd.DataFrame({"omega": [1.0, 10.0], "margin_db": [1.5, np.inf]}))
    doc = json.loads(json.dumps(design_document({1: rec}, design_frequencies=[1.0, 10.0])))
    assert doc["loops"]["1"]["margins_db"] == {"1": 1.5, "10": None}
    assert doc["family"] == "paper" and doc["design_frequencies"] == [1.0, 10.0]
    got_pid, got_pf = read_design(doc)[1]
    assert got_pid.kp == pytest.approx(pid.kp) and got_pid.ki == pytest.approx(pid.ki)
    assert got_pid.kd == pytest.approx(pid.kd)
    assert got_pf == Prefilter(60.0, 200.0)
