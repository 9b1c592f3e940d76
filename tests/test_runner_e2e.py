"""End to end: `rig sim` as a process, `rig calibrate` and `rig runs resume` as processes, real wires.

Covers the issue's evidence: a completed run over Modbus TCP and over serial whose certificate
passes and whose coefficients match the simulated probe's truth within their stated uncertainty;
kill -9 at random poses then resume (every pose exactly once, agreement with an uninterrupted
run, integrity_check ok); a dropped probe link suspends and resumes; E-stop fails with the reason;
Ctrl-C aborts and stops the stand; a certificate altered by one character fails verification.
"""

from __future__ import annotations

import json
import random
import signal
import time
from contextlib import closing

import numpy as np
import pytest

from rig import store
from rig.sim import send
from tests.runner_fixtures import (calibrate_args, calibrating, committed_poses, integrity, rig, sim_process,
                                   wait_for)

pytestmark = pytest.mark.timeout(240)
POSES = 36 + 18


@pytest.fixture(scope="module")
def sim():
    with sim_process(stands=3, seed=11) as endpoints:
        yield endpoints


@pytest.fixture(scope="module")
def reference_run(sim, tmp_path_factory):
    """An uninterrupted calibration of stand 1 over Modbus TCP."""
    db = tmp_path_factory.mktemp("reference") / "ref.db"
    result = rig(*calibrate_args(sim, db), env={"RIG_KEY_DIR": str(db.parent / "keys")})
    assert result.returncode == 0, result.stdout + result.stderr
    return db, result


def certificate_of(db, run_id=1) -> dict:
    with closing(store.open_db(db)) as conn:
        found = store.find_certificates(conn, run_id=run_id)
        assert len(found) == 1
        return store.get_certificate(conn, found[0]["id"])["certificate"]


def journal_states(db, run_id=1) -> list[tuple[str, str | None]]:
    with closing(store.open_db(db)) as conn:
        return [(e["state"], e["reason"]) for e in store.run_events(conn, run_id, kind="state")]


def coefficients(cert: dict) -> tuple[dict, dict]:
    entries = cert["coefficients"]["coefficients"]
    return ({n: e["value"] for n, e in entries.items()}, {n: e["standard_error"] for n, e in entries.items()})


def test_calibration_over_modbus_tcp_passes_and_matches_truth(sim, reference_run):
    db, result = reference_run
    assert "completed: PASS" in result.stdout
    assert "pose 54/54" in result.stdout
    cert = certificate_of(db)
    assert cert["result"] == "pass" and cert["probe_serial"] == sim["stands"][0]["probe_serial"]
    assert sorted(r["pose_index"] for r in cert["readings"]) == list(range(POSES))
    truth = send(sim["control"], {"cmd": "truth", "stand": "sim-1"})["truth"]["coefficients"]
    values, errors = coefficients(cert)
    z = [(values[n] - truth[n]["value"]) / errors[n] for n in values]
    assert max(abs(v) for v in z) < 5, dict(zip(values, np.round(z, 2)))
    assert integrity(db) == "ok"


def test_calibration_over_serial_ascii_passes(sim, tmp_path):
    db = tmp_path / "ascii.db"
    result = rig(*calibrate_args(sim, db, "ascii", 1), env={"RIG_KEY_DIR": str(tmp_path / "keys")})
    assert result.returncode == 0, result.stdout + result.stderr
    assert certificate_of(db)["result"] == "pass"


