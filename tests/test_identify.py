"""Tests of qftlab.arm.identify: integrator-lag fits from input/output records."""

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp

from qftlab.arm import identify as idf
from qftlab.arm import linearize, records, validation

T = 6.0
N = 6001
t_grid = np.linspace(0.0, T, N)


def excitation(t, phase=0.0):
    """Smooth input that starts and ends at zero (window sin^3), several frequencies."""
    win = np.sin(np.pi * t / T) ** 3
    return win * (
        np.sin(2 * np.pi * 0.4 * t + phase)
        + 0.6 * np.sin(2 * np.pi * 1.7 * t + 1.0 + phase)
        + 0.3 * np.sin(2 * np.pi * 5.3 * t + 2.0 - phase)
    )


def simulate_exact(a, b, u_fun, y0=0.3):
    """High-accuracy ODE solution of y'' + b y' = a u (noise-free 'measurement')."""
    sol = solve_ivp(
        lambda tt, x: [x[1], -b * x[1] + a * u_fun(tt)],
        (0.0, T),
        [y0, 0.0],
        t_eval=t_grid,
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
    )
    assert sol.success
    return sol.y[0]


# (a, b) over the paper's ranges: b at both ends of [0.01, 30], negative a as in P21
CASES = [(0.62, 0.01), (1.1, 30.0), (2.5, 0.01), (2.2, 30.0), (0.75, 2.2), (-0.3, 1.81),
         (0.24, 2.37)]


@pytest.mark.parametrize("start", ["free", "rest"])
@pytest.mark.parametrize(("a", "b"), CASES)
def test_fit_integrator_lag_noise_free(a, b, start):
    y = simulate_exact(a, b, excitation)
    a_hat, b_hat = idf.fit_integrator_lag(t_grid, excitation(t_grid), y, start=start)
    assert a_hat == pytest.approx(a, rel=1e-4)
    assert b_hat == pytest.approx(b, rel=1e-4)


@pytest.mark.parametrize(("a", "b"), CASES)
def test_fit_integrator_lag_one_percent_noise(a, b):
    """Stated tolerance with 1 % noise (std 1 % of the output's std), three seeds:
    a within 1 % relative, b within 0.01 rad/s + 1 % of b."""
    y = simulate_exact(a, b, excitation)
    u = excitation(t_grid)
    for seed in range(3):
        rng = np.random.default_rng(seed)
        y_noisy = y + 0.01 * np.std(y) * rng.standard_normal(N)
        a_hat, b_hat = idf.fit_integrator_lag(t_grid, u, y_noisy)
        assert abs(a_hat / a - 1) < 0.01
        assert abs(b_hat - b) < 0.01 + 0.01 * b


def test_fit_is_not_fooled_by_wrong_model():
    """A plant with an extra fast pole is not fitted exactly: the fit criterion can fail."""
    import control

    sys = control.tf([50.0], [1.0, 2.0, 0.0]) * control.tf([1.0], [1.0 / 3.0, 1.0])
    resp = control.forced_response(sys, t_grid, excitation(t_grid))
    a_hat, b_hat = idf.fit_integrator_lag(t_grid, excitation(t_grid), resp.outputs)
    assert abs(b_hat / 2.0 - 1) > 1e-3 or abs(a_hat / 50.0 - 1) > 1e-3


def mimo_inputs(t):
    win = np.sin(np.pi * t / T) ** 3
    u1 = win * (np.sin(2 * np.pi * 0.5 * t) + 0.5 * np.sin(2 * np.pi * 2.1 * t + 1.0))
    u2 = win * (np.cos(2 * np.pi * 0.8 * t) + 0.4 * np.sin(2 * np.pi * 3.7 * t + 2.0))
    return np.stack([u1, u2], axis=-1)


