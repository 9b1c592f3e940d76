"""Runs over HTTP on simulated stands: start, list, get, pause/resume/abort, errors, and an SSE
stream followed through a whole 36 + 18-pose run until its certificate is committed."""

from __future__ import annotations

import json
import time

import httpx

from tests.api_fixtures import finished_run, server  # noqa: F401


def read_events(server, run_id: int, role: str = "operator", last_event_id: str | None = None,
                timeout_s: float = 40.0, params: dict | None = None) -> list[tuple[str, str | None, dict]]:
    """(event, id, data) of a run's SSE stream until its "end" event (bounded in time)."""
    headers = {"Authorization": f"Bearer {server.tokens[role]}", "Accept": "text/event-stream"}
    if last_event_id:
        headers["Last-Event-ID"] = last_event_id
    events, current = [], {}
    deadline = time.monotonic() + timeout_s
    with httpx.stream("GET", f"{server.url}/api/runs/{run_id}/events", headers=headers, params=params,
                      timeout=httpx.Timeout(10, read=15)) as response:
        assert response.status_code == 200, response.read()
        assert response.headers["content-type"].startswith("text/event-stream")
        for line in response.iter_lines():
            assert time.monotonic() < deadline, "the stream did not end in time"
            if line == "":
                if "data" in current:
                    events.append((current.get("event", "message"), current.get("id"), json.loads(current["data"])))
                    if current.get("event") == "end":
                        break
                current = {}
            elif not line.startswith(":"):
                key, _, value = line.partition(":")
                current[key] = value[1:] if value.startswith(" ") else value
    return events


def start(server, stand="sim-2", role="operator", **body):
    payload = {"stand_id": stand, "probe_serial": server.probe_serials.get(stand, "X"), **body}
    return server.post("/api/runs", role, json=payload)


