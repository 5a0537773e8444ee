"""Benchmark of the loop shaper app in the real browser (Playwright, headless Chromium).

Serves ``python -m qftlab.app`` on a free local port (on a copy of ``data/``, or of
``--data-dir``), opens it in the Chromium the browser tests use, and measures in the page
(``performance.now()``), from the user's event (key, click, typed value) to

* the readout redrawn (a mutation of the readout's element) and
* the chart redrawn (the ipympl canvas receiving its next picture: ``drawImage``),

for: an arrow key on the kd slider (goal ≤ 50 ms to the readout, ≤ 100 ms to the chart), an
edit of the |T| limit (new bounds computed and drawn, goal ≤ 200 ms), a joint switch (goal
≤ 200 ms); and the time to a usable page (readout and chart drawn, goal ≤ 4 s): the first
page, from the server's "listening on" line (printed once the preheated kernel has run the
page's cell; before it the server prints "port bound"), and a page opened once the server's
preheated kernel is ready again (the usual case). Beside it, the server's own start: from
launching ``python -m qftlab.app`` to its "port bound" and "listening on" lines, and to the
first page usable.

Run from the repository root:

    .venv/bin/python bench/app_browser.py [--runs 15] [--rounds 3] [--data-dir DIR]

Each round starts a fresh server. Asserts nothing. Prints each round and then the medians
over the rounds with the machine's load average (1 min) before and after; the last line is
one JSON object (milliseconds, seconds).
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "browser"))

from browser_env import find_chromium, missing_browser  # noqa: E402
from conftest import Server, free_port, server_env  # noqa: E402
from shaper_page import READY, slider  # noqa: E402

INSTRUMENT = """() => {
  const q = window.__q = {event: 0, readout: 0, draw: 0};
  for (const t of ['keydown', 'click', 'change'])
    document.addEventListener(t, () => { q.event = performance.now(); }, true);
  const ro = document.querySelector('.qftlab-readout').parentElement;
  new MutationObserver(() => { q.readout = performance.now(); })
    .observe(ro, {childList: true, subtree: true, characterData: true});
  const draw = CanvasRenderingContext2D.prototype.drawImage;
  CanvasRenderingContext2D.prototype.drawImage = function (...a) {
    if (this.canvas.closest('.jupyter-matplotlib-canvas-div')) q.draw = performance.now();
    return draw.apply(this, a);
  };
}"""
DONE = "() => window.__q.readout > window.__q.event && window.__q.draw > window.__q.event"
#: the first readout mutation and the last picture after the event
LAT = "() => [window.__q.readout - window.__q.event, window.__q.draw - window.__q.event]"
FIRST_READOUT = """() => {
  const q = window.__q;
  const ro = document.querySelector('.qftlab-readout').parentElement;
  q.first = 0;
  new MutationObserver(() => { if (!q.first) q.first = performance.now(); })
    .observe(ro, {childList: true, subtree: true, characterData: true});
}"""


def measure(page, action, runs):
    """Latencies (ms) to readout and to chart of ``action(k)`` for k in range(runs)."""
    out = []
    for k in range(runs):
        page.evaluate("() => { window.__q.first = 0; }")
        action(k)
        page.wait_for_function(DONE, timeout=60_000)
        # a later picture of the same action counts (the chart is drawn after the readout)
        page.wait_for_timeout(150)
        r, c = page.evaluate(LAT)
        first = page.evaluate("() => window.__q.first - window.__q.event")
        out.append((first if first > 0 else r, c))
    return out


def stats(vals):
    r = [v[0] for v in vals]
    c = [v[1] for v in vals]
    return {"readout_median_ms": round(statistics.median(r), 1), "readout_max_ms": round(max(r), 1),
            "chart_median_ms": round(statistics.median(c), 1), "chart_max_ms": round(max(c), 1)}


def _kernels(srv) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(srv.proc.pid)], capture_output=True, text=True)
    return [int(x) for x in out.stdout.split()]


def _cpu_s(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return -1.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_preheated(srv, exclude=(), timeout=120.0):
    """Until the server holds exactly one kernel besides ``exclude`` (the pages' kernels, not
    culled yet): the pooled one, and it has used no CPU for a second (it has run the page's
    cell)."""
    deadline = time.monotonic() + timeout
    last, still = None, 0
    while time.monotonic() < deadline:
        k = [pid for pid in _kernels(srv) if pid not in exclude]
        cpu = _cpu_s(k[0]) if len(k) == 1 else None
        still = still + 1 if cpu is not None and cpu == last else 0
        last = cpu
        if still >= 4:
            return
        time.sleep(0.25)
    raise RuntimeError("no preheated kernel became ready")


def one_round(pw, data_src: Path, runs: int) -> dict:
    result = {}
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp)
        for name in ("paper.json", "design.json"):
            shutil.copy(data_src / name, data / name)
        port = free_port()
        srv = Server([sys.executable, "-m", "qftlab.app", "--port", str(port), "--no-browser",
                      "--data-dir", str(data)], server_env(data))
        browser = pw.chromium.launch(executable_path=find_chromium(), headless=True)
        t_launch = time.monotonic()
        srv.start(lambda s: "port bound" in s.output or "listening on" in s.output)
        t_bound = time.monotonic()
        while "listening on" not in srv.output:
            if srv.proc.poll() is not None or time.monotonic() - t_launch > 120:
                raise RuntimeError(f"server never said it listens:\n{srv.output}")
            time.sleep(0.05)
        t_up = time.monotonic()
        result["launch_to_bound_s"] = round(t_bound - t_launch, 2)
        result["launch_to_listening_s"] = round(t_up - t_launch, 2)
        try:
            # the pooled kernel, which the first page takes: it lives on until it is culled,
            # while the pool refills (the first page's request starts the refill)
            pages = set(_kernels(srv))
            context = browser.new_context(viewport={"width": 1280, "height": 800})
            page = context.new_page()
            page.goto(f"http://127.0.0.1:{port}/", timeout=120_000)
            page.wait_for_function(READY, timeout=120_000)
            result["first_page_s"] = round(time.monotonic() - t_up, 2)
            result["launch_to_first_page_s"] = round(time.monotonic() - t_launch, 2)
            context.close()
            wait_preheated(srv, exclude=pages)
            context = browser.new_context(viewport={"width": 1280, "height": 800})
            page = context.new_page()
            t0 = time.monotonic()
            page.goto(f"http://127.0.0.1:{port}/", timeout=120_000)
            page.wait_for_function(READY, timeout=120_000)
            result["preheated_page_s"] = round(time.monotonic() - t0, 2)
            page.wait_for_timeout(1000)
            page.evaluate(INSTRUMENT)
            page.evaluate(FIRST_READOUT)
            handle = slider(page, "kd")
            handle.focus()
            result["key"] = stats(measure(
                page, lambda k: handle.press("ArrowUp" if k % 2 else "ArrowDown"), runs))
            mu = page.get_by_role("spinbutton", name="|T| ≤", exact=True)

            def spec(k):
                mu.fill(f"{1.21 + 0.01 * k:.2f}")  # a new limit each time: new bounds
                mu.press("Enter")

            result["spec_edit"] = stats(measure(page, spec, max(3, runs // 2)))
            result["joint_switch"] = stats(measure(
                page, lambda k: page.get_by_role("button", name=f"joint {2 - k % 2}",
                                                 exact=True).click(), max(4, runs // 2)))
        finally:
            browser.close()
            srv.stop()
    return result


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=15, help="key presses per round")
    ap.add_argument("--rounds", type=int, default=3, help="fresh servers")
    ap.add_argument("--data-dir", default=str(REPO / "data"),
                    help="folder with the paper.json and design.json to serve (copied)")
    args = ap.parse_args(argv)
    reason = missing_browser()
    if reason:
        print(reason, file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    load0 = os.getloadavg()[0]
    rounds = []
    with sync_playwright() as pw:
        for k in range(args.rounds):
            r = one_round(pw, Path(args.data_dir), args.runs)
            rounds.append(r)
            print(f"round {k + 1}: {json.dumps(r)}", flush=True)
    load1 = os.getloadavg()[0]
    med = {key: round(statistics.median(r[key] for r in rounds), 2)
           for key in ("first_page_s", "preheated_page_s", "launch_to_bound_s",
                       "launch_to_listening_s", "launch_to_first_page_s")}
    for key in ("key", "spec_edit", "joint_switch"):
        med[key] = {m: round(statistics.median(r[key][m] for r in rounds), 1)
                    for m in rounds[0][key]}
    med["load_average_1min"] = [round(load0, 2), round(load1, 2)]
    med["rounds"] = len(rounds)
    print(f"medians over {len(rounds)} rounds (load average {load0:.2f} before, {load1:.2f} "
          f"after, {os.cpu_count()} cores):")
    print(f"page usable: {med['first_page_s']} s (first page, from the server's 'listening on' "
          f"line), {med['preheated_page_s']} s (a page opened with the preheated kernel ready)")
    print(f"server start: 'port bound' {med['launch_to_bound_s']} s, 'listening on' "
          f"{med['launch_to_listening_s']} s, first page usable "
          f"{med['launch_to_first_page_s']} s after launching python -m qftlab.app")
    for key, what in (("key", "arrow key on kd"), ("spec_edit", "|T| limit edited"),
                      ("joint_switch", "joint switch")):
        s = med[key]
        print(f"{what}: readout {s['readout_median_ms']} ms (max {s['readout_max_ms']}), "
              f"chart {s['chart_median_ms']} ms (max {s['chart_max_ms']})")
    print(json.dumps(med))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
