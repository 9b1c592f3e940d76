"""The operator's station in headless Chromium (issue 13), one test per defect the issue lists: a wrong or
bad serial is refused in words before any run exists; the chosen stand never changes by itself; the
verdict is unmistakable (state apart from decision, FAIL red with why and the tiles over the limit, next
steps, "Next probe"); the current pose by phase and the page following it; one right button per state,
abort in an in-page dialog with a reason; Chinese everywhere with dates in the chosen language."""

from __future__ import annotations

import re
import time

import pytest

from tests.api_fixtures import server  # noqa: F401
from tests.ui_fixtures import browser, chromium_available, fail_run, set_language, sign_in, wait_idle  # noqa: F401

playwright_api = pytest.importorskip("playwright.sync_api")
pytestmark = pytest.mark.skipif(not chromium_available(), reason="needs Debian's chromium (scripts/setup installs it)")


@pytest.fixture
def page(browser):
    context = browser.new_context(locale="en-US", viewport={"width": 1024, "height": 768})
    page = context.new_page()
    page.set_default_timeout(15000)
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.on("dialog", lambda dialog: (errors.append(f"browser dialog: {dialog.message}"), dialog.dismiss()))
    yield page
    context.close()
    assert errors == []


def runs_count(server) -> int:
    return len(server.get("/api/runs?limit=1000", "operator").json())


def expect_toast(page, text: str) -> None:
    page.wait_for_function("text => document.getElementById('toast').textContent === text", arg=text)


def choose_stand(page, stand: str) -> None:
    page.locator(f'[data-stand="{stand}"]').get_by_role("button").click()
    assert page.locator("#stand").input_value() == stand


def test_a_wrong_or_bad_serial_is_refused_in_words_and_nothing_is_created(server, page):
    wait_idle(server, "sim-1")
    sign_in(page, server, "operator")
    page.locator('[data-stand="sim-1"]').wait_for()
    before = runs_count(server)
    assert page.locator("#stand").input_value() == ""  # nothing is chosen for the operator
    page.locator("#serial").type(server.probe_serials["sim-1"], delay=2)
    page.keyboard.press("Enter")
    assert "Choose the stand" in page.locator("#start-error").inner_text() and runs_count(server) == before
    choose_stand(page, "sim-1")
    page.fill("#serial", "")
    page.locator("#serial").click()
    page.keyboard.type("B" * 64, delay=2)
    page.keyboard.press("Enter")
    error = page.locator("#start-error")
    error.wait_for()
    assert server.probe_serials["sim-1"] in error.inner_text() and "sim-1" in error.inner_text()
    assert page.url.endswith("#/operator") and runs_count(server) == before
    assert page.locator("#stand").input_value() == "sim-1"
    page.fill("#serial", "A" * 300)
    assert len(page.locator("#serial").input_value()) == 300  # never cut
    assert "300" in page.locator("#serial-error").inner_text() and page.locator("#start").is_disabled()
    page.press("#serial", "Enter")
    time.sleep(0.3)
    assert runs_count(server) == before


def test_the_chosen_stand_never_changes_by_itself(server, page):
    wait_idle(server, "sim-1")
    wait_idle(server, "sim-2")
    sign_in(page, server, "operator")
    page.locator('[data-stand="sim-1"]').wait_for()
    choose_stand(page, "sim-1")
    page.locator("#serial").type("SIM0", delay=5)
    other = server.post("/api/runs", "admin", json={"stand_id": "sim-1", "probe_serial": server.probe_serials["sim-1"]})
    assert other.status_code == 201, other.text
    before = runs_count(server)
    try:
        page.locator("#stand-note").wait_for(timeout=6000)  # the next poll of the stands (every 2 s)
        time.sleep(2.5)  # and one more
        assert page.locator("#stand").input_value() == "sim-1"
        assert "sim" in page.locator("#stand-note").inner_text().lower() and page.locator("#start").is_disabled()
        page.locator("#serial").type("0001", delay=5)
        page.press("#serial", "Enter")
        time.sleep(0.5)
        assert runs_count(server) == before and page.url.endswith("#/operator")
    finally:
        server.post(f"/api/runs/{other.json()['id']}/abort", "admin")
        server.wait_for_run(other.json()["id"])
    page.locator("#stand-note").wait_for(state="hidden", timeout=6000)
    assert page.locator("#stand").input_value() == "sim-1" and page.locator("#start").is_enabled()