def simulate_mimo_exact(A, B, y0):
    pairs = [(0, 0), (0, 1), (1, 0), (1, 1)]

    def rhs(tt, x):
        uu = mimo_inputs(np.asarray(tt))
        d = np.empty(8)
        for k, (i, j) in enumerate(pairs):
            d[2 * k] = x[2 * k + 1]
            d[2 * k + 1] = -B[i, j] * x[2 * k + 1] + A[i, j] * uu[j]
        return d

    sol = solve_ivp(rhs, (0.0, T), np.zeros(8), t_eval=t_grid, method="DOP853", rtol=1e-12,
                    atol=1e-14)
    x = sol.y
    return np.stack([x[0] + x[2], x[4] + x[6]], axis=1) + np.asarray(y0)


A_TRUE = np.array([[0.9, 0.5], [-0.2, 2.3]])
B_TRUE = np.array([[1.0, 2.3], [2.0, 15.0]])


@pytest.mark.parametrize("start", ["free", "rest"])
def test_mimo_fit_recovers_known_plant(start):
    u = mimo_inputs(t_grid)
    y = simulate_mimo_exact(A_TRUE, B_TRUE, (0.1, -0.2))
    model = idf.fit_mimo_integrator_lag(t_grid, u, y, start=start)
    np.testing.assert_allclose(model.a, A_TRUE, rtol=1e-4)
    np.testing.assert_allclose(model.b, B_TRUE, rtol=1e-4)
    y_hat = model.simulate(t_grid, u, y[0])
    assert min(idf.fit_percent(y[:, i], y_hat[:, i]) for i in range(2)) > 99.99
    table = model.table()
    assert list(table["element"]) == ["P11", "P12", "P21", "P22"]
    assert table["a"].tolist() == pytest.approx(A_TRUE.ravel().tolist(), rel=1e-4)


def test_mimo_fit_with_noise():
    """Stated tolerance with 1 % output noise: a within 5 %, b within 10 % relative
    (measured over eight seeds: at most 2.7 % and 4.8 %)."""
    u = mimo_inputs(t_grid)
    y = simulate_mimo_exact(A_TRUE, B_TRUE, (0.0, 0.0))
    rng = np.random.default_rng(7)
    y_noisy = y + 0.01 * y.std(axis=0) * rng.standard_normal(y.shape)
    model = idf.fit_mimo_integrator_lag(t_grid, u, y_noisy)
    np.testing.assert_allclose(model.a, A_TRUE, rtol=0.05)
    np.testing.assert_allclose(model.b, B_TRUE, rtol=0.10)


def test_mimo_refuses_proportional_inputs():
    u1 = mimo_inputs(t_grid)[:, 0]
    u = np.stack([u1, -2.0 * u1 + 1e-9 * np.cos(t_grid)], axis=1)
    y = np.cumsum(np.cumsum(u, axis=0), axis=0) * 1e-6
    assert idf.input_condition_number(t_grid, u) > 1e3
    with pytest.raises(ValueError, match="proportional"):
        idf.fit_mimo_integrator_lag(t_grid, u, y)
    assert idf.input_condition_number(t_grid, mimo_inputs(t_grid)) < 3


def test_equivalent_diagonal_is_inverse_of_inverse_diagonal():
    model = idf.MimoIntegratorLag(a=A_TRUE, b=B_TRUE)
    w = np.geomspace(0.1, 100, 50)
    q11, q22 = idf.equivalent_diagonal_response(model, w)
    inv = np.linalg.inv(model.frequency_response(w))
    np.testing.assert_allclose(q11, 1.0 / inv[:, 0, 0], rtol=1e-10)
    np.testing.assert_allclose(q22, 1.0 / inv[:, 1, 1], rtol=1e-10)
    # uncoupled plant: q_ii = P_ii, and the a/(s(s+b)) approximation is exact
    diag = idf.MimoIntegratorLag(a=np.array([[0.9, 0.0], [0.0, 2.3]]), b=B_TRUE)
    fits = idf.equivalent_diagonal_fit(diag, w)
    assert fits["q11"][:2] == pytest.approx((0.9, 1.0), rel=1e-10)
    assert fits["q22"][:2] == pytest.approx((2.3, 15.0), rel=1e-10)
    assert fits["q11"][2] == pytest.approx(100.0)
    # coupled plant: q11 is of higher order, the approximation is good but not exact
    fits = idf.equivalent_diagonal_fit(model, w)
    assert 50.0 < fits["q11"][2] < 100.0 - 1e-6


