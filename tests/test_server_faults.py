"""Each simulator fault, on a run started over the API, ends in its documented state as GET /api/runs/{id}
reports it (docs/protocols.md "Faults", docs/runner.md "States").

One `rig serve --simulate 10` (Modbus TCP, ASCII and RTU stands mixed), one run per fault, all at once. The
in-process simulator's control socket is the address `rig serve` prints at start ("simulator control").

| fault | injected after a few poses | expected, as the API reports it |
|---|---|---|
| drop 2 | the next 2 stand replies not sent (< 3 tries) | retried: completed, no suspension |
| corrupt 2 | the next 2 replies corrupted | retried: completed, no suspension |
| delay_s 2 | every stand reply late (> timeout x tries) | suspended (reason names the stand); cleared: completed |
| stall inclination | the axis stops following | failed, the reason names the stall |
| estop | E-stop pressed | failed, the reason says estop |
| probe_disconnect | probe silent | suspended (reason names the probe); cleared: completed |
| flapping link | probe_disconnect on/off five times | completed; no pose measured twice |
| cable flapping (ASCII) | stand_disconnect on 0.15 s / off 0.25 s, five times | completed; no pose measured twice |
| cable pulled (RTU, TCP) | stand_disconnect for longer than timeout x tries | suspended (reason names the stand); plugged back: completed |
| slip 1 | the probe slips 0.5° in its clamp on the next move | completed; the fit flags that pose, it is measured again |

The protocols cycle TCP, ASCII, RTU: the cable of sim-8 is ASCII, of sim-9 RTU, of sim-10 TCP.
"""

from __future__ import annotations

import sqlite3
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

from rig.sim import send

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import line_load  # noqa: E402

pytestmark = pytest.mark.timeout(150)
TIME_SCALE = 50
POSES = 36 + 18


def run_of(client, run_id):
    return client.get(f"/api/runs/{run_id}").json()


def wait_for(client, run_id, predicate, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    run = None
    while time.monotonic() < deadline:
        run = run_of(client, run_id)
        if predicate(run):
            return run
        time.sleep(0.1)
    raise AssertionError(f"run {run_id}: timed out waiting for {what}; last: {run and run['state']} "
                         f"{run and run.get('reason')}")


def query(db: Path, sql: str, *params) -> list[tuple]:
    """Rows of one query on a read-only connection to the server's database (it keeps running meanwhile)."""
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=10)
    try:
        return conn.execute(sql, params).fetchall()
    finally:
        conn.close()


def states_of(db: Path, run_id: int) -> list[tuple[str, str | None]]:
    return query(db, "SELECT state, reason FROM run_events WHERE run_id = ? AND kind = 'state' ORDER BY id", run_id)


def assert_measured_once(db: Path, run_id: int, name: str) -> list[int]:
    """Every pose has one first attempt, and a second only where the fit flagged it as an outlier (the
    documented re-measurement, docs/runner.md); a fault's retry or a resume never adds one."""
    attempts = query(db, "SELECT pose_index, attempt FROM pose_readings WHERE run_id = ? ORDER BY id", run_id)
    flagged = {row[0] for row in query(
        db, "SELECT pose_index FROM run_events WHERE run_id = ? AND kind = 'note' AND detail LIKE '%outlier%'", run_id)}
    assert sorted(index for index, attempt in attempts if attempt == 1) == list(range(POSES)), name
    again = sorted(index for index, attempt in attempts if attempt > 1)
    assert again == sorted(flagged) and all(attempt <= 2 for _, attempt in attempts), (name, again, flagged)
    return again


def finished(run):
    return run["state"] in ("completed", "failed", "aborted")


SCENARIOS = ["drop", "corrupt", "delay", "stall", "estop", "probe_disconnect", "flapping",
             "cable_flapping", "cable_pulled_rtu", "cable_pulled_tcp", "slip"]


