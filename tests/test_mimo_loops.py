"""Loop-by-loop MIMO design: the equivalent and sequential plants as rational families, the
coupled loop's steps, and the coupled-loop check.

Each test names the mistake it catches."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from qftlab import design_check, mimo, paper, specs
from qftlab.controllers import PID, Prefilter
from qftlab.mimo.time import settling_times, step_responses
from qftlab.structures import PIDStructure

W = np.array([0.01, 0.7, 2.0, 10.0, 100.0, 1000.0, 1e4])


@pytest.fixture(scope="module")
def family():
    e = paper.load().elements
    return mimo.PlantMatrix.from_elements([[e["P11"], e["P12"]], [e["P21"], e["P22"]]],
                                          n_random=30, seed=1)


def test_equivalent_plant_is_one_over_the_inverse_diagonal(family):
    """q_ii of the rational family equals 1/[P(jω)⁻¹]_ii member by member; its denominator
    has degree 4 (no leftover factor s + b_jj). Fails on q11 and q22 swapped, a dropped
    P12 P21 term, or an uncancelled power of s (a spurious closed-loop pole at 0)."""
    Pw = family.freqresp(W)
    inv = np.linalg.inv(Pw)
    for i in (0, 1):
        q = mimo.equivalent_plant(family, i)
        got = q.freqresp(W, mimo.loop_family(q, family))
        np.testing.assert_allclose(got, 1.0 / inv[:, :, i, i], rtol=1e-10)
        num, den = q.coefficients(mimo.loop_family(q, family))
        assert den.shape[1] == 5 and np.all(den[:, -1] == 0) and np.all(den[:, -2] != 0)


def test_equivalent_plant_of_a_three_by_three_plant():
    """The Laplace expansion for n = 3 against numpy's inverse. Fails on a sign error in the
    cofactor expansion."""
    rng = np.random.default_rng(3)
    samples = []
    for _ in range(4):
        rows = []
        for i in range(3):
            rows.append([([rng.uniform(0.5, 2.0)], [1.0, rng.uniform(0.5, 3.0), 0.0])
                         if i == j else ([rng.uniform(-0.3, 0.3)], [1.0, rng.uniform(1, 4)])
                         for j in range(3)])
        samples.append([[__import__("control").tf(*e) for e in r] for r in rows])
    P = mimo.PlantMatrix.from_transfer_functions(samples)
    Pw = P.freqresp(W)
    inv = np.linalg.inv(Pw)
    for i in range(3):
        q = mimo.equivalent_plant(P, i)
        np.testing.assert_allclose(q.freqresp(W, mimo.loop_family(q, P)),
                                   1.0 / inv[:, :, i, i], rtol=1e-9)


def test_sequential_plant_is_what_the_closed_first_loop_leaves(family):
    """p22 − p21 p12 g1/(1 + g1 p11) member by member. Fails on the first loop's sensitivity
    taken as 1/(1 − g1 p11) or on p12 and p21 crossed."""
    g1 = PID(1.8e4, 1.4e5, 290.0)
    sp = mimo.sequential_plant(family, 0, g1)
    R = family.freqresp(W)
    G = g1.freqresp(W)[:, None]
    want = R[:, :, 1, 1] - R[:, :, 1, 0] * R[:, :, 0, 1] * G / (1 + G * R[:, :, 0, 0])
    np.testing.assert_allclose(sp.freqresp(W, mimo.loop_family(sp, family)), want, rtol=1e-9)
    with pytest.raises(ValueError, match="closed"):
        mimo.sequential_plant(family, 2, g1)


def test_coupled_steps_match_an_independent_ode(family):
    """The batched exact discretisation of the coupled loop against a direct ODE of the same
    loop (elements y'' + b y' = a u, PID on the exact error rate, two-pole prefilters).
    Fails on the error taken as y − r_f, a dropped derivative term, or the prefilter's rate
    left out of the derivative."""
    pub = paper.load()
    G = [pub.controllers[1], pub.controllers[2]]
    F = [Prefilter(*pub.prefilters[1]), Prefilter(*pub.prefilters[2])]
    t = np.linspace(0.0, 0.1, 401)
    y = step_responses(family, G, F, t, samples=[0, 7])
    a, b = family.a, family.b
    for kk, k in enumerate([0, 7]):
        for ch in range(2):
            def rhs(_, X, k=k, ch=ch):
                Y = X[:8].reshape(2, 2, 2)
                z, xf = X[8:10], X[10:14].reshape(2, 2)
                e = xf[:, 0] - Y[:, :, 0].sum(1)
                ed = xf[:, 1] - Y[:, :, 1].sum(1)
                u = np.array([G[j].kp * e[j] + G[j].ki * z[j] + G[j].kd * ed[j] for j in (0, 1)])
                dY = np.stack([Y[:, :, 1], -b[k] * Y[:, :, 1] + a[k] * u[None, :]], axis=-1)
                r = np.eye(2)[ch]
                dxf = np.stack([xf[:, 1], [F[j].p1 * F[j].p2 * (r[j] - xf[j, 0])
                                           - (F[j].p1 + F[j].p2) * xf[j, 1] for j in (0, 1)]], 1)
                return np.concatenate([dY.ravel(), e, dxf.ravel()])

            sol = solve_ivp(rhs, (0, 0.1), np.zeros(14), t_eval=t, method="Radau",
                            rtol=1e-10, atol=1e-12)
            ref = sol.y[:8].reshape(2, 2, 2, -1)[:, :, 0].sum(1)
            np.testing.assert_allclose(y[kk, :, :, ch], ref.T, atol=1e-8)


def test_coupled_check_reduces_to_the_siso_loops_when_decoupled():
    """With P12 = P21 = 0 the coupled loop is two SISO loops: disturbance_2x2 equals the
    worst |1/(1 + g p_ii)|, the coupling rows are zero, stability_2x2 the SISO peak.
    Fails on S_ii taken as 1 + T_ii, or on the loops' order mixed up."""
    a = np.array([[[1.0, 0.0], [0.0, 2.0]], [[1.5, 0.0], [0.0, 2.5]]])
    bb = np.array([[[1.0, 0.0], [0.0, 3.0]], [[2.0, 0.0], [0.0, 4.0]]])
    P = mimo.PlantMatrix.from_integrator_lag(a, bb)
    G = {1: PID(30.0, 5.0, 8.0), 2: PID(20.0, 4.0, 5.0)}
    F = {1: Prefilter(5.0, 20.0), 2: Prefilter(5.0, 20.0)}
    tu, tl = specs.tracking_models()
    w = np.array([0.5, 2.0, 10.0])
    rows = design_check.coupled_check(
        P, G, F, w, np.logspace(-1, 2, 31), stability_margin=1.5,
        disturbance={1: lambda x: np.full(np.shape(x), 0.9), 2: 0.9},
        tracking_models=(tu, tl), tau={(0, 1): 0.1, (1, 0): 0.1},
        step_t=np.linspace(0, 2, 201), overshoot=0.5, settling_time=1.5)
    s = 1j * w
    for j, i in ((1, 0), (2, 1)):
        L = G[j].freqresp(w)[:, None] * a[:, i, i] / (s[:, None] * (s[:, None] + bb[:, i, i]))
        want = np.abs(1.0 / (1.0 + L)).max(axis=1)
        got = rows[(rows.loop == j) & (rows.spec == "disturbance_2x2")]["worst"].to_numpy()
        np.testing.assert_allclose(got, want, rtol=1e-10)
    coupling = rows[rows.spec.str.startswith("coupling")]["worst"]
    assert np.all(coupling < 1e-12)
    assert set(rows.spec) >= {"stability_2x2", "tracking_2x2", "tracking_band_2x2",
                              "poles_2x2", "step_overshoot_2x2", "step_settling_2x2"}


def _small_problem(coupling):
    """12 diagonally dominant integrator-lag 2 x 2 samples (off-diagonal gains uniform in
    ``coupling``), three design frequencies, |T| <= 1.3 and a PD per loop."""
    rng = np.random.default_rng(0)
    n = 12
    a = np.empty((n, 2, 2))
    bb = np.empty((n, 2, 2))
    a[:, 0, 0], a[:, 1, 1] = rng.uniform(1, 2, n), rng.uniform(2, 3, n)
    a[:, 0, 1], a[:, 1, 0] = rng.uniform(*coupling, n), rng.uniform(*coupling, n)
    bb[:] = rng.uniform(1, 3, (n, 2, 2))
    P = mimo.PlantMatrix.from_integrator_lag(a, bb)
    return (P, np.array([0.5, 5.0, 50.0]), {i: [specs.RobustStability(1.3)] for i in (0, 1)},
            {i: PIDStructure("pd") for i in (0, 1)})


def test_design_loops_gives_verified_designs_for_both_methods():
    """A small diagonally dominant family: both methods return designs that passed their
    verification, and the coupled loop is stable. Fails if design_loops designs loop 2 of
    the sequential method on q22 instead of the plant loop 1 leaves."""
    P, w, spec_sets, structures = _small_problem(coupling=(-0.2, -0.1))
    for method in ("non-sequential", "sequential"):
        out = mimo.design_loops(P, spec_sets, w, structures, method=method, maxiter=15)
        assert all(r["design"].verification.passed for r in out.values())
        G = [out[i]["design"].controller for i in (0, 1)]
        assert mimo.robustly_stable(P, G).stable
        if method == "sequential":
            assert out[1]["plant"].name == "p22 | loop 1 closed"
    with pytest.raises(ValueError, match="order"):
        mimo.design_loops(P, spec_sets, w, structures, order=(0, 0))


def test_a_refinement_pass_makes_the_last_loop_meet_its_spec_on_the_coupled_loop():
    """``refine=1``: both loops designed again, each on the plant the other's controller
    leaves, so what the loop designed last was verified on is the coupled 2 x 2 loop itself:
    numpy's ``[(I + P G)^-1 P G]_22`` over every sample, on the verification's grid, has
    the verified peak of ``|T|``. Fails if the pass closes the wrong loop (the plant is then
    p11 or q22 again) or designs on the previous pass's controller (the peaks differ)."""
    P, w, spec_sets, structures = _small_problem(coupling=(-0.6, -0.4))
    out = mimo.design_loops(P, spec_sets, w, structures, refine=1, maxiter=15)
    assert [out[i]["plant"].name for i in (0, 1)] == ["p11 | loop 2 closed",
                                                      "p22 | loop 1 closed"]
    assert all(len(out[i]["history"]) == 2 for i in (0, 1))
    assert out[1]["history"][-1] == out[1]["design"].controller
    G = [out[i]["design"].controller for i in (0, 1)]
    dense = out[1]["design"].verification.dense_omega
    Pw = P.freqresp(dense)                                   # (w, n, 2, 2)
    Gw = np.zeros((dense.size, 2, 2), complex)
    Gw[:, 0, 0], Gw[:, 1, 1] = G[0].freqresp(dense), G[1].freqresp(dense)
    L = Pw @ Gw[:, None]
    T = np.linalg.solve(np.eye(2) + L, L)
    peak = out[1]["design"].robust_stability_peak
    assert np.abs(T[..., 1, 1]).max() == pytest.approx(peak, rel=1e-9)
    assert mimo.robustly_stable(P, G).stable
    with pytest.raises(ValueError, match="refine"):
        mimo.design_loops(P, spec_sets, w, structures, refine=-1)


def test_settling_times_is_the_first_time_every_sample_stays_in_the_band():
    """Two samples, two loops: loop 1 leaves the 2 % band last at t[5] (sample 1), so it
    settles at t[6]; loop 2 never leaves it (t[0]); a loop still outside at the end is nan.
    Fails on an off-by-one (the last time outside instead of the first time inside), on a
    sample or an output mixed up (the coupling outputs y[:, :, i, j], i != j, must not
    count), or on a band read in percent."""
    t = np.linspace(0.0, 0.9, 10)
    y = np.ones((2, 10, 2, 2))
    y[0, :3, 0, 0] = 0.5
    y[1, 5, 0, 0] = 1.03
    y[:, :, 0, 1] = 5.0  # coupling: ignored
    np.testing.assert_allclose(settling_times(y, t), [t[6], t[0]])
    np.testing.assert_allclose(settling_times(y, t, band=0.05), [t[3], t[0]])
    y[0, -1, 1, 1] = 0.9
    got = settling_times(y, t)
    assert got[0] == t[6] and np.isnan(got[1])
    with pytest.raises(ValueError, match="y must be step_responses"):
        settling_times(y[:, :5], t)