def test_certificate_export_verify_and_one_altered_character(reference_run, tmp_path):
    db, _ = reference_run
    env = {"RIG_KEY_DIR": str(db.parent / "keys")}
    path = tmp_path / "cert.json"
    assert rig("certificates", "export", "1", "--db", str(db), "--format", "json", "-o", str(path), env=env).returncode == 0
    good = rig("certificates", "verify", str(path), "--trust", str(db.parent / "keys" / "signing_key.pub.pem"))
    assert good.returncode == 0 and good.stdout.startswith("VALID: "), good.stdout + good.stderr
    text = path.read_text()
    where = text.index('"probe_serial": "') + len('"probe_serial": "')
    altered = text[:where] + ("X" if text[where] != "X" else "Y") + text[where + 1:]
    path.write_text(altered)
    bad = rig("certificates", "verify", str(path), "--trust", str(db.parent / "keys" / "signing_key.pub.pem"))
    assert bad.returncode == 1 and "INVALID" in bad.stdout
    for fmt, check in (("pdf", lambda p: p.read_bytes().startswith(b"%PDF")),
                       ("coefficients", lambda p: "K11" in p.read_text())):
        out = tmp_path / f"out.{fmt}"
        assert rig("certificates", "export", "1", "--db", str(db), "--format", fmt, "-o", str(out), env=env).returncode == 0
        assert check(out)
    listing = json.loads(rig("certificates", "list", "--db", str(db), "--json").stdout)
    assert listing[0]["result"] == "pass"
    runs = json.loads(rig("runs", "list", "--db", str(db), "--json").stdout)
    assert runs[0]["state"] == "completed"


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_kill_9_at_a_random_pose_then_resume(sim, reference_run, tmp_path, seed):
    db = tmp_path / "crash.db"
    kill_at = random.Random(seed).randint(2, POSES - 2)
    with calibrating(sim, db, "modbus_tcp", 2) as process:
        wait_for(lambda: committed_poses(db) >= kill_at or process.poll() is not None, 60, f"{kill_at} poses")
        process.send_signal(signal.SIGKILL)
        process.wait(10)
    assert integrity(db) == "ok"
    killed_with = committed_poses(db)
    assert killed_with < POSES
    assert journal_states(db)[-1][0] == "running"  # the crash left it unfinished

    resumed = rig("runs", "resume", "1", "--db", str(db), env={"RIG_KEY_DIR": str(tmp_path / "keys")})
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert integrity(db) == "ok"
    cert = certificate_of(db)
    indices = [(r["pose_index"]) for r in cert["readings"]]
    assert sorted(indices) == list(range(POSES))  # every pose exactly once
    with closing(store.open_db(db)) as conn:
        firsts = [r["pose_index"] for r in store.all_readings(conn, 1) if r["attempt"] == 1]
    assert sorted(firsts) == list(range(POSES))  # none measured twice
    # agrees, within noise, with the uninterrupted run of the same simulated line (another stand's probe,
    # so compare each with its own truth instead): both within their stated uncertainty
    truth = send(sim["control"], {"cmd": "truth", "stand": "sim-3"})["truth"]["coefficients"]
    values, errors = coefficients(cert)
    assert max(abs(values[n] - truth[n]["value"]) / errors[n] for n in values) < 5
    assert [s for s, _ in journal_states(db)].count("running") >= 2


def test_same_probe_resumed_run_agrees_with_uninterrupted_run(sim, reference_run, tmp_path):
    """Interrupt a run on stand 1 and resume it: its coefficients agree with the reference run's."""
    db = tmp_path / "again.db"
    with calibrating(sim, db) as process:
        wait_for(lambda: committed_poses(db) >= 20, 60, "20 poses")
        process.send_signal(signal.SIGKILL)
        process.wait(10)
    assert rig("runs", "resume", "1", "--db", str(db), env={"RIG_KEY_DIR": str(tmp_path / "keys")}).returncode == 0
    interrupted = coefficients(certificate_of(db))
    uninterrupted = coefficients(certificate_of(reference_run[0]))
    for name, value in interrupted[0].items():
        combined = np.hypot(interrupted[1][name], uninterrupted[1][name])
        assert abs(value - uninterrupted[0][name]) < 5 * combined, name


def test_dropped_probe_link_suspends_then_resumes(sim, tmp_path):
    db = tmp_path / "drop.db"
    with calibrating(sim, db, "modbus_tcp", 1) as process:
        try:
            wait_for(lambda: committed_poses(db) >= 5, 60, "5 poses")
            send(sim["control"], {"cmd": "fault", "stand": "sim-2", "fault": "probe_disconnect", "value": True})
            wait_for(lambda: any(s == "suspended" for s, _ in journal_states(db)), 30, "suspension")
            held = committed_poses(db)
            time.sleep(0.5)
            assert committed_poses(db) == held  # nothing measured while the probe is gone
            send(sim["control"], {"cmd": "fault", "stand": "sim-2", "fault": "probe_disconnect", "value": False})
            out, err = process.communicate(timeout=120)
        finally:
            send(sim["control"], {"cmd": "clear", "stand": "sim-2"})
    assert process.returncode == 0, out + err
    states = [s for s, _ in journal_states(db)]
    assert states[-1] == "completed"
    suspended_at = states.index("suspended")
    assert states[suspended_at + 1] == "running"
    reason = dict(journal_states(db))["suspended"]
    assert sim["stands"][1]["probe"] in reason or "probe" in reason.lower()
    assert certificate_of(db)["result"] == "pass"


