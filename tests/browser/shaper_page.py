"""Reading the loop shaper as a person sees it in the browser: readout, chart, sliders."""

from __future__ import annotations

import math
import re

READOUT = ".widget-html:has-text('kp =')"
NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?|inf"
GREEN, RED = "#1a7f37", "#cf222e"


def readout(page) -> dict:
    """The readout: ``margins`` {omega: (margin dB, met)} as shown (sign and colour must agree),
    and the numbers ``K, T1, T2, kp, ki, kd`` and ``max_T``, parsed from the text shown."""
    loc = page.locator(READOUT)
    data = loc.evaluate(
        "e => ({text: e.innerText, rows: [...e.querySelectorAll('tr')].slice(1).map("
        "r => [...r.querySelectorAll('td')].map(td => [td.innerText, td.getAttribute('style')"
        " || '']))})")
    margins = {}
    for (w_txt, _), (m_txt, style) in data["rows"]:
        m = float(m_txt)
        met = GREEN in style
        assert met != (RED in style), f"margin at {w_txt} shown neither green nor red: {style}"
        assert met == (m >= 0 or math.isinf(m)), f"colour and sign disagree at ω = {w_txt}"
        margins[float(w_txt)] = (m, met)
    out = {"margins": margins, "text": data["text"]}
    for key in ("K", "T1", "T2", "kp", "ki", "kd"):
        out[key] = float(re.search(rf"\b{key} = ({NUMBER})", data["text"]).group(1))
    out["max_T"] = float(re.search(rf"max \|T\|.*?= ({NUMBER})", data["text"]).group(1))
    return out


def wait_readout_change(page, old_text: str) -> dict:
    """Wait (no fixed sleep) until the readout text differs from ``old_text``; return it."""
    from playwright.sync_api import expect

    expect(page.locator(READOUT)).not_to_have_text(old_text, use_inner_text=True)
    return readout(page)


def chart(page) -> bytes:
    """The chart as the screen shows it (PNG of the image element)."""
    return page.locator(".widget-image").screenshot()


def slider_handle(page, name: str):
    """The handle of slider ``name`` (``K``, ``T1``, ``T2``, ``a``) for keyboard input."""
    row = page.locator(".widget-slider").filter(
        has=page.locator("label.widget-label", has_text=re.compile(rf"^{re.escape(name)}$")))
    return row.locator(".noUi-handle")


def press(page, name: str, key: str) -> dict:
    """Press ``key`` on slider ``name`` (focused, as after a click or Tab) and wait for the
    kernel's new readout."""
    old = page.locator(READOUT).inner_text()
    handle = slider_handle(page, name)
    handle.focus()
    handle.press(key)
    return wait_readout_change(page, old)


def click(page, label: str, *, changes_readout=True) -> dict:
    """Click the button ``label`` and (optionally) wait for the readout to change."""
    old = page.locator(READOUT).inner_text()
    page.get_by_role("button", name=label, exact=True).click()
    return wait_readout_change(page, old) if changes_readout else readout(page)
