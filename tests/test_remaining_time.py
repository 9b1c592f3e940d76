"""remaining_s through the API of a real `rig serve --simulate 1 --time-scale 10`: true within 15 % (median)
from 30 % progress on, null while paused, and in the live progress events."""

from __future__ import annotations

import json
import shutil
import statistics
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import pytest

from tests import api_fixtures

pytestmark = [pytest.mark.timeout(240), pytest.mark.serial]  # wall-clock asserts: run alone (tests/conftest.py)
TIME_SCALE = 10


@pytest.fixture(scope="module")
def server10():
    tmp = Path(tempfile.mkdtemp(prefix="rig-remaining-"))
    saved = api_fixtures.TIME_SCALE
    api_fixtures.TIME_SCALE = TIME_SCALE  # start_server's scale: this test is about real-ish timing
    try:
        server = api_fixtures.start_server(tmp, stands=1)
    finally:
        api_fixtures.TIME_SCALE = saved
    yield server
    server.stop()
    shutil.rmtree(tmp, ignore_errors=True)


def _start(server, sequence: str = "yan2017-36") -> int:
    response = server.post("/api/runs", "operator", json={"stand_id": "sim-1", "sequence": sequence,
                                                         "probe_serial": server.probe_serials["sim-1"]})
    assert response.status_code == 201, response.text
    return response.json()["id"]


def _utc(text: str) -> float:
    return datetime.strptime(text, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=timezone.utc).timestamp()


def test_remaining_s_is_within_15_percent_from_30_percent_progress_on(server10):
    run_id = _start(server10)
    samples = []  # (wall time, remaining_s, progress)
    deadline = time.monotonic() + 120
    with server10.client("operator") as client:
        while time.monotonic() < deadline:
            run = client.get(f"/api/runs/{run_id}").json()
            if run["state"] in ("completed", "failed", "aborted"):
                break
            if run["state"] == "running" and run["remaining_s"] is not None:
                samples.append((time.time(), run["remaining_s"], run["poses_done"] / run["poses_total"]))
            time.sleep(0.2)
    assert run["state"] == "completed", run.get("reason")
    assert run["remaining_s"] == 0
    ended = _utc(run["state_at"])
    errors = [abs(estimate - (ended - at)) / (ended - at) for at, estimate, progress in samples
              if progress >= 0.3 and ended - at > 0.5]
    assert len(errors) >= 20, samples
    median = statistics.median(errors)
    print(f"remaining_s: median relative error {median:.3f} over {len(errors)} samples from 30 % progress on")
    assert median <= 0.15, (median, [(round(ended - at, 1), round(e, 1), round(p, 2)) for at, e, p in samples])


def test_remaining_s_is_null_while_paused_and_live_in_progress_events(server10):
    run_id = _start(server10)
    with server10.client("operator") as client:
        progress = []
        with client.stream("GET", f"/api/runs/{run_id}/events", timeout=30) as stream:
            event = None
            for line in stream.iter_lines():
                if line.startswith("event:"):
                    event = line.split(":", 1)[1].strip()
                elif line.startswith("data:") and event == "progress":
                    progress.append(json.loads(line.split(":", 1)[1]))
                    if len(progress) >= 6:
                        break
        assert all(isinstance(p["remaining_s"], float) and p["remaining_s"] > 0 for p in progress), progress
        assert client.post(f"/api/runs/{run_id}/pause").status_code == 200
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            run = client.get(f"/api/runs/{run_id}").json()
            if run["state"] == "paused":
                break
            time.sleep(0.1)
        assert run["state"] == "paused" and run["remaining_s"] is None
        assert client.post(f"/api/runs/{run_id}/resume").status_code == 200
        time.sleep(0.5)
        running = client.get(f"/api/runs/{run_id}").json()
        assert running["state"] == "running" and running["remaining_s"] > 0
        assert client.post(f"/api/runs/{run_id}/abort").status_code == 200
        server10.wait_for_run(run_id)
        assert client.get(f"/api/runs/{run_id}").json()["remaining_s"] is None
