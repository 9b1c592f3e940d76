"""The API as the operator's station uses it (issue 13): check the probe before a run is created, error
bodies with a stable code, params and a detail in the caller's language, no developer text in them,
and an abort with a reason that goes into the journal and the audit. Against a live `rig serve`."""

from __future__ import annotations

import re
import time

from server.messages import MESSAGES
from tests.api_fixtures import server  # noqa: F401

#: Text an operator must never see in an API message: CLI commands, function names, class names, URLs.
DEVELOPER_TEXT = re.compile(r"`|\brig (runs|users|tokens|certificates|serve)\b|find_certificates|upsert_stand|"
                            r"[A-Z][a-z]+(Error|Exception|Reset)\b|modbus-(tcp|rtu)://|serial://|socket://|/dev/")


def runs_count(server) -> int:
    return len(server.get("/api/runs?limit=1000", "operator").json())


def start(server, stand: str, serial: str, lang: str | None = None, role: str = "operator"):
    headers = {"Accept-Language": lang} if lang else {}
    return server.post("/api/runs", role, json={"stand_id": stand, "probe_serial": serial}, headers=headers)


def assert_error_body(response, code: str) -> dict:
    body = response.json()
    assert set(body) == {"code", "params", "detail"}, body
    assert body["code"] == code, body
    assert isinstance(body["params"], dict) and isinstance(body["detail"], str) and body["detail"]
    assert not DEVELOPER_TEXT.search(body["detail"]), body["detail"]
    return body


def test_a_wrong_serial_is_refused_before_anything_is_created(server):
    before = runs_count(server)
    for serial in ("WRONG-0001", "B" * 64, "<script>alert(1)</script>"):
        response = start(server, "sim-1", serial)
        assert response.status_code == 409, response.text
        body = assert_error_body(response, "probe_serial_mismatch")
        assert body["params"] == {"stand": "sim-1", "serial": serial, "found": server.probe_serials["sim-1"]}
        assert server.probe_serials["sim-1"] in body["detail"] and serial in body["detail"]
    assert runs_count(server) == before  # no run, so no journal row either
    status = server.get("/api/stands/sim-1/status", "operator").json()
    assert status["active_run_id"] is None and status["state"] == "idle"  # no lease
    assert server.get("/api/probes/WRONG-0001", "operator").status_code == 404
    zh = start(server, "sim-1", "WRONG-0001", lang="zh-CN,zh;q=0.9,en;q=0.8")
    assert zh.status_code == 409 and "标定台 sim-1" in zh.json()["detail"]


def test_serials_are_validated_never_cut(server):
    before = runs_count(server)
    long = start(server, "sim-1", "A" * 300)
    assert long.status_code == 422
    body = assert_error_body(long, "probe_serial_invalid")
    assert body["params"] == {"problem": "too_long", "length": 300} and "300" in body["detail"]
    control = start(server, "sim-1", "SIM\x0700001")
    assert control.status_code == 422 and assert_error_body(control, "probe_serial_invalid")["params"]["problem"] == \
        "control"
    blank = start(server, "sim-1", "   ", lang="zh-CN")
    assert blank.status_code == 422 and "为空" in assert_error_body(blank, "probe_serial_invalid")["detail"]
    assert runs_count(server) == before


def test_every_error_has_a_code_params_and_a_detail_in_the_callers_language(server):
    cases = [
        (server.get("/api/runs/999999", "operator", headers={"Accept-Language": "zh-CN"}), 404, "run_not_found", "运行"),
        (server.get("/api/runs"), 401, "not_signed_in", None),
        (server.post("/api/session", json={"name": "operator", "password": "wrong-password"},
                     headers={"Accept-Language": "zh-CN"}), 401, "sign_in_failed", "密码"),
        (start(server, "sim-1", server.probe_serials["sim-1"], role="qa", lang="zh"), 403, "role_forbidden", "质检"),
        (start(server, "nowhere", "X", lang="en"), 404, "stand_not_connected", "sim-1"),
        (server.post("/api/runs", "operator", json={"probe_serial": "X"}), 422, "invalid_request", "stand_id"),
        (server.get("/api/certificates/999999", "qa", headers={"Accept-Language": "zh-CN"}), 404,
         "certificate_not_found", "证书"),
        (server.get("/api/no-such-route", "operator"), 404, "not_found", None),
        (server.get("/api/certificates/%C2%B3", "qa"), 404, "certificate_not_found", "³"),  # a digit int() refuses
    ]
    for response, status, code, text in cases:
        assert response.status_code == status, (code, response.text)
        body = assert_error_body(response, code)
        if text:
            assert text in body["detail"], (code, body)


