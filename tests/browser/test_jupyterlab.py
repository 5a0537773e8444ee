"""Notebook 05 opened in JupyterLab, run up to the loop shaper, renders a live widget."""

import re
import shutil
import signal
import sys

import pytest
from conftest import Server, free_port, port_open, server_env
from shaper_page import READOUT, press, readout

from qftlab import paper
from qftlab.io import REPO_ROOT

pytestmark = pytest.mark.browser

NOTEBOOK = "05-loop-shaping.ipynb"
KERNEL_IDLE = ("() => { const w = window.jupyterapp && window.jupyterapp.shell.currentWidget;"
               " const k = w && w.sessionContext && w.sessionContext.session"
               " && w.sessionContext.session.kernel;"
               " return !!k && k.status === 'idle' && w.sessionContext.isReady; }")


@pytest.fixture()
def lab(browser, tmp_path, data_dir):
    """JupyterLab on a free local port, on a copy of notebook 05 (autosave never touches the
    committed one), with data and figures going to temporary folders."""
    root = tmp_path / "root"
    root.mkdir()
    shutil.copy(REPO_ROOT / "notebooks" / NOTEBOOK, root / NOTEBOOK)
    for sub in ("figures", "settings", "workspaces"):
        (tmp_path / sub).mkdir()
    env = server_env(data_dir, tmp_path / "figures")
    env["JUPYTERLAB_SETTINGS_DIR"] = str(tmp_path / "settings")
    env["JUPYTERLAB_WORKSPACES_DIR"] = str(tmp_path / "workspaces")
    port = free_port()
    srv = Server([sys.executable, "-m", "jupyterlab", "--no-browser", f"--port={port}",
                  "--ServerApp.ip=127.0.0.1", "--ServerApp.port_retries=0",
                  "--IdentityProvider.token=qftlab-test", f"--ServerApp.root_dir={root}",
                  "--LabApp.news_url=None", "--LabApp.extension_manager=readonly",
                  "--expose-app-in-browser", "--allow-root",
                  # server extensions the test does not use (faster start, no probing)
                  "--ServerApp.jpserver_extensions=jupyter_lsp=False",
                  "--ServerApp.jpserver_extensions=jupyter_server_terminals=False",
                  "--ServerApp.jpserver_extensions=voila.server_extension=False"], env)
    srv.url = f"http://127.0.0.1:{port}/lab/tree/{NOTEBOOK}?token=qftlab-test"
    srv.start(lambda s: port_open(port))
    try:
        yield srv
    finally:
        srv.stop(sig=signal.SIGTERM)


def _menu(page, top, entry):
    page.locator(".lm-MenuBar-item", has_text=re.compile(rf"^{top}$")).click()
    page.locator(".lm-Menu-item:visible", has_text=re.compile(rf"^{re.escape(entry)}")).first.click()


def test_notebook_05_renders_the_live_shaper_in_jupyterlab(page, lab):
    """Open notebook 05, wait for its kernel to be ready, clear the committed outputs, run the
    cells up to the shaper: the widget renders with the published G1 in the readout, and a key
    on the K slider changes it (the kernel is live, not a stale saved output).

    Fails if JupyterLab cannot render ipywidgets 8 views (extension mismatch), if the cells
    are run before the kernel is ready (the known cause of flaky first loads), or if the
    notebook's shaper cell errors."""
    page.goto(lab.url)
    page.locator(".jp-Notebook .jp-Cell").first.wait_for()
    page.wait_for_function(KERNEL_IDLE)
    _menu(page, "Edit", "Clear Outputs of All Cells")
    assert page.locator(READOUT).count() == 0
    cell = page.locator(".jp-CodeCell", has_text="interactive.loop_shaper(")
    cell.locator(".jp-InputPrompt").click()
    _menu(page, "Run", "Run All Above Selected Cell")
    page.wait_for_function(KERNEL_IDLE)
    cell.locator(".jp-InputPrompt").click()
    page.keyboard.press("Shift+Enter")
    page.locator(READOUT).wait_for()
    r = readout(page)
    g1 = paper.load().controllers[1]
    for key in ("kp", "ki", "kd"):
        assert r[key] == pytest.approx(getattr(g1, key), rel=6e-5), key
    assert not r["margins"][200.0][1]  # as the notebook's prose says: G1 misses 200 rad/s
    page.wait_for_function(KERNEL_IDLE)
    r2 = press(page, "K", "ArrowUp")
    assert r2["K"] > r["K"] and r2["kd"] > r["kd"]
    assert page.locator(".jp-OutputArea-output[data-mime-type='application/vnd.jupyter.stderr']"
                        ).count() == 0
