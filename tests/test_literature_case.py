"""Literature case: the main tracking example of the QFT toolbox manual.

P = k·a/(s(s+a)), k, a in [1, 10]; design frequencies {0.1, 0.5, 1, 2, 10, 15, 100} rad/s;
robust stability |T| <= 1.2 at all of them; tracking at the first five with
Tu = 0.6584(s+30)/(s²+4s+19.752) and Tl = 120/(s³+17s²+82s+120). The published controller
must meet (or touch) every bound. The template is the manual's: 14 plants on the edges of
the parameter box, nominal k = a = 1; a dense 41-per-edge boundary is checked as well.
"""

import control
import numpy as np
import pytest
from bound_oracle import disagreement_db, oracle_forbidden

from qftlab import bounds as bd
from qftlab import specs
from qftlab.plant import ParametricPlant
from qftlab.templates import templates

W = [0.1, 0.5, 1.0, 2.0, 10.0, 15.0, 100.0]
G = control.tf([3.0787e6, 3.5365e8, 3.8529e8], [1.0, 1.5288e3, 1.0636e6, 4.2810e7])
TU = control.tf([0.6584, 0.6584 * 30.0], [1.0, 4.0, 19.752])
TL = control.tf([120.0], [1.0, 17.0, 82.0, 120.0])
# the manual's 14 plants, in order around the box boundary (k, a)
MANUAL = [(1, 1), (2.5, 1), (6, 1), (10, 1), (10, 1.5), (10, 3), (10, 6), (10, 10),
          (6, 10), (2.5, 10), (1, 10), (1, 6), (1, 3), (1, 1.5)]


def plant():
    return ParametricPlant(lambda s, k, a: k * a / (s * (s + a)),
                           {"k": (1.0, 10.0), "a": (1.0, 10.0)}, nominal={"k": 1.0, "a": 1.0})


def case(samples):
    tpl = templates(plant(), W, samples)
    stab = bd.compute_bounds(tpl, specs.RobustStability(1.2))
    trk = bd.compute_bounds(tpl, specs.Tracking.from_models(TU, TL, omega=W[:5]))
    return tpl, stab, trk, bd.combine(stab, trk)


def manual_samples():
    k, a = zip(*MANUAL, strict=True)
    return plant().points({"k": k, "a": a}, boundary=range(len(MANUAL)))


def nominal_loop():
    return G * control.tf([1.0], [1.0, 1.0, 0.0])


@pytest.mark.parametrize("sampling", ["manual", "dense_edges"])
def test_published_controller_meets_every_bound(sampling):
    samples = manual_samples() if sampling == "manual" else plant().edges(41)
    tpl, stab, trk, both = case(samples)
    margins = bd.check_loop(both, nominal_loop(), templates=tpl)
    print(f"\n{sampling} margins (dB):", margins[["omega", "margin_db"]].round(3).to_dict("list"))
    assert np.all(margins["margin_db"] > -0.05), margins  # met or touching
    # the tracking bound is active at low frequency: the design is close to it there
    assert margins["margin_db"].iloc[0] < 3.0
    # cross-check against the definitions, evaluated on the family directly
    Gw = np.asarray(G(1j * np.array(W))).ravel()
    L = Gw[:, None] * tpl.response
    T = np.abs(L / (1 + L))
    assert np.all(T.max(axis=1) <= 1.2)
    lam = np.abs(np.asarray(TU(1j * np.array(W))).ravel() / np.asarray(TL(1j * np.array(W))).ravel())
    assert np.all((T.max(1) / T.min(1))[:5] <= lam[:5])


def test_family_closed_loops_are_stable():
    nG, dG = (np.ravel(x[0][0]) for x in control.tfdata(G))
    for k, a in MANUAL + [(10, 10), (1, 1), (5.5, 5.5)]:
        char = np.polyadd(np.polymul(dG, [1.0, a, 0.0]), np.polymul(nG, [k * a]))
        assert np.all(np.roots(char).real < 0), (k, a)