def test_fit_frequency_response_exact():
    w = np.geomspace(0.01, 1000, 80)
    a, b = idf.fit_frequency_response(w, idf.integrator_lag_response(w, 0.62, 0.01))
    assert (a, b) == pytest.approx((0.62, 0.01), rel=1e-9)


def test_simulate_integrator_lag_step():
    t = np.linspace(0.0, 2.0, 2001)
    y = idf.simulate_integrator_lag(t, np.ones_like(t), 3.0, 2.0, y0=0.5)
    exact = 0.5 + 3.0 / 2.0 * (t - (1.0 - np.exp(-2.0 * t)) / 2.0)
    np.testing.assert_allclose(y, exact, atol=1e-9)


def test_fit_percent_definition():
    y = np.sin(np.linspace(0, 6, 100))
    assert idf.fit_percent(y, y) == pytest.approx(100.0)
    assert idf.fit_percent(y, np.full_like(y, y.mean())) == pytest.approx(0.0)
    assert idf.fit_percent(y, y + 0.1 * (y - y.mean())) == pytest.approx(90.0)
    with pytest.raises(ValueError, match="constant"):
        idf.fit_percent(np.ones(5), np.ones(5))
    with pytest.raises(ValueError, match="shape"):
        idf.fit_percent(np.ones(5), np.ones(4))


def test_finite_fourier_against_analytic():
    t = np.linspace(0.0, 3.0, 3000)  # even count exercises the 3/8 closing rule
    w = np.array([0.1, 1.0, 10.0])
    s = 1j * w
    X = records.finite_fourier(t, t, w)
    exact = (1.0 - np.exp(-s * 3.0) * (1.0 + 3.0 * s)) / s**2
    np.testing.assert_allclose(X, exact, rtol=1e-10)


def test_interval_hull():
    fits = pd.DataFrame(
        {"trajectory": ["x", "y", "x", "y"], "element": ["P11", "P11", "P12", "P12"],
         "a": [1.0, 2.0, -1.0, 0.5], "b": [0.1, 0.05, 3.0, 4.0]}
    )
    hull = linearize.interval_hull(fits)
    assert list(hull.columns) == ["element", "a_min", "a_max", "b_min", "b_max", "n_fits"]
    assert hull.iloc[0].tolist() == ["P11", 1.0, 2.0, 0.05, 0.1, 2]
    assert hull.iloc[1].tolist() == ["P12", -1.0, 0.5, 3.0, 4.0, 2]
    with pytest.raises(ValueError, match="column"):
        linearize.interval_hull(fits.drop(columns="b"))


