"""Controllers of eq. 9–11 and the prefilter."""

import json
import math

import control
import numpy as np
import pytest

from qftlab import controllers, paper
from qftlab.controllers import PID, LagLead, Prefilter, Rational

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


# ---------------------------------------------------------------------- structures
def test_rational_matches_its_transfer_function_and_round_trips():
    """Rational's response, tf() and from_coefficients agree; a complex pair keeps (ω, ζ).

    Fails on a quadratic factor written as s² + ζωs + ω² (the 2 dropped) or on roots sorted
    into the wrong kind."""
    import control

    from qftlab.controllers import Rational, from_dict

    G = Rational(3.0, zeros=[2.0], poles=[10.0, 40.0], complex_zeros=[(5.0, 0.3)],
                 complex_poles=[(80.0, 0.6)], integrators=1)
    w = np.logspace(-1, 3, 50)
    np.testing.assert_allclose(G.response(w), np.ravel(G.tf()(1j * w)), rtol=1e-12)
    s = 1j * w
    want = 3.0 * (s + 2) * (s * s + 3.0 * s + 25) / (s * (s + 10) * (s + 40) * (s * s + 96 * s + 6400))
    np.testing.assert_allclose(G.response(w), want, rtol=1e-12)
    back = Rational.from_coefficients(G.num, G.den)
    np.testing.assert_allclose(back.response(w), G.response(w), rtol=1e-9)
    assert back.integrators == 1 and back.complex_poles[0] == pytest.approx((80.0, 0.6))
    assert from_dict(G.to_dict()) == G
    assert G.relative_degree == 2 and G.high_frequency_gain == 3.0
    assert Rational(16.0, complex_poles=[(4.0, 0.7)]).dc_gain == pytest.approx(1.0)
    num, den = control.tfdata(Rational(16.0, complex_poles=[(4.0, 0.7)]).tf())
    np.testing.assert_allclose(np.ravel(den[0][0]) / 16.0, [1 / 16, 0.35, 1.0])


def test_structures_give_the_controllers_they_describe():
    """FixedStructure.coefficients (monic, kc = 1) equal the Rational it builds divided by
    kc; a PIDStructure's shape gives kp, ki, kd with kd = kc (ideal) or the filtered PID's
    kp + kd/tau = kc; lead and lag keep the pole on their side of the zero.

    Fails on kp and ki swapped in the conversion, or on a lead with its pole below the
    zero."""
    from qftlab.controllers import FilteredPID
    from qftlab.structures import FixedStructure, PIDStructure

    w = np.logspace(-1, 3, 40)
    st = FixedStructure(zeros=1, poles=2, complex_poles=1)
    x = np.log10([2.0, 30.0, 300.0, 100.0, 0.5])
    num, den = st.coefficients(x[None])
    G = st.controller(x, 7.0)
    np.testing.assert_allclose(7.0 * np.polyval(num[0], 1j * w) / np.polyval(den[0], 1j * w),
                               G.response(w), rtol=1e-12)
    assert st.relative_degree == G.relative_degree == 3
    pid = PIDStructure(zeros="real").controller(np.log10([5.0, 0.5]), 2.0)
    assert (pid.kd, pid.kp, pid.ki) == pytest.approx((2.0, 2.0 * 5.5, 2.0 * 2.5))
    cpx = PIDStructure(zeros="complex").controller(np.log10([3.0, 0.4]), 2.0)
    assert (cpx.kd, cpx.kp, cpx.ki) == pytest.approx((2.0, 2.0 * 2.4, 2.0 * 9.0))
    filt = PIDStructure(derivative_filter="free", zeros="real").controller(
        np.log10([5.0, 0.5, 200.0]), 2.0)
    assert isinstance(filt, FilteredPID)
    assert filt.high_frequency_gain == pytest.approx(2.0)
    np.testing.assert_allclose(filt.response(w),
                               2.0 * (1j * w + 5) * (1j * w + 0.5) / (1j * w * (1j * w + 200)),
                               rtol=1e-12)
    lead = FixedStructure.lead().controller(np.log10([10.0, 8.0]), 1.0)
    lag = FixedStructure.lag().controller(np.log10([10.0, 8.0]), 1.0)
    assert lead.poles[0] == pytest.approx(80.0) and lag.poles[0] == pytest.approx(1.25)


def test_root_excess_flags_real_roots_outside_the_range():
    """A zero pair of large damping has one root far above and one far below ω: the
    optimiser must see that (else a 'PID' with a tiny kd and a huge kp wins)."""
    from qftlab.structures import PIDStructure

    st = PIDStructure(zeros="any")
    X = np.log10([[1.0, 0.5], [1.0, 100.0]])
    ex = st.root_excess(X, (0.01, 1000.0))
    assert ex[0] == 0.0
    # roots 100 ± sqrt(100² − 1): 199.995 (inside) and 0.005 (half the lower end)
    r_lo = 100.0 - np.sqrt(100.0**2 - 1.0)
    assert ex[1] == pytest.approx(np.log10(0.01 / r_lo), rel=1e-9)


def test_new_controllers_refuse_bad_input():
    from qftlab.controllers import FilteredPID, Rational
    from qftlab.structures import FixedStructure, PIDStructure

    with pytest.raises(ValueError, match="kc"):
        Rational(0.0)
    with pytest.raises(TypeError, match="complex_poles"):
        Rational(1.0, complex_poles=[3.0])
    with pytest.raises(ValueError, match="tau"):
        FilteredPID(1.0, 1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="no zero or pole"):
        FixedStructure(integrators=1)
    with pytest.raises(ValueError, match="lead_lag"):
        FixedStructure(zeros=2, poles=1, lead_lag="lead")
    with pytest.raises(ValueError, match="derivative filter|derivative_filter"):
        PIDStructure("pi", derivative_filter="free")
    with pytest.raises(ValueError, match="X"):
        FixedStructure(zeros=1, poles=2).coefficients([[1.0, 2.0]])


def test_text_prints_each_factor_with_its_sign_and_rounds_to_the_digits_asked():
    """The printed form notebooks check: a right-half-plane zero keeps its sign, a quadratic
    prints zeta before omega, integrators show as s^k and every number has ``digits``
    significant digits.

    Fails if a negative zero prints as ``(s + z)`` (the sign dropped), if a factor is
    dropped, if omega and zeta swap, or if the full float leaks into a checked output."""
    r = Rational(11.168162161447079, zeros=(486.13169886136393, -2.5),
                 complex_poles=((73.68308926748391, 0.9225286327672616),), integrators=1)
    assert r.text() == ("11.17 (s + 486.1) (s - 2.5) / (s (s^2 + 2·0.9225·73.68 s + 73.68^2))")
    assert Rational(2.0, poles=(1.0,), integrators=2).text(3) == "2 / (s^2 (s + 1))"
    assert Rational(5.0).text() == "5"
    assert Prefilter(45.123456, math.inf).text() == "1 / (s/45.12 + 1)"
    assert Prefilter(3.0, 70.123456).text(2) == "1 / ((s/3 + 1) (s/70 + 1))"
    with pytest.raises(ValueError, match="digits"):
        r.text(18)
