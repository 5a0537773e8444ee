"""The loop shaper app (``python -m qftlab.app``) in Chromium, read as a person reads it.

One server serves the whole module (a fresh page per test, from its preheated kernel); it
culls the kernels of closed pages after 4 idle seconds, so that the culling test runs in
seconds.
"""

import hashlib
import json
import math
import os
import shutil
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import Server, free_port, new_page, port_open, server_env
from shaper_page import (
    CHART,
    READOUT,
    READY,
    chart,
    click,
    press,
    readout,
    slider,
    type_value,
    wait_chart_change,
    wait_readout_change,
)

from qftlab import paper
from qftlab.app_page import paper_problems
from qftlab.controllers import PID
from qftlab.interactive import KEY_STEP, check_for_save
from qftlab.io import REPO_ROOT

pytestmark = pytest.mark.browser

COMMITTED = REPO_ROOT / "data" / "design.json"
ICON_CSS = "cdn.jsdelivr.net/npm/@fortawesome/fontawesome-free"
CULL_S = 4
#: a page's kernel may have to start and run the page's cell when the page is opened (no
#: preheated kernel ready yet): on a loaded 2-core machine that can take half a minute
READY_MS = 120_000


def _committed():
    return json.loads(COMMITTED.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def server(browser, tmp_path_factory):
    """``python -m qftlab.app`` on a free local port, saving into a temporary data folder."""
    data = tmp_path_factory.mktemp("data")
    for name in ("paper.json", "design.json"):
        shutil.copy(REPO_ROOT / "data" / name, data / name)
    port = free_port()
    srv = Server([sys.executable, "-m", "qftlab.app", "--port", str(port), "--no-browser",
                  "--data-dir", str(data), "--cull-idle", str(CULL_S)], server_env(data))
    srv.url, srv.port, srv.data_dir = f"http://127.0.0.1:{port}/", port, data
    srv.start(lambda s: "listening on" in s.output)
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def problems(server):
    return paper_problems(server.data_dir)[0]


def _open(page, server) -> dict:
    """Load the app page and wait until the kernel has drawn the readout and the chart."""
    page.goto(server.url)
    page.wait_for_function(READY, timeout=READY_MS)
    return readout(page)


def _kernels(server) -> list[str]:
    return subprocess.run(["pgrep", "-P", str(server.proc.pid)], capture_output=True,
                          text=True).stdout.split()


def _pid_of(r) -> PID:
    """The PID of a readout (its 5 significant digits)."""
    return PID(r["kp"], r["ki"], r["kd"])


def _rec_pid(rec) -> PID:
    """The exact PID of a loop of design.json (what the page loads)."""
    return PID(rec["kp"], rec["ki"], rec["kd"])


def _assert_pid(r, rec, what, rel=6e-5):
    for key in ("kp", "ki", "kd"):
        assert r[key] == pytest.approx(rec[key], rel=rel), f"{what}: {key}"


def _keys_to_violate(problem, pid) -> tuple[int, float]:
    """How many kd keys down first violate a bound (and where), from the kernel's own state."""
    for n in range(1, 40):
        scaled = PID(pid.kp * 10 ** (-KEY_STEP * n), pid.ki * 10 ** (-KEY_STEP * n),
                     pid.kd * 10 ** (-KEY_STEP * n))
        m = problem.state(scaled)["margins"]
        if not m["met"].all():
            return n, float(m.loc[~m["met"], "omega"].iloc[0])
    raise AssertionError("40 keys down still meet every bound")


def _layout_ok(page, width: int, height: int | None):
    """Chart, sliders, buttons and every margin row inside the window, nothing sideways,
    no button label cut."""
    boxes = {"chart": page.locator(CHART).bounding_box(),
             "readout": page.locator(READOUT).bounding_box(),
             "kd": slider(page, "kd").bounding_box(),
             "ζ": slider(page, "ζ").bounding_box()}
    for name in ("save", "save relaxed", "start from optimum", "start from paper"):
        boxes[name] = page.get_by_role("button", name=name, exact=True).bounding_box()
    for name, b in boxes.items():
        assert b is not None and b["x"] >= 0 and b["x"] + b["width"] <= width + 0.5, name
        if height is not None:
            assert b["y"] >= 0 and b["y"] + b["height"] <= height + 0.5, (name, b)
    assert page.evaluate("() => document.documentElement.scrollWidth") <= width
    cut = page.evaluate("() => [...document.querySelectorAll('button')].filter("
                        "b => b.offsetParent && b.scrollWidth > b.clientWidth + 1)"
                        ".map(b => b.innerText)")
    assert cut == [], cut


def test_page_shows_the_saved_optimum_every_control_named_and_fits_1280_and_1024(browser,
                                                                                 server):
    """The page comes up titled "qftlab loop shaper", with no JavaScript error and no code:
    sliders and buttons found by their accessible names, the readout on design.json's
    optimum of joint 1 (kp, ki, kd, every margin as saved, the summary "all N met"), the
    data folder named. At 1280×800 the chart, the sliders, the buttons and every margin row
    are inside the window together, nothing overflows sideways and no button label is cut;
    so they are at 1024×800 (the controls beside the chart, not under it). Joint 2 shows its
    own optimum on another chart; the published PID's longer readout of joint 1 still fits
    at 1024×800.

    Fails if a widget does not render (a widget-manager, ipympl or anywidget mismatch), if a
    slider has no accessible name, if a loaded design is rounded (kd off by up to 1 %), if
    the tab title is the notebook's file name, or on the issue's layout (the readout cut off
    at 200 rad/s at 1280×800, button labels truncated at 1024 px; at 1024 px the controls
    wrapped under the chart, below the window, and the published PID's readout ran past
    800 px)."""
    context, page = new_page(browser, viewport={"width": 1280, "height": 800})
    try:
        r = _open(page, server)
        assert page.title() == "qftlab loop shaper"
        # the app says it listens (and opens a browser) once its preheated kernel has run
        # the page's cell, not as soon as the port is bound
        assert server.output.index("port bound") < server.output.index("listening on")
        # and gives no address before then (a page opened early would wait for the kernel)
        bound = next(ln for ln in server.output.splitlines() if "port bound" in ln)
        assert "http" not in bound, bound
        doc = _committed()
        rec = doc["loops"]["1"]
        _assert_pid(r, rec, "joint 1 at start")
        assert r["summary"] == f"all {len(rec['margins_db'])} met"
        for w, m in rec["margins_db"].items():
            shown, met, _ = r["margins"][float(w)]
            assert met and (m is None or shown == pytest.approx(m, abs=0.0051)), w
        for name in ("kd", "ωn", "ζ", "a", "δ scale"):
            assert slider(page, name).is_visible(), name
        for name in ("start from optimum", "start from paper", "reset", "save", "save relaxed",
                     "joint 1", "joint 2", "zoom", "pan", "reset view"):
            assert page.get_by_role("button", name=name, exact=True).is_visible(), name
        body = page.inner_text("body")
        for text in ("PID limit", "templates at L0", "specifications of joint 1", "|T| ≤",
                     "optimum from design.json", str(server.data_dir)):
            assert text in body, text
        assert page.locator(".jp-InputArea-editor:visible, .cm-editor:visible").count() == 0
        assert "build_shaper" not in body and "import" not in body
        _layout_ok(page, 1280, 800)
        page.set_viewport_size({"width": 1024, "height": 800})
        page.wait_for_timeout(300)  # the layout reflows
        _layout_ok(page, 1024, 800)
        before = chart(page)
        r2 = click(page, "joint 2")
        _assert_pid(r2, doc["loops"]["2"], "joint 2")
        assert "specifications of joint 2" in page.inner_text("body")
        assert wait_chart_change(page, before) != before
        # the longest readout: the published PID on joint 1 (eight violations, a three-line
        # summary) still fits 1024 x 800 down to its last line
        click(page, "joint 1")
        r3 = click(page, "start from paper")
        assert r3["summary"].startswith("8 violated"), r3["summary"]
        _layout_ok(page, 1024, 800)
        assert page.console.errors == [], page.console.errors
        assert all(ICON_CSS in url for url in page.external), page.external
    finally:
        context.close()


def test_keys_typed_values_and_rapid_clicks_show_the_last_action(page, server, problems):
    """Arrow keys down on kd (0.1 dB of loop gain each) until the kernel's own state first
    violates a bound: that row turns red and the summary names it, one key up meets it
    again, and every margin shown is the state's at the PID shown. A typed kd is taken
    exactly; a typed ζ of 0.7 gives complex zeros, shown as such with no K, T1, T2. Thirty
    alternating clicks of "start from paper"/"start from optimum" end on the optimum: kp,
    ki, kd, the margins and the slider boxes all show it.

    Fails if key events do not reach the kernel, if the readout or the chart is not redrawn,
    if colour and sign of a margin disagree, or if rapid clicks leave a mixed design (the
    issue's K, T1 of the optimum with T2 = 0.116 of the paper, 100 rad/s red)."""
    p = problems[1]
    rec = _committed()["loops"]["1"]
    r0 = _open(page, server)
    _assert_pid(r0, rec, "joint 1 at start")
    png0 = chart(page)
    # from the exact PID the page loaded, not from the readout's 5 digits: a design on the
    # edge of a bound (the optimum's 0.1 dB at 10 rad/s is 0.0 dB one key down) is met by
    # the exact PID and missed by its rounded copy
    n, w_bad = _keys_to_violate(p, _rec_pid(rec))

    def check(r):
        want = p.state(_pid_of(r))["margins"]
        for w, m in zip(want["omega"], want["margin_db"], strict=True):
            shown = r["margins"][float(w)][0]
            assert (m == shown == float("inf")) or abs(shown - m) <= 0.011, w

    for _ in range(n):
        r1 = press(page, "kd", "ArrowDown")
    assert r1["kd"] == pytest.approx(rec["kd"] * 10 ** (-KEY_STEP * n), rel=6e-5)
    m, met, spec = r1["margins"][w_bad]
    assert not met and m < 0
    assert f"violated: {w_bad:g} rad/s {spec} −" in r1["summary"]
    assert wait_chart_change(page, png0) != png0
    check(r1)
    r2 = press(page, "kd", "ArrowUp")
    assert r2["margins"][w_bad][1], r2["summary"]
    check(r2)
    r3 = type_value(page, "kd", "280.5")
    assert r3["kd"] == 280.5 and "kd = 280.5," in r3["text"]
    r4 = type_value(page, "ζ", "0.7")
    assert r4["zeta"] == 0.7 and r4["K"] is None and "complex zeros at −" in r4["text"]

    buttons = ["start from paper", "start from optimum"] * 15
    for name in buttons:
        page.get_by_role("button", name=name, exact=True).click()
    from playwright.sync_api import expect

    expect(page.locator(READOUT)).to_contain_text(f"kp = {rec['kp']:.5g},")
    kd_box = str(float(f"{rec['kd']:.6g}")).rstrip("0").rstrip(".")
    expect(page.get_by_role("spinbutton", name="kd value")).to_have_value(kd_box)
    # the optimum is also shown between the clicks: the kernel handles messages in order,
    # so once it shows joint 2 (clicked after the 30) it is done with all of them; joint 2
    # must still be on its own optimum (no late slider value of joint 1 landed on it)
    # (the spec title is written after the readout, in the same update)
    page.get_by_role("button", name="joint 2", exact=True).click()
    expect(page.get_by_text("specifications of joint 2")).to_be_visible()
    _assert_pid(readout(page), _committed()["loops"]["2"], "joint 2 after the clicks")
    page.get_by_role("button", name="joint 1", exact=True).click()
    expect(page.get_by_text("specifications of joint 1")).to_be_visible()
    expect(page.get_by_role("spinbutton", name="kd value")).to_have_value(kd_box)
    r = readout(page)
    _assert_pid(r, rec, "after 30 clicks")
    assert r["summary"] == f"all {len(rec['margins_db'])} met"
    check(r)
    assert float(page.get_by_role("spinbutton", name="ζ value").input_value()) == \
        pytest.approx(r["zeta"], rel=1e-5)
    assert page.console.errors == [], page.console.errors


def _relaxed_only(problem, pid, mu, k) -> tuple[float, PID]:
    """A typed ωn (6 digits) that makes ``pid`` (kd and ζ kept, as the page does) miss the
    workbook's specs but meet the relaxed ``|T| ≤ mu``, ``δ × k``: ``(ωn, PID)``."""
    kd = pid.kd
    wn0 = math.sqrt(pid.ki / kd)
    zeta = pid.kp / (2.0 * math.sqrt(pid.ki * kd))
    for f in (1.4, 1.2, 1.7, 2.0, 2.5, 0.9, 0.8):
        wn = float(f"{wn0 * f:.6g}")
        g = PID(2.0 * zeta * wn * kd, wn * wn * kd, kd)
        if not check_for_save(problem, g).passed and check_for_save(problem, g, mu, k).passed:
            return wn, g
    raise AssertionError(f"no ωn of {problem.name}'s optimum meets only the relaxed specs")


def test_save_refuses_then_saves_relaxed_with_the_specs_recorded(page, server, problems):
    """"start from paper" on joint 1 and "save": refused in red, naming joint 1 and every
    bound the save check finds missed, by spec and frequency; nothing written. Joint 1 back
    on a design that passes the save check (the optimum, keys up until it does), joint 2 on
    its optimum with ωn typed so that it misses a workbook bound but meets the panel's
    relaxed |T| ≤ 2 and δ × 10: "save" still refuses (the workbook's specs) and says "save
    relaxed" would write it; "save relaxed" writes "relaxed": true, joint 2's |T| limit and
    δ scale, the workbook's specs, margins against those bounds, keeps the file's mode
    (0644), and the status says saved until the next edit clears it.

    Fails if the save checks only green margins, if relaxed specs pass as the workbook's (the
    issue's saved G2 with "stability_margin": 1.2 and no δ), or if the file turns 0600."""
    saved = server.data_dir / "design.json"
    os.chmod(saved, 0o644)
    committed_hash = hashlib.sha256(COMMITTED.read_bytes()).hexdigest()
    doc0 = _committed()
    before = saved.read_bytes()
    _open(page, server)
    click(page, "start from paper")
    page.get_by_role("button", name="save", exact=True).click()
    status = page.locator(".qftlab-status")
    status.filter(has_text="not saved").wait_for()
    text = status.inner_text()
    missed = [f for f in check_for_save(problems[1], paper.load().controllers[1]).failures
              if f["check"] == "bound"]
    assert missed and text.startswith("joint 1: ")
    for f in missed:
        assert f"{f['spec']} bound at {f['omega']:g} rad/s missed by" in text, f["text"]
    assert "cf222e" in status.get_attribute("style")
    assert saved.read_bytes() == before

    r = click(page, "start from optimum")
    _assert_pid(r, doc0["loops"]["1"], "joint 1 optimum")
    pid = _rec_pid(doc0["loops"]["1"])
    ups = next(k for k in range(0, 20) if check_for_save(problems[1], PID(
        *(x * 10 ** (KEY_STEP * k) for x in (pid.kp, pid.ki, pid.kd)))).passed)
    for _ in range(ups):
        press(page, "kd", "ArrowUp")
    r = click(page, "joint 2")
    _assert_pid(r, doc0["loops"]["2"], "joint 2 optimum")
    wn, g2 = _relaxed_only(problems[2], _rec_pid(doc0["loops"]["2"]), 2.0, 10.0)
    type_value(page, "ωn", f"{wn:.6g}")
    mu = page.get_by_role("spinbutton", name="|T| ≤", exact=True)
    old = page.locator(READOUT).inner_text()
    mu.fill("2")
    mu.press("Enter")
    wait_readout_change(page, old)
    type_value(page, "δ scale", "10")
    page.get_by_role("button", name="save", exact=True).click()
    status.filter(has_text="save relaxed").wait_for()
    assert status.inner_text().startswith("joint 2: ")
    assert saved.read_bytes() == before
    page.get_by_role("button", name="save relaxed", exact=True).click()
    status.filter(has_text="saved design.json").wait_for()
    doc = json.loads(saved.read_text(encoding="utf-8"))
    assert doc["relaxed"] is True
    assert doc["loops"]["2"]["specs"] == {"stability_margin": 2.0, "disturbance_scale": 10.0}
    assert doc["loops"]["1"]["specs"] == {"stability_margin": 1.2, "disturbance_scale": 1.0}
    assert doc["stability_margin"] == 2.0 and doc["disturbance_scale"] == 10.0
    assert doc["workbook_specs"] == {"stability_margin": 1.2, "disturbance_scale": 1.0}
    for key in ("kp", "ki", "kd"):
        assert doc["loops"]["2"][key] == pytest.approx(getattr(g2, key), rel=1e-9), key
    want = check_for_save(problems[2], g2, 2.0, 10.0).margins
    for w, m in zip(want["omega"], want["margin_db"], strict=True):
        got = doc["loops"]["2"]["margins_db"][f"{w:g}"]
        assert got is None if m == float("inf") else got == pytest.approx(m, abs=1e-5)
    assert stat.S_IMODE(saved.stat().st_mode) == 0o644
    press(page, "kd", "ArrowUp")
    assert page.locator(".qftlab-status").count() == 0  # "saved" does not outlive an edit
    assert hashlib.sha256(COMMITTED.read_bytes()).hexdigest() == committed_hash
    assert page.console.errors == [], page.console.errors


def _settle(server, want: int, timeout: float):
    deadline = time.monotonic() + timeout
    while len(_kernels(server)) != want and time.monotonic() < deadline:
        time.sleep(0.25)
    return _kernels(server)


def test_kernels_of_closed_pages_are_culled_and_a_preheated_one_is_not(browser, server):
    """Idle, the server holds one kernel: the preheated one. A page opened after that kernel
    has been idle for longer than the cull timeout gets it, and it stays alive (a key
    reaches it after a few cull intervals), where the default rule shut such a kernel down
    before its page connected. Once the page is closed its kernel is culled and the server
    is back to one preheated kernel.

    Fails if closed pages leave their kernels running (the issue's 10 kernels, 3 GB, after
    one round of browser tests: Voila's shutdown request on unload is refused with 403), or
    if the culler races the page for a preheated kernel (a dead page)."""
    kernels = _settle(server, 1, 12 * CULL_S)
    assert len(kernels) == 1, f"not one preheated kernel when idle: {kernels}"
    pooled = kernels[0]
    time.sleep(CULL_S + 1.5)  # the pooled kernel is now idle for longer than the timeout
    context, pg = new_page(browser)
    try:
        pg.goto(server.url)
        pg.wait_for_function(READY, timeout=READY_MS)
        pg.wait_for_timeout(2500 * max(1, CULL_S // 3))  # cull rounds pass
        r = press(pg, "kd", "ArrowUp")  # the page's kernel is alive and answers
        assert r["kd"] > 0 and Path(f"/proc/{pooled}").exists()
    finally:
        context.close()
    deadline = time.monotonic() + 12 * CULL_S
    while Path(f"/proc/{pooled}").exists() and time.monotonic() < deadline:
        time.sleep(0.25)
    assert not Path(f"/proc/{pooled}").exists(), "the closed page's kernel was not culled"
    assert len(_settle(server, 1, 12 * CULL_S)) == 1, server.output[-2000:]


def test_ctrl_c_stops_the_server_and_its_kernels(server):
    """Fails if the server hangs on Ctrl-C or leaves a kernel (the preheated one) running."""
    kernels = _settle(server, 1, 60)
    assert kernels, "no kernel process under the app server"
    rc = server.stop()
    assert rc == 0, server.output
    assert "qftlab loop shaper stopped" in server.output
    assert not port_open(server.port)
    assert not any(Path(f"/proc/{pid}").exists() for pid in kernels), "kernel left running"