class TestBadInput:
    u = excitation(t_grid)
    y = np.cumsum(np.cumsum(excitation(t_grid))) * 1e-6

    def test_mismatched_lengths(self):
        with pytest.raises(ValueError, match="length mismatch"):
            idf.fit_integrator_lag(t_grid, self.u[:-1], self.y)
        with pytest.raises(ValueError, match="length mismatch"):
            idf.fit_integrator_lag(t_grid, self.u, self.y[:-3])

    def test_non_increasing_time(self):
        t = t_grid.copy()
        t[10], t[11] = t[11], t[10]
        with pytest.raises(ValueError, match="increasing"):
            idf.fit_integrator_lag(t, self.u, self.y)
        with pytest.raises(ValueError, match="increasing"):
            idf.fit_integrator_lag(t_grid[::-1], self.u, self.y)

    def test_non_uniform_time(self):
        t = t_grid ** 1.01
        with pytest.raises(ValueError, match="uniform"):
            idf.fit_integrator_lag(t, self.u, self.y)

    def test_too_short(self):
        with pytest.raises(ValueError, match="too short"):
            idf.fit_integrator_lag(t_grid[:20], self.u[:20], self.y[:20])

    def test_constant_input(self):
        with pytest.raises(ValueError, match="constant"):
            idf.fit_integrator_lag(t_grid, np.full(N, 2.0), self.y)
        u2 = np.stack([self.u, np.zeros(N)], axis=1)
        with pytest.raises(ValueError, match="constant"):
            idf.fit_mimo_integrator_lag(t_grid, u2, np.stack([self.y, self.y], axis=1))

    def test_non_finite_and_channels_and_freqs(self):
        y = self.y.copy()
        y[5] = np.nan
        with pytest.raises(ValueError, match="NaN"):
            idf.fit_integrator_lag(t_grid, self.u, y)
        with pytest.raises(ValueError, match="channel"):
            idf.fit_integrator_lag(t_grid, np.stack([self.u, self.u], 1), self.y)
        with pytest.raises(ValueError, match="start"):
            idf.fit_integrator_lag(t_grid, self.u, self.y, start="unknown")
        with pytest.raises(ValueError, match="positive"):
            idf.fit_integrator_lag(t_grid, self.u, self.y, freqs=[-1.0, 1.0, 2.0, 3.0])


# ----------------------------------------------------------------------------- exact simulation
@pytest.mark.parametrize(("a", "b"), [(1.3, 0.0), (2.0, -2.9), (0.5, 30.0)])
def test_simulate_integrator_lag_matches_lsim(a, b):
    """The loop-free exact discretisation agrees with scipy's lsim (same input hold)."""
    from scipy import signal

    rng = np.random.default_rng(3)
    u = np.cumsum(rng.standard_normal(N)) * 0.01
    sys = signal.StateSpace([[0, 1], [0, -b]], [[0], [a]], [[1, 0]], [[0]])
    _, y_ref, _ = signal.lsim(sys, u, t_grid, X0=[0.2, 0.1])
    y = idf.simulate_integrator_lag(t_grid, u, a, b, y0=0.2, yd0=0.1)
    np.testing.assert_allclose(y, y_ref, rtol=1e-10, atol=1e-12)
    with pytest.raises(ValueError, match="uniform"):
        idf.simulate_integrator_lag(t_grid**1.01, u, a, b)


def test_mimo_model_validates_shapes():
    with pytest.raises(ValueError, match="2 x 2"):
        idf.MimoIntegratorLag(a=np.ones(4), b=np.ones((2, 2)))
    with pytest.raises(ValueError, match="NaN"):
        idf.MimoIntegratorLag(a=np.ones((2, 2)), b=np.full((2, 2), np.nan))


# ----------------------------------------------------------------------------- closed loop
from qftlab import paper  # noqa: E402
from qftlab.arm import paths  # noqa: E402
from qftlab.arm.robot import TwoLinkArm  # noqa: E402

DECOUPLED = idf.MimoIntegratorLag(a=np.array([[0.9, 0.0], [0.0, 2.3]]),
                                  b=np.array([[1.0, 0.7], [0.4, 15.0]]))
SHORT_MOTION = paths.joint_motion("short", 2.5, (-1.0, 1.5), (-0.4, 0.5),
                                  (((0.15, 4, 0.7),), ((0.25, 3, 0.0),)))


def test_pd_gains_place_the_poles():
    kp, kd = validation.pd_gains([1.2, 0.36], omega_n=10.0, zeta=0.7)
    np.testing.assert_allclose(kp, [120.0, 36.0])
    np.testing.assert_allclose(kd, [16.8, 5.04])
    inertia_model = idf.MimoIntegratorLag(a=np.diag([1 / 1.2, 1 / 0.36]), b=np.zeros((2, 2)))
    poles = validation.pd_loop_poles(inertia_model, kp, kd)
    assert poles.size == 4  # zero-gain elements and equal poles add no hidden modes
    np.testing.assert_allclose(np.abs(poles), 10.0, rtol=1e-10)
    np.testing.assert_allclose(-poles.real / np.abs(poles), 0.7, rtol=1e-10)
    for bad in ({"inertia": [1.0]}, {"inertia": [1.0, -1.0]}, {"inertia": [1.0, 1.0],
                                                                  "omega_n": 0.0}):
        with pytest.raises(ValueError):
            validation.pd_gains(**{"omega_n": 10.0, **bad})


