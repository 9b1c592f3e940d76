"""The browser UI in headless Chromium (Debian's /usr/bin/chromium, driven by Playwright; no download):
an operator signs in, scans a probe serial, watches the pose grid fill and sees PASS; QA opens the
certificate, downloads the PDF (checked with pdftotext); the Chinese UI renders real glyphs.
Screenshots go to tests/artifacts/ (git-ignored).

The pages have a Content-Security-Policy without 'unsafe-eval': a wait_for_function that polls must be
given a function ("() => ..."), which Playwright does not evaluate as a string; a bare expression is
refused by the page's policy."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from tests.api_fixtures import server  # noqa: F401

playwright_api = pytest.importorskip("playwright.sync_api")
CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = Path(__file__).parent / "artifacts"

pytestmark = pytest.mark.skipif(not Path(CHROMIUM).exists() or not shutil.which("pdftotext"),
                                reason="needs Debian's chromium and poppler-utils (scripts/setup installs them)")


@pytest.fixture
def browser():
    ARTIFACTS.mkdir(exist_ok=True)
    with playwright_api.sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        try:
            yield chromium
        finally:
            chromium.close()


def sign_in(page, server, name: str) -> None:
    page.goto(server.url + "/")
    page.fill("#signin-name", name)
    page.fill("#signin-password", server.passwords[name])
    page.click("#signin-submit")
    page.wait_for_selector("#sign-out:not([hidden])")


# The Chinese glyphs really render (not tofu): two different characters give different pixels,
# whereas a missing font draws the same empty box for both.
GLYPHS_DIFFER = """([a, b]) => {
  const font = getComputedStyle(document.body).fontFamily;
  const draw = (ch) => { const c = document.createElement('canvas'); c.width = 40; c.height = 40;
    const x = c.getContext('2d'); x.font = `32px ${font}`; x.fillText(ch, 2, 34);
    return Array.from(x.getImageData(0, 0, 40, 40).data).join(','); };
  return draw(a) !== draw(b);
}"""


def test_operator_runs_a_calibration_and_qa_downloads_the_certificate(server, browser, tmp_path):
    context = browser.new_context(locale="en-US", viewport={"width": 1366, "height": 900}, accept_downloads=True)
    page = context.new_page()
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.set_default_timeout(15000)
    sign_in(page, server, "operator")
    card = page.locator('[data-stand="sim-2"]')
    card.wait_for()
    serial = card.locator(".probe-hint").inner_text().strip()
    assert serial == server.probe_serials["sim-2"]
    page.screenshot(path=str(ARTIFACTS / "operator-stands.png"), full_page=True)

    card.get_by_role("button", name="Use this stand").click()
    assert page.locator("#stand").input_value() == "sim-2"
    page.locator("#serial").click()
    page.keyboard.type(serial, delay=5)  # as a barcode scanner: fast keystrokes, then Enter
    page.keyboard.press("Enter")
    page.wait_for_url(re.compile(r".*#/run/\d+$"))
    page.wait_for_function("() => document.querySelectorAll('.tile').length === 54")
    page.wait_for_function("() => document.querySelectorAll('.tile.done').length >= 10")
    page.screenshot(path=str(ARTIFACTS / "operator-run-progress.png"), full_page=True)
    verdict = page.locator("#verdict .verdict-word")
    verdict.wait_for(timeout=40000)
    assert verdict.inner_text() == "PASS"
    assert page.locator(".tile.done").count() == 54
    page.locator("#outcome svg.plot").first.wait_for()
    assert page.locator("#outcome svg.plot circle.dot").count() >= 18
    page.screenshot(path=str(ARTIFACTS / "operator-run-pass.png"), full_page=True)
    number = page.locator("#certificate-link").inner_text().split()[-1]
    page.click("#sign-out")
    page.wait_for_selector("#signin-form")

    sign_in(page, server, "qa")
    page.wait_for_url(re.compile(r".*#/qa$"))
    page.fill("#search-serial", serial)
    page.click("#search")
    page.locator("#certificate-table td a", has_text=number).click()
    page.wait_for_selector("#certificate-number")
    assert page.locator("#certificate-number").inner_text() == number
    assert "✓" in page.locator("#signature-check").inner_text()
    assert page.locator("svg.plot").count() == 2
    assert page.locator("#reissue").is_visible() and page.locator("#revoke").is_visible()
    page.screenshot(path=str(ARTIFACTS / "qa-certificate.png"), full_page=True)
    with page.expect_download() as download_info:
        page.click("#pdf-download")
    pdf_path = tmp_path / "certificate.pdf"
    download_info.value.save_as(pdf_path)
    text = subprocess.run(["pdftotext", str(pdf_path), "-"], capture_output=True, text=True, timeout=30).stdout
    assert number in text and serial in text
    with page.expect_download() as coefficients_info:
        page.click("#coefficients-download")
    coefficient_path = tmp_path / "probe.coef"
    coefficients_info.value.save_as(coefficient_path)
    assert coefficient_path.read_text().startswith("RIGCOEF 1")

    page.click('[data-lang="zh"]')
    page.wait_for_function("() => document.documentElement.lang === 'zh-CN'")
    page.wait_for_selector("#certificate-number")
    assert page.locator('#tabs a[data-view="qa"]').inner_text() == "证书"
    assert "签名" in page.locator("main").inner_text()
    assert page.evaluate(GLYPHS_DIFFER, ["标", "定"])
    page.screenshot(path=str(ARTIFACTS / "qa-certificate-zh.png"), full_page=True)
    page.goto(server.url + "/#/operator")
    page.wait_for_selector('[data-stand="sim-1"]')
    assert "开始标定" in page.locator("main").inner_text()
    page.screenshot(path=str(ARTIFACTS / "operator-stands-zh.png"), full_page=True)
    assert errors == []
    context.close()


def test_browser_language_is_the_default(server, browser):
    context = browser.new_context(locale="zh-CN")
    page = context.new_page()
    page.goto(server.url + "/")
    page.wait_for_selector("#signin-form")
    assert page.locator("#signin-submit").inner_text() == "登录"
    context.close()
