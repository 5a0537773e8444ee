"""Controllers of eq. 9–11 and the prefilter."""

import json
import math

import control
import numpy as np
import pytest

from qftlab import controllers, paper
from qftlab.controllers import PID, LagLead, Prefilter

W = np.logspace(-2, 4, 61)


def test_laglead_tends_to_its_pid_limit():
    """Eq. 10 with a large ``a`` matches eq. 11's PID to ~(ωT1 + 1/(ωT2))/a.

    Fails on a lead pole written ``1/(a T1)`` or a missing factor ``a`` in the gain (the
    responses then differ by orders of magnitude), or on swapped kp/ki formulas."""
    ll = LagLead(K=100.0, T1=0.01, T2=0.5)
    pid = ll.pid_limit()
    for a in (1e6, 1e8):
        ratio = LagLead(ll.K, ll.T1, ll.T2, a).freqresp(W) / pid.freqresp(W)
        bound = 3.0 * (W * ll.T1 + 1.0 / (W * ll.T2)) / a
        assert np.all(np.abs(ratio - 1.0) <= bound + 1e-12)
    # and it is really a lag-lead at moderate a (not the PID itself)
    assert np.max(np.abs(LagLead(ll.K, ll.T1, ll.T2, 10.0).freqresp(W) / pid.freqresp(W) - 1)) > 0.1


def test_eq11_numbers_and_round_trip_on_the_published_g1():
    """kp = K(T1+T2)/T2, ki = K/T2, kd = K T1, inverted exactly for the paper's G1 and G2.

    Fails on a dropped T1 in kp or on taking the slow zero as the lead zero (T1 > T2)."""
    for pid in paper.load().controllers.values():
        ll = pid.as_lag_lead()
        assert ll.T1 < ll.T2
        back = ll.pid_limit()
        assert back.kp == pytest.approx(pid.kp, rel=1e-12)
        assert back.ki == pytest.approx(pid.ki, rel=1e-12)
        assert back.kd == pytest.approx(pid.kd, rel=1e-12)
        assert ll.K * (ll.T1 + ll.T2) / ll.T2 == pytest.approx(pid.kp, rel=1e-12)
    g1 = paper.load().controllers[1].as_lag_lead()
    # zeros of 291.468 s² + 18470 s + 137700 (independent: numpy roots)
    z = np.sort(-np.roots([291.468, 18470.0, 137700.0]).real)
    assert 1 / g1.T2 == pytest.approx(z[0], rel=1e-10)
    assert 1 / g1.T1 == pytest.approx(z[1], rel=1e-10)
    assert g1.K == pytest.approx(291.468 * z[1], rel=1e-10)


def test_pi_and_pd_cases():
    """One zero: PI is T1 = 0 (lag only), PD is T2 = inf (lead only); both directions.

    Fails if the PI limit keeps a derivative term or the PD keeps an integrator."""
    pi = PID.pi(20.0, 50.0)
    ll = pi.as_lag_lead()
    assert ll.T1 == 0 and ll.T2 == pytest.approx(0.4)
    np.testing.assert_allclose(ll.freqresp(W), 20 + 50 / (1j * W), rtol=1e-12)
    np.testing.assert_allclose(LagLead(ll.K, 0.0, ll.T2, 1e9).freqresp(W), pi.freqresp(W),
                               rtol=1e-6)
    pd = PID.pd(20.0, 0.5)
    ll = pd.as_lag_lead()
    assert math.isinf(ll.T2) and ll.T1 == pytest.approx(0.025)
    np.testing.assert_allclose(ll.freqresp(W), 20 + 0.5j * W, rtol=1e-12)
    np.testing.assert_allclose(LagLead(ll.K, ll.T1, math.inf, 1e9).freqresp(W), pd.freqresp(W),
                               rtol=1e-4)


def test_tf_matches_freqresp():
    """The control.TransferFunction and the vectorised response are the same function.

    Fails on a polynomial built in the wrong order (ascending powers)."""
    objs = [PID(10.0, 3.0, 0.2), PID.pd(4.0, 0.1), LagLead(5.0, 0.02, 1.0, 20.0),
            LagLead(5.0, 0.0, 1.0, 20.0), LagLead(5.0, 0.02, math.inf, 20.0),
            Prefilter(50.0, 120.0), Prefilter(30.0)]
    for obj in objs:
        np.testing.assert_allclose(np.ravel(obj.tf()(1j * W)), obj.freqresp(W), rtol=1e-10)
    assert Prefilter(58.86, 241.9).freqresp(np.array([0.0]))[0] == 1.0
    # the published prefilter matches paper.prefilter_tf
    pub = paper.load()
    f = Prefilter(*pub.prefilters[1])
    np.testing.assert_allclose(np.ravel(pub.prefilter_tf(1)(1j * W)), f.freqresp(W), rtol=1e-12)


def test_json_round_trip():
    """to_dict → JSON → from_dict gives back an equal object (inf travels as null)."""
    for obj in (PID(1.0, 2.0, 3.0), LagLead(2.0, 0.1, math.inf), LagLead(2.0, 0.0, 3.0, 50.0),
                Prefilter(10.0, 20.0), Prefilter(10.0)):
        text = json.dumps(obj.to_dict())
        assert controllers.from_dict(json.loads(text)) == obj
    with pytest.raises(ValueError, match="type"):
        controllers.from_dict({"type": "Lead"})


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="kp"):
        PID(-1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="a must be > 1"):
        LagLead(1.0, 0.1, 1.0, 0.5)
    with pytest.raises(TypeError, match="K"):
        LagLead("1", 0.1, 1.0)
    with pytest.raises(ValueError, match="complex"):
        PID(1.0, 10.0, 10.0).as_lag_lead()
    with pytest.raises(ValueError, match="p1"):
        Prefilter(0.0, 1.0)


def test_paper_pid_is_the_controllers_pid():
    assert paper.PID is PID
    g1 = paper.load().controllers[1]
    assert isinstance(g1.tf(), control.TransferFunction)