def test_estop_fails_the_run_with_its_reason(sim, tmp_path):
    db = tmp_path / "estop.db"
    with calibrating(sim, db, "modbus_tcp", 1) as process:
        try:
            wait_for(lambda: committed_poses(db) >= 4, 60, "4 poses")
            send(sim["control"], {"cmd": "fault", "stand": "sim-2", "fault": "estop", "value": True})
            out, err = process.communicate(timeout=60)
        finally:
            send(sim["control"], {"cmd": "clear", "stand": "sim-2"})  # releases the E-stop and resets the alarm
    assert process.returncode == 1
    state, reason = journal_states(db)[-1]
    assert state == "failed" and "estop" in reason
    assert "estop" in out
    with closing(store.open_db(db)) as conn:
        assert store.find_certificates(conn, run_id=1) == []


def test_ctrl_c_aborts_and_stops_the_stand(sim, tmp_path):
    db = tmp_path / "abort.db"
    with calibrating(sim, db, "modbus_tcp", 1) as process:
        wait_for(lambda: committed_poses(db) >= 3, 60, "3 poses")
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=60)
    assert process.returncode == 1
    state, reason = journal_states(db)[-1]
    assert state == "aborted" and "Ctrl-C" in reason
    status = send(sim["control"], {"cmd": "state", "stand": "sim-2"})
    assert status["state"]["moving"] is False
    assert status["stops"] >= 1


def test_overdue_stand_cannot_start(sim, tmp_path):
    db = tmp_path / "overdue.db"
    stations = tmp_path / "stations.toml"
    stations.write_text(
        f'[stands.old]\nurl = "modbus-tcp://{sim["stands"][0]["modbus_tcp"]}"\n'
        f'probe = "serial://{sim["stands"][0]["probe"]}"\nreference_due_date = "2020-01-01"\n')
    result = rig("calibrate", "--db", str(db), "--stations", str(stations), "--stand", "old",
                 "--serial", sim["stands"][0]["probe_serial"], "--operator", "t")
    assert result.returncode == 1
    assert "old" in result.stderr and "2020-01-01" in result.stderr and "Traceback" not in result.stderr


def test_wrong_probe_serial_fails_clearly(sim, tmp_path):
    db = tmp_path / "wrong.db"
    args = calibrate_args(sim, db)
    args[args.index("--serial") + 1] = "NOT-THIS-ONE"
    result = rig(*args, env={"RIG_KEY_DIR": str(tmp_path / "keys")})
    assert result.returncode == 1
    assert "NOT-THIS-ONE" in result.stdout and sim["stands"][0]["probe_serial"] in result.stdout


def test_runs_abort_refuses_a_run_another_process_executes_and_ends_a_crashed_one(sim, tmp_path):
    db = tmp_path / "abort2.db"
    with calibrating(sim, db, "modbus_tcp", 1) as process:
        wait_for(lambda: committed_poses(db) >= 2, 60, "2 poses")
        refused = rig("runs", "abort", "1", "--db", str(db))
        assert refused.returncode == 1 and "another process" in refused.stderr
        process.send_signal(signal.SIGKILL)
        process.wait(10)
    stops_before = send(sim["control"], {"cmd": "state", "stand": "sim-2"})["stops"]
    ended = rig("runs", "abort", "1", "--db", str(db), "--operator", "qa-lead")
    assert ended.returncode == 0 and "aborted" in ended.stdout, ended.stderr
    assert journal_states(db)[-1] == ("aborted", "aborted by qa-lead")
    assert send(sim["control"], {"cmd": "state", "stand": "sim-2"})["stops"] > stops_before
    again = rig("runs", "resume", "1", "--db", str(db))
    assert again.returncode == 1 and "already aborted" in again.stderr
