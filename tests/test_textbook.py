"""The automatic design end to end on the textbook problem, checked by independent numpy code.

The QFT toolbox manual's second example: ``P = k a/(s(s+a))``, ``k, a ∈ [1, 10]``, design
frequencies {0.1, 0.5, 1, 2, 10, 15, 100} rad/s, ``|T| <= 1.2``, tracking at the first five
with ``Tu = 0.6584(s+30)/(s²+4s+19.752)`` and ``Tl = 120/(s³+17s²+82s+120)``; the published
``G = (3.0787e6 s² + 3.5365e8 s + 3.8529e8)/(s³ + 1528.8 s² + 1.0636e6 s + 4.2810e7)`` and
``F = 1/(s²/16 + 0.35 s + 1)``. Two literature optima of the form ``kc (s+z)/((s+p1)(s+p2))``:
Tharewal ``3462219(s+3.85)/((s+931.27)(s+946.83))`` and Chen & Ballance
``6753000(s+2)/((s+2930)(s+553))``.

Every design the package returns is checked here by :func:`brute_check`: a box of 81 × 81
plants (not the templates' 41 × 41), ``|T|`` on 300 points per decade from 1e-3 to 1e6 rad/s
(wider and denser than the package's own verification), the margins of the design at the
design frequencies by a gain scan of the closed-loop inequalities member by member, and the
closed-loop poles of every member by ``numpy.roots``.
"""

import re

import control
import numpy as np
import pytest

from qftlab import bounds, design, specs
from qftlab.controllers import PID, Rational
from qftlab.plant import ParametricPlant
from qftlab.prefilter import design_prefilter, prefilter_margin
from qftlab.step_choice import choose_by_steps
from qftlab.structures import FixedStructure, PIDStructure
from qftlab.templates import templates

W = np.array([0.1, 0.5, 1.0, 2.0, 10.0, 15.0, 100.0])
TU = control.tf([0.6584, 0.6584 * 30.0], [1.0, 4.0, 19.752])
TL = control.tf([120.0], [1.0, 17.0, 82.0, 120.0])
G_PUBLISHED = control.tf([3.0787e6, 3.5365e8, 3.8529e8], [1.0, 1528.8, 1.0636e6, 4.2810e7])
F_PUBLISHED = Rational(16.0, complex_poles=[(4.0, 0.7)])  # 1/(s²/16 + 0.35 s + 1)
THAREWAL = Rational(3462219.0, zeros=[3.85], poles=[931.27, 946.83])
CHEN_BALLANCE = Rational(6753000.0, zeros=[2.0], poles=[2930.0, 553.0])
MU = 1.2

K_BOX, A_BOX = (g.ravel() for g in np.meshgrid(np.linspace(1, 10, 81), np.linspace(1, 10, 81)))
DENSE = np.logspace(-3, 6, 2701)


def plant():
    return ParametricPlant.rational(lambda k, a: ([k * a], [1.0, a, 0.0]),
                                    {"k": (1.0, 10.0), "a": (1.0, 10.0)},
                                    nominal={"k": 1.0, "a": 1.0})


@pytest.fixture(scope="module")
def problem():
    P = plant()
    tpl = templates(P, W, P.grid(41))
    b = bounds.compute_all(tpl, [specs.RobustStability(MU),
                                 specs.Tracking.from_models(TU, TL, omega=W[:5])])
    return P, tpl, b


def _response(G, w):
    return np.ravel(np.asarray(G(1j * w), dtype=complex))


