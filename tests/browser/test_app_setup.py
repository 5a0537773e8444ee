"""The app's set-up without a browser: skip/fail rule, command line, data folder, and the
exact slider values against a browser's rounding."""

import asyncio
import datetime
import json
import os
import shutil
from pathlib import Path

import browser_env
import pandas as pd
import pytest

from qftlab import app, app_page, design, document
from qftlab.controllers import PID, Prefilter
from qftlab.interactive import check_for_save
from qftlab.io import REPO_ROOT


def test_missing_browser_skips_with_the_install_line_or_fails_when_required(monkeypatch,
                                                                             tmp_path):
    """Without Chromium the browser tests skip with a reason that says how to install it;
    with QFTLAB_REQUIRE_BROWSER=1 the same situation is a failure.

    Fails if the lookup ignores QFTLAB_CHROMIUM, or if a required browser can go missing
    silently (a skip in CI would let the browser tests never run)."""
    monkeypatch.setenv("QFTLAB_CHROMIUM", str(tmp_path / "no-such-chromium"))
    reason = browser_env.missing_browser()
    assert reason is not None and "apt-get install chromium" in reason
    monkeypatch.delenv("QFTLAB_REQUIRE_BROWSER", raising=False)
    with pytest.raises(pytest.skip.Exception, match="apt-get install chromium"):
        browser_env.skip_or_fail(reason)
    monkeypatch.setenv("QFTLAB_REQUIRE_BROWSER", "1")
    with pytest.raises(pytest.fail.Exception, match="QFTLAB_REQUIRE_BROWSER=1"):
        browser_env.skip_or_fail(reason)
    fake = tmp_path / "chromium"
    fake.write_text("")
    monkeypatch.setenv("QFTLAB_CHROMIUM", str(fake))
    assert browser_env.find_chromium() == str(fake)


def test_command_line_binds_localhost_exactly_the_given_port():
    """Fails if the default address is not local or Voilà may wander to another port."""
    argv = app.voila_argv(8866)
    assert "--Voila.ip=127.0.0.1" in argv and "--port=8866" in argv
    assert "--Voila.port_retries=0" in argv and argv[0] == str(app.APP_NOTEBOOK)
    assert app.APP_NOTEBOOK.is_file()
    assert "--no-browser" in app.voila_argv(8866, open_browser=False)
    assert "--no-browser" not in argv
    for bad in (0, 70000, 80.0, True):
        with pytest.raises(ValueError, match="port"):
            app.voila_argv(bad)
    assert app._parser().parse_args([]).ip == "127.0.0.1"


def test_bad_data_folder_is_refused(tmp_path, capsys):
    assert app.main(["--data-dir", str(tmp_path / "missing"), "--no-browser"]) == 2
    assert "not a folder" in capsys.readouterr().err
    with pytest.raises(TypeError, match="data_dir"):
        app_page.paper_problems(3)


def test_problems_read_design_json_or_recompute_the_optimum(tmp_path):
    """From a folder with design.json the optimum is that file's controller, to the bit; from
    an empty folder (paper.json falls back to the repository's) it is recomputed (eq. 9's
    PID, real or complex zeros) and passes the save check.

    Fails if the app reads the wrong joint, or if a missing design.json stops the app
    instead of being recomputed."""
    committed = json.loads((REPO_ROOT / "data" / "design.json").read_text())
    full = tmp_path / "full"
    full.mkdir()
    shutil.copy(REPO_ROOT / "data" / "design.json", full / "design.json")
    problems, extra, info = app_page.paper_problems(full)
    assert info["optimum_source"] == "design.json"
    assert extra["design_frequencies"] == committed["design_frequencies"]
    for j, p in problems.items():
        rec = committed["loops"][str(j)]
        want = document.read_design(committed)[j][0]
        assert p.start_design("optimum") == want
        assert (want.kp, want.ki, want.kd) == (rec["kp"], rec["ki"], rec["kd"])
        assert p.paper is not None
    empty = tmp_path / "empty"
    empty.mkdir()
    problems2, _, info2 = app_page.paper_problems(empty)
    assert info2["optimum_source"] == "recomputed"
    assert info2["paper_json"] == REPO_ROOT / "data" / "paper.json"
    for p in problems2.values():
        assert check_for_save(p, p.start_design("optimum")).passed


