"""The loop shaper served as a web page (Voilà).

``python -m qftlab.app [--port N] [--ip IP] [--no-browser] [--data-dir DIR] [--cull-idle S]
[--no-preheat]`` serves the interactive loop shaper of :mod:`qftlab.interactive` for the
joints of ``design.json``'s problem as a standalone page: the joint selector, the sliders,
the live Nichols chart with the bounds, the readout, the spec panel and the buttons, with no
code cells. It listens on 127.0.0.1 only unless ``--ip`` says otherwise, prints where it
listens, and stops cleanly on Ctrl-C (its kernels are shut down with it).

The page is the notebook ``loop_shaper_app.ipynb`` shipped beside this module; its one code
cell calls :func:`qftlab.app_page.build_shaper`, which builds the joints' problems from
``design.json`` in the page's kernel. This module, the server, imports neither the QFT
engine nor python-control, so it binds its port about 2 s sooner. "Save" writes
``design.json`` into the data folder, which is ``--data-dir`` or the ``QFTLAB_DATA_DIR``
environment variable or the repository's ``data/`` (:func:`data_folder`).

One kernel is kept preheated (Voilà's pool: it has run the page's cell before the page is
opened), so that a page opens in about a second; kernels of closed pages are culled after
``--cull-idle`` seconds, and a kernel handed to a page that has not connected yet gets the
same time to connect (:func:`_kernel_manager_class`). With preheating the app prints its
"listening on" line (and opens the browser) once that first kernel has run the page's cell,
so the first page is as quick as the next; until then it prints that it is preparing the
page (the port is already bound, a page opened then waits for that kernel).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from pathlib import Path

from . import _validate as V
from . import io as qio

__all__ = ["APP_NOTEBOOK", "CULL_IDLE", "DATA_ENV", "POOL_REFILL_S", "READY_TIMEOUT_S",
           "data_folder", "main", "voila_argv"]

#: the notebook Voilà serves (one code cell: :func:`qftlab.app_page.build_shaper`)
APP_NOTEBOOK = Path(__file__).with_name("loop_shaper_app.ipynb")
#: environment variable naming the data folder (read by :mod:`qftlab.io` and the kernel)
DATA_ENV = "QFTLAB_DATA_DIR"
#: seconds after which the idle kernel of a closed page is shut down
CULL_IDLE = 60.0
#: seconds after a preheated kernel is taken before the next one is started
POOL_REFILL_S = 5.0
#: seconds the app waits for its first preheated kernel before it says it listens anyway
READY_TIMEOUT_S = 45.0


def data_folder(data_dir=None) -> Path:
    """The data folder the app reads and saves in: ``data_dir``, else ``$QFTLAB_DATA_DIR``,
    else the repository's ``data/``.

    Parameters
    ----------
    data_dir : str or pathlib.Path, optional
        An existing folder.

    Returns
    -------
    pathlib.Path
    """
    if data_dir is None:
        data_dir = os.environ.get(DATA_ENV) or qio.DATA_DIR
    if not isinstance(data_dir, (str, Path)):
        raise TypeError(f"data_dir must be a str or pathlib.Path, got {type(data_dir).__name__}")
    path = Path(data_dir)
    if not path.is_dir():
        raise ValueError(f"data_dir {str(path)!r} is not a folder; create it or pass another")
    return path


def _kernel_manager_class():
    """Voilà's kernel manager with a cull rule that a preheated kernel survives.

    A kernel that no page has connected to is culled only after it has gone the whole idle
    timeout without a connection since the culler first saw it outside Voilà's pool: a
    pooled kernel handed to a page has been idle since it was ready, and the default rule
    could shut it down before the page's websocket connects. Once a page has connected, the
    default rule applies (idle, no connection).
    """
    # the web server: optional (pip install voila), needed only to serve
    from voila.configuration import VoilaConfiguration

    base = VoilaConfiguration().multi_kernel_manager_class

    class AppKernelManager(base):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self._connected_once = set()
            self._unconnected_since = {}

        def notify_connect(self, kernel_id):
            self._connected_once.add(kernel_id)
            self._unconnected_since.pop(kernel_id, None)
            return super().notify_connect(kernel_id)

        async def cull_kernel_if_idle(self, kernel_id):
            kernel = self._kernels.get(kernel_id)
            if (kernel is not None and kernel_id not in self._connected_once
                    and getattr(kernel, "execution_state", None) != "dead"):
                first = self._unconnected_since.setdefault(kernel_id, time.monotonic())
                if time.monotonic() - first <= self.cull_idle_timeout:
                    return None
            return await super().cull_kernel_if_idle(kernel_id)

        async def shutdown_kernel(self, kernel_id, *args, **kwargs):
            self._connected_once.discard(kernel_id)
            self._unconnected_since.pop(kernel_id, None)
            return await super().shutdown_kernel(kernel_id, *args, **kwargs)

    return AppKernelManager


def voila_argv(port: int, ip: str = "127.0.0.1", open_browser: bool = True,
               cull_idle: float = CULL_IDLE, preheat: bool = True) -> list[str]:
    """Voilà's command line for serving the app notebook on ``ip:port`` (exactly that port).

    Parameters
    ----------
    port : int
    ip : str
    open_browser : bool
    cull_idle : float
        Seconds after which the kernel of a closed page (idle, no connection) is shut down;
        Voilà's own shutdown request on closing a tab is not relied on (it is refused when
        the page holds no XSRF cookie). A kernel with a page still connected is never culled,
        nor one handed to a page that has not connected yet for ``cull_idle`` seconds (see
        :func:`main`, which serves with that rule).
    preheat : bool
        Keep one kernel that has already run the page's cell ready for the next visitor
        (Voilà's kernel pool; refilled :data:`POOL_REFILL_S` after it is taken, so that the
        refill does not compete with the page being loaded).
    """
    if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
        raise ValueError(f"port must be an integer in 1..65535, got {port!r}")
    if not isinstance(ip, str) or not ip:
        raise ValueError(f"ip must be a non-empty address string, got {ip!r}")
    cull_idle = V.real(cull_idle, "cull_idle", positive=True, unit="(s)")
    V.instance(preheat, bool, "preheat", "True or False")
    interval = max(1, int(cull_idle // 3))
    argv = [str(APP_NOTEBOOK), f"--port={port}", f"--Voila.ip={ip}", "--Voila.port_retries=0",
            "--theme=light", "--VoilaConfiguration.show_tracebacks=True",
            f"--MappingKernelManager.cull_idle_timeout={int(math.ceil(cull_idle))}",
            f"--MappingKernelManager.cull_interval={interval}",
            "--MappingKernelManager.cull_connected=False"]
    if preheat:
        argv += ["--VoilaConfiguration.preheat_kernel=True",
                 "--VoilaConfiguration.default_pool_size=1",
                 f"--VoilaKernelManager.fill_delay={POOL_REFILL_S:g}"]
    if not open_browser:
        argv.append("--no-browser")
    return argv


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m qftlab.app",
        description="Serve the QFT loop shaper (the joints of design.json's problem) as a web "
                    "page.")
    ap.add_argument("--port", type=int, default=8866, help="port to listen on (default 8866)")
    ap.add_argument("--ip", default="127.0.0.1",
                    help="address to bind (default 127.0.0.1: this machine only)")
    ap.add_argument("--no-browser", action="store_true", help="do not open a browser")
    ap.add_argument("--cull-idle", type=float, default=CULL_IDLE, metavar="SECONDS",
                    help="shut down the kernel of a closed page after this many idle seconds "
                         f"(default {CULL_IDLE:g})")
    ap.add_argument("--data-dir", default=None,
                    help="folder read for paper.json/design.json and written by 'save' "
                         f"(default ${DATA_ENV} or the repository's data/)")
    ap.add_argument("--no-preheat", action="store_true",
                    help="start each page's kernel when the page is opened (slower pages, one "
                         "kernel fewer while idle)")
    return ap


def main(argv=None) -> int:
    """Command-line entry: serve the app until Ctrl-C; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        folder = data_folder(args.data_dir).resolve()
        preheat = not args.no_preheat
        # with preheating the app opens the browser itself, once the page is ready
        vargv = voila_argv(args.port, args.ip, open_browser=not (args.no_browser or preheat),
                           cull_idle=args.cull_idle, preheat=preheat)
    except (TypeError, ValueError) as exc:
        print(f"qftlab.app: {exc}", file=sys.stderr)
        return 2
    if not APP_NOTEBOOK.is_file():
        print(f"qftlab.app: the app notebook {APP_NOTEBOOK} is missing", file=sys.stderr)
        return 2
    # the kernel Voilà starts inherits the environment: it reads and saves in this folder
    os.environ[DATA_ENV] = str(folder)
    os.environ.setdefault("MPLBACKEND", "Agg")

    # the web server: optional (pip install voila), needed only to serve, not to import
    import tornado.ioloop
    from traitlets.config import Config
    from voila.app import Voila

    host = f"[{args.ip}]" if ":" in args.ip else args.ip
    url = f"http://{host}:{args.port}/"

    loop = tornado.ioloop.IOLoop.current()
    announced = []

    def announce(note=""):
        if announced:
            return
        announced.append(True)
        print(f"qftlab loop shaper listening on {url} (data folder {folder}){note}; "
              "Ctrl-C stops it", flush=True)
        if preheat and not args.no_browser:
            app.launch_browser()

    def started():
        # runs once the server's loop is up, i.e. after the port is bound
        if not preheat or announced:
            announce()
            return
        # no address yet: a page opened now would wait for the kernel; the address comes
        # with "listening on", once a page is ready within about two seconds
        print(f"qftlab loop shaper: port bound ({args.port} on {args.ip}), preparing the page "
              "(a kernel runs its cell); its address follows when it is ready ...", flush=True)
        loop.call_later(READY_TIMEOUT_S, announce,
                        f" (the page's kernel is not ready after {READY_TIMEOUT_S:g} s; a page "
                        "waits for it)")
        ticker.start()

    renders = []

    def poll():
        # Voilà's pool (0.5): {notebook: [task -> {"task": the notebook's run, ...}]}; a
        # kernel taken by a page leaves the pool, its run stays in ``renders``
        if announced:
            ticker.stop()
            return
        for pool in getattr(app.kernel_manager, "_pools", {}).values():
            for item in pool:
                if not item.done():
                    continue
                if item.cancelled() or item.exception() is not None:
                    announce(" (the page's kernel failed to start)")
                    return
                run = item.result().get("task")
                if run is not None and run not in renders:
                    renders.append(run)
        if any(run.done() for run in renders):
            announce()

    ticker = tornado.ioloop.PeriodicCallback(poll, 100)
    loop.add_callback(started)
    config = Config()
    config.VoilaConfiguration.multi_kernel_manager_class = _kernel_manager_class()
    app = Voila(config=config)
    app.initialize(vargv)
    # Ctrl-C stops the loop between callbacks, as Voilà's SIGTERM does, rather than by
    # Python's KeyboardInterrupt raised wherever the server happens to be (e.g. inside a
    # kernel start while the pool refills), which can leave a future that the shutdown
    # then awaits unresolved
    def on_ctrl_c(sig, frame):
        signal.signal(signal.SIGINT, signal.default_int_handler)  # a 2nd Ctrl-C interrupts
        app._handle_signal_stop(sig, frame)

    signal.signal(signal.SIGINT, on_ctrl_c)
    app.start()  # returns after Ctrl-C / SIGTERM, kernels shut down
    print("qftlab loop shaper stopped", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
