"""Where the browser tests find Playwright and Chromium, and what they do when they cannot."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

INSTALL_HINT = ("install Chromium (`apt-get install chromium`, or set QFTLAB_CHROMIUM to a "
                "Chrome/Chromium binary) and Playwright (`pip install -r environment.txt`); "
                "QFTLAB_REQUIRE_BROWSER=1 turns this skip into a failure")


def require_browser() -> bool:
    return os.environ.get("QFTLAB_REQUIRE_BROWSER", "") not in ("", "0")


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome binary, or None."""
    env = os.environ.get("QFTLAB_CHROMIUM")
    if env:
        return env if Path(env).is_file() else None
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def missing_browser() -> str | None:
    """Why the browser tests cannot run here, or None when they can."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "Playwright is not installed: " + INSTALL_HINT
    if find_chromium() is None:
        return "Chromium not found: " + INSTALL_HINT
    return None


def skip_or_fail(reason: str):
    if require_browser():
        pytest.fail(f"QFTLAB_REQUIRE_BROWSER=1 but {reason}", pytrace=False)
    pytest.skip(reason)
