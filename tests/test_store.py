"""rig.store on SQLite files on disk: schema, migrations, the journal, leases, readings, users."""

from __future__ import annotations

import sqlite3
from datetime import date, timedelta

import pytest

from rig import store
from rig.store.connection import write_transaction

SHA = "0" * 64


@pytest.fixture
def db(tmp_path):
    database = store.open_db(tmp_path / "rig.db")
    store.upsert_stand(database, "S1", "Stand 1", reference_certificate="TX3S-REF-1",
                       reference_due_date=(date.today() + timedelta(days=100)).isoformat())
    yield database
    database.close()


def new_run(db, stand="S1", serial="P0001"):
    return store.create_run(db, stand, serial, "yan2017-36", SHA, "yan2017", "alice", {"samples": 64},
                            poses_total=36)


def reading(i: int, **extra) -> dict:
    return dict(position=i + 1, inclination_deg=-90.0 + 10 * i, toolface_deg=0.0, ax=0.0, ay=1.0, az=0.01 * i,
                ax_std=1e-4, ay_std=1e-4, az_std=1e-4, count=64, raw_samples=[[0.0, 1.0, 0.0]] * 3,
                temperature_c=21.5, **extra)


def test_schema_from_empty_has_every_table_and_view(tmp_path):
    db = store.open_db(tmp_path / "new.db")
    assert store.schema_version(db) == store.LATEST_VERSION == store.MIGRATIONS[-1].version
    tables = set(db.table_names())
    assert {"stands", "probes", "runs", "run_events", "pose_readings", "solutions", "certificates",
            "revocations", "users", "tokens", "audit_log", "stand_leases", "schema_version", "procedures"} <= tables
    assert {"run_status", "certificate_status", "committed_pose_readings", "stand_status"} <= set(db.view_names())
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert db.execute("PRAGMA foreign_keys").fetchone()[0] == 1
    assert db.execute("PRAGMA busy_timeout").fetchone()[0] >= 1000
    db.close()
    again = store.open_db(tmp_path / "new.db")  # a second open migrates nothing
    assert [r["version"] for r in again.query("SELECT version FROM schema_version")] == [
        migration.version for migration in store.MIGRATIONS]
    again.close()


