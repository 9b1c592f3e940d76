"""A stand's health chart through the API: five runs at the stand's own pose error, then one on a worn stand
(the simulator's pose_error_deg fault at 0.15° through the control socket): only the last point is out of
control; QA acknowledges it (audited) and stand_blocked() clears. Plus the chart's math on its own."""

from __future__ import annotations

import time
from pathlib import Path

import httpx
import pytest

from rig.calibration.control_chart import BASELINE_RUNS, broken_rules, individuals_limits, judge
from rig.sim.control import send
from rig.sim.faults import Faults, parse_fault_option
from rig.store import open_db
from rig.store.trend import stand_blocked
from tests.api_fixtures import REPO  # noqa: F401  (puts benchmarks/ on the path)

import line_load  # noqa: E402

TIME_SCALE = 200  # the chart judges pose errors, not time: six runs go by fast
STAND = "sim-1"


def test_individuals_limits_and_rules():
    limits = individuals_limits([0.02, 0.024, 0.021, 0.025, 0.022])
    assert limits.center == pytest.approx(0.0224)
    assert limits.sigma == pytest.approx((0.004 + 0.003 + 0.004 + 0.003) / 4 / 1.128)
    assert broken_rules([0.035], limits) == ["3sigma"]
    assert broken_rules([0.0224 + 2.5 * limits.sigma, 0.0224 + 2.5 * limits.sigma], limits) == ["2of3_2sigma"]
    assert broken_rules([0.0230] * 8, limits) == ["8_above"]
    assert broken_rules([0.0230] * 7, limits) == []
    assert broken_rules([0.0], limits) == []  # upper side only: a better stand is no alarm
    assert individuals_limits([0.02]) is None


def test_judge_keeps_baseline_unjudged_and_restarts_it():
    points = [{"run_id": i, "pose_error_deg": v} for i, v in enumerate([0.02, 0.022, 0.021, 0.023, 0.02, 0.15, 0.1])]
    marked, limits = judge(points)
    assert [p["out_of_control"] for p in marked] == [False] * 5 + [True, True]
    assert "pose_error_deg:3sigma" in marked[5]["rules"]
    assert limits["status"] == "monitoring" and limits["baseline_run_ids"] == [0, 1, 2, 3, 4]
    marked, limits = judge(points, baseline_start=5)
    assert limits["status"] == "baseline" and not any(p["out_of_control"] for p in marked)


def test_fleet_distribution_flags_the_odd_probe_by_median_and_mad():
    from rig.calibration.fleet import distribution
    stats = distribution([1.00, 1.01, 0.99, 1.02, 0.98, 1.00, 1.50])
    assert stats["median"] == 1.00 and stats["mad"] == pytest.approx(0.01)
    assert stats["outliers"] == [6]
    assert distribution([2.0, 2.0, 2.0])["outliers"] == []  # MAD 0: nothing judged
    assert distribution([])["count"] == 0


def test_pose_error_fault_is_a_float_with_a_range():
    faults = Faults()
    faults.set("pose_error_deg", "0.15")
    assert faults.pose_error_deg == 0.15
    with pytest.raises(ValueError, match="0 to 5 degrees"):
        faults.set("pose_error_deg", "-1")
    assert parse_fault_option("sim-1:pose_error_deg=0.15") == ("sim-1", "pose_error_deg", "0.15")


@pytest.fixture(scope="module")
def line(tmp_path_factory):
    server = line_load.start_server(tmp_path_factory.mktemp("trend"), 1, TIME_SCALE, seed=3)
    try:
        server.tokens = line_load.make_tokens(server)
        yield server
    finally:
        server.stop()


def run_once(client: httpx.Client, serial: str) -> dict:
    response = client.post("/api/runs", json={"stand_id": STAND, "probe_serial": serial})
    assert response.status_code == 201, response.text
    run_id = response.json()["id"]
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        run = client.get(f"/api/runs/{run_id}").json()
        if run["state"] in ("completed", "failed", "aborted"):
            return run
        time.sleep(0.3)
    raise AssertionError(f"run {run_id} did not finish in 90 s")


