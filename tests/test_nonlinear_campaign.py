"""qftlab.arm.nonlinear: model-error runs and the Monte-Carlo campaign (arms, corners,
summaries, convergence, joblib and dask), and the campaign figures of
qftlab.plotting.analysis_plots."""

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from qftlab import io, plotting
from qftlab.arm import nonlinear, paths
from qftlab.arm.robot import TwoLinkArm
from qftlab.arm.simulate import closed_loop, run_metrics
from qftlab.controllers import PID, Prefilter
from qftlab.document import read_design

DESIGN = {1: (PID(1.8e4, 1.4e5, 290.0), Prefilter(60.0, 240.0)),
          2: (PID(1.5e4, 2.5e3, 210.0), Prefilter(50.0, 120.0))}
SHORT = [paths.ellipse_path(duration=0.3)]


def test_random_arms_lie_in_the_box_and_follow_the_seed():
    """Factors lie in their ranges, the same seed gives the same arms and another seed
    others. Fails if a range is applied to the wrong parameter or the draws ignore the seed."""
    box = {"m1": (0.5, 1.5), "l1": (0.8, 1.2)}
    a = nonlinear.random_arms(500, 3, box)
    assert a["m1"].between(0.5, 1.5).all() and a["l1"].between(0.8, 1.2).all()
    assert a["m1"].max() > 1.4 and a["l1"].max() < 1.2 and a["l1"].min() > 0.8
    pd.testing.assert_frame_equal(a, nonlinear.random_arms(500, 3, box))
    assert not np.allclose(a["m1"], nonlinear.random_arms(500, 4, box)["m1"])
    assert (a["kind"] == "random").all() and list(a["run"]) == list(range(500))


def test_corner_arms_are_every_corner_once():
    """2^4 corners, each combination of the ends once. Fails on a missing or repeated
    corner."""
    c = nonlinear.corner_arms(start=10)
    assert len(c) == 16 and list(c["run"]) == list(range(10, 26))
    combos = {tuple(r) for r in c[list(nonlinear.MONTE_CARLO_BOX)].to_numpy()}
    assert len(combos) == 16
    for p, (lo, hi) in nonlinear.MONTE_CARLO_BOX.items():
        assert set(c[p]) == {lo, hi}


def test_monte_carlo_rows_are_the_single_runs_in_order():
    """A campaign in tasks of CHUNK arms (here more arms than one task, with the corners)
    returns, row for row, the metrics of closed_loop on each arm. Fails if chunks are
    reassembled out of order or a task reuses one arm's state for the next."""
    box = {"m1": (0.5, 1.5), "m2": (0.5, 1.5)}
    n = nonlinear.CHUNK + 3
    mc = nonlinear.monte_carlo(DESIGN, n=n, seed=5, paths_=SHORT, box=box, corners=True)
    assert len(mc) == n + 4 and list(mc["run"]) == list(range(n + 4))
    assert list(mc["kind"]) == ["random"] * n + ["corner"] * 4
    traj = paths.cartesian_to_joint(TwoLinkArm(), SHORT[0])
    G, F = {j: DESIGN[j][0] for j in (1, 2)}, {j: DESIGN[j][1] for j in (1, 2)}
    for i in (0, nonlinear.CHUNK, n + 3):
        row = mc.iloc[i]
        arm = TwoLinkArm(m1=2.0 * row["m1"], m2=3.0 * row["m2"])
        want = run_metrics(closed_loop(arm, traj, G, F))
        assert row["max_abs_ferr_q1"] == want["max_abs_ferr_q1"]
        assert row["max_abs_tau2"] == want["max_abs_tau2"]
    assert (mc["worst_ferr"] == mc[["max_abs_ferr_q1", "max_abs_ferr_q2"]].max(axis=1)).all()


def synthetic_campaign():
    """A campaign table with known answers: 100 random arms with errors 1..100 (x1e-5 rad)
    and two corners, one of which is the worst arm."""
    rows = []
    for d in ("paper", "workbook"):
        for i in range(100):
            rows.append({"design": d, "path": "ellipse", "run": i, "kind": "random",
                         "m1": 1.0, "m2": 1.0, "worst_ferr": (i + 1) * 1e-5,
                         "worst_joint_err": (i + 1) * 1e-3, "max_abs_tau1": 10.0 + i,
                         "max_abs_tau2": 5.0})
        rows.append({"design": d, "path": "ellipse", "run": 100, "kind": "corner", "m1": 1.5,
                     "m2": 0.5, "worst_ferr": 0.5, "worst_joint_err": 0.5,
                     "max_abs_tau1": 199.0, "max_abs_tau2": 5.0})
    return pd.DataFrame(rows)