def _mimo_document(path, loops, n_random=8):
    """A design.json of the MIMO problem (loops on q11, q22) as notebook 05 writes it, with
    keys the app does not read; ``loops``: loop -> PID."""
    w = [0.01, 0.7, 2.0, 10.0, 100.0, 200.0, 500.0, 1000.0, 10000.0]
    m = pd.DataFrame({"omega": w + [50.0], "margin_db": [0.5] * 10})
    doc = document.design_document(
        {j: document.loop_record(g, Prefilter(70.0, 120.0), m) for j, g in loops.items()},
        family="paper", design_frequencies=w, tracking_frequencies=w, stability_margin=1.2,
        plants={"1": "q11", "2": "q22"}, method="non-sequential", margin_db=0.1,
        prefilter_omega_range=[0.01, 10000.0])
    doc["family_sampling"] = {"plant": "equivalent plants q_ii of the paper's 2x2 family",
                              "sampling": {"kind": "corners+random", "n_random": n_random,
                                           "seed": 0}}
    path.write_text(json.dumps(doc))
    return doc


def test_a_mimo_design_with_complex_zeros_loads_exactly_and_its_keys_survive_a_save(tmp_path):
    """design.json of the MIMO problem (plants q11, q22; "K": null for complex zeros): the
    loops are built on the equivalent plants of qftlab.arm.problem's family with its specs
    (coupling and load included), at the frequencies the saved margins were measured at; a
    PID with complex zeros (the optimum of eq. 9 found on that problem) starts exactly, and
    "save" keeps the keys the app does not read.

    Fails if the app rebuilds today's problem from a MIMO document, rounds or refuses the
    complex-zero PID, or drops the lead's keys (family, family_sampling, method, margin_db)
    on save."""
    first = {1: PID(10800.0, 270000.0, 300.0), 2: PID(14000.0, 130000.0, 360.0)}
    _mimo_document(tmp_path / "design.json", first)
    problems, extra, info = app_page.paper_problems(tmp_path)
    assert info["plants"] == {1: "q11", 2: "q22"}
    p = problems[1]
    assert p.templates.plant.names == ("sample",)
    assert p.templates.n_samples == 256 + 8 + 1  # corners, random, nominal
    assert 50.0 in p.templates.omega and p.templates.omega.size == 10
    assert p.start_design("optimum") == first[1]
    optimum = {}
    for j, q in problems.items():
        q.recompute_bounds(1.2, 1.0)
        assert {"stability", "tracking", "disturbance", "coupling", "load"} <= set(q.bounds)
        optimum[j] = design.optimal_pid(q.templates, q.bounds, zeros="complex" if j == 1
                                        else "real", seed=0, maxiter=10, popsize=6).pid
    g = optimum[1]
    assert g.kp ** 2 < 4 * g.kd * g.ki  # complex zeros
    doc = _mimo_document(tmp_path / "design.json", optimum)
    assert doc["loops"]["1"]["K"] is None
    sh = app_page.build_shaper(tmp_path)
    assert sh.current_values()["pid"] == g and sh.current_values()["K"] is None
    assert "joint 1 on q11" in sh.info.value
    assert sh.save() is not None, sh.status.value
    out = json.loads((tmp_path / "design.json").read_text())
    for key in ("family", "family_sampling", "method", "margin_db", "plants",
                "design_frequencies"):
        assert out[key] == doc[key], key
    assert out["relaxed"] is False
    assert document.read_design(out)[1][0] == g


