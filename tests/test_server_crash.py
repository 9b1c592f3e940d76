"""kill -9 of `rig serve --simulate N` mid-run, then a restart on the same database: every run resumes by
itself and completes, no pose is lost or measured twice, and `PRAGMA integrity_check` is ok after each kill.

The simulator lives in the server process, so it dies with it and comes back with the restart: the same
seed gives the same probe serials, but the ports and ptys are new, so the stations are registered again
at start (checked: the stands' stored URLs change) and the resumed runs reach their stands over the new ones.
"""

from __future__ import annotations

import os
import random
import signal
import sqlite3
import sys
import time
from pathlib import Path

import httpx
import pytest

from rig.store.run_states import ACTIVE_STATES

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import line_load  # noqa: E402

pytestmark = pytest.mark.timeout(120)
TIME_SCALE = 50
POSES = 36 + 18  # yan2017-36 and verify-production
PROTOCOLS = "modbus_tcp,ascii"


def query(db: Path, sql: str, *args):
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=10)
    try:
        return conn.execute(sql, args).fetchall()
    finally:
        conn.close()


def latest_states(db: Path) -> dict[int, str]:
    """Run id -> its state now: the last state row of the journal."""
    return dict(query(db, "SELECT run_id, state FROM run_events WHERE id IN (SELECT max(id) FROM run_events "
                          "WHERE kind = 'state' GROUP BY run_id)"))


def committed(db: Path, run_id: int) -> int:
    return query(db, "SELECT count(*) FROM pose_readings WHERE run_id = ?", run_id)[0][0]