def test_campaign_summary_counts_random_arms_and_finds_the_worst_corner():
    """Quantiles and fractions come from the random arms only, maxima and the worst arm from
    every arm. Fails if the corners (not a random sample) enter the quantiles or fractions,
    or if the worst arm is taken from the random arms alone."""
    s = nonlinear.campaign_summary(synthetic_campaign(), targets={"ellipse": 5e-4})
    r = s.loc[("paper", "ellipse")]
    assert r["n_random"] == 100
    assert r["meets_rf"] == 0.5 and r["meets_r"] == 0.0
    assert r["meets_rf_lo"] < 0.5 < r["meets_rf_hi"] and 0.38 < r["meets_rf_lo"] < 0.42
    assert np.isclose(r["worst_ferr_q50"], 50.5e-5)
    assert r["worst_ferr_max"] == 0.5 and r["tau1_max"] == 199.0
    assert r["worst_run"] == 100 and r["worst_kind"] == "corner" and r["worst_m1"] == 1.5


def test_convergence_ends_on_the_whole_campaign():
    """The estimate over all n arms is the summary's; over the first 10 arms it is theirs.
    Fails if the arms are taken in another order than their run number."""
    table = synthetic_campaign()
    conv = nonlinear.convergence(table, "worst_ferr", targets={"ellipse": 5e-4})
    last = conv[conv["design"] == "paper"].iloc[-1]
    assert last["n"] == 100 and np.isclose(last["median"], 50.5e-5) and last["meets"] == 0.5
    first = conv[(conv["design"] == "paper") & (conv["n"] == 10)].iloc[0]
    assert np.isclose(first["median"], 5.5e-5) and first["meets"] == 1.0


def test_masses_only_model_error_keeps_the_reference_tip():
    """Scaling the masses (not the lengths) leaves the plant's tip reference on the desired
    path, while scaling lengths moves it. Fails if nonlinear_runs scales the lengths when
    asked for the masses only (the figure's reference and the metric would disagree)."""
    _, frames = nonlinear.nonlinear_runs({"d": DESIGN}, TwoLinkArm(), SHORT, cases=[(1.5, 1.0)],
                                         scaled=("m1", "m2"))
    f = frames[("d", SHORT[0].name, 1.5, 1.0)]
    np.testing.assert_allclose(f[["x_d", "y_d"]].iloc[::50].to_numpy(),
                               SHORT[0].p[::50], atol=1e-9)
    table, frames = nonlinear.nonlinear_runs({"d": DESIGN}, TwoLinkArm(), SHORT,
                                             cases=[(1.5, 1.0)])
    assert table["scaled"].iat[0] == "m1+m2+l1+l2"
    assert np.abs(frames[("d", SHORT[0].name, 1.5, 1.0)]["x_d"] - SHORT[0].p[:, 0]).max() > 0.1


def test_campaign_records_seed_n_and_version():
    """The meta record says how to reproduce the table. Fails if a field is dropped."""
    table, meta = nonlinear.campaign({"d": DESIGN}, n=2, seed=9, n_jobs=1,
                                     box={"m1": (0.9, 1.1)}, step=4e-3)
    assert meta["seed"] == 9 and meta["n"] == 2 and meta["n_corners"] == 2
    assert meta["runs"] == len(table) == 2 * 2 * 2  # (2 random + 2 corners) x 2 paths
    assert meta["qftlab_version"] and meta["box"] == {"m1": [0.9, 1.1]}


def test_a_committed_campaign_is_read_only_for_the_designs_it_ran(tmp_path, monkeypatch):
    """The meta records each design's coefficients; reading the campaign for the same designs
    works, for a design whose kd moved by 1e-5 (or a design the campaign never ran) it
    raises and says to re-run. Fails if notebook 07 could show a campaign of an earlier
    design as this one's."""
    monkeypatch.setattr(io, "DATA_DIR", tmp_path)
    table, meta = nonlinear.campaign({"d": DESIGN}, n=1, seed=9, n_jobs=1,
                                     box={"m1": (0.9, 1.1)}, step=4e-3)
    assert "wall_time_s" not in meta  # the file's bytes depend only on the computation
    io.write_csv(table, nonlinear.CAMPAIGN_FILE, significant=nonlinear.CAMPAIGN_DIGITS)
    io.write_json(meta, nonlinear.CAMPAIGN_META)
    got, got_meta = nonlinear.read_campaign({"d": DESIGN})
    assert len(got) == len(table) and got_meta["design_coefficients"] == meta[
        "design_coefficients"]
    c = DESIGN[2][0]
    moved = {1: DESIGN[1], 2: (PID(c.kp, c.ki, c.kd * (1 + 1e-5)), DESIGN[2][1])}
    with pytest.raises(ValueError, match=r"another 'd' design: joint 2's controller.*re-run"):
        nonlinear.read_campaign({"d": moved})
    with pytest.raises(ValueError, match=r"no design 'e'.*re-run"):
        nonlinear.read_campaign({"e": DESIGN})
    rec = nonlinear.design_record(DESIGN)["1"]["controller"]
    # PID(kp, ki, kd) = (kd s² + kp s + ki)/s
    assert rec == [[290.0, 1.8e4, 1.4e5], [1.0, 0.0]]