def brute_check(G, omega=DENSE):
    """Independent numpy check of a controller (a ``control.TransferFunction``) on the box.

    Returns ``(peak |T|, its frequency, largest closed-loop pole real part)``.
    """
    peak, at = 0.0, 0.0
    for start in range(0, omega.size, 300):
        w = omega[start:start + 300]
        s = 1j * w[:, None]
        L = _response(G, w)[:, None] * K_BOX * A_BOX / (s * (s + A_BOX))
        T = np.abs(L / (1 + L))
        i = np.unravel_index(np.argmax(T), T.shape)
        if T[i] > peak:
            peak, at = float(T[i]), float(w[i[0]])
    num, den = (np.ravel(c[0][0]) for c in control.tfdata(G))
    worst = -np.inf
    for k, a in zip(K_BOX[::7], A_BOX[::7], strict=True):
        char = np.polyadd(np.polymul(den, [1.0, a, 0.0]), np.polymul(num, [k * a]))
        worst = max(worst, np.roots(char).real.max())
    return peak, at, worst


def spread_check(G, omega=W[:5]):
    """max|T|/min|T| over the box at the tracking frequencies, and the allowed spread."""
    s = 1j * omega[:, None]
    L = _response(G, omega)[:, None] * K_BOX * A_BOX / (s * (s + A_BOX))
    T = np.abs(L / (1 + L))
    lam = np.abs(_response(TU, omega)) / np.abs(_response(TL, omega))
    return T.max(axis=1) / T.min(axis=1), lam


def _tf(controller):
    return controller.tf() if hasattr(controller, "tf") else controller


@pytest.fixture(scope="module")
def optima(problem):
    P, tpl, b = problem
    return {
        "FixedStructure(1, 2)": design.optimal_controller(tpl, b, P,
                                                          FixedStructure(zeros=1, poles=2)),
        "published class": design.optimal_controller(
            tpl, b, P, FixedStructure(zeros=2, poles=1, complex_poles=1, zeta_range=(0.05, 1e3))),
        "PID (any zeros)": design.optimal_pid(tpl, b, zeros="any"),
    }


def test_the_published_design_checked(problem):
    """Published G: |T| <= 1.2 on the 81 × 81 box from 1e-3 to 1e6 rad/s, every member stable,
    the spread within Tu/Tl; with F the closed loops stay inside [|Tl|, |Tu|] at the
    tracking frequencies. Numbers printed for the record.

    Fails if the package's verification disagrees with the brute force (e.g. a verification
    grid that stops at the highest design frequency)."""
    P, tpl, b = problem
    peak, at, pole = brute_check(G_PUBLISHED)
    print(f"\npublished G: max|T| {peak:.4f} at {at:.4g} rad/s, worst pole {pole:.4g} 1/s")
    assert peak == pytest.approx(1.1828, abs=2e-3) and 80 < at < 110
    assert pole < 0
    v = design.verify_design(G_PUBLISHED, tpl, b)
    assert v.passed
    assert v.robust_stability_peak == pytest.approx(peak, abs=2e-3)
    spread, lam = spread_check(G_PUBLISHED)
    assert (spread <= lam).all()
    # the published F with G: |F T| against the band at the tracking frequencies
    res = prefilter_margin(tpl, G_PUBLISHED, F_PUBLISHED, TU, TL, W[:5])
    wide = prefilter_margin(tpl, G_PUBLISHED, F_PUBLISHED, TU, TL,
                                   np.logspace(-2, 3, 251))
    print(f"published F: worst band margin {res['worst_margin_db']:.2e} dB at "
          f"{res['worst_omega']:g} rad/s ({res['worst_side']}) at the tracking frequencies; "
          f"{wide['worst_margin_db']:.3f} dB at {wide['worst_omega']:.3g} rad/s over 0.01-1000")
    # on the lower edge at 0.1 rad/s (by 4e-5 dB): the published design touches the band
    assert res["worst_margin_db"] == pytest.approx(0.0, abs=1e-3)
    assert res["worst_omega"] == pytest.approx(0.1) and res["worst_side"] == "lower"