def test_closed_loop_poles_decoupled_analytic():
    """Decoupled a/(s(s+b)) under PD: roots of s^2 + (b + a kd) s + a kp per joint."""
    kp, kd = np.array([80.0, 30.0]), np.array([9.0, 4.0])
    expected = np.concatenate([
        np.roots([1.0, 1.0 + 0.9 * 9.0, 0.9 * 80.0]), np.roots([1.0, 15.0 + 2.3 * 4.0, 2.3 * 30.0])])
    got = validation.pd_loop_poles(DECOUPLED, kp, kd)
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(expected), rtol=1e-10)


def test_closed_loop_stability_nominal_and_unstable():
    arm = TwoLinkArm()
    q_all = np.concatenate([tr.q for tr in paths.identification_trajectories(dt=1e-2)])
    inertia = np.diagonal(arm.mass_matrix(q_all).mean(axis=0))
    kp, kd = validation.pd_gains(inertia, 10.0, 0.7)
    centre = linearize.box_centre_model(paper.load().elements)
    np.testing.assert_allclose(centre.a, [[0.86, 0.495], [-0.1505, 2.35]])
    assert np.all(validation.pd_loop_poles(centre, kp, kd).real < 0)
    # a negative diagonal gain turns the PD loop unstable: the check can fail
    flipped = idf.MimoIntegratorLag(a=centre.a * np.array([[-1.0, 1.0], [1.0, 1.0]]), b=centre.b)
    assert np.max(validation.pd_loop_poles(flipped, kp, kd).real) > 0
    # an open-loop pole shared by a row that the PD cannot see is not reported
    shared = idf.MimoIntegratorLag(a=np.array([[1.0, -0.5], [-0.5, 2.0]]),
                                   b=np.array([[0.2, 0.3], [-3.0, -3.0]]))
    assert validation.pd_loop_poles(shared, kp, kd).size == 5


def test_closed_loop_linear_truth_agrees():
    """Exactly linear decoupled truth: the vectorised cubic-hold closed loop matches the
    adaptive ODE solution of the same loop, and a model with a wrong gain does not."""
    kp, kd = validation.pd_gains([1 / 0.9, 1 / 2.3], 10.0, 0.7)
    other = idf.MimoIntegratorLag(a=DECOUPLED.a * 1.5, b=DECOUPLED.b)
    res = validation.closed_loop_validation(DECOUPLED, {"same": DECOUPLED, "other": other},
                                     SHORT_MOTION, kp, kd, rtol=1e-11, atol=1e-13)
    e = res.e_truth
    assert np.abs(e).max() > 1e-3  # the reference is not tracked trivially
    assert np.abs(res.e_models["same"] - e).max() < 1e-9  # measured 9e-12
    np.testing.assert_allclose(e[0], 0.0, atol=1e-14)  # starts on the reference
    table = res.table()
    assert list(table.columns) == ["motion", "model", "stable", "max_pole_real", "fit_e1",
                                   "fit_e2", "peak_e1", "peak_e2", "peak_truth1",
                                   "peak_truth2"]
    same = table.set_index("model").loc["same"]
    assert same.fit_e1 > 99.99 and same.fit_e2 > 99.99 and same.stable
    assert same.peak_e1 == pytest.approx(np.abs(e[:, 0]).max(), rel=1e-5)
    worse = table.set_index("model").loc["other"]
    assert worse.fit_e1 < 90 and worse.fit_e2 < 90  # a wrong gain is seen in the error


