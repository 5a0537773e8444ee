"""The identification is well posed: its accepted fits do not follow the round-off.

The workbook's family came out different on another machine because the output-error fit
stopped anywhere along a flat valley of its cost (a finite-difference Jacobian and a stop on
a small change of the cost) and because one row's unstable pole amplified the round-off of
the record by the growth of its mode. These tests fail on either cause:

* a perturbation of the records by 1e-12 relative moves every accepted (a, b) by less than
  1e-9 relative (the old refinement moved them by up to 1e-6, the ill-conditioned row by
  8e-6);
* the same fits with a single BLAS thread, in a fresh interpreter, agree to 1e-9;
* the gradient of the projected cost is the analytic one (a dropped term in the column
  derivatives would break it) and vanishes at the returned poles;
* a row whose unstable mode grows by more than MAX_MODE_GROWTH over its record is rejected,
  with the reason.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from qftlab.arm import identify as idf
from qftlab.arm import linearize as lin
from qftlab.arm import paths
from qftlab.arm.records import check_record, default_frequencies, finite_fourier
from qftlab.arm.robot import TwoLinkArm

ARM = TwoLinkArm()


@pytest.fixture(scope="module")
def records():
    return {tr.name: lin.torque_record(ARM, tr) for tr in paths.identification_trajectories()}


@pytest.fixture(scope="module")
def reference(records):
    fits, _ = lin.identify_trajectories(ARM, paths.identification_trajectories())
    return lin.gate_fits(fits, min_fit=50.0)


def _refit(records, perturb=None):
    rows = []
    for name, (t, u, y) in records.items():
        if perturb is not None:
            u, y = perturb(u), perturb(y)
        w = default_frequencies(t, records[name][1])
        model = idf.fit_mimo_integrator_lag(t, u, y, freqs=w, start="rest")
        for element, i, j in (("P11", 0, 0), ("P12", 0, 1), ("P21", 1, 0), ("P22", 1, 1)):
            rows.append((name, element, model.a[i, j], model.b[i, j]))
    return pd.DataFrame(rows, columns=["trajectory", "element", "a", "b"])


def _relative_moves(reference, other):
    acc = reference[reference.accepted & reference.element.str.startswith("P")]
    merged = acc.merge(other, on=["trajectory", "element"], suffixes=("", "_new"))
    assert len(merged) == len(acc)
    return np.maximum(np.abs(merged.a_new / merged.a - 1), np.abs(merged.b_new / merged.b - 1))


def test_accepted_fits_do_not_follow_a_1e12_perturbation(records, reference):
    rng = np.random.default_rng(12)

    def perturb(x):
        return x * (1 + 1e-12 * rng.standard_normal(x.shape))

    moves = _relative_moves(reference, _refit(records, perturb))
    assert moves.max() < 1e-9, f"largest relative move {moves.max():.2e}"


def test_fits_with_one_blas_thread_agree(reference):
    script = (
        "import json; from qftlab.arm import linearize, paths; from qftlab.arm.robot import TwoLinkArm;"
        "f, _ = linearize.identify_trajectories(TwoLinkArm(), paths.identification_trajectories());"
        "print(json.dumps(f[['trajectory', 'element', 'a', 'b']].to_dict('list')))"
    )
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                         text=True, check=True, timeout=600)
    other = pd.DataFrame(json.loads(out.stdout.strip().splitlines()[-1]))
    moves = _relative_moves(reference, other)
    assert moves.max() < 1e-9, f"largest relative move {moves.max():.2e}"


def test_every_accepted_fit_converged_and_is_well_conditioned(reference):
    acc = reference[reference.accepted]
    assert acc.converged.all()
    assert (acc.mode_growth <= lin.MAX_MODE_GROWTH).all()
    # the rows rejected for conditioning say so
    grows = reference[reference.mode_growth > lin.MAX_MODE_GROWTH]
    assert not grows.accepted.any()
    assert grows[grows.element.str.startswith("P")].reason.str.contains("ill-conditioned").all()


@pytest.mark.parametrize("start", ["rest", "free"])
def test_projected_gradient_is_exact_and_vanishes_at_the_fit(records, start):
    t, u, y = records["elbow-open"]
    t, u2, y2 = check_record(t, u, y)
    w = default_frequencies(t, u2)
    U, Y = finite_fourier(t, u2, w), finite_fourier(t, y2, w)
    row = idf._Row(t, u2, U, Y[:, 1], w, start)
    weight = 1.0 / np.maximum(np.abs(Y[:, 1]), 1e-3 * np.abs(Y[:, 1]).max())

    def cost(b):
        return 0.5 * float(np.sum(row.project(b, weight)[1] ** 2))

    for bs in (np.array([-0.4, 0.7]), np.array([2e-5, 2.0]), np.array([1.3, 1.31])):
        _, r, J = row.project(bs, weight, jacobian=True)
        h = 1e-6
        fd = [(cost(bs + h * e) - cost(bs - h * e)) / (2 * h) for e in np.eye(2)]
        np.testing.assert_allclose(J.T @ r, fd, rtol=1e-6, atol=1e-9 * abs(cost(bs)))
    a, b, info = idf._fit_row(row)
    assert info["converged"]
    _, r, J = row.project(b, _stage_weight(row), jacobian=True)
    assert np.abs(J.T @ r).max() < 1e-10 * np.linalg.norm(J) * np.linalg.norm(r)


def _stage_weight(row):
    """The weight _fit_row uses (stage-1 model output with a floor)."""
    _, b0 = idf._equation_error_start(row.s, row.T, row.U, row.Y)
    b_init = np.full(row.m, b0)
    theta0, _ = row.solve(b_init, np.ones_like(row.w))
    mag = np.abs(row.model(b_init, theta0))
    return 1.0 / np.maximum(mag, 1e-3 * mag.max())


def test_mode_growth():
    assert idf.mode_growth([0.5, 2.0], 6.0) == 1.0
    assert idf.mode_growth([-1.0, 3.0], 2.0) == pytest.approx(np.exp(2.0))
    assert np.isfinite(idf.mode_growth([-1e6], 10.0))


def test_gate_rejects_ill_conditioned_rows_with_the_reason():
    rows = []
    for name, growth in (("good", 5.0), ("bad", 5e4)):
        for element in ("P11", "P12", "P21", "P22", "q11", "q22"):
            row2 = element in ("P21", "P22")
            rows.append((name, element, 1.0, 0.1, 90.0, growth if row2 or element[0] == "q"
                         else 1.0, True))
    fits = pd.DataFrame(rows, columns=["trajectory", "element", "a", "b", "fit_percent",
                                       "mode_growth", "converged"])
    gated = lin.gate_fits(fits, min_fit=50.0)
    bad = gated[gated.trajectory == "bad"].set_index("element")
    assert bad.loc[["P11", "P12"], "accepted"].all()
    assert not bad.loc[["P21", "P22", "q11", "q22"], "accepted"].any()
    assert "x5e+04" in bad.loc["P21", "reason"]
    assert bad.loc["q22", "reason"] == "built from rejected P21, P22"
    assert gated[gated.trajectory == "good"].accepted.all()
    # a looser limit accepts it; a non-converged row is rejected whatever its growth
    assert lin.gate_fits(fits, 50.0, max_growth=1e5).accepted.all()
    stuck = fits.assign(converged=fits.element != "P11")
    g = lin.gate_fits(stuck, 50.0, max_growth=1e5).set_index(["trajectory", "element"])
    assert g.loc[("good", "P11"), "reason"] == "refinement not converged"
    with pytest.raises(ValueError, match="max_growth"):
        lin.gate_fits(fits, 50.0, max_growth=0.5)