def test_a_relaxed_document_keeps_the_workbook_specs():
    """A relaxed design.json (top-level |T| limit and δ scale as checked) gives back the
    workbook's specs from its workbook_specs, so the next "save" checks against those.

    Fails if a relaxed file's |T| ≤ 2 became the workbook's spec on the next start."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        doc = json.loads((REPO_ROOT / "data" / "design.json").read_text())
        doc.update(relaxed=True, stability_margin=2.0, disturbance_scale=10.0,
                   workbook_specs={"stability_margin": 1.2, "disturbance_scale": 1.0})
        (Path(tmp) / "design.json").write_text(json.dumps(doc))
        problems, extra, _ = app_page.paper_problems(tmp)
    assert all(p.workbook_specs == (1.2, 1.0) for p in problems.values())
    assert extra["stability_margin"] == 1.2 and "disturbance_scale" not in extra
    assert "workbook_specs" not in extra and "relaxed" not in extra


def test_command_line_culls_closed_pages_and_preheats_one_kernel():
    """Fails if the kernels of closed pages are left to Voila's shutdown request on unload
    (refused with 403 for want of an XSRF cookie: 10 kernels, 3 GB after one test round), if
    connected pages could be culled, or if no kernel is preheated (pages take 7 s)."""
    argv = app.voila_argv(8866, cull_idle=5)
    assert "--MappingKernelManager.cull_idle_timeout=5" in argv
    assert "--MappingKernelManager.cull_connected=False" in argv
    assert "--VoilaConfiguration.preheat_kernel=True" in argv
    assert "--VoilaConfiguration.default_pool_size=1" in argv
    assert not any("preheat" in a for a in app.voila_argv(8866, preheat=False))
    assert app._parser().parse_args([]).cull_idle == app.CULL_IDLE
    assert app._parser().parse_args(["--no-preheat"]).no_preheat
    with pytest.raises(ValueError, match="cull_idle"):
        app.voila_argv(8866, cull_idle=0)


class _Kernel:
    execution_state = "idle"
    kernel_name = "python3"

    def __init__(self, idle_s):
        from jupyter_server._tz import utcnow

        self.last_activity = utcnow() - datetime.timedelta(seconds=idle_s)
        self.kernel_spec = type("Spec", (), {"metadata": {}})()


def test_the_cull_rule_gives_an_unconnected_kernel_the_timeout_to_connect(monkeypatch):
    """The app's kernel manager: a kernel idle since long (a pooled kernel just handed to a
    page) but never connected is not culled until it has gone cull_idle_timeout without a
    connection since the culler first saw it; once a page has connected and left, the
    default rule culls it at once.

    Fails on the race that made the previous engineer turn preheating off: the pooled
    kernel culled between being handed to a page and the page's websocket connecting."""
    km = app._kernel_manager_class()()
    km.cull_idle_timeout = 10
    culled = []

    async def shutdown(kid, *a, **k):
        culled.append(kid)

    monkeypatch.setattr(km, "shutdown_kernel", shutdown)
    clock = [1000.0]
    monkeypatch.setattr(app.time, "monotonic", lambda: clock[0])
    for kid in ("handed", "closed"):
        km._kernels[kid] = _Kernel(idle_s=3600)
        km._kernel_connections[kid] = 0
    km.notify_connect("closed")
    km.notify_disconnect("closed")
    asyncio.run(km.cull_kernel_if_idle("handed"))
    asyncio.run(km.cull_kernel_if_idle("closed"))
    assert culled == ["closed"]
    clock[0] += 9.0
    asyncio.run(km.cull_kernel_if_idle("handed"))
    assert culled == ["closed"]
    clock[0] += 2.0
    asyncio.run(km.cull_kernel_if_idle("handed"))
    assert culled == ["closed", "handed"]


def test_the_app_starts_both_joints_exactly_on_the_saved_optimum(tmp_path):
    """build_shaper puts each joint on design.json's controller to the last bit (no slider
    step in between) and says where the data folder is, in a line that outlives every
    status message.

    Fails if a loaded design is rounded by a slider (kd off by up to 1 %) or if the data
    folder line disappears after the first spec change (as it did)."""
    shutil.copy(REPO_ROOT / "data" / "design.json", tmp_path / "design.json")
    shaper = app_page.build_shaper(tmp_path)
    doc = json.loads((tmp_path / "design.json").read_text())
    for j in (1, 2):
        rec = doc["loops"][str(j)]
        want = document.read_design(doc)[j][0]
        assert shaper.designs[j]["pid"] == want and shaper.designs[j]["pid_limit"]
        assert want.kd == rec["kd"]
    shaper.set_specs(1.3, 1.0)
    assert str(tmp_path) in shaper.info.value and "optimum from design.json" in shaper.info.value


def test_a_preheated_page_follows_a_design_json_saved_after_it_was_built(tmp_path):
    """A page built before design.json changed (a preheated kernel, then a save from
    another page) shows the new file's optimum once its chart connects.

    Fails if a reloaded page serves the optimum of before the last save."""
    shutil.copy(REPO_ROOT / "data" / "design.json", tmp_path / "design.json")
    shaper = app_page.build_shaper(tmp_path)
    doc = json.loads((tmp_path / "design.json").read_text())
    new = PID(doc["loops"]["1"]["kp"] * 1.01, doc["loops"]["1"]["ki"], doc["loops"]["1"]["kd"])
    doc["loops"]["1"].update(kp=new.kp, K=None, T1=None, T2=None)
    (tmp_path / "design.json").write_text(json.dumps(doc))
    os.utime(tmp_path / "design.json", ns=(1, 2))  # a different signature for sure
    # what the chart's view sends when it is ready in the browser
    shaper.canvas._msg_callbacks(shaper.canvas, {"type": "initialized"}, [])
    loop_box = shaper.ui.children[1]
    assert any(getattr(w, "value", None) == 1 for w in loop_box.children)
    fresh = [w for w in loop_box.children if hasattr(w, "options")][0]
    assert fresh is not shaper.loop  # the box shows a fresh shaper's widgets
    readout = [w for w in loop_box.children if "qftlab-readout" in str(getattr(w, "value", ""))]
    assert f"kp = {new.kp:.5g}" in readout[0].value