def test_closed_loop_arm_small_motion_matches_linearisation():
    """For a tiny motion the gravity-compensated arm is M(q0)^-1/s^2: the fit is near 100 %,
    and clearly lower for a model with 30 % too much gain."""
    arm = TwoLinkArm()
    q0 = (-1.0, 1.5)
    tiny = paths.joint_motion("tiny", 2.0, q0, (0.002, -0.002),
                              (((0.001, 2, 0.0),), ((0.001, 3, 0.5),)))
    Minv = np.linalg.inv(arm.mass_matrix(np.array(q0)))
    lin = idf.MimoIntegratorLag(a=Minv, b=np.zeros((2, 2)))
    off = idf.MimoIntegratorLag(a=1.3 * Minv, b=np.zeros((2, 2)))
    kp, kd = validation.pd_gains(np.diagonal(arm.mass_matrix(np.array(q0))), 10.0, 0.7)
    table = validation.closed_loop_validation(arm, {"lin": lin, "off": off}, tiny, kp, kd).table()
    table = table.set_index("model")
    assert min(table.loc["lin", ["fit_e1", "fit_e2"]]) > 99.0
    assert max(table.loc["off", ["fit_e1", "fit_e2"]]) < 95.0


class TestClosedLoopBadInput:
    kp, kd = np.array([80.0, 30.0]), np.array([9.0, 4.0])

    @pytest.mark.parametrize(("kp", "kd"), [([80.0], [9.0, 4.0]), ([80.0, -1.0], [9.0, 4.0]),
                                            ([80.0, 30.0], [9.0, np.nan]),
                                            ([[80.0, 0.0], [0.0, 30.0]], [9.0, 4.0])])
    def test_bad_gains(self, kp, kd):
        with pytest.raises(ValueError, match="kp|kd"):
            validation.closed_loop_validation(DECOUPLED, {"m": DECOUPLED}, SHORT_MOTION, kp, kd)
        with pytest.raises(ValueError, match="kp|kd"):
            validation.pd_loop_poles(DECOUPLED, kp, kd)

    def test_bad_models_plant_and_trajectory(self):
        with pytest.raises(ValueError, match="non-empty"):
            validation.closed_loop_validation(DECOUPLED, {}, SHORT_MOTION, self.kp, self.kd)
        with pytest.raises(TypeError, match="MimoIntegratorLag"):
            validation.closed_loop_validation(DECOUPLED, {"m": np.eye(2)}, SHORT_MOTION, self.kp,
                                       self.kd)
        with pytest.raises(TypeError, match="plant"):
            validation.closed_loop_validation("arm", {"m": DECOUPLED}, SHORT_MOTION, self.kp, self.kd)
        tr = SHORT_MOTION
        warped = paths.Trajectory(t=tr.t**1.01, q=tr.q, qd=tr.qd, qdd=tr.qdd, name="warped")
        with pytest.raises(ValueError, match="uniform"):
            validation.closed_loop_validation(DECOUPLED, {"m": DECOUPLED}, warped, self.kp, self.kd)
        with pytest.raises(ValueError, match="P22"):
            linearize.box_centre_model({"P11": paper.load().elements["P11"]})


def test_coverage_of_the_error_envelope():
    t = np.linspace(0.0, 1.0, 101)
    e = np.stack([np.sin(6 * t), np.cos(4 * t)], axis=1)
    res = validation.ClosedLoopValidation(motion="m", t=t, reference=e, e_truth=e,
                                   e_models={"lo": e - 0.1, "hi": e + 0.1, "below": e - 0.5},
                                   poles={})
    np.testing.assert_allclose(res.coverage(), [1.0, 1.0])
    np.testing.assert_allclose(res.coverage(["lo", "below"]), [0.0, 0.0])
    half = res.e_models["hi"].copy()
    half[:50, 0] = e[:50, 0] - 0.2
    res.e_models["half"] = half
    np.testing.assert_allclose(res.coverage(["lo", "half"]), [51 / 101, 1.0])
    with pytest.raises(ValueError, match="subset"):
        res.coverage(["nope"])