def test_path_resolution(tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_DB", str(tmp_path / "env.db"))
    assert store.resolve_db_path() == tmp_path / "env.db"
    assert store.resolve_db_path(tmp_path / "x.db") == tmp_path / "x.db"
    monkeypatch.delenv("RIG_DB")
    assert store.resolve_db_path().name == "calibrations.db"
    assert store.resolve_db_path().parent == store.connection.repository_root()


def test_newer_schema_refused(tmp_path):
    db = store.open_db(tmp_path / "a.db")
    db.execute("INSERT INTO schema_version VALUES (99, 'future', 'now')")
    db.close()
    with pytest.raises(store.SchemaTooNew, match="upgrade rig"):
        store.open_db(tmp_path / "a.db")


def test_foreign_keys_enforced(db):
    with pytest.raises(sqlite3.IntegrityError, match="FOREIGN KEY"):
        db.execute("INSERT INTO run_events (run_id, at, kind) VALUES (999, 'now', 'note')")
    with pytest.raises(store.NotFound):
        store.create_run(db, "NO-SUCH-STAND", "P1", "s", SHA, "yan2017", "alice")


def test_journal_is_append_only_and_state_derived(db):
    run = new_run(db)
    assert store.get_run(db, run)["state"] == "queued"
    store.append_event(db, run, "state", "running")
    store.append_event(db, run, "state", "suspended", detail={"reason": "link dropped"})
    status = store.get_run(db, run)
    assert (status["state"], status["reason"]) == ("suspended", "link dropped")
    store.append_event(db, run, "note", detail={"text": "cable replugged"})
    store.append_event(db, run, "state", "running")
    assert store.get_run(db, run)["state"] == "running"
    assert [e["state"] for e in store.run_events(db, run, kind="state")] == ["queued", "running", "suspended",
                                                                              "running"]
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        db.execute("UPDATE run_events SET state = 'completed' WHERE run_id = ?", [run])
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        db.execute("DELETE FROM run_events WHERE run_id = ?", [run])
    assert "state" not in db.table("runs").columns_dict  # no state column to update in place
    with pytest.raises(ValueError, match="not one of"):
        store.append_event(db, run, "state", "exploded")


def test_terminal_state_releases_stand_and_is_final(db):
    run = new_run(db)
    with pytest.raises(store.StandBusy, match=f"run {run}"):
        new_run(db, serial="P0002")
    store.append_event(db, run, "state", "running")
    store.append_event(db, run, "state", "aborted", reason="operator pressed abort")
    assert store.get_run(db, run)["holds_stand"] is False
    with pytest.raises(store.RunFinished):
        store.append_event(db, run, "state", "running")
    second = new_run(db, serial="P0002")
    assert store.unfinished_runs(db) == [second]


def test_overdue_stand_refused(db):
    store.upsert_stand(db, "OLD", "Old stand", reference_due_date="2020-01-31")
    with pytest.raises(store.StandCalibrationOverdue, match="2020-01-31"):
        new_run(db, stand="OLD")
    assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 0
    assert store.list_stands(db)[0]["overdue"] == 1
    with pytest.raises(ValueError, match="YYYY-MM-DD"):
        store.upsert_stand(db, "OLD", reference_due_date="31/01/2020")


def test_readings_latest_attempt_and_next_pose(db):
    run = new_run(db)
    store.append_event(db, run, "state", "running")
    for i in range(3):
        store.record_reading(db, run, i, 1, reading(i))
    store.record_reading(db, run, 1, 2, reading(1, settle_s=2.5))  # re-measured outlier
    committed = store.committed_readings(db, run)
    assert [(r["pose_index"], r["attempt"]) for r in committed] == [(0, 1), (1, 2), (2, 1)]
    assert committed[1]["extra"] == {"settle_s": 2.5}
    assert committed[0]["raw_samples"] == [[0.0, 1.0, 0.0]] * 3
    assert store.next_pose_index(db, run) == 3
    values = store.committed_values(db, run)  # the same rows without the JSON columns, for a fit
    assert [(r["pose_index"], r["attempt"], r["ax"]) for r in values] == \
        [(r["pose_index"], r["attempt"], r["ax"]) for r in committed]
    assert "raw_samples" not in values[0] and "extra" not in values[0]
    assert store.attempts_by_pose(db, run) == {0: 1, 1: 2, 2: 1}
    assert [(r["pose_index"], r["attempt"]) for r in store.superseded_values(db, run)] == [(1, 1)]
    assert store.get_run(db, run)["poses_done"] == 3
    assert len(store.all_readings(db, run)) == 4
    assert len(store.run_events(db, run, kind="pose")) == 4
    with pytest.raises(store.DuplicateReading, match="next pose to measure is 3"):
        store.record_reading(db, run, 2, 1, reading(2))
    with pytest.raises(ValueError, match="lacks ax"):
        store.record_reading(db, run, 3, 1, {"inclination_deg": 0, "toolface_deg": 0, "ay": 1, "az": 0})
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        db.execute("DELETE FROM pose_readings")


def test_record_reading_is_atomic(db, monkeypatch):
    run = new_run(db)
    from rig.store import runs

    def broken(*args, **kwargs):
        raise RuntimeError("power cut between the reading and its journal row")

    monkeypatch.setattr(runs, "_insert_event", broken)
    with pytest.raises(RuntimeError, match="power cut"):
        store.record_reading(db, run, 0, 1, reading(0))
    monkeypatch.undo()
    assert db.execute("SELECT COUNT(*) FROM pose_readings").fetchone()[0] == 0
    assert store.next_pose_index(db, run) == 0
    assert not db.conn.in_transaction
    store.record_reading(db, run, 0, 1, reading(0))  # and the connection still works
    assert store.next_pose_index(db, run) == 1


def test_outer_transaction_groups_writes(db):
    run = new_run(db)
    with pytest.raises(KeyError):
        with write_transaction(db):
            store.record_reading(db, run, 0, 1, reading(0))
            store.append_event(db, run, "note", detail={"text": "inside"})
            raise KeyError("undo both")
    assert store.run_events(db, run, kind="note") == []
    assert store.committed_readings(db, run) == []


def test_list_runs_filters(db):
    store.upsert_stand(db, "S2", "Stand 2")
    first = new_run(db)
    second = new_run(db, stand="S2", serial="P0002")
    store.append_event(db, first, "state", "failed", reason="probe never settled at pose 4")
    assert [r["id"] for r in store.list_runs(db)] == [second, first]
    assert [r["id"] for r in store.list_runs(db, state="failed")] == [first]
    assert [r["id"] for r in store.list_runs(db, probe_serial="P0002")] == [second]
    assert [r["id"] for r in store.list_runs(db, stand_id="S1", date_from=date.today().isoformat(),
                                             date_to=date.today().isoformat())] == [first]
    assert store.list_runs(db, state="failed")[0]["reason"] == "probe never settled at pose 4"
    assert store.list_probes(db)[0]["runs"] == 1


def test_solution_stored_and_append_only(db):
    run = new_run(db)
    solution = {"format": "rig-coefficients", "model": "yan2017", "coefficients": {"k11": {"value": 1.0}}}
    store.store_solution(db, run, solution)
    assert store.latest_solution(db, run) == solution
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        db.execute("UPDATE solutions SET model = 'linear6'")


def test_users_tokens_audit(db):
    password = store.add_user(db, "ops", "operator")
    assert len(password) >= 12
    store.add_user(db, "qa", "qa", password="s3cret-pass")
    assert store.verify_password(db, "qa", "s3cret-pass")["role"] == "qa"
    assert store.verify_password(db, "qa", "wrong") is None
    assert store.verify_password(db, "nobody", "s3cret-pass") is None
    stored = db.execute("SELECT password_hash FROM users WHERE name = 'qa'").fetchone()[0]
    assert "s3cret-pass" not in stored and stored.startswith("scrypt$")
    with pytest.raises(ValueError, match="role"):
        store.add_user(db, "x", "superuser")
    with pytest.raises(store.StoreError, match="already exists"):
        store.add_user(db, "qa", "qa")
    token = store.create_token(db, "qa", label="LIMS")
    assert store.user_for_token(db, token)["name"] == "qa"
    assert store.user_for_token(db, token + "x") is None
    assert token not in str(list(db.query("SELECT * FROM tokens")))
    store.set_disabled(db, "qa")
    assert store.user_for_token(db, token) is None
    assert store.verify_password(db, "qa", "s3cret-pass") is None
    store.set_disabled(db, "qa", False)
    assert store.revoke_token(db, token) is True
    assert store.user_for_token(db, token) is None
    entry = store.audit(db, "qa", "certificate.revoke", "RIG-2026-000001", {"reason": "typo"})
    assert store.audit_entries(db)[0]["id"] == entry
    assert store.audit_entries(db, user="qa")[0]["detail"] == {"reason": "typo"}
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        db.execute("DELETE FROM audit_log")


def test_certificate_lookup_by_odd_ids_is_not_found(tmp_path):
    from rig.store import NotFound, get_certificate, open_db

    db = open_db(tmp_path / "odd.db")
    for odd in ("³", "٣", str(2**63), str(2**70), "-1", "RIG-1999-000001"):
        with pytest.raises(NotFound):
            get_certificate(db, odd)
    db.close()


@pytest.mark.serial  # gives up within 2 s: runs alone (tests/conftest.py)
def test_writers_of_one_process_queue_on_one_lock_and_give_up_with_a_clear_error(tmp_path, monkeypatch):
    """A writer waits for another thread's write transaction, and after BUSY_TIMEOUT_MS says why it stopped."""
    import threading
    import time

    from rig.store import connection

    path = tmp_path / "lock.db"
    store.open_db(path).close()
    holding, release, order = threading.Event(), threading.Event(), []

    def hold():
        db = store.open_db(path)
        with write_transaction(db):
            store.ensure_probe(db, "HELD")
            holding.set()
            release.wait(5)
            order.append("first")
        db.close()

    holder = threading.Thread(target=hold)
    holder.start()
    assert holding.wait(5)
    monkeypatch.setattr(connection, "BUSY_TIMEOUT_MS", 200)
    db = store.open_db(path)
    started = time.monotonic()
    with pytest.raises(sqlite3.OperationalError, match="another writer of this process held it for 0.2 s"):
        with write_transaction(db):
            pass
    assert time.monotonic() - started < 2
    monkeypatch.setattr(connection, "BUSY_TIMEOUT_MS", 10_000)

    def wait_then_write():
        other = store.open_db(path)
        store.ensure_probe(other, "WAITED")
        order.append("second")
        other.close()

    waiter = threading.Thread(target=wait_then_write)
    waiter.start()
    time.sleep(0.1)
    release.set()
    holder.join(5)
    waiter.join(5)
    assert order == ["first", "second"]
    assert store.get_probe(db, "WAITED")["serial"] == "WAITED"
    db.close()


def test_json_columns_are_plain_and_refuse_non_finite_numbers_anywhere():
    import math

    import numpy as np

    from rig.json_values import dumps, plain

    assert plain({"a": (1, 2.5), "b": np.array([[1.0, 2.0]]), "c": np.float64(3.0), "d": [True, None, "x"]}) == \
        {"a": [1, 2.5], "b": [[1.0, 2.0]], "c": 3.0, "d": [True, None, "x"]}
    samples = [[0.1, 0.2, 0.3]] * 4
    assert plain(samples) == samples and plain(samples)[0] is not samples[0]  # a copy, not the caller's list
    for bad in ([[0.1, math.nan, 0.3]], {"x": [1.0, math.inf]}, np.array([1.0, np.nan]), math.nan):
        with pytest.raises(ValueError, match="NaN or infinite"):
            dumps(bad)
    assert plain({"x": [1.0, math.nan]}, non_finite="null") == {"x": [1.0, None]}