def test_literature_bounds_agree_with_the_oracle():
    tpl, stab, trk, both = case(manual_samples())
    ph = bd.phase_grid(3.0)
    mags = np.arange(-60.0, 80.0, 0.1)
    for spec in (specs.RobustStability(1.2), specs.Tracking.from_models(TU, TL, omega=W[:5])):
        b = bd.compute_bounds(tpl, spec, phases=ph, method="points")
        assert disagreement_db(b, oracle_forbidden(tpl, spec, ph, mags), mags) <= 0.1


def test_bounds_have_the_expected_shape():
    _, stab, trk, both = case(manual_samples())
    # stability bounds: closed bands around -180 deg; none at -20 deg
    j180 = int(np.argmin(np.abs(stab.phases + 180.0)))
    j20 = int(np.argmin(np.abs(stab.phases + 20.0)))
    assert np.isfinite(stab.lo[:, j180, 0]).all() and np.isfinite(stab.hi[:, j180, 0]).all()
    assert np.isnan(stab.lo[:, j20]).all()
    # tracking only at the first five frequencies, open below at low frequency
    np.testing.assert_array_equal(trk.active, [True] * 5 + [False] * 2)
    assert np.isneginf(trk.lo[0, :, 0]).all()
    assert both.feasible



@pytest.mark.parametrize("target_db", [-0.5, 0.5])
def test_bounds_are_sharp_at_the_loop_phase(target_db):
    """The opposite of the check above, which bounds that are too loose would also pass.

    At every design frequency where a bound exists at the loop's phase, the loop's gain is
    moved so that its nominal point lies 0.5 dB inside the forbidden set (``target_db``
    −0.5) or 0.5 dB outside it (+0.5). ``check_loop`` must give that margin, and a
    brute-force evaluation of the moved loop on a dense 181 × 181 grid of the (k, a) box,
    independent of the engine, must find the specification broken inside and met outside.
    Catches a bound that is too conservative (inside: the spec still holds) or too loose
    (outside: it is already broken) by more than 0.5 dB: e.g. a tracking bound built for
    the spread λ² instead of λ, or a stability bound for μ = 1.3 instead of 1.2. The dense
    41-per-edge template is used: the manual's 14-plant template leaves gaps between its
    members' stability bands at 100 rad/s (notebook 04 shows them).
    """
    from qftlab import analysis

    tpl, stab, trk, both = case(plant().edges(41))
    moved = analysis.shift_to_margin(both, nominal_loop(), target_db)
    bounded = np.isfinite(moved["shift_db"]).to_numpy()
    assert bounded.sum() == 6  # every frequency but 15 rad/s (nothing forbidden at its phase)
    np.testing.assert_allclose(moved["shifted_margin_db"][bounded], target_db, atol=1e-6)
    w = np.array(W)
    k, a = (x.ravel() for x in np.meshgrid(np.linspace(1, 10, 181), np.linspace(1, 10, 181)))
    s = 1j * w[:, None]
    Gw = np.asarray(G(1j * w)).ravel()[:, None]
    lam = np.abs(np.asarray(TU(1j * w)).ravel() / np.asarray(TL(1j * w)).ravel())
    L0 = np.asarray(nominal_loop()(1j * w)).ravel()
    for i in np.nonzero(bounded)[0]:
        gain = 10.0 ** (moved["shift_db"].iloc[i] / 20.0)
        per_spec = {name: bd.check_loop(b, L0 * gain)["margin_db"].iloc[i]
                    for name, b in (("stability", stab), ("tracking", trk))}
        L = gain * Gw[i] * k * a / (s[i] * (s[i] + a))
        T = np.abs(L / (1.0 + L))
        value = {"stability": T.max() / 1.2, "tracking": T.max() / T.min() / lam[i]}
        # the spec whose bound is nearest decides; the others are met with room
        nearest = min(per_spec, key=lambda name: abs(per_spec[name] - target_db))
        assert per_spec[nearest] == pytest.approx(target_db, abs=1e-6)
        if target_db < 0:
            assert value[nearest] > 1.0, (w[i], nearest, value)
        else:
            assert max(value[n] for n, m in per_spec.items() if np.isfinite(m)) <= 1.0, (
                w[i], value)
