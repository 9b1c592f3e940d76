"""The QA workspace's views in headless Chromium (Debian's chromium through Playwright) at 1024×768 and
1440×900: runs (filters, run <-> certificate links), a stand's health page, the audit log, the admin
views (add a user, a token shown once and revoked), no sideways scroll, no page errors."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.api_fixtures import finished_run, server  # noqa: F401

playwright_api = pytest.importorskip("playwright.sync_api")
CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SIZES = [(1024, 768), (1440, 900)]
pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium (scripts/setup)")


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        try:
            yield chromium
        finally:
            chromium.close()


def signed_in_page(browser, server, name: str, size, lang: str = "en"):
    context = browser.new_context(locale="en-US", viewport={"width": size[0], "height": size[1]})
    context.add_init_script(f"localStorage.setItem('rig.lang', '{lang}')")
    page = context.new_page()
    page.errors = []
    page.on("pageerror", lambda error: page.errors.append(str(error)))
    page.set_default_timeout(15000)
    page.goto(server.url + "/")
    page.fill("#signin-name", name)
    page.fill("#signin-password", server.passwords[name])
    page.click("#signin-submit")
    page.wait_for_selector("#sign-out:not([hidden])")
    return page


def fits(page) -> bool:
    return page.evaluate("document.documentElement.scrollWidth <= window.innerWidth")


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_every_qa_view_fits_without_sideways_scroll(server, finished_run, browser, size):
    page = signed_in_page(browser, server, "admin", size)
    cert_id = finished_run["certificates"][0]["id"]
    for hash_, ready in (("#/runs", "#runs-table"), ("#/stand/sim-1", "#trend-charts svg"),
                         ("#/audit", "#audit-table"), ("#/admin", "#users-table"),
                         (f"#/certificate/{cert_id}", "#run-link"), ("#/fleet", '#fleet svg[data-coefficient="b1"]')):
        page.goto(f"{server.url}/{hash_}")
        page.wait_for_selector(ready)
        assert fits(page), (hash_, size)
    assert page.errors == []
    page.context.close()


def test_runs_link_to_certificates_and_back(server, finished_run, browser):
    page = signed_in_page(browser, server, "qa", SIZES[0])
    page.goto(f"{server.url}/#/runs")
    page.wait_for_selector("#stand-summaries .summary-card .last-run")
    assert page.locator('#stand-summaries [data-stand="sim-1"] .last-run').inner_text().strip() != ""
    page.select_option("#runs-state", "completed")
    page.click("#runs-search")
    row = page.locator(f'#runs-table tr[data-run="{finished_run["id"]}"]')
    row.wait_for()
    number = finished_run["certificates"][0]["number"]
    row.locator(".certificate-link").click()
    page.wait_for_url(re.compile(r".*#/certificate/\d+$"))
    assert page.locator("#certificate-number").inner_text() == number
    assert "lang=en" in page.locator("#pdf-link").get_attribute("href")
    page.click("#run-link")
    page.wait_for_url(re.compile(rf".*#/run/{finished_run['id']}$"))
    # QA sees the audit tab but not the admin tab
    assert page.locator('#tabs a[data-view="audit"]').is_visible()
    assert not page.locator('#tabs a[data-view="admin"]').is_visible()
    page.goto(f"{server.url}/#/audit")
    page.select_option("#audit-action", "run.start")
    page.click("#audit-search")
    page.wait_for_function("() => [...document.querySelectorAll('#audit-table tbody tr')].length > 0 && "
                           "[...document.querySelectorAll('#audit-table tbody td.mono')].every((td, i) => "
                           "i % 2 === 1 || td.textContent === 'run.start')")
    assert page.errors == []
    page.context.close()


def test_admin_adds_a_user_and_a_token_shown_once(server, browser):
    page = signed_in_page(browser, server, "admin", SIZES[1])
    page.goto(f"{server.url}/#/admin")
    page.wait_for_selector("#users-table")
    page.fill("#new-user-name", "ui-olga")
    page.select_option("#new-user-role", "operator")
    page.click("#add-user button[type=submit]")
    secret = page.locator("#admin-users #secret-once .secret-value")
    secret.wait_for()
    assert len(secret.inner_text()) >= 10
    user_row = page.locator('#users-table tr[data-user="ui-olga"]')
    user_row.wait_for()
    user_row.locator('[data-action="tokens"]').click()
    page.fill("#token-label", "line PC")
    page.click("#create-token button[type=submit]")
    token = page.locator("#admin-tokens #secret-once .secret-value")
    token.wait_for()
    assert len(token.inner_text()) > 20
    page.locator("#tokens-table tbody tr").first.get_by_role("button").click()
    page.wait_for_selector("#tokens-table .status-revoked")
    user_row.locator('[data-action="toggle"]').click()
    page.wait_for_selector('#users-table tr[data-user="ui-olga"] .status-revoked')
    user_row = page.locator('#users-table tr[data-user="ui-olga"]')
    user_row.locator('[data-action="password"]').click()
    page.wait_for_selector("#admin-users #secret-once")
    assert page.locator("#procedures-empty, #procedures-table").count() == 1
    assert page.errors == []
    page.context.close()