def test_sse_follows_a_whole_run_to_its_certificate(server):
    started = time.monotonic()
    response = start(server, sequence="yan2017-36")
    assert response.status_code == 201, response.text
    body = response.json()
    assert set(body) == {"id", "state"} and body["state"] in ("queued", "running")
    events = read_events(server, body["id"])
    elapsed = time.monotonic() - started
    kinds = [kind for kind, _, _ in events]
    states = [data["state"] for kind, _, data in events if kind == "state"]
    readings = [data for kind, _, data in events if kind == "reading"]
    progress = [data for kind, _, data in events if kind == "progress"]
    assert states[0] == "queued" and states[-1] == "completed" and "running" in states
    assert len(readings) >= 54 and {r["pose_index"] for r in readings} == set(range(54))
    assert all(r["stand_inclination_deg"] is not None and r["ax"] is not None for r in readings)
    assert {"moving", "in_position"} <= {p["stage"] for p in progress}
    assert any(p.get("eta_s") for p in progress)
    journal_ids = [int(event_id) for kind, event_id, _ in events if event_id and kind != "end"]
    assert journal_ids == sorted(journal_ids) and len(set(journal_ids)) == len(journal_ids)
    end = events[-1][2]
    assert kinds[-1] == "end" and end["state"] == "completed" and end["result"] in ("pass", "fail")
    certificate = server.get(f"/api/certificates/{end['certificate_id']}", "qa").json()
    assert certificate["run_id"] == body["id"] and certificate["number"] == end["number"]
    assert certificate["certificate"]["operator"] == "operator"  # the signed-in user
    assert certificate["certificate"]["procedure"]["name"] == "yan2017-production"
    assert certificate["certificate"]["engineering_run"] is None
    assert len(certificate["certificate"]["verification"]["points"]) == 18
    assert elapsed < 30, f"a 54-pose run at time scale 50 took {elapsed:.1f} s"

    # a browser that reconnects with Last-Event-ID gets only what it has not seen
    middle = str(journal_ids[len(journal_ids) // 2])
    replay = read_events(server, body["id"], last_event_id=middle)
    replay_ids = [int(event_id) for kind, event_id, _ in replay if event_id and kind != "end"]
    assert replay_ids and min(replay_ids) > int(middle) and replay_ids == journal_ids[len(journal_ids) // 2 + 1:]
    assert replay[-1][0] == "end"


def test_start_errors_say_what_to_do(server, finished_run):
    unknown = start(server, stand="nowhere")
    assert unknown.status_code == 404 and "sim-1" in unknown.json()["detail"]
    bad_sequence = start(server, stand="sim-1", sequence="no-such-sequence")
    assert bad_sequence.status_code == 422 and bad_sequence.json()["code"] == "unknown_sequence"
    verification_only = start(server, stand="sim-1", sequence="verify-production")
    assert verification_only.status_code == 422
    missing = server.post("/api/runs", "operator", json={"probe_serial": "X"})
    assert missing.status_code == 422 and "stand_id" in missing.json()["detail"]
    as_qa = start(server, stand="sim-1", role="qa")
    assert as_qa.status_code == 403


def test_pause_resume_abort_a_live_run(server):
    response = start(server, stand="sim-2")
    assert response.status_code == 201, response.text
    run_id = response.json()["id"]
    busy = start(server, stand="sim-2")
    assert busy.status_code == 409 and "busy" in busy.json()["detail"]
    paused = server.post(f"/api/runs/{run_id}/pause", "operator")
    assert paused.status_code == 200 and paused.json()["state"] == "pausing"
    deadline = time.monotonic() + 10
    while server.get(f"/api/runs/{run_id}", "operator").json()["state"] != "paused":
        assert time.monotonic() < deadline, "the run did not pause"
        time.sleep(0.05)
    held = server.get(f"/api/runs/{run_id}", "operator").json()["poses_done"]
    time.sleep(0.5)
    assert server.get(f"/api/runs/{run_id}", "operator").json()["poses_done"] == held
    assert server.post(f"/api/runs/{run_id}/pause", "operator").status_code == 409
    assert server.post(f"/api/runs/{run_id}/resume", "operator").json()["state"] == "running"
    aborted = server.post(f"/api/runs/{run_id}/abort", "admin")
    assert aborted.status_code == 200 and aborted.json()["state"] in ("aborting", "aborted")
    final = server.wait_for_run(run_id)
    assert final["state"] == "aborted" and "admin" in final["reason"]
    assert server.post(f"/api/runs/{run_id}/abort", "operator").status_code == 409
    assert server.post("/api/runs/999999/abort", "operator").status_code == 404
    actions = [e["action"] for e in server.get(f"/api/audit?target={run_id}", "qa").json()]
    assert {"run.start", "run.pause", "run.resume", "run.abort"} <= set(actions)


def test_a_state_event_says_its_reason_for_people_in_the_streams_language(server):
    """The run page shows a state's reason from its event (reason_message), the same words GET /api/runs/{id}
    gives in that language; a browser's EventSource chooses the language with ?lang=."""
    response = start(server, stand="sim-2")
    assert response.status_code == 201, response.text
    run_id = response.json()["id"]
    assert server.post(f"/api/runs/{run_id}/abort", "operator", json={"reason": "探管松动"}).status_code == 200
    server.wait_for_run(run_id)
    messages = {}
    for lang, header in (("zh", "zh-CN"), ("en", "en")):
        said = server.get(f"/api/runs/{run_id}", "operator", headers={"Accept-Language": header}).json()
        events = read_events(server, run_id, params={"lang": lang})
        aborted = [data for kind, _, data in events if kind == "state" and data["state"] == "aborted"]
        assert aborted and aborted[0]["reason_message"] == said["reason_message"], (lang, aborted, said)
        messages[lang] = aborted[0]["reason_message"]
    assert "探管松动" in messages["zh"] and "中止" in messages["zh"] and "中止" not in messages["en"]
    assert server.get(f"/api/runs/{run_id}/events", "operator", params={"lang": "../fr"}).status_code == 422


def test_wrong_probe_is_refused_before_the_run_is_created(server):
    response = start(server, stand="sim-2", probe_serial="WRONG-0001")
    assert response.status_code == 409 and response.json()["code"] == "probe_serial_mismatch"
    assert server.probe_serials["sim-2"] in response.json()["detail"]


def test_list_filter_and_get_runs(server, finished_run):
    runs = server.get("/api/runs", "qa", params={"stand_id": "sim-1", "state": "completed"}).json()
    assert finished_run["id"] in [run["id"] for run in runs]
    assert all(run["stand_id"] == "sim-1" and run["state"] == "completed" for run in runs)
    assert server.get("/api/runs", "qa", params={"probe_serial": "none-such"}).json() == []
    assert server.get("/api/runs", "qa", params={"state": "sleeping"}).status_code == 422
    detail = server.get(f"/api/runs/{finished_run['id']}", "operator").json()
    assert len(detail["plan"]) == 54 and len(detail["readings"]) == 54
    assert detail["plan"][36]["phase"] == "verify-production"
    assert detail["certificates"][0]["run_id"] == finished_run["id"]
    assert server.get("/api/runs/424242", "operator").status_code == 404
    assert server.get("/api/runs/424242/events", "operator").status_code == 404


def test_stand_status_shows_probe_hint_and_last_angles(server, finished_run):
    statuses = {s["stand_id"]: s for s in server.get("/api/stands/status", "operator").json()}
    assert set(statuses) == {"sim-1", "sim-2"}
    sim1 = statuses["sim-1"]
    assert sim1["probe_serial_hint"] == server.probe_serials["sim-1"]
    assert sim1["state"] == "idle" and sim1["reachable"] is True
    assert sim1["angles"]["inclination_deg"] is not None
    assert sim1["last_pose"]["run_id"] >= finished_run["id"]


def test_probes_list_and_history(server, finished_run):
    serial = finished_run["probe_serial"]
    probes = {p["serial"]: p for p in server.get("/api/probes", "operator").json()}
    assert probes[serial]["runs"] >= 1 and probes[serial]["certificates"] >= 1
    history = server.get(f"/api/probes/{serial}", "qa").json()
    assert any(run["id"] == finished_run["id"] for run in history["run_list"])
    assert history["certificate_list"][0]["probe_serial"] == serial
    assert server.get("/api/probes/NOPE", "qa").status_code == 404


def test_sequences(server):
    calibration = server.get("/api/sequences", "operator", params={"purpose": "calibration"}).json()
    assert "yan2017-36" in [s["name"] for s in calibration]
    assert all(s["purpose"] == "calibration" for s in calibration)
    detail = server.get("/api/sequences/yan2017-36", "operator").json()
    assert len(detail["pose_list"]) == 36 and detail["pose_list"][0]["inclination_deg"] == -90
    assert server.get("/api/sequences/nope", "operator").status_code == 404


def test_run_options_are_checked_never_dropped(server):
    unknown = start(server, stand="sim-1", options={"speed": 3})
    assert unknown.status_code == 422 and "speed" in unknown.text
    field = start(server, stand="sim-1", options={"field_nT": 50000})
    assert field.status_code == 403 and "set by the procedure" in field.json()["detail"]
    bad_model = start(server, stand="sim-1", options={"model": "cubic"})
    assert bad_model.status_code == 403