def test_a_fail_is_red_says_why_marks_the_tiles_and_offers_the_next_probe(server, page):
    run = fail_run(server, "sim-1")
    sign_in(page, server, "operator")
    page.goto(f"{server.url}/#/run/{run['id']}")
    page.locator("#verdict.fail").wait_for()
    page.locator("#verdict-why .why-line").first.wait_for()
    assert page.locator("#run-state").inner_text() == "Completed"
    state_colour = page.eval_on_selector("#run-state", "el => getComputedStyle(el).backgroundColor")
    assert state_colour not in ("rgb(220, 250, 230)",)  # not the PASS green beside a FAIL
    assert page.locator("#run-decision").inner_text() == "FAIL"
    why = page.locator("#verdict-why").inner_text()
    assert re.search(r"(Inclination|Toolface) error up to \d\.\d{3}° exceeded the limit of ±0\.002° at \d+ "
                     r"verification poses: #\d", why), why
    over = page.locator('.tile.over[data-phase="verification"]')
    assert over.count() >= 1 and "°" in over.first.locator(".tile-error").inner_text()
    assert page.locator(".tile.over .tile-error .exceeded").count() >= 1
    assert page.locator('.tile.over[data-phase="calibration"]').count() == 0
    assert "call QA" in page.locator("#next-steps").inner_text()
    page.click("#next-probe")
    page.wait_for_url(re.compile(r".*#/operator/sim-1$"))
    page.locator('[data-stand="sim-1"]').wait_for()
    assert page.locator("#stand").input_value() == "sim-1" and page.locator("#serial").input_value() == ""
    assert page.evaluate("document.activeElement.id") == "serial"


def test_the_current_pose_by_phase_the_page_follows_it_and_live_angles(server, browser):
    context = browser.new_context(locale="en-US", viewport={"width": 1440, "height": 900})
    page = context.new_page()
    page.set_default_timeout(20000)
    wait_idle(server, "sim-2")
    sign_in(page, server, "operator")
    response = server.post("/api/runs", "operator", json={"stand_id": "sim-2", "probe_serial": server.probe_serials["sim-2"]})
    assert response.status_code == 201
    page.goto(f"{server.url}/#/run/{response.json()['id']}")
    page.evaluate("""() => { window.seen = []; new MutationObserver(() => {
        const label = document.getElementById('current-label'), angles = document.getElementById('live-angles');
        const stage = document.getElementById('current-stage');
        const tile = document.querySelector(`.tile[data-index="${document.getElementById('pose-grid').dataset.current}"]`);
        const r = tile && tile.getBoundingClientRect();
        if (label) window.seen.push({label: label.textContent, angles: angles.textContent, stage: stage.textContent,
          visible: !!r && r.top >= 0 && r.bottom <= innerHeight}); }).observe(document.body, {subtree: true, childList: true}); }""")
    page.locator("#verdict").wait_for(timeout=60000)
    seen = page.evaluate("window.seen")
    context.close()
    labels = {entry["label"] for entry in seen}
    assert any(re.fullmatch(r"Calibration \d+ / 36", label) for label in labels), labels
    assert any(re.fullmatch(r"Verification \d+ / 18", label) for label in labels), labels
    assert "Verification 18 / 18" in labels or "Verification 17 / 18" in labels
    assert any(entry["stage"] == "Moving" and entry["angles"] != "–" for entry in seen)
    # (the last pose's "Measured" comes as the page scrolls up to the verdict)
    late = [entry for entry in seen if entry["label"].startswith("Verification") and entry["stage"] != "Measured"]
    assert late and all(entry["visible"] for entry in late[-5:]), late[-5:]  # the page followed it below the fold


def test_one_right_button_per_state_and_abort_asks_a_reason_in_the_page(server, page):
    wait_idle(server, "sim-2")
    sign_in(page, server, "operator")
    response = server.post("/api/runs", "operator", json={"stand_id": "sim-2", "probe_serial": server.probe_serials["sim-2"]})
    run_id = response.json()["id"]
    page.goto(f"{server.url}/#/run/{run_id}")
    page.locator("#pause:visible").wait_for()
    assert not page.locator("#resume").is_visible() and not page.locator("#retry").is_visible()
    page.click("#pause")
    expect_toast(page, "Pausing after this pose")
    page.wait_for_function("() => document.getElementById('run-state').textContent === 'Paused'")
    assert page.locator("#resume").is_visible() and not page.locator("#pause").is_visible()
    assert not page.locator("#retry").is_visible() and page.locator("#abort").is_visible()
    assert "Paused" in page.locator("#run-status").inner_text()
    page.click("#abort")
    dialog = page.locator("#reason-dialog")
    dialog.wait_for()
    assert "Abort run" in page.locator("#reason-title").inner_text()
    page.fill("#reason-text", "wrong adapter fitted")
    page.click("#reason-ok")
    expect_toast(page, "Aborting: the stand stops")
    page.locator("#verdict.stopped").wait_for()
    assert "wrong adapter fitted" in page.locator("#verdict-why").inner_text()
    assert not page.locator("#abort").is_visible() and not page.locator("#resume").is_visible()
    final = server.wait_for_run(run_id)
    assert final["reason"] == "aborted by operator: wrong adapter fitted"