class _LinearArm:
    """A decoupled linear 'arm' with a known answer: tau_i = m_i q_i'' + d_i q_i' + G_i, so
    that q_i = (1/m_i)/(s(s + d_i/m_i)) once the constant 'gravity' G is taken off."""

    m = np.array([1.25, 0.4])
    d = np.array([2.5, 6.0])
    G = np.array([3.0, -1.0])

    def __init__(self, cubic=0.0):
        self.cubic = cubic  # N·m/(rad/s)^3 of cubic damping on joint 2 (0: linear)

    def inverse_dynamics(self, q, qd, qdd):
        extra = np.stack([np.zeros_like(qd[..., 1]), self.cubic * qd[..., 1] ** 3], -1)
        return self.m * qdd + self.d * qd + self.G + extra

    def gravity(self, q):
        return np.broadcast_to(self.G, np.shape(q))


def test_identify_trajectories_recovers_a_known_plant_and_its_fit_percent():
    """identify_trajectories on records with a known answer: P11 = 0.8/(s(s+2)),
    P22 = 2.5/(s(s+15)), no coupling. The gains and poles come back to 1e-5 relative, the
    coupling gains below 1e-8, and the output fits above 99.999 %. A model with 10 % more gain
    has, from rest on this record, the fit 100 (1 - 0.1 ||y - y0|| / ||y - mean y||), checked
    to 0.001 percentage points. Fails on gravity not taken off the torques, on a fit percent
    with the wrong norm (e.g. squared), on swapped outputs or elements, and on a fit that
    only roughly recovers the plant."""
    arm = _LinearArm()
    fits, models = linearize.identify_trajectories(arm, [SHORT_MOTION])
    row = fits.set_index("element")
    a_true, b_true = 1 / arm.m, arm.d / arm.m
    for k, name in enumerate(("P11", "P22")):
        assert row.loc[name, "a"] == pytest.approx(a_true[k], rel=1e-5)
        assert row.loc[name, "b"] == pytest.approx(b_true[k], rel=1e-5)
        assert row.loc[name, "fit_percent"] > 99.999
        q = f"q{k + 1}{k + 1}"  # uncoupled: q_ii = P_ii exactly
        assert (row.loc[q, "a"], row.loc[q, "b"]) == pytest.approx((a_true[k], b_true[k]), rel=1e-5)
        assert row.loc[q, "fit_percent"] == pytest.approx(100.0, abs=1e-6)
    assert abs(row.loc["P12", "a"]) < 1e-8 and abs(row.loc["P21", "a"]) < 1e-8
    t, u, y = linearize.torque_record(arm, SHORT_MOTION)
    np.testing.assert_allclose(u, arm.m * SHORT_MOTION.qdd + arm.d * SHORT_MOTION.qd,
                               rtol=1e-12, atol=1e-12)
    _, u_all, _ = linearize.torque_record(arm, SHORT_MOTION, gravity="include")
    np.testing.assert_allclose(u_all - u, np.broadcast_to(arm.G, u.shape), atol=1e-12)
    model = models[SHORT_MOTION.name]
    big = idf.MimoIntegratorLag(a=1.1 * model.a, b=model.b)
    table = linearize.validation_table(arm, {"same": model, "big": big}, SHORT_MOTION).set_index("model")
    for i, col in enumerate(("fit_q1", "fit_q2")):
        dev = y[:, i] - y[0, i]
        expect = 100 * (1 - 0.1 * np.linalg.norm(dev) / np.linalg.norm(y[:, i] - y[:, i].mean()))
        assert table.loc["big", col] == pytest.approx(expect, abs=1e-3)
        assert table.loc["same", col] > 99.999
        assert table.loc["big", col] < 90.0
    # a fit percent belongs to its output: with a nonlinearity on joint 2 only, the P2j rows
    # carry the (worse) fit of q2 and the P1j rows the fit of q1
    rough = linearize.identify_trajectories(_LinearArm(cubic=20.0), [SHORT_MOTION])[0]
    fp = rough.set_index("element")["fit_percent"]
    assert fp["P11"] == fp["P12"] > 99.99 and fp["P21"] == fp["P22"] < 99.0