def test_a_busy_stand_says_so_in_words_and_abort_records_the_reason(server):
    response = start(server, "sim-2", server.probe_serials["sim-2"])
    assert response.status_code == 201, response.text
    run_id = response.json()["id"]
    busy = start(server, "sim-2", server.probe_serials["sim-2"], lang="zh-CN")
    assert busy.status_code == 409
    body = assert_error_body(busy, "stand_busy")
    assert body["params"] == {"stand": "sim-2", "run_id": run_id} and "标定台 sim-2" in body["detail"]
    busy_en = assert_error_body(start(server, "sim-2", server.probe_serials["sim-2"]), "stand_busy")
    assert "rig runs abort" not in busy_en["detail"] and "choose another stand" in busy_en["detail"]
    aborted = server.post(f"/api/runs/{run_id}/abort", "operator", json={"reason": "probe\nslipped in its clamp"})
    assert aborted.status_code == 200 and aborted.json()["state"] in ("aborting", "aborted")
    final = server.wait_for_run(run_id)
    assert final["state"] == "aborted" and final["reason"] == "aborted by operator: probe slipped in its clamp"
    entry = [e for e in server.get(f"/api/audit?target={run_id}", "qa").json() if e["action"] == "run.abort"][0]
    assert entry["detail"]["reason"] == "probe slipped in its clamp"
    again = server.post(f"/api/runs/{run_id}/abort", "operator", headers={"Accept-Language": "en"})
    assert again.status_code == 409
    assert assert_error_body(again, "run_state_conflict")["params"] == {"run_id": run_id, "state": "aborted"}


def test_abort_without_a_body_still_works(server):
    response = start(server, "sim-2", server.probe_serials["sim-2"])
    assert response.status_code == 201, response.text
    run_id = response.json()["id"]
    assert server.post(f"/api/runs/{run_id}/abort", "operator").status_code == 200
    final = server.wait_for_run(run_id)
    assert final["state"] == "aborted" and final["reason"] == "aborted by operator"


def test_the_catalogue_has_both_languages_for_every_code():
    for code, texts in MESSAGES.items():
        assert set(texts) == {"en", "zh"} and all(texts.values()), code
        assert not DEVELOPER_TEXT.search(texts["en"] + texts["zh"]), code


def test_live_progress_carries_stand_angles_while_moving(server):
    response = start(server, "sim-2", server.probe_serials["sim-2"])
    assert response.status_code == 201, response.text
    run_id = response.json()["id"]
    moving_with_angles = 0
    deadline = time.monotonic() + 20
    try:
        with server.client("operator") as client, client.stream("GET", f"/api/runs/{run_id}/events") as stream:
            event = None
            for line in stream.iter_lines():
                assert time.monotonic() < deadline, "no moving progress event with the stand's angles"
                if line.startswith("event:"):
                    event = line.split(":", 1)[1].strip()
                elif line.startswith("data:") and event == "progress" and '"stage":"moving"' in line.replace(" ", ""):
                    if '"stand_inclination_deg":' in line and '"stand_inclination_deg":null' not in line.replace(" ", ""):
                        moving_with_angles += 1
                        if moving_with_angles >= 2:
                            break
    finally:
        server.post(f"/api/runs/{run_id}/abort", "operator")
        server.wait_for_run(run_id)
    assert moving_with_angles >= 2