def test_chinese_everywhere_roles_messages_toasts_phases_and_dates(server, browser):
    context = browser.new_context(locale="en-US", viewport={"width": 1024, "height": 768})
    page = context.new_page()
    page.set_default_timeout(15000)
    page.goto(server.url + "/#/signin")
    set_language(page, "zh")
    page.fill("#signin-name", "operator")
    page.fill("#signin-password", "not-the-password")
    page.click("#signin-submit")
    page.locator("#signin-error:not([hidden])").wait_for()
    assert "密码" in page.locator("#signin-error").inner_text()
    assert "admin" not in page.locator("main").inner_text() and "rig" not in page.locator("main").inner_text()
    sign_in(page, server, "operator")
    assert page.locator("#who").inner_text().endswith("操作员")
    page.locator('[data-stand="sim-1"]').wait_for()
    wait_idle(server, "sim-1")
    choose_stand(page, "sim-1")
    page.fill("#serial", "WRONG-0001")
    page.press("#serial", "Enter")
    page.locator("#start-error:not([hidden])").wait_for()
    assert "标定台 sim-1" in page.locator("#start-error").inner_text()
    response = server.post("/api/runs", "operator", json={"stand_id": "sim-1", "probe_serial": server.probe_serials["sim-1"]})
    run_id = response.json()["id"]
    page.goto(f"{server.url}/#/run/{run_id}")
    page.locator("#pause:visible").wait_for()
    page.wait_for_function("() => /^标定 \\d+ \\/ 36$/.test(document.getElementById('current-label')?.textContent || '')")
    page.click("#pause")
    expect_toast(page, "将在此位置测完后暂停")
    facts = page.locator(".facts-line").inner_text()
    assert re.search(r"\d{4}年\d{1,2}月\d{1,2}日 \d{2}:\d{2}:\d{2}", facts), facts
    assert "AM" not in facts and "PM" not in facts
    page.wait_for_function("() => document.getElementById('run-state').textContent === '已暂停'")
    server.post(f"/api/runs/{run_id}/abort", "operator", json={"reason": "测试结束"})
    page.locator("#verdict").wait_for()
    assert "由 operator 中止：测试结束" in page.locator("#verdict-why").inner_text()
    context.close()


def test_a_role_that_may_not_start_runs_is_told_why_not_shown_a_grey_form(server, page):
    sign_in(page, server, "qa")
    page.goto(server.url + "/#/operator")
    page.locator("#no-run-permission").wait_for()
    assert "QA" in page.locator("#no-run-permission").inner_text()
    assert page.locator("main input:disabled, main select:disabled, main button:disabled").count() == 0


def simulator_control(server) -> str:
    found = re.search(r"simulator control (\S+)", "".join(server.output))
    assert found, server.output
    return found.group(1)


