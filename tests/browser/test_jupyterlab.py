"""Notebook 05 opened in JupyterLab, run up to the loop shaper, renders a live widget."""

import json
import re
import shutil
import signal
import sys

import pytest
from conftest import Server, free_port, port_open, server_env
from shaper_page import READOUT, press, readout

from qftlab.io import REPO_ROOT

pytestmark = pytest.mark.browser

NOTEBOOK = "05-loop-shaping.ipynb"
#: Run All of notebook 05 (the committed design study read, the two loops' designs rebuilt,
#: prefilters, step envelopes) on a loaded 2-core machine
RUN_ALL_MS = 600_000
KERNEL_IDLE = ("() => { const w = window.jupyterapp && window.jupyterapp.shell.currentWidget;"
               " const k = w && w.sessionContext && w.sessionContext.session"
               " && w.sessionContext.session.kernel;"
               " return !!k && k.status === 'idle' && w.sessionContext.isReady; }")


@pytest.fixture()
def lab(browser, tmp_path, data_dir):
    """JupyterLab on a free local port, on a copy of notebook 05 (autosave never touches the
    committed one), with data (the committed paper.json, design.json and design study) and
    figures going to temporary folders."""
    root = tmp_path / "root"
    root.mkdir()
    # the committed design study, as a fresh clone has it (without it, cell 9 re-runs the
    # whole study: about 5 minutes of the suite's CI time)
    for name in ("design_study.csv", "design_study_meta.json"):
        shutil.copy(REPO_ROOT / "data" / name, data_dir / name)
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
    srv.data_dir = data_dir
    srv.start(lambda s: port_open(port))
    try:
        yield srv
    finally:
        srv.stop(sig=signal.SIGTERM)


def _menu(page, top, entry):
    page.locator(".lm-MenuBar-item", has_text=re.compile(rf"^{top}$")).click()
    page.locator(".lm-Menu-item:visible", has_text=re.compile(rf"^{re.escape(entry)}")).first.click()


def test_run_all_of_notebook_05_ends_on_the_optimum_in_jupyterlab(page, lab):
    """Open notebook 05, wait for its kernel, clear the committed outputs and Run All: the
    shaper renders live, and once the kernel is idle it shows the optimum that the notebook
    computed and wrote to design.json (kp, ki, kd and every margin met), because the cell
    that calls ``shaper.start_from("optimum")`` loads it whole; a key on K still reaches the
    kernel.

    Fails if JupyterLab cannot render the shaper's widgets (ipywidgets, ipympl or anywidget
    extension missing), or on the issue's mixed state after Run All (K, T1 of the optimum,
    T2 = 0.116 of the published PID, 100 rad/s red), which came from the browser sending
    rounded slider values back while the cells ran."""
    page.goto(lab.url)
    page.locator(".jp-Notebook .jp-Cell").first.wait_for()
    page.wait_for_function(KERNEL_IDLE, timeout=RUN_ALL_MS)
    _menu(page, "Edit", "Clear Outputs of All Cells")
    assert page.locator(READOUT).count() == 0
    _menu(page, "Run", "Run All Cells")
    page.locator(READOUT).wait_for(timeout=RUN_ALL_MS)
    # the last cell's output is there and the kernel is idle: every cell has run
    page.locator(".jp-CodeCell").last.locator(".jp-OutputArea-output").first.wait_for(
        timeout=RUN_ALL_MS)
    page.wait_for_function(KERNEL_IDLE, timeout=RUN_ALL_MS)
    doc = json.loads((lab.data_dir / "design.json").read_text(encoding="utf-8"))
    rec = doc["loops"]["1"]
    page.locator(READOUT).scroll_into_view_if_needed()
    r = readout(page)
    for key in ("kp", "ki", "kd"):
        assert r[key] == pytest.approx(rec[key], rel=6e-5), key
    assert all(met for _, met, _ in r["margins"].values()), r["summary"]
    r2 = press(page, "kd", "ArrowUp")
    assert r2["kd"] > r["kd"] and r2["kp"] > r["kp"]
    assert page.locator(".jp-OutputArea-output[data-mime-type='application/vnd.jupyter.stderr']"
                        ).count() == 0