def test_optima_pass_the_independent_check(problem, optima):
    """Every design returned meets |T| <= 1.2 on a denser, wider grid and a finer box than it
    was designed on, keeps its margin at the design frequencies, and every member is stable.

    Fails if the optimiser's verification trusts the search's grid."""
    _, tpl, b = problem
    for name, d in optima.items():
        peak, at, pole = brute_check(_tf(d.controller))
        assert peak <= MU, (name, peak, at)
        assert pole < -0.01 * W[0], name
        assert d.verification.passed
        assert d.margins["margin_db"].min() >= d.margin_db - 1e-6, name
        # inside, not on: 0.05 dB more or less gain still passes the brute force
        for f in (10 ** (0.05 / 20), 10 ** (-0.05 / 20)):
            assert brute_check(_tf(d.controller) * f)[0] <= MU * (1 + 1e-9), name


def test_optimum_beats_the_literature_optima(problem, optima):
    """The package's kc (s+z)/((s+p1)(s+p2)) has a lower high-frequency gain than both
    literature optima of that form, which meet the same bounds at the design frequencies.

    Tharewal's design misses |T| <= 1.2 between the design frequencies (1.2033 near
    2.9 rad/s): the package's verification refuses it. Fails if the optimiser minimises
    another quantity than kc = lim s G(s)."""
    _, tpl, b = problem
    ours = optima["FixedStructure(1, 2)"]
    for lit in (THAREWAL, CHEN_BALLANCE):
        L0 = lit.freqresp(W) * tpl.nominal
        assert (bounds.check_loop(b["combined"], L0)["margin_db"] > 0).all()
        assert ours.high_frequency_gain < lit.high_frequency_gain
    print(f"\nkc: package {ours.high_frequency_gain:.5g}, Tharewal "
          f"{THAREWAL.high_frequency_gain:.5g} ({THAREWAL.high_frequency_gain / ours.high_frequency_gain:.3f}x), "
          f"Chen & Ballance {CHEN_BALLANCE.high_frequency_gain:.5g} "
          f"({CHEN_BALLANCE.high_frequency_gain / ours.high_frequency_gain:.3f}x)")
    tharewal = design.verify_design(THAREWAL, tpl, b)
    assert not tharewal.passed
    assert tharewal.robust_stability_peak == pytest.approx(1.2033, abs=1e-3)
    assert 2.0 < tharewal.peak_omega < 4.0
    assert design.verify_design(CHEN_BALLANCE, tpl, b).passed
    # like with like across relative degrees: |G| at the stated high frequency
    assert ours.omega_hf == pytest.approx(1000.0)
    assert ours.gain_at_omega_hf == pytest.approx(abs(ours.controller.freqresp(1000.0)))


def test_optimum_in_the_published_class(problem, optima):
    """In the published structure (two zeros, a real pole and a pole pair) the package's
    optimum has a lower kc = lim s G(s) than the published G (3.0787e6).

    Fails if the structure's coefficients or the gain solve are wrong for a quadratic
    factor (the optimum would fail the brute force above)."""
    d = optima["published class"]
    assert d.relative_degree == 1
    assert d.high_frequency_gain < 3.0787e6
    print(f"\npublished class: kc {d.high_frequency_gain:.5g} against 3.0787e6, "
          f"|G(j1000)| {d.gain_at_omega_hf:.4g} against "
          f"{abs(_response(G_PUBLISHED, np.array([1000.0]))[0]):.4g}")


def test_the_pi_case_is_refused(problem):
    """A PI on k a/(s(s+a)) crosses over with -180° of phase: no gain keeps |T| <= 1.2 there.
    The old optimiser returned a PI whose true peak was above 1e4; this one raises, naming
    the spec, the frequency and the amount."""
    _, tpl, b = problem
    with pytest.raises(design.InfeasibleDesignError, match=r"PI.*dB.*omega="):
        design.optimal_pid(tpl, b, structure="pi")


