"""`rig db backup` while runs write, the restore of its copy, and `rig db check`.

The backup runs as its own process (`rig db backup`) while an in-process RunEngine calibrates on a
simulated line, so the copy is taken under real concurrent writes. Each copy must pass
integrity_check, its certificates must verify against the signing key, and the running run's
journal in it must be a prefix of the journal the run finally wrote, with every journaled pose's
reading present. The restore opens a copy taken mid-run and finishes that run from it.
"""

from __future__ import annotations

import shutil
import sqlite3
import time
from contextlib import closing

import pytest

from rig import store
from rig.certificates import signing
from rig.cli.db_commands import check_database
from rig.cli.main import main
from rig.runner import RunEngine
from rig.sim import SimulatedLine
from rig.runner.stations import bindings, register_stations, simulated_stations
from tests.runner_fixtures import rig

pytestmark = pytest.mark.timeout(180)
SHORT = {"time_scale": 50.0, "verification": "verify-smoke", "samples_per_pose": 16}


@pytest.fixture(scope="module")
def line():
    with SimulatedLine(stands=2, time_scale=50.0, seed=31) as simulated:
        yield simulated


@pytest.fixture
def setup(line, tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    db_path = tmp_path / "live.db"
    stations = simulated_stations(line.endpoints(), protocols=("modbus_tcp",))
    with closing(store.open_db(db_path)) as db:
        register_stations(db, stations)
    engine = RunEngine(db_path, bindings(stations))
    yield engine, db_path, stations
    engine.shutdown(5)


def trusted_key(tmp_path):
    return [tmp_path / "keys" / "signing_key.pub.pem"]


def journal(db_path, run_id):
    with closing(sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)) as conn:
        return conn.execute("SELECT id, kind, state, pose_index, detail FROM run_events WHERE run_id = ? ORDER BY id",
                            [run_id]).fetchall()


def readings(db_path, run_id):
    with closing(sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)) as conn:
        return conn.execute("SELECT id, pose_index, attempt, ax FROM pose_readings WHERE run_id = ? ORDER BY id",
                            [run_id]).fetchall()


def verify_certificates(db_path, keys) -> int:
    with closing(store.open_db(db_path)) as db:
        found = store.find_certificates(db)
        for row in found:
            ok, reason = signing.verify(store.certificate_document(db, row["id"]), keys)
            assert ok, reason
    return len(found)


def test_backup_while_a_run_writes_then_restore_and_finish_it(setup, line, tmp_path):
    engine, db_path, _ = setup
    done = engine.start_run("sim-1", line.stands[0].probe.serial, "yan2017-sphere-12", operator="op", options=SHORT)
    assert engine.wait(done, 60) == "completed"
    running = engine.start_run("sim-2", line.stands[1].probe.serial, "yan2017-36", operator="op",
                               options={**SHORT, "verification": "verify-production"})
    copies = []
    deadline = time.monotonic() + 90
    while len(copies) < 4 and time.monotonic() < deadline and engine.active_runs():
        copy = tmp_path / f"copy-{len(copies)}.db"
        result = rig("db", "backup", str(copy), "--db", str(db_path), timeout_s=60)
        assert result.returncode == 0, result.stdout + result.stderr
        assert "integrity ok" in result.stdout
        copies.append((copy, len(readings(copy, running))))
        time.sleep(0.3)
    assert engine.wait(running, 120) == "completed"
    final_journal = journal(db_path, running)
    final_readings = readings(db_path, running)
    mid_run = [c for c, n in copies if 0 < n < len(final_readings)]
    assert mid_run, f"no backup was taken mid-run: {copies}"

    for copy, _ in copies:
        assert check_database(copy)["ok"], check_database(copy)["problems"]
        assert verify_certificates(copy, trusted_key(tmp_path)) >= 1
        copied = journal(copy, running)
        assert copied == final_journal[:len(copied)]  # a consistent prefix of what the run wrote
        copied_readings = readings(copy, running)
        assert copied_readings == final_readings[:len(copied_readings)]
        pose_events = [e for e in copied if e[1] == "pose"]
        assert len(pose_events) == len(copied_readings)  # every journaled pose has its reading, and no more

    # restore: a copy taken mid-run is a working database; the run it caught resumes there and completes
    restored = tmp_path / "restored.db"
    shutil.copy(mid_run[-1], restored)
    assert main(["db", "check", str(restored)]) == 0
    stations = simulated_stations(line.endpoints(), protocols=("modbus_tcp",))
    again = RunEngine(restored, bindings(stations))
    try:
        assert again.resume_unfinished() == [running]
        assert again.wait(running, 120) == "completed"
    finally:
        again.shutdown(5)
    with closing(store.open_db(restored)) as db:
        indices = sorted(r["pose_index"] for r in store.committed_readings(db, running))
        firsts = sorted(r["pose_index"] for r in store.all_readings(db, running) if r["attempt"] == 1)
    assert indices == firsts == list(range(36 + 18))
    assert verify_certificates(restored, trusted_key(tmp_path)) == 2
    assert check_database(restored)["ok"]