@pytest.fixture(scope="module")
def line(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("faults")
    server = line_load.start_server(tmp, len(SCENARIOS), TIME_SCALE, "modbus_tcp,ascii,modbus_rtu", seed=5)
    try:
        assert server.control, server.output  # rig serve --simulate prints the control address
        assert send(server.control, {"cmd": "ping"}) == {"ok": True}
        server.tokens = line_load.make_tokens(server)
        yield server
    finally:
        server.stop()


def scenario(server, stand_id, serial, name, outcome: dict) -> None:
    control = server.control
    headers = {"Authorization": f"Bearer {server.tokens['operator']}"}
    with httpx.Client(base_url=server.url, headers=headers, timeout=20) as client:
        run_id = client.post("/api/runs", json={"stand_id": stand_id, "probe_serial": serial}).json()["id"]
        outcome["run_id"] = run_id
        wait_for(client, run_id, lambda r: r["poses_done"] >= 3 or finished(r), 60, "3 poses")

        def fault(fault, value=True):
            send(control, {"cmd": "fault", "stand": stand_id, "fault": fault, "value": value})

        try:
            if name in ("drop", "corrupt"):
                fault(name, 2)
            elif name == "slip":
                fault("slip", 1)  # fewer than the driver's 3 tries: the retry gets through
            elif name == "delay":
                fault("delay_s", 2.0)
                outcome["while"] = wait_for(client, run_id, lambda r: r["state"] == "suspended" or finished(r), 40,
                                            "suspension")
                fault("delay_s", 0.0)
            elif name == "stall":
                fault("stall", "inclination")
            elif name == "estop":
                fault("estop", True)
            elif name == "probe_disconnect":
                fault("probe_disconnect", True)
                outcome["while"] = wait_for(client, run_id, lambda r: r["state"] == "suspended" or finished(r), 40,
                                            "suspension")
                held = outcome["while"]["poses_done"]
                time.sleep(0.3)
                outcome["held"] = run_of(client, run_id)["poses_done"] == held  # nothing measured meanwhile
                fault("probe_disconnect", False)
            elif name in ("flapping", "cable_flapping"):
                which = "probe_disconnect" if name == "flapping" else "stand_disconnect"
                for _ in range(5):
                    fault(which, True)
                    time.sleep(0.15)
                    fault(which, False)
                    time.sleep(0.25)
            elif name.startswith("cable_pulled"):
                fault("stand_disconnect", True)
                outcome["while"] = wait_for(client, run_id, lambda r: r["state"] == "suspended" or finished(r), 40,
                                            "suspension")
                fault("stand_disconnect", False)
            outcome["final"] = wait_for(client, run_id, finished, 90, "the end of the run")
        finally:
            send(control, {"cmd": "clear", "stand": stand_id})


def test_each_fault_ends_in_its_documented_state(line):
    with httpx.Client(base_url=line.url, headers={"Authorization": f"Bearer {line.tokens['operator']}"}) as client:
        hints = {s["stand_id"]: s["probe_serial_hint"] for s in client.get("/api/stands/status").json()}
    outcomes = {name: {} for name in SCENARIOS}
    errors = []

    def guarded(stand, name):
        try:
            scenario(line, stand, hints[stand], name, outcomes[name])
        except BaseException as error:  # noqa: BLE001 - reported below, with the scenario's name
            errors.append(f"{name}: {error!r}")

    threads = [threading.Thread(target=guarded, args=(f"sim-{k + 1}", name), daemon=True)
               for k, name in enumerate(SCENARIOS)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(140)
    assert not errors, errors
    final = {name: outcome["final"] for name, outcome in outcomes.items()}
    journal = {name: states_of(line.db, outcome["run_id"]) for name, outcome in outcomes.items()}
    summary = {name: (run["state"], run.get("reason")) for name, run in final.items()}

    for name in ("drop", "corrupt"):  # a retry absorbs them: never suspended
        assert final[name]["state"] == "completed", summary
        assert "suspended" not in [s for s, _ in journal[name]], journal[name]
    for name in ("delay", "probe_disconnect", "cable_pulled_rtu", "cable_pulled_tcp"):
        assert outcomes[name]["while"]["state"] == "suspended", summary
        assert final[name]["state"] == "completed", summary
        states = [s for s, _ in journal[name]]
        assert states[states.index("suspended") + 1] == "running"
    assert "sim-3" in outcomes["delay"]["while"]["reason"] or "stand" in outcomes["delay"]["while"]["reason"].lower()
    [(probe_url,)] = query(line.db, "SELECT probe_url FROM stands WHERE id = 'sim-6'")
    assert probe_url in outcomes["probe_disconnect"]["while"]["reason"]  # names the probe's line
    assert outcomes["probe_disconnect"]["held"]
    assert final["stall"]["state"] == "failed" and "stall" in final["stall"]["reason"], summary
    assert final["estop"]["state"] == "failed" and "estop" in final["estop"]["reason"], summary
    assert final["flapping"]["state"] == "completed", summary
    assert final["cable_flapping"]["state"] == "completed", summary
    assert final["slip"]["state"] == "completed", summary
    for name, stand_id in (("cable_pulled_rtu", "sim-9"), ("cable_pulled_tcp", "sim-10")):
        assert stand_id in outcomes[name]["while"]["reason"], outcomes[name]["while"]  # names the stand

    with httpx.Client(base_url=line.url, headers={"Authorization": f"Bearer {line.tokens['qa']}"}) as client:
        for name, run in final.items():
            detail = client.get(f"/api/runs/{run['id']}").json()
            if run["state"] == "completed":
                assert len(detail["certificates"]) == 1, name
                assert sorted(r["pose_index"] for r in detail["readings"]) == list(range(POSES)), name
                again = assert_measured_once(line.db, run["id"], name)
                if name == "slip":
                    assert len(again) == 1, again  # the slipped pose, measured once more
                    [replaced] = detail["superseded_readings"]  # the slipped reading stays on the record
                    assert (replaced["pose_index"], replaced["attempt"]) == (again[0], 1)
                    used = {r["pose_index"]: r["attempt"] for r in detail["readings"]}
                    assert used[again[0]] == 2
                else:
                    assert detail["superseded_readings"] == [], name
            else:
                assert detail["certificates"] == [], name  # a failed run issues nothing
    assert query(line.db, "PRAGMA integrity_check") == [("ok",)]