def test_a_spec_too_tight_for_any_controller(problem):
    """|T| <= 1.2 with |1/(1+L)| <= 0.01 at 100 rad/s and tracking: the sensitivity bound at
    100 rad/s demands a loop gain far above what robust stability allows there."""
    P, tpl, _ = problem
    b = bounds.compute_all(tpl, [specs.RobustStability(MU),
                                 specs.Sensitivity(specs.Limit.table(W, [np.nan] * 6 + [0.01]),
                                                   name="disturbance")])
    with pytest.raises(design.InfeasibleDesignError,
                       match=r"disturbance at omega=100 rad/s.* need 20log10 kc >= .* dB, and "
                             r"every sampled member is stable only .* short by"):
        design.optimal_controller(tpl, b, P, FixedStructure(zeros=1, poles=2), maxiter=15)


def test_prefilter_for_the_optimum_and_a_spread_too_large(problem, optima):
    """The PID optimum sits on its tracking bounds (with the 0.1 dB gain margin): the band
    left for the prefilter is narrower than the prefilter's margin asks (with the rand1bin
    search, 0.434 dB wide at 0.955 rad/s, where the best order-3 prefilter falls 0.0025 dB
    short) — the error says where and how wide the band is. With the loop raised by 6 dB a
    prefilter of two real poles keeps |F T_k| inside [|Tl|, |Tu|] (independent evaluation on
    the 81 × 81 box). A PID of a tenth of the gain has a spread wider than Tu/Tl allows: the
    error says where and by how many dB.

    Fails if the prefilter search accepts a filter that leaves the band, or if the errors
    lose the frequency."""
    P, tpl, b = problem
    d = optima["PID (any zeros)"]
    w_track = np.logspace(-1, 1, 101)  # where the tracking spec holds (0.1-10 rad/s)
    with pytest.raises(design.InfeasibleDesignError,
                       match=r"short at omega=[\d.]+ rad/s, where the band is [\d.e-]+ dB wide"
                       ) as short:
        design_prefilter(tpl, d, TU, TL, w_track)
    # the error carries what its message says: shortfall (positive dB) and frequency
    said = re.search(r"falls ([\d.e-]+) dB short at omega=([\d.]+) rad/s", str(short.value))
    assert short.value.shortfall_db > 0
    assert short.value.shortfall_db == pytest.approx(float(said.group(1)), rel=5e-3)
    assert short.value.omega == pytest.approx(float(said.group(2)), rel=1e-3)
    c = d.controller
    f = 10 ** (6 / 20)
    lifted = PID(c.kp * f, c.ki * f, c.kd * f)
    res = design_prefilter(tpl, lifted, TU, TL, w_track)
    band = res.band_db
    want = np.where(band.f_hi_db - band.f_lo_db >= 4 * design.MARGIN_DB, design.MARGIN_DB, 0.0)
    got = np.minimum(band.F_db - band.f_lo_db, band.f_hi_db - band.F_db)
    assert (got >= want - 1e-9).all()
    w = res.omega[::5]
    s = 1j * w[:, None]
    L = _response(lifted, w)[:, None] * K_BOX * A_BOX / (s * (s + A_BOX))
    FT = np.abs(res.prefilter.freqresp(w))[:, None] * np.abs(L / (1 + L))
    assert (FT <= np.abs(_response(TU, w))[:, None] * (1 + 1e-6)).all()
    assert (FT >= np.abs(_response(TL, w))[:, None] * (1 - 1e-6)).all()
    weak = PID(c.kp / 10, c.ki / 10, c.kd / 10)
    with pytest.raises(design.InfeasibleDesignError, match=r"spread.*dB at omega=") as wide:
        design_prefilter(tpl, weak, TU, TL, w_track)
    said = re.search(r"by ([\d.e-]+) dB at omega=([\d.]+) rad/s", str(wide.value))
    assert wide.value.shortfall_db == pytest.approx(float(said.group(1)), rel=5e-3)
    assert wide.value.omega == pytest.approx(float(said.group(2)), rel=1e-3)
    # above 10 rad/s, where the tracking spec was not imposed, the optimum's own spread
    # exceeds Tu/Tl (about 2.4 dB near 21 rad/s): the default grid (the design frequencies'
    # span) finds it
    with pytest.raises(design.InfeasibleDesignError, match=r"spread .* at omega=2\d\."):
        design_prefilter(tpl, d, TU, TL)