def test_monte_carlo_on_a_local_dask_cluster_matches_joblib():
    """joblib's dask backend on a local dask.distributed cluster gives the same rows as the
    local run. Fails if a task depends on process-local state the workers lack. Skips
    without dask."""
    distributed = pytest.importorskip("distributed")
    local = nonlinear.monte_carlo(DESIGN, n=3, seed=2, paths_=SHORT, box={"m1": (0.5, 1.5)})
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster):
        remote = nonlinear.monte_carlo(DESIGN, n=3, seed=2, paths_=SHORT,
                                       box={"m1": (0.5, 1.5)}, backend="dask")
    pd.testing.assert_frame_equal(local, remote)


def test_campaign_figures_draw_every_design_and_path():
    """The CDF figure has a curve per design in every panel and the target line; the
    convergence figure a line per design and path. Fails if a design is dropped or the
    step CDFs do not reach 1."""
    table = synthetic_campaign()
    table2 = table.assign(path="arbitrary")
    both = pd.concat([table, table2], ignore_index=True)
    fig, axes = plotting.plot_campaign_cdfs(both, targets={"ellipse": 5e-4, "arbitrary": 4e-3})
    assert axes.shape == (3, 2)
    labels = [line.get_label() for line in axes[0, 0].get_lines()]
    assert "paper" in labels and "workbook" in labels and any("target" in x for x in labels)
    step = axes[0, 0].get_lines()[0]
    assert step.get_ydata()[-1] == 1.0
    conv = nonlinear.convergence(both, "worst_ferr")
    fig2, axes2 = plotting.plot_campaign_convergence(conv)
    assert len(axes2[0].get_legend().get_texts()) == 4
    plt.close(fig)
    plt.close(fig2)


def test_cli_prints_the_committed_campaign(capsys):
    """``python -m qftlab.arm.nonlinear`` without --full reads data/monte_carlo.csv and
    prints its summary. Fails if the committed file is missing or unreadable."""
    assert nonlinear.main([]) == 0
    out = capsys.readouterr().out
    assert "committed campaign" in out and "meets_rf" in out


def test_bad_arguments_name_themselves():
    with pytest.raises(ValueError, match="box"):
        nonlinear.random_arms(3, 0, {"mass": (0.5, 1.5)})
    with pytest.raises(ValueError, match="box"):
        nonlinear.random_arms(3, 0, {"m1": (1.5, 0.5)})
    with pytest.raises(TypeError, match="scaled"):
        nonlinear.nonlinear_runs({"d": DESIGN}, TwoLinkArm(), SHORT, scaled="m1")
    with pytest.raises(ValueError, match="table"):
        nonlinear.campaign_summary(pd.DataFrame({"x": [1]}))
    with pytest.raises(TypeError, match="designs"):
        nonlinear.campaign(DESIGN)


def test_a_design_json_with_filtered_pid_and_rational_prefilter_runs():
    """A design.json loop with ``tau`` (a filtered PID) and a ``prefilter`` num/den (complex
    poles, unit DC gain), read back by read_design, runs in the nonlinear loop and
    tracks the 6 s ellipse: the error against r_f stays below 3e-3 rad and r_f starts on r. Fails if the loop
    accepts only today's (PID, two-pole Prefilter) pairs."""
    w, z = 80.0, 0.7
    doc = {"loops": {"1": {"kp": 1.8e4, "ki": 1.4e5, "kd": 290.0, "tau": 1e-3,
                           "prefilter": {"num": [w * w], "den": [1.0, 2 * z * w, w * w]}},
                     "2": {"kp": 1.5e4, "ki": 2.5e3, "kd": 210.0,
                           "prefilter_poles": [50.0, 120.0]}}}
    f = nonlinear.nonlinear_run(read_design(doc), TwoLinkArm(), paths.ellipse_path())
    assert np.abs(f[["ef1", "ef2"]].to_numpy()).max() < 3e-3
    np.testing.assert_allclose(f[["rf1", "rf2"]].iloc[0], f[["r1", "r2"]].iloc[0], atol=1e-12)
