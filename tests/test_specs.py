"""Specifications, limits and tracking models."""

import control
import numpy as np
import pytest
import scipy.signal

from qftlab import specs


def test_limits_constant_table_tf_function():
    w = np.array([0.01, 0.7, 2.0])
    np.testing.assert_allclose(specs.Limit.constant(1.2)(w), 1.2)
    tab = specs.Limit.table(w, [np.nan, 0.0005, 0.0016])
    out = tab([0.01, 0.7, 2.0, np.sqrt(0.7 * 2.0)])
    assert np.isnan(out[0])
    np.testing.assert_allclose(out[1:], [0.0005, 0.0016, np.sqrt(0.0005 * 0.0016)])
    with pytest.raises(ValueError, match="outside that range|cannot be evaluated"):
        tab([5.0])
    wtf = specs.Limit.transfer_function(control.tf([1.0, 0.0], [1.0, 1.0]))
    np.testing.assert_allclose(wtf(w), w / np.sqrt(1 + w**2))
    fn = specs.Limit.function(lambda om: 2.0 + om)
    np.testing.assert_allclose(fn(w), 2.0 + w)
    assert specs.Limit.coerce(3).kind == "constant"


@pytest.mark.parametrize("bad", [0.0, -1.0, np.inf, np.nan])
def test_non_positive_limits_are_rejected(bad):
    with pytest.raises(ValueError, match="positive"):
        specs.RobustStability(bad)


def test_limit_zero_in_table_or_tf_is_rejected():
    with pytest.raises(ValueError, match="> 0"):
        specs.Limit.table([1.0, 2.0], [0.1, 0.0])
    zero_at_1 = specs.Sensitivity(control.tf([1.0, 0.0, 1.0], [1.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match="> 0.*1 rad/s"):
        zero_at_1.limit([1.0])
    with pytest.raises(ValueError, match="blank"):
        specs.Limit.table([1.0, 2.0], [np.nan, np.nan])


def test_closed_loop_functions_and_holds():
    L = np.array([[1.0 + 1.0j, 2.0]])
    P = np.array([[0.5, 0.25]])
    G = np.array([4.0])
    np.testing.assert_allclose(specs.RobustStability(1.2).closed_loop(L), L / (1 + L))
    np.testing.assert_allclose(specs.Sensitivity(1.0).closed_loop(L), 1 / (1 + L))
    np.testing.assert_allclose(specs.InputDisturbance(1.0).closed_loop(L, P), P / (1 + L))
    np.testing.assert_allclose(specs.ControlEffort(1.0).closed_loop(L, G=G), G[:, None] / (1 + L))
    assert specs.OutputDisturbance is specs.Sensitivity
    t = specs.Tracking(2.0)
    spread = np.abs(L / (1 + L)).max() / np.abs(L / (1 + L)).min()
    assert t.evaluate(L)[0] == pytest.approx(spread)
    assert t.holds([1.0], L)[0] == (spread <= 2.0)
    stab = specs.RobustStability(0.65)  # |T| = 0.632, 0.667
    assert not stab.holds([1.0], L)[0]
    with pytest.raises(ValueError, match="needs the plant"):
        specs.InputDisturbance(1.0).closed_loop(L)


def test_critical_point_is_rejected():
    with pytest.raises(ValueError, match="critical point"):
        specs.RobustStability(1.2).evaluate(np.array([[-1.0 + 0j, 2.0]]))


def test_active_mask_from_table_blanks_and_spec_frequencies():
    w = [0.01, 0.7, 2.0, 10.0]
    s = specs.Sensitivity(specs.Limit.table(w, [np.nan, 0.1, 0.2, 0.3]), name="disturbance")
    np.testing.assert_array_equal(s.active(w), [False, True, True, True])
    t = specs.Tracking(2.0, omega=[0.7, 2.0])
    np.testing.assert_array_equal(t.active(w), [False, True, True, False])
    assert s.name == "disturbance" and specs.RobustStability(1.2).name == "stability"
    assert s.describe()["limit"]["values"][0] is None


def _step_metrics(tf, t_end=0.4):
    num, den = control.tfdata(tf)
    t = np.linspace(0, t_end, 200001)
    _, y = scipy.signal.step((np.ravel(num[0][0]), np.ravel(den[0][0])), T=t)
    over = y.max() - 1.0
    outside = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
    return over, t[outside[-1] + 1]


def test_tracking_models_meet_the_time_domain_spec():
    tu, tl = specs.tracking_models(overshoot=0.05, settling_time=0.08)
    par = specs.tracking_model_parameters()
    assert par["zeta_2nd"] == pytest.approx(0.690, abs=1e-3)
    assert par["omega_n_2nd"] == pytest.approx(72.45, abs=0.05)
    for tf in (tu, tl):
        assert abs(complex(tf(0)) - 1.0) < 1e-12
    over_u, ts_u = _step_metrics(tu)
    over_l, ts_l = _step_metrics(tl)
    assert over_u == pytest.approx(0.05, abs=2e-4)
    assert ts_u == pytest.approx(0.08, rel=5e-3)
    assert over_l <= 0 and ts_l == pytest.approx(0.08, rel=5e-3)
    # during the rise Tl's step stays below Tu's; after ts both are inside the 2 % band
    t = np.linspace(0, 0.3, 3001)
    _, yu = control.step_response(tu, t)
    _, yl = control.step_response(tl, t)
    yu, yl = np.asarray(yu).ravel(), np.asarray(yl).ravel()
    rise = t <= t[np.argmax(yu)]
    assert np.all(yl[rise] <= yu[rise])
    late = t >= 0.081
    assert np.all(np.abs(yu[late] - 1) <= 0.02) and np.all(np.abs(yl[late] - 1) <= 0.02)
    # allowed spread >= 1 and growing at high frequency
    w = np.logspace(-2, 4, 200)
    lam = specs.Tracking.from_models(tu, tl).limit(w)
    assert np.all(lam >= 1.0)
    assert np.all(np.diff(lam[w > 300]) > 0) and lam[-1] > 100 * lam[w <= 100][-1]


def test_tracking_model_inputs_checked():
    for kw in ({"overshoot": 0.0}, {"overshoot": 1.5}, {"settling_time": -1.0}):
        with pytest.raises(ValueError):
            specs.tracking_models(**kw)