def wait_until(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def kill_9(server: line_load.Server) -> None:
    server.process.send_signal(signal.SIGKILL)
    server.process.wait(10)


def start_a_run_on_each_stand(server: line_load.Server) -> tuple[dict, dict, list[int]]:
    """(operator auth header, stand id -> probe serial, run ids), one run started on each stand."""
    tokens = line_load.make_tokens(server)
    auth = {"Authorization": f"Bearer {tokens['operator']}"}
    with httpx.Client(base_url=server.url, headers=auth, timeout=20) as client:
        hints = {s["stand_id"]: s["probe_serial_hint"] for s in client.get("/api/stands/status").json()}
        run_ids = [client.post("/api/runs", json={"stand_id": stand, "probe_serial": serial}).json()["id"]
                   for stand, serial in sorted(hints.items())]
    return auth, hints, run_ids


def engine_pid(server: line_load.Server) -> int:
    health = httpx.get(f"{server.url}/api/health", timeout=10).json()
    assert health["status"] == "ok", health
    return health["engine_pid"]


def process_gone(pid: int) -> bool:
    """No such process, or a zombie nobody reaped yet: it runs no more code either way."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except (FileNotFoundError, ProcessLookupError):
        return True


def wait_for_runs(client: httpx.Client, run_ids: list[int], timeout_s: float) -> dict:
    deadline = time.monotonic() + timeout_s
    runs = {}
    while time.monotonic() < deadline:
        runs = {r: client.get(f"/api/runs/{r}").json() for r in run_ids}
        if all(run["state"] in ("completed", "failed", "aborted") for run in runs.values()):
            break
        time.sleep(0.3)
    return runs


def assert_each_pose_once(server: line_load.Server, client: httpx.Client, runs: dict) -> None:
    assert all(run["state"] == "completed" for run in runs.values()), \
        {r: (run["state"], run.get("reason")) for r, run in runs.items()}
    for run_id, run in runs.items():
        assert len(run["certificates"]) == 1
        certificate = client.get(f"/api/certificates/{run['certificates'][0]['id']}").json()["certificate"]
        assert sorted(r["pose_index"] for r in certificate["readings"]) == list(range(POSES))
        firsts = [i for (i,) in query(server.db, "SELECT pose_index FROM pose_readings WHERE run_id = ? "
                                                 "AND attempt = 1", run_id)]
        assert sorted(firsts) == list(range(POSES))  # each pose once: none lost, none measured twice
        verify = client.get(f"/api/certificates/{run['certificates'][0]['id']}/verify").json()
        assert verify["valid_signature"] and verify["trusted_key"]


#: seed -> the ranges of committed poses (of the first run) at which the server is killed, one kill each:
#: in calibration, twice, and in verification (after the fit, before the certificate).
KILL_WINDOWS = {1: [(2, 18)], 2: [(2, 18), (22, 34)], 3: [(40, 52)]}


@pytest.mark.parametrize("seed", sorted(KILL_WINDOWS))
def test_kill_9_mid_run_then_restart_resumes_every_run(tmp_path, seed):
    rng = random.Random(seed)
    server = line_load.start_server(tmp_path, 2, TIME_SCALE, PROTOCOLS, seed=seed)
    try:
        auth, hints, run_ids = start_a_run_on_each_stand(server)
        urls_before = dict(query(server.db, "SELECT id, url FROM stands"))
        kills = len(KILL_WINDOWS[seed])
        for low, high in KILL_WINDOWS[seed]:
            kill_at = rng.randint(low, high)
            wait_until(lambda: committed(server.db, run_ids[0]) >= kill_at, 60, f"{kill_at} committed poses")
            engine = engine_pid(server)
            kill_9(server)
            # the runs' engine process dies with it (PR_SET_PDEATHSIG): nothing moves a stand meanwhile
            wait_until(lambda: process_gone(engine), 5, f"the engine process {engine} to end with rig serve")
            assert query(server.db, "PRAGMA integrity_check")[0][0] == "ok"
            done = [committed(server.db, r) for r in run_ids]
            assert all(n < POSES for n in done), done  # killed mid-run
            states = latest_states(server.db)
            # unfinished, not ended: killing rig serve also ends its simulated stands, so a run whose device read
            # failed in the moment before its engine process died is suspended, which the restart takes up too
            assert all(states[r] in ACTIVE_STATES for r in run_ids), states
            server = line_load.start_server(tmp_path, 2, TIME_SCALE, PROTOCOLS, seed=seed, db=server.db)
            assert any("resumed unfinished runs" in line for line in server.output), server.output
            # re-registered: new ports / ptys for the same stands and the same probes
            urls_after = dict(query(server.db, "SELECT id, url FROM stands"))
            assert set(urls_after) == set(urls_before) and urls_after != urls_before
            urls_before = urls_after
        with httpx.Client(base_url=server.url, headers=auth, timeout=20) as client:
            assert {s["stand_id"]: s["probe_serial_hint"] for s in client.get("/api/stands/status").json()} == hints
            assert_each_pose_once(server, client, wait_for_runs(client, run_ids, 60))
        running = [s for (s,) in query(server.db, "SELECT state FROM run_events WHERE run_id = ? AND kind = 'state'",
                                       run_ids[0])]
        assert running.count("running") >= 1 + kills  # it was taken up again after each kill
    finally:
        server.stop()
    assert query(server.db, "PRAGMA integrity_check")[0][0] == "ok"


def test_kill_9_of_the_engine_process_mid_run_restarts_it_and_resumes_every_run(tmp_path):
    """The runs' process alone is killed: rig serve keeps serving, starts a new engine, and it resumes the runs."""
    server = line_load.start_server(tmp_path, 2, TIME_SCALE, "modbus_rtu,ascii", seed=4)
    try:
        auth, _, run_ids = start_a_run_on_each_stand(server)
        with httpx.Client(base_url=server.url, headers=auth, timeout=20) as client:
            first = engine_pid(server)
            wait_until(lambda: committed(server.db, run_ids[0]) >= 10, 60, "10 committed poses")
            os.kill(first, signal.SIGKILL)
            assert client.get("/api/runs").status_code == 200  # the API does not wait for the engine
            wait_until(lambda: httpx.get(f"{server.url}/api/health", timeout=10).json()["engine_pid"] not in
                       (first, None) and httpx.get(f"{server.url}/api/health").json()["status"] == "ok",
                       30, "a new engine process")
            health = client.get("/api/health").json()
            assert health["engine_restarts"] == 1 and health["active_runs"] == 2, health
            assert_each_pose_once(server, client, wait_for_runs(client, run_ids, 60))
        assert any("the run engine process ended (exit code -9)" in line for line in server.output), server.output
    finally:
        server.stop()
    assert query(server.db, "PRAGMA integrity_check")[0][0] == "ok"


def test_kill_9_while_a_run_awaits_release_keeps_it_waiting_and_qa_releases_it_after_the_restart(tmp_path):
    """A run of a release = "qa" procedure that waits for QA survives a kill -9 of rig serve: after the restart
    it still waits (not resumed, not ended, no certificate), its stand stays free, and QA's release signs it."""
    from tests.test_procedures import QUICK_QA

    server = line_load.start_server(tmp_path, 1, TIME_SCALE, PROTOCOLS, seed=5)
    try:
        tokens = line_load.make_tokens(server)
        operator, qa = ({"Authorization": f"Bearer {tokens[role]}"} for role in ("operator", "qa"))
        with httpx.Client(base_url=server.url, timeout=20) as client:
            assert client.post("/api/procedures", headers=qa, json={"toml": QUICK_QA}).status_code == 201
            stand = client.get("/api/stands/status", headers=operator).json()[0]
            started = client.post("/api/runs", headers=operator, json={
                "stand_id": stand["stand_id"], "probe_serial": stand["probe_serial_hint"],
                "procedure": "quick-qa-release"})
            assert started.status_code == 201, started.text
            run_id = started.json()["id"]
            wait_until(lambda: client.get(f"/api/runs/{run_id}", headers=qa).json()["state"] in
                       ("awaiting_release", "completed", "failed"), 60, "the run to end its poses")
            assert client.get(f"/api/runs/{run_id}", headers=qa).json()["state"] == "awaiting_release"
        kill_9(server)
        assert query(server.db, "PRAGMA integrity_check")[0][0] == "ok"
        server = line_load.start_server(tmp_path, 1, TIME_SCALE, PROTOCOLS, seed=5, db=server.db)
        with httpx.Client(base_url=server.url, timeout=20) as client:
            run = client.get(f"/api/runs/{run_id}", headers=qa).json()
            assert run["state"] == "awaiting_release" and run["certificates"] == [] and not run["holds_stand"], run
            assert client.get("/api/health").json()["active_runs"] == 0  # nothing resumed it
            released = client.post(f"/api/runs/{run_id}/release", headers=qa, json={"comment": "after a restart"})
            assert released.status_code == 200, released.text
            run = client.get(f"/api/runs/{run_id}", headers=qa).json()
            assert run["state"] == "completed" and len(run["certificates"]) == 1
            verify = client.get(f"/api/certificates/{run['certificates'][0]['id']}/verify", headers=qa).json()
            assert verify["valid_signature"] and verify["trusted_key"]
    finally:
        server.stop()
    assert query(server.db, "PRAGMA integrity_check")[0][0] == "ok"


@pytest.mark.parametrize("signal_number", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_to_the_whole_process_group_stops_both_processes_in_order(tmp_path, signal_number):
    """Ctrl-C in a terminal (SIGINT) and a service manager's stop (SIGTERM) reach every process of the group: the
    engine ignores them and is stopped by rig serve, so its runs stay unfinished and resume at the next start."""
    server = line_load.start_server(tmp_path, 2, TIME_SCALE, PROTOCOLS, seed=5, new_session=True)
    try:
        auth, _, run_ids = start_a_run_on_each_stand(server)
        engine = engine_pid(server)
        wait_until(lambda: committed(server.db, run_ids[0]) >= 5, 60, "5 committed poses")
        os.killpg(server.process.pid, signal_number)
        server.process.wait(30)
        wait_until(lambda: process_gone(engine), 5, "the engine process to end")
        assert not any("engine process ended" in line for line in server.output), server.output
        states = latest_states(server.db)
        assert all(states[r] in ("running", "queued") for r in run_ids), states  # left to resume, not ended
        server = line_load.start_server(tmp_path, 2, TIME_SCALE, PROTOCOLS, seed=5, db=server.db)
        with httpx.Client(base_url=server.url, headers=auth, timeout=20) as client:
            assert_each_pose_once(server, client, wait_for_runs(client, run_ids, 60))
    finally:
        server.stop()
    assert query(server.db, "PRAGMA integrity_check")[0][0] == "ok"