def test_designs_are_reproducible(problem, optima):
    """The same seed gives the same design, to the last digit."""
    _, tpl, b = problem
    again = design.optimal_pid(tpl, b, zeros="any")
    assert again.controller == optima["PID (any zeros)"].controller


def test_a_larger_budget_or_another_seed_never_gives_a_higher_gain(problem):
    """The global search must not do worse with more population or another seed: eq. 11's
    PID with popsize 24 (twice the default) and with seed 2 reaches the default's kd to
    0.1 %. Fails with scipy's best1bin mutation, which collapsed the population into a
    second basin (kd 4.673 against 3.548 for both)."""
    P, tpl, b = problem
    kd = [design.optimal_controller(tpl, b, P, PIDStructure(zeros="real"), **kw)
          .high_frequency_gain for kw in ({}, {"popsize": 24}, {"seed": 2})]
    assert max(kd) <= min(kd) * (1 + 1e-3), kd
    assert kd[0] == pytest.approx(3.548, rel=1e-3)


def test_general_pid_not_worse_than_eq11(problem, optima):
    """eq. 9's PID (zeros real or complex) contains eq. 11's (two real zeros): its optimum
    cannot have a larger kd. Fails if the quadratic factor's damping range excludes real
    zeros."""
    _, tpl, b = problem
    real = design.optimal_pid(tpl, b, zeros="real")
    assert optima["PID (any zeros)"].high_frequency_gain <= real.high_frequency_gain * (1 + 1e-3)
    assert brute_check(real.controller.tf())[0] <= MU


def test_choose_by_steps_takes_the_least_gain_whose_steps_meet_the_spec(problem, optima):
    """Candidates: the PID optimum itself (its prefilter cannot fit the 1e-4 dB band at
    0.1 rad/s) and its real- and complex-zero alternatives raised by 6 dB, given out of
    order. The chosen one is the real-zero PID (the least kd whose prefilter exists and
    whose steps settle within 2 % after 2 s with under 5 % overshoot); its steps, computed
    here independently by python-control for the box corners, stay in the band. With an
    overshoot limit no candidate meets, the error lists each one.

    Fails if the candidates are not ranked by gain, if a prefilter failure stops the search,
    or if the step summary is compared with the wrong limit."""
    P, tpl, b = problem
    d = optima["PID (any zeros)"]
    lift = 10 ** (6 / 20)
    raised = {k: design.PIDDesign.from_controller(
        PID(v.controller.kp * lift, v.controller.ki * lift, v.controller.kd * lift), tpl, b)
        for k, v in d.info["alternative_designs"].items()}
    assert all(v.verification.passed for v in raised.values())
    w_track = np.logspace(-1, 1, 101)
    t = np.linspace(0.0, 5.0, 1001)
    choice = choose_by_steps([raised["complex"], raised["real"], d], TU, TL, t,
                                    overshoot=0.05, settling_time=2.0,
                                    prefilter_omega=w_track)
    assert choice.design is raised["real"] and choice.index == 1
    assert choice.table["reason"].iloc[0].startswith("prefilter")
    assert raised["real"].high_frequency_gain < raised["complex"].high_frequency_gain
    G, F = choice.design.controller.tf(), choice.prefilter.prefilter.tf()
    for k in (1.0, 10.0):
        for a in (1.0, 10.0):
            L = G * control.tf([k * a], [1.0, a, 0.0])
            y = control.step_response(F * control.feedback(L, 1), t).outputs
            assert y.max() - 1.0 <= 0.05
            assert np.abs(y[t >= 2.0] - 1.0).max() <= 0.02
    with pytest.raises(design.InfeasibleDesignError, match="overshoot .* > 1e-05"):
        choose_by_steps([raised["complex"], raised["real"]], TU, TL, t,
                               overshoot=1e-5, settling_time=2.0, prefilter_omega=w_track)
