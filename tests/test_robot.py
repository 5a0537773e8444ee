"""Physics and kinematics checks of qftlab.robot (paper eq. 4-8)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from qftlab import paper
from qftlab.robot import TwoLinkArm

ARM = TwoLinkArm()
RNG = np.random.default_rng(20261213)


def random_states(n=200):
    q = RNG.uniform(-np.pi, np.pi, size=(n, 2))
    qd = RNG.normal(scale=3.0, size=(n, 2))
    qdd = RNG.normal(scale=10.0, size=(n, 2))
    return q, qd, qdd


def test_eq8_coefficients_match_paper():
    published = paper.load().eq8_coefficients
    derived = ARM.coefficients()
    assert set(published) == set(derived)
    for key, value in published.items():
        # the paper prints four significant digits
        assert derived[key] == pytest.approx(value, abs=5e-5), key


def test_eq8_torques_match_paper_formula():
    q, qd, qdd = random_states()
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    tau1 = ((0.94667 + 0.72 * c2) * qdd[:, 0] + (0.36 + 0.36 * c2) * qdd[:, 1]
            - 0.72 * qd[:, 0] * qd[:, 1] * s2 - 0.36 * qd[:, 1] ** 2 * s2
            + 15.68 * np.cos(q[:, 0]) + 8.82 * np.cos(q[:, 0] + q[:, 1]))
    tau2 = ((0.36 + 0.36 * c2) * qdd[:, 0] + 0.36 * qdd[:, 1] + 0.36 * qd[:, 0] ** 2 * s2
            + 8.82 * np.cos(q[:, 0] + q[:, 1]))
    tau = ARM.inverse_dynamics(q, qd, qdd)
    # 0.94667 is the printed 0.9467 to five digits; the residual is 3.3e-6 * qdd1
    np.testing.assert_allclose(tau[:, 0], tau1, rtol=0, atol=1e-3)
    np.testing.assert_allclose(tau[:, 1], tau2, atol=1e-10)


def test_inverse_forward_round_trip():
    q, qd, qdd = random_states()
    tau = ARM.inverse_dynamics(q, qd, qdd)
    np.testing.assert_allclose(ARM.forward_dynamics(q, qd, tau), qdd, rtol=1e-10, atol=1e-9)


def test_mass_matrix_symmetric_positive_definite():
    q2 = np.linspace(-np.pi, np.pi, 721)
    q = np.stack([np.zeros_like(q2), q2], -1)
    m = ARM.mass_matrix(q)
    np.testing.assert_array_equal(m, np.swapaxes(m, -1, -2))
    assert np.linalg.eigvalsh(m).min() > 0


def test_mass_matrix_rate_is_time_derivative():
    q, qd, _ = random_states(50)
    h = 1e-6
    numeric = (ARM.mass_matrix(q + h * qd) - ARM.mass_matrix(q - h * qd)) / (2 * h)
    np.testing.assert_allclose(ARM.mass_matrix_rate(q, qd), numeric, atol=1e-7)


def test_mdot_minus_2c_skew_symmetric():
    q, qd, _ = random_states()
    n = ARM.mass_matrix_rate(q, qd) - 2 * ARM.coriolis(q, qd)
    np.testing.assert_allclose(n + np.swapaxes(n, -1, -2), 0.0, atol=1e-12)
    # and it is not trivially zero
    assert np.abs(n).max() > 0.1


def test_gravity_is_gradient_of_potential():
    q, _, _ = random_states(50)
    h = 1e-6
    grad = np.stack(
        [(ARM.potential_energy(q + h * e) - ARM.potential_energy(q - h * e)) / (2 * h)
         for e in np.eye(2)], -1)
    np.testing.assert_allclose(ARM.gravity(q), grad, atol=1e-7)


def test_power_balance():
    # d/dt (T + V) = qd . tau for any motion: checks M, C, G together.
    q, qd, qdd = random_states(50)
    tau = ARM.inverse_dynamics(q, qd, qdd)
    h = 1e-6
    def energy(s):
        return ARM.kinetic_energy(q + s * qd, qd + s * qdd) + ARM.potential_energy(q + s * qd)
    de = (energy(h) - energy(-h)) / (2 * h)
    np.testing.assert_allclose(de, np.sum(qd * tau, -1), rtol=1e-6, atol=1e-6)


def test_vectorised_over_leading_dimensions():
    q = RNG.normal(size=(3, 4, 2))
    qd = RNG.normal(size=(3, 4, 2))
    qdd = RNG.normal(size=(3, 4, 2))
    tau = ARM.inverse_dynamics(q, qd, qdd)
    assert tau.shape == (3, 4, 2)
    assert ARM.mass_matrix(q).shape == (3, 4, 2, 2)
    np.testing.assert_allclose(tau[1, 2], ARM.inverse_dynamics(q[1, 2], qd[1, 2], qdd[1, 2]))


@settings(max_examples=200, deadline=None)
@given(r=st.floats(0.2001, 0.9999), phi=st.floats(-np.pi, np.pi), elbow=st.sampled_from(["up", "down"]))
def test_ik_fk_round_trip(r, phi, elbow):
    x, y = r * np.cos(phi), r * np.sin(phi)
    q = ARM.inverse_kinematics(x, y, elbow=elbow)
    xf, yf = ARM.forward_kinematics(q)
    assert abs(xf - x) < 1e-9 and abs(yf - y) < 1e-9
    assert (q[1] >= 0) if elbow == "down" else (q[1] <= 0)


def test_fk_ik_round_trip_in_joint_space():
    for elbow, sign in (("down", 1), ("up", -1)):
        q = np.stack([RNG.uniform(-np.pi / 2, np.pi / 2, 100), sign * RNG.uniform(0.05, 3.0, 100)], -1)
        x, y = ARM.forward_kinematics(q)
        np.testing.assert_allclose(ARM.inverse_kinematics(x, y, elbow=elbow), q, atol=1e-9)


def test_scaled_model():
    big = ARM.scaled(1.2)
    assert big.m1 == pytest.approx(2.4) and big.l2 == pytest.approx(0.72) and big.g == ARM.g
    only_mass = ARM.scaled(1.5, params=("m1", "m2"))
    assert only_mass.l1 == ARM.l1 and only_mass.m2 == pytest.approx(4.5)
    with pytest.raises(ValueError, match="factor"):
        ARM.scaled(0.0)
    with pytest.raises(ValueError, match="unknown"):
        ARM.scaled(1.1, params=("mass",))


@pytest.mark.parametrize("kw", [{"m1": 0.0}, {"m2": -1.0}, {"l1": 0.0}, {"l2": float("nan")}, {"g": -9.8}])
def test_invalid_parameters(kw):
    name = next(iter(kw))
    with pytest.raises(ValueError, match=name):
        TwoLinkArm(**kw)


def test_unreachable_point_and_bad_shapes():
    with pytest.raises(ValueError, match="unreachable"):
        ARM.inverse_kinematics(1.5, 0.0)
    with pytest.raises(ValueError, match="unreachable"):
        ARM.inverse_kinematics(0.1, 0.0)
    with pytest.raises(ValueError, match="elbow"):
        ARM.inverse_kinematics(0.5, 0.1, elbow="left")
    with pytest.raises(ValueError, match="q must"):
        ARM.mass_matrix([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="non-finite"):
        ARM.gravity([np.nan, 0.0])
