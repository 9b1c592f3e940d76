"""Real threads, each with its own connection, on one database file."""

from __future__ import annotations

import threading
from datetime import date, timedelta

from rig import store

SHA = "0" * 64


def test_concurrent_create_run_on_one_stand_exactly_one_wins(tmp_path):
    path = tmp_path / "race.db"
    setup = store.open_db(path)
    store.upsert_stand(setup, "S1", "Stand 1", reference_due_date=(date.today() + timedelta(days=9)).isoformat())
    setup.close()
    threads_count = 8
    barrier = threading.Barrier(threads_count)
    outcomes: list = []
    lock = threading.Lock()

    def contender(i: int):
        db = store.open_db(path)
        try:
            barrier.wait()
            try:
                run = store.create_run(db, "S1", f"P{i}", "yan2017-36", SHA, "yan2017", f"op{i}")
                result = ("won", run)
            except store.StandBusy as error:
                result = ("busy", error.run_id)
            except Exception as error:  # any other outcome is a failure of the test
                result = ("error", repr(error))
        finally:
            db.close()
        with lock:
            outcomes.append(result)

    threads = [threading.Thread(target=contender, args=(i,)) for i in range(threads_count)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(30)
    winners = [value for kind, value in outcomes if kind == "won"]
    assert len(outcomes) == threads_count
    assert len(winners) == 1, outcomes
    assert all(kind == "busy" and value == winners[0] for kind, value in outcomes if kind != "won"), outcomes
    db = store.open_db(path)
    assert db.execute("SELECT COUNT(*) FROM runs").fetchone()[0] == 1  # the losers left nothing behind
    assert store.unfinished_runs(db) == winners
    db.close()


def test_readers_and_a_writer_in_threads(tmp_path):
    path = tmp_path / "rw.db"
    db = store.open_db(path)
    store.upsert_stand(db, "S1", "Stand 1")
    run = store.create_run(db, "S1", "P1", "seq", SHA, "yan2017", "alice")
    db.close()
    errors: list = []
    done = threading.Event()

    def writer():
        conn = store.open_db(path)
        try:
            for i in range(60):
                store.record_reading(conn, run, i, 1, dict(inclination_deg=0.0, toolface_deg=0.0,
                                                           ax=0.0, ay=0.0, az=1.0))
        except Exception as error:
            errors.append(repr(error))
        finally:
            done.set()
            conn.close()

    def reader():
        conn = store.open_db(path)
        try:
            while not done.is_set():
                status = store.get_run(conn, run)
                readings = store.committed_readings(conn, run)
                assert status["poses_done"] <= 60 and len(readings) <= 60
        except Exception as error:
            errors.append(repr(error))
        finally:
            conn.close()

    threads = [threading.Thread(target=writer)] + [threading.Thread(target=reader) for _ in range(3)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(30)
    assert errors == []
    conn = store.open_db(path)
    assert store.next_pose_index(conn, run) == 60
    conn.close()