def test_a_suspended_run_shows_one_button_and_says_why_and_when_it_retries(server, page):
    from rig.sim import send
    control = simulator_control(server)
    wait_idle(server, "sim-2")
    sign_in(page, server, "operator")
    response = server.post("/api/runs", "operator", json={"stand_id": "sim-2", "probe_serial": server.probe_serials["sim-2"]})
    run_id = response.json()["id"]
    # The reason comes with the run's record, fetched after the state event: slow that fetch down so the
    # page would show a suspension without its reason, if it ever did, and record every text it shows.
    page.route(f"**/api/runs/{run_id}", lambda route: (time.sleep(0.4), route.continue_()))
    page.goto(f"{server.url}/#/run/{run_id}")
    page.wait_for_function("() => document.querySelectorAll('.tile.done').length >= 3")
    page.evaluate("""() => {
        window.statusTexts = [];
        const status = document.getElementById('run-status');
        new MutationObserver(() => window.statusTexts.push(status.textContent))
            .observe(status, {childList: true, characterData: true, subtree: true});
    }""")
    send(control, {"cmd": "fault", "stand": "sim-2", "fault": "probe_disconnect", "value": True})
    try:
        page.wait_for_function("() => document.getElementById('run-state').textContent === 'Suspended'", timeout=30000)
        page.wait_for_function("() => /Retrying in \\d+ s/.test(document.getElementById('run-status').textContent)")
        status = page.locator("#run-status").inner_text()
        assert "The probe on stand sim-2 does not answer" in status, status
        shown = page.evaluate("() => window.statusTexts")
        assert not [text for text in shown if "–" in text], shown
        assert "serial://" not in status and "/dev/" not in status and "Error" not in status
        assert page.locator("#retry").is_visible() and page.locator("#abort").is_visible()
        assert not page.locator("#pause").is_visible() and not page.locator("#resume").is_visible()
        page.unroute(f"**/api/runs/{run_id}")
        # Retry now while the probe is still away: the run asks again at once and stays suspended. (With the
        # fault cleared first, the engine's own retry, every 0.2 s at this time scale, races the click.)
        page.click("#retry")
        expect_toast(page, "Asking the stand and the probe again now")
        assert page.locator("#run-state").inner_text() == "Suspended" and page.locator("#retry").is_visible()
    finally:
        send(control, {"cmd": "clear", "stand": "sim-2"})
    page.wait_for_function("() => document.getElementById('run-state').textContent === 'Running'", timeout=30000)
    assert page.locator("#pause").is_visible() and not page.locator("#retry").is_visible()
    server.post(f"/api/runs/{run_id}/abort", "operator")
    server.wait_for_run(run_id)


def test_time_left_comes_from_remaining_s_and_is_not_shown_without_it(server, page):
    """remaining_s is the server's (the motion model); the UI shows it and counts it down, and says Paused
    while it is null (never the old per-pose average ETA)."""
    wait_idle(server, "sim-2")
    sign_in(page, server, "operator")
    response = server.post("/api/runs", "operator", json={"stand_id": "sim-2", "probe_serial": server.probe_serials["sim-2"]})
    run_id = response.json()["id"]
    server.post(f"/api/runs/{run_id}/pause", "operator")
    deadline = time.monotonic() + 15
    while server.get(f"/api/runs/{run_id}", "operator").json()["state"] != "paused":
        assert time.monotonic() < deadline
        time.sleep(0.05)
    page.goto(f"{server.url}/#/run/{run_id}")
    page.locator("#resume:visible").wait_for()
    # the server's remaining_s is null while paused: the page says Paused, not a number
    page.wait_for_function("() => document.getElementById('time-left').textContent === 'Paused'")

    def with_remaining(route, value):
        answer = route.fetch()
        body = answer.json()
        body["remaining_s"] = value
        route.fulfill(response=answer, json=body)
    page.route(f"**/api/runs/{run_id}", lambda route: with_remaining(route, 125))
    server.post(f"/api/runs/{run_id}/resume", "operator")
    # the routed 125 s, or (once the run's progress events bring the server's own remaining_s) that number
    page.wait_for_function("() => /^Time left: (\\d+ min )?\\d+ s$/.test(document.getElementById('time-left').textContent)")
    page.unroute_all(behavior="ignoreErrors")  # a poll still in flight must not outlive the page
    server.post(f"/api/runs/{run_id}/abort", "operator")
    server.wait_for_run(run_id)


def test_certificate_numbers_stay_on_one_line_and_the_placeholder_is_no_serial(server, page):
    run = fail_run(server, "sim-1")
    sign_in(page, server, "qa")
    page.goto(f"{server.url}/#/certificate/{run['certificates'][0]['id']}")
    page.locator("#certificate-table td a").first.wait_for()
    line_height = page.eval_on_selector("#certificate-number", "el => parseFloat(getComputedStyle(el).lineHeight) || 30")
    assert page.eval_on_selector("#certificate-number", "el => el.getBoundingClientRect().height") < 1.6 * line_height
    heights = page.eval_on_selector_all("#certificate-table td a", "els => els.map(a => a.getClientRects().length)")
    assert heights and all(rects == 1 for rects in heights), heights
    page.click("#sign-out")
    sign_in(page, server, "operator")
    page.locator("#serial").wait_for()
    placeholder = page.get_attribute("#serial", "placeholder")
    assert placeholder and not re.fullmatch(r"[A-Z0-9-]{4,}", placeholder), placeholder
