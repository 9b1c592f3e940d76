"""Finding 9: a hung run engine (SIGSTOP stands in for a deadlock) was never replaced: requests got 503 after
30 s, the runs stood still, and `rig serve` did not stop on SIGTERM. Now the API process's watchdog kills an
engine that misses its heartbeat (RIG_ENGINE_WATCHDOG_S, here 2 s instead of 10) and the new engine resumes
the runs; and SIGTERM ends `rig serve` within 10 s with its engine stopped, the runs left to resume.

Real processes, as in test_server_crash.py: `rig serve --simulate 2` on a free port, its engine child."""

from __future__ import annotations

import os
import signal
import time

import httpx
import pytest

from tests.test_server_crash import (POSES, PROTOCOLS, TIME_SCALE, assert_each_pose_once, committed, latest_states,
                                     line_load, process_gone, start_a_run_on_each_stand, wait_for_runs,
                                     wait_until)

pytestmark = [pytest.mark.timeout(150), pytest.mark.serial]  # wall-clock asserts: run alone (tests/conftest.py)


def health(server) -> dict:
    try:
        return httpx.get(f"{server.url}/api/health", timeout=15).json()
    except httpx.HTTPError:
        return {}


def test_a_hung_engine_is_killed_by_the_watchdog_and_a_new_one_resumes_the_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_ENGINE_WATCHDOG_S", "2")
    server = line_load.start_server(tmp_path, 2, TIME_SCALE, PROTOCOLS, seed=6)
    try:
        auth, _, run_ids = start_a_run_on_each_stand(server)
        first = health(server)["engine_pid"]
        wait_until(lambda: committed(server.db, run_ids[0]) >= 5, 60, "5 committed poses")
        os.kill(first, signal.SIGSTOP)  # hangs: alive, answers nothing
        hung_at = time.monotonic()
        wait_until(lambda: process_gone(first), 15, "the watchdog to kill the hung engine")
        assert time.monotonic() - hung_at < 2 + 0.5 + 3  # the watchdog's timeout, a heartbeat interval, slack
        wait_until(lambda: health(server).get("engine_pid") not in (first, None)
                   and health(server).get("status") == "ok", 30, "a new engine process")
        with httpx.Client(base_url=server.url, headers=auth, timeout=20) as client:
            assert_each_pose_once(server, client, wait_for_runs(client, run_ids, 90))
        assert any("did not answer its heartbeat in 2 s: killed" in line for line in server.output), server.output
    finally:
        try:
            os.kill(first, signal.SIGCONT)
        except (ProcessLookupError, UnboundLocalError):
            pass
        server.stop()


def test_sigterm_ends_rig_serve_within_10_s_even_with_a_hung_engine(tmp_path):
    server = line_load.start_server(tmp_path, 2, TIME_SCALE, PROTOCOLS, seed=7)
    try:
        auth, _, run_ids = start_a_run_on_each_stand(server)
        engine = health(server)["engine_pid"]
        wait_until(lambda: committed(server.db, run_ids[0]) >= 5, 60, "5 committed poses")
        os.kill(engine, signal.SIGSTOP)
        time.sleep(0.5)
        started = time.monotonic()
        server.process.send_signal(signal.SIGTERM)
        server.process.wait(15)
        assert time.monotonic() - started < 10.0
        wait_until(lambda: process_gone(engine), 5, "the hung engine to be gone")
        wait_until(lambda: any("did not stop within" in line for line in server.output), 5, "the kill to be logged")
        done = [committed(server.db, r) for r in run_ids]
        assert all(n < POSES for n in done), done
        states = latest_states(server.db)
        assert all(states[r] in ("running", "queued") for r in run_ids), states  # left to resume, not ended
        server = line_load.start_server(tmp_path, 2, TIME_SCALE, PROTOCOLS, seed=7, db=server.db)
        with httpx.Client(base_url=server.url, headers=auth, timeout=20) as client:
            assert_each_pose_once(server, client, wait_for_runs(client, run_ids, 90))
    finally:
        server.stop()