def test_worn_stand_is_out_of_control_only_on_the_last_point(line):
    operator = httpx.Client(base_url=line.url, headers={"Authorization": f"Bearer {line.tokens['operator']}"},
                            timeout=20)
    qa = httpx.Client(base_url=line.url, headers={"Authorization": f"Bearer {line.tokens['qa']}"}, timeout=20)
    serial = line.serials.get(STAND) or [s for s in operator.get("/api/stands/status").json()
                                          if s["stand_id"] == STAND][0]["probe_serial_hint"]
    runs = [run_once(operator, serial) for _ in range(BASELINE_RUNS)]
    assert all(run["state"] == "completed" for run in runs), [(r["state"], r["reason"]) for r in runs]
    trend = operator.get(f"/api/stands/{STAND}/trend").json()
    assert [p["run_id"] for p in trend["points"]] == [r["id"] for r in runs]
    assert trend["limits"]["status"] == "monitoring" and not trend["out_of_control"]

    send(line.control, {"cmd": "fault", "stand": STAND, "fault": "pose_error_deg", "value": 0.15})
    try:
        worn = run_once(operator, serial)
    finally:
        send(line.control, {"cmd": "clear", "stand": STAND})
    assert worn["state"] == "completed", worn["reason"]

    trend = operator.get(f"/api/stands/{STAND}/trend").json()
    points = trend["points"]
    assert len(points) == BASELINE_RUNS + 1
    assert set(points[0]) >= {"run_id", "certificate_id", "at", "pose_error_deg", "probe_noise",
                              "verification_rms_inclination_deg", "verification_rms_toolface_deg",
                              "out_of_control", "rules"}
    assert [p["out_of_control"] for p in points] == [False] * BASELINE_RUNS + [True], points
    assert "pose_error_deg:3sigma" in points[-1]["rules"]
    assert points[-1]["pose_error_deg"] > 3 * max(p["pose_error_deg"] for p in points[:-1])
    assert trend["out_of_control"] and trend["unacknowledged"] == [worn["id"]]
    limits = trend["limits"]["metrics"]["pose_error_deg"]
    assert limits["center"] < limits["ucl"] < points[-1]["pose_error_deg"]

    # the stand's record and card say so; run start can ask stand_blocked() for the reason
    stand = operator.get(f"/api/stands/{STAND}").json()
    assert stand["out_of_control"] is True and stand["last_run"]["run_id"] == worn["id"]
    card = [s for s in operator.get("/api/stands/status").json() if s["stand_id"] == STAND][0]
    assert card["out_of_control"] is True and card["last_run"]["result"] in ("pass", "fail")
    db = open_db(line.db)
    try:
        reason = stand_blocked(db, STAND)
        assert reason and f"since run {worn['id']}" in reason and "QA" in reason
    finally:
        db.close()

    if Path("/usr/bin/chromium").exists():
        seen_in_browser(line, worn["id"])

    # only QA (or admin) acknowledges, with a reason, and it is audited
    assert operator.post(f"/api/stands/{STAND}/trend/acknowledge", json={"reason": "seen"}).status_code == 403
    assert qa.post(f"/api/stands/{STAND}/trend/acknowledge", json={}).status_code == 422
    answer = qa.post(f"/api/stands/{STAND}/trend/acknowledge", json={"reason": "bearing replaced, checked"})
    assert answer.status_code == 200, answer.text
    assert answer.json()["out_of_control"] is False and answer.json()["points"][-1]["acknowledged"] is True
    again = qa.post(f"/api/stands/{STAND}/trend/acknowledge", json={"reason": "again"})
    assert again.status_code == 409 and "no out-of-control point" in again.json()["detail"]
    entries = qa.get("/api/audit", params={"action": "stand.trend_acknowledge"}).json()
    assert entries and entries[0]["target"] == STAND and entries[0]["detail"]["acknowledged_run_ids"] == [worn["id"]]
    db = open_db(line.db)
    try:
        assert stand_blocked(db, STAND) is None
    finally:
        db.close()
    operator.close()
    qa.close()


def seen_in_browser(line, run_id: int) -> None:
    """The run page and the operator's stand card say "Out of control"; the stand page draws the red point."""
    from playwright.sync_api import sync_playwright
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync"]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=flags)
        try:
            page = browser.new_context(locale="en-US", viewport={"width": 1024, "height": 768}).new_page()
            page.set_default_timeout(15000)
            page.goto(line.url + "/")
            page.fill("#signin-name", "load-operator")
            page.fill("#signin-password", "operator-password-1")
            page.click("#signin-submit")
            page.wait_for_selector("#sign-out:not([hidden])")
            page.locator(f'[data-stand="{STAND}"] .stand-health a.bad').wait_for()
            page.goto(f"{line.url}/#/run/{run_id}")
            page.wait_for_selector("#run-health:not([hidden])")
            assert "pose_error_deg:3sigma" in page.locator("#run-health").inner_text()
            page.goto(f"{line.url}/#/stand/{STAND}")
            page.wait_for_selector('#trend-charts svg[data-metric="pose_error_deg"] circle.ooc')
            assert page.locator("#ooc-warning").is_visible()
        finally:
            browser.close()
