"""Browser fixtures: Debian's Chromium driven by Playwright, one local server per test.

The browser tests skip (with the way to install what is missing) when Playwright or Chromium
is absent; with ``QFTLAB_REQUIRE_BROWSER=1`` (set by ``.ci/run``) that is a failure instead.
Chromium is looked up as ``$QFTLAB_CHROMIUM``, then ``chromium``, ``chromium-browser``,
``google-chrome`` on the PATH (Playwright's own browser download is not used).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from browser_env import find_chromium, missing_browser, skip_or_fail

from qftlab.io import REPO_ROOT

#: servers and the kernel must come up within this (s); a page action waits at most WAIT_MS
START_TIMEOUT = 60.0
WAIT_MS = 30_000

@pytest.fixture(scope="module")
def browser():
    """A headless Chromium (one per test module, closed after it)."""
    reason = missing_browser()
    if reason:
        skip_or_fail(reason)
    from playwright.sync_api import expect, sync_playwright

    expect.set_options(timeout=WAIT_MS)
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=find_chromium(), headless=True)
        try:
            yield b
        finally:
            b.close()


class ConsoleLog:
    """JavaScript errors of a page: console messages of type error and uncaught exceptions."""

    def __init__(self, page):
        self.errors: list[str] = []
        page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda exc: self.errors.append(f"uncaught: {exc}"))


#: the Voila page template links the Font Awesome icon stylesheets from a CDN; the app uses no
#: icons, so they are answered with an empty stylesheet (no network needed, no load error)
ICON_CSS = "cdn.jsdelivr.net/npm/@fortawesome/fontawesome-free"


def new_page(browser, viewport=None, **context_options):
    """``(context, page)``: a fresh page; requests leaving 127.0.0.1 are recorded in
    ``page.external`` and refused (except the icon stylesheets, answered empty); JavaScript
    errors in ``page.console.errors``. Close the context when done."""
    context = browser.new_context(viewport=viewport or {"width": 1400, "height": 950},
                                  **context_options)
    pg = context.new_page()
    pg.set_default_timeout(WAIT_MS)
    pg.external = []

    def route(r):
        url = r.request.url
        if url.startswith(("http://127.0.0.1", "ws://127.0.0.1", "data:", "blob:")):
            return r.continue_()
        pg.external.append(url)
        if ICON_CSS in url:
            return r.fulfill(status=200, content_type="text/css", body="")
        return r.abort()

    context.route("**/*", route)
    pg.console = ConsoleLog(pg)
    return context, pg


@pytest.fixture()
def page(browser):
    """A fresh page of :func:`new_page` (1400 × 950), closed after the test."""
    context, pg = new_page(browser)
    try:
        yield pg
    finally:
        context.close()


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_open(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


class Server:
    """A server subprocess whose output is collected; started by :meth:`start`."""

    def __init__(self, argv, env, cwd=None):
        self.argv, self.env, self.cwd = argv, env, cwd
        self.lines: list[str] = []
        self.proc = None

    def start(self, ready, timeout=START_TIMEOUT):
        """Start and wait until ``ready(self)`` is true (no fixed sleep: polls every 50 ms)."""
        self.proc = subprocess.Popen(self.argv, env=self.env, cwd=self.cwd, text=True,
                                     stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT)
        threading.Thread(target=self._read, daemon=True).start()
        deadline = time.monotonic() + timeout
        while not ready(self):
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.output}")
            if time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"server not ready after {timeout} s:\n{self.output}")
            time.sleep(0.05)
        return self

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def stop(self, timeout=20.0, sig=signal.SIGINT) -> int:
        """Ctrl-C (SIGINT, as a person stops it) or ``sig``; returns the exit status. Still
        alive after ``timeout`` s: killed, and an AssertionError shows its last output."""
        if self.proc is None or self.proc.poll() is not None:
            return None if self.proc is None else self.proc.returncode
        self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"the server did not stop within {timeout:g} s of {sig!r} "
                                 f"and was killed; its last output:\n{self.output[-4000:]}"
                                 ) from None


def server_env(data_dir: Path, figures_dir: Path | None = None) -> dict:
    env = dict(os.environ, QFTLAB_DATA_DIR=str(data_dir), MPLBACKEND="Agg",
               PYTHONUNBUFFERED="1")
    if figures_dir is not None:
        env["QFTLAB_FIGURES_DIR"] = str(figures_dir)
    return env


@pytest.fixture()
def data_dir(tmp_path):
    """A temporary data folder holding copies of the committed paper.json and design.json."""
    d = tmp_path / "data"
    d.mkdir()
    for name in ("paper.json", "design.json"):
        shutil.copy(REPO_ROOT / "data" / name, d / name)
    return d


@pytest.fixture()
def app(browser, data_dir):
    """``python -m qftlab.app`` on a free local port, saving into the temporary data folder."""
    port = free_port()
    srv = Server([sys.executable, "-m", "qftlab.app", "--port", str(port), "--no-browser",
                  "--data-dir", str(data_dir)], server_env(data_dir))
    srv.url = f"http://127.0.0.1:{port}/"
    srv.port = port
    srv.data_dir = data_dir
    srv.start(lambda s: "listening on" in s.output)
    try:
        yield srv
    finally:
        srv.stop()
