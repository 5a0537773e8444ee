"""Tests of qftlab.identify: integrator-lag fits from input/output records."""

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp

from qftlab import identify as idf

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
    X = idf.finite_fourier(t, t, w)
    exact = (1.0 - np.exp(-s * 3.0) * (1.0 + 3.0 * s)) / s**2
    np.testing.assert_allclose(X, exact, rtol=1e-10)


def test_interval_hull():
    fits = pd.DataFrame(
        {"trajectory": ["x", "y", "x", "y"], "element": ["P11", "P11", "P12", "P12"],
         "a": [1.0, 2.0, -1.0, 0.5], "b": [0.1, 0.05, 3.0, 4.0]}
    )
    hull = idf.interval_hull(fits)
    assert list(hull.columns) == ["element", "a_min", "a_max", "b_min", "b_max", "n_fits"]
    assert hull.iloc[0].tolist() == ["P11", 1.0, 2.0, 0.05, 0.1, 2]
    assert hull.iloc[1].tolist() == ["P12", -1.0, 0.5, 3.0, 4.0, 2]
    with pytest.raises(ValueError, match="column"):
        idf.interval_hull(fits.drop(columns="b"))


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
