"""What the browser tests and scripts/screenshots.py share: launching Debian's Chromium through Playwright
(no `playwright install`), signing in, the runs every view needs, and the list of views.

The views are found, not listed by hand where they can be: the header's tabs of each role give every
top-level view (new views show up in the layout tests and the screenshots by being in the header).
"""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SIZES = {"1024x768": (1024, 768), "1440x900": (1440, 900)}
LANGUAGES = ("en", "zh")

#: A procedure QA adds for the tests: limits no real probe meets, so the simulated probe's run FAILs
#: (verification errors over the limit). Operators cannot send limits: only a procedure sets them.
FAILING_PROCEDURE = "test-tight-limits"
FAILING_PROCEDURE_TOML = f"""
name = "{FAILING_PROCEDURE}"
version = 1
description = "tests: the production poses with limits no probe meets"
calibration = "yan2017-36"
verification = ["verify-production"]
model = "yan2017"
samples_per_pose = 64

[decision]
max_inclination_error_deg = 0.002
max_toolface_error_deg = 0.002

[instructions]
fail = "Remount the probe and run it again. If it fails a second time, set it aside and call QA."
fail_zh = "重新安装探管并再次运行。如第二次仍不合格，请将其放在一边并联系质量部门。"
"""


@pytest.fixture(scope="module")
def browser():
    """One headless Chromium for a test module (Debian's, started with the flags this machine needs)."""
    playwright_api = pytest.importorskip("playwright.sync_api")
    with playwright_api.sync_playwright() as p:
        chromium = launch(p)
        try:
            yield chromium
        finally:
            chromium.close()


def launch(playwright):
    return playwright.chromium.launch(executable_path=CHROMIUM, args=FLAGS)


def chromium_available() -> bool:
    return Path(CHROMIUM).exists()


def sign_in(page, server, role: str) -> None:
    page.goto(server.url + "/#/signin")
    page.wait_for_selector("#signin-form")
    page.fill("#signin-name", role)
    page.fill("#signin-password", server.passwords[role])
    page.click("#signin-submit")
    page.wait_for_selector("#sign-out:not([hidden])")


def set_language(page, code: str) -> None:
    page.click(f'[data-lang="{code}"]')
    page.wait_for_function(f"() => document.documentElement.lang === '{'zh-CN' if code == 'zh' else 'en'}'")


def wait_idle(server, stand: str, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while server.get(f"/api/stands/{stand}/status", "operator").json()["active_run_id"] is not None:
        assert time.monotonic() < deadline, f"stand {stand} stayed busy"
        time.sleep(0.1)


def completed_run(server, stand: str, procedure: str | None = None, role: str = "operator") -> dict:
    """A run on `stand` with its simulated probe, to the end (procedure: e.g. FAILING_PROCEDURE)."""
    wait_idle(server, stand)
    body = {"stand_id": stand, "probe_serial": server.probe_serials[stand]}
    if procedure:
        body["procedure"] = procedure
    response = server.post("/api/runs", role, json=body)
    assert response.status_code == 201, response.text
    return server.wait_for_run(response.json()["id"], timeout_s=60)


def fail_run(server, stand: str = "sim-1") -> dict:
    added = server.post("/api/procedures", "qa", json={"toml": FAILING_PROCEDURE_TOML})
    assert added.status_code in (201, 409), added.text  # 409: an earlier test added it to this server
    run = completed_run(server, stand, FAILING_PROCEDURE)
    assert run["state"] == "completed" and run["certificates"][0]["result"] == "fail", run["state"]
    return run


def header_views(page) -> list[str]:
    """The hash of every view in the header's tabs that the signed-in role sees."""
    return page.eval_on_selector_all("#tabs a[href^='#/']",
                                     "links => links.filter(a => !a.hidden).map(a => a.getAttribute('href'))")


def page_overflow(page) -> dict:
    """How far the page is wider than the window (0 = no sideways scroll)."""
    return page.evaluate("""() => ({scroll: document.documentElement.scrollWidth, inner: window.innerWidth,
        body: document.body.scrollWidth})""")


def small_targets(page) -> list[str]:
    """Visible buttons, button-links, inputs and selects less than 44 px tall or wide."""
    return page.evaluate("""() => {
      const small = [];
      for (const el of document.querySelectorAll('button, a.button, input:not([type=hidden]), select, #tabs a')) {
        const r = el.getBoundingClientRect();
        if (r.width === 0 && r.height === 0) continue;  // hidden
        if (r.height < 44 || r.width < 44) small.push(`${el.tagName.toLowerCase()}#${el.id || ''}.${el.className} ${Math.round(r.width)}x${Math.round(r.height)} "${(el.innerText || el.value || '').slice(0, 30)}"`);
      }
      return small;
    }""")


def run_hash(run_id: int) -> str:
    return f"#/run/{run_id}"


def slug(hash_: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", hash_.lower()).strip("-") or "home"