def test_backup_refusals_are_one_clear_line(setup, tmp_path, capsys):
    _, db_path, _ = setup
    assert main(["db", "backup", str(tmp_path / "a.db"), "--db", str(tmp_path / "missing.db")]) == 1
    assert "no database at" in capsys.readouterr().err
    assert main(["db", "backup", str(db_path), "--db", str(db_path), "--force"]) == 1
    assert "the database itself" in capsys.readouterr().err
    target = tmp_path / "b.db"
    assert main(["db", "backup", str(target), "--db", str(db_path)]) == 0
    assert main(["db", "backup", str(target), "--db", str(db_path)]) == 1
    assert "--force" in capsys.readouterr().err
    assert main(["db", "backup", str(target), "--db", str(db_path), "--force"]) == 0
    assert main(["db", "backup", str(tmp_path / "no" / "c.db"), "--db", str(db_path)]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.partial"))


def test_db_check_finds_corruption_foreign_key_violations_and_a_newer_schema(setup, tmp_path, capsys):
    _, db_path, _ = setup
    assert main(["db", "check", "--db", str(db_path)]) == 0
    assert capsys.readouterr().out.startswith("ok:")

    orphan = tmp_path / "orphan.db"
    assert main(["db", "backup", str(orphan), "--db", str(db_path)]) == 0
    with closing(sqlite3.connect(orphan)) as conn:  # foreign keys are off on a plain connection
        conn.execute("INSERT INTO run_events (run_id, at, kind, detail) VALUES (999, 'x', 'note', '{}')")
        conn.commit()
    assert main(["db", "check", str(orphan)]) == 1
    assert "foreign_key_check" in capsys.readouterr().out

    newer = tmp_path / "newer.db"
    assert main(["db", "backup", str(newer), "--db", str(db_path)]) == 0
    with closing(sqlite3.connect(newer)) as conn:
        conn.execute("INSERT INTO schema_version VALUES (99, 'from the future', 'x')")
        conn.commit()
    assert main(["db", "check", str(newer)]) == 1
    assert "newer than this rig" in capsys.readouterr().out

    damaged = tmp_path / "damaged.db"
    assert main(["db", "backup", str(damaged), "--db", str(db_path)]) == 0
    data = bytearray(damaged.read_bytes())
    page = 4096
    for offset in range(2 * page, len(data) - page, page):  # scribble over every page after the first two
        data[offset + 8: offset + 200] = b"\xa5" * 192
    damaged.write_bytes(bytes(data))
    assert main(["db", "check", str(damaged), "--json"]) == 1
    assert '"ok": false' in capsys.readouterr().out
    (tmp_path / "text.db").write_text("not a database")
    assert main(["db", "check", str(tmp_path / "text.db")]) == 1
    assert "cannot read" in capsys.readouterr().out
