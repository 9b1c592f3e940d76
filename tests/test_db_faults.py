"""Database faults during a run: a full disk and a read-only database suspend the run, corrupt nothing,
and the run resumes and completes when the fault clears.

Made real, not mocked: the full disk is a small tmpfs holding the database, filled up by another
file mid-run (SQLITE_FULL); the read-only database is the immutable flag (chattr +i) on the
database and its WAL while the runner holds them open (SQLITE_IOERR_WRITE on its writes,
SQLITE_READONLY on fresh connections). Both need root; each test skips, saying why, where the
mechanism is not available. PRAGMA integrity_check is run during the fault and after.
"""

from __future__ import annotations

import sqlite3
import subprocess
import time
from contextlib import closing, contextmanager
from pathlib import Path

import pytest

from rig import store
from rig.certificates import signing
from rig.sim import SimulatedLine
from tests.runner_fixtures import engine_on, wait_for

pytestmark = pytest.mark.timeout(180)
OPTIONS = {"time_scale": 50.0, "verification": "verify-smoke", "samples_per_pose": 16, "retry_interval_s": 1.0,
           "retry_interval_max_s": 5.0}
POSES = 12 + 5


@pytest.fixture(scope="module")
def line():
    with SimulatedLine(stands=1, time_scale=50.0, seed=41) as simulated:
        yield simulated


@contextmanager
def tmpfs(where: Path, size: str):
    where.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                            capture_output=True, text=True)
    if result.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root and CAP_SYS_ADMIN): {result.stderr.strip()}")
    try:
        yield where
    finally:
        if subprocess.run(["umount", str(where)], capture_output=True).returncode != 0:
            subprocess.run(["umount", "-l", str(where)], capture_output=True)


def set_immutable(paths, on: bool) -> None:
    flag = "+i" if on else "-i"
    result = subprocess.run(["chattr", flag, *map(str, paths)], capture_output=True, text=True)
    if result.returncode != 0:
        if on:
            pytest.skip(f"cannot set the immutable flag here (needs root and a file system with it): "
                        f"{result.stderr.strip()}")
        raise RuntimeError(result.stderr)


def read_only(db_path: Path):
    return closing(sqlite3.connect(f"file:{db_path}?mode=ro", uri=True, timeout=5))


def poses_done(db_path: Path) -> int:
    with read_only(db_path) as conn:
        return conn.execute("SELECT count(*) FROM pose_readings").fetchone()[0]


def integrity(db_path: Path) -> str:
    with read_only(db_path) as conn:
        return conn.execute("PRAGMA integrity_check").fetchone()[0]


def start(line, db_path: Path, tmp_path: Path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    engine = engine_on(line, db_path)
    subscription = engine.subscribe()
    run_id = engine.start_run("sim-1", line.stands[0].probe.serial, "yan2017-sphere-12", operator="op",
                              options=OPTIONS)
    return engine, subscription, run_id


def live_suspension(subscription, timeout_s: float = 30) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        event = subscription.get(0.1)
        if event and event.get("type") == "state" and event.get("state") == "suspended":
            return event
    raise AssertionError("the run did not suspend")


def check_outcome(db_path: Path, tmp_path: Path, run_id: int, reason_has: str) -> None:
    assert integrity(db_path) == "ok"
    with closing(store.open_db(db_path)) as db:
        states = [(e["state"], e["reason"], e["detail"]) for e in store.run_events(db, run_id, kind="state")]
        firsts = sorted(r["pose_index"] for r in store.all_readings(db, run_id) if r["attempt"] == 1)
        committed = sorted(r["pose_index"] for r in store.committed_readings(db, run_id))
        (cert_row,) = store.find_certificates(db, run_id=run_id)
        certificate = store.certificate_document(db, cert_row["id"])
        violations = db.execute("PRAGMA foreign_key_check").fetchall()
    names = [s for s, _, _ in states]
    assert names[-1] == "completed"
    suspended = [i for i, (s, _, _) in enumerate(states) if s == "suspended"]
    assert suspended, names
    reason = states[suspended[0]][1]
    assert reason_has in reason and "refused a write" in reason, reason
    assert names[suspended[0] + 1] == "running"  # journaled (late, in order) and then resumed
    assert committed == firsts == list(range(POSES))  # no pose lost, none measured twice
    assert violations == []
    ok, why = signing.verify(certificate, [tmp_path / "keys" / "signing_key.pub.pem"])
    assert ok, why


def test_full_disk_suspends_the_run_and_it_completes_when_space_is_freed(line, tmp_path, monkeypatch):
    with tmpfs(tmp_path / "small-disk", "3m") as disk:
        db_path = disk / "runs.db"
        engine, subscription, run_id = start(line, db_path, tmp_path, monkeypatch)
        filler = disk / "filler"
        try:
            wait_for(lambda: poses_done(db_path) >= 3, 60, "3 poses")
            with open(filler, "wb") as handle:  # take every free block of the file system
                chunk = b"\0" * 65536
                for _ in range(1000):  # bounded: 64 MB at most, far beyond the 3 MB disk
                    try:
                        handle.write(chunk)
                        handle.flush()
                    except OSError:
                        break
            event = live_suspension(subscription)
            assert "full" in event["reason"], event
            held = poses_done(db_path)
            time.sleep(0.5)
            assert poses_done(db_path) == held  # nothing is measured while the record cannot be kept
            assert integrity(db_path) == "ok"
        finally:
            filler.unlink(missing_ok=True)
        try:
            assert engine.wait(run_id, 120) == "completed"
        finally:
            engine.shutdown(5)
            subscription.close()
        check_outcome(db_path, tmp_path, run_id, "full")


def test_read_only_database_suspends_the_run_and_it_completes_when_writable_again(line, tmp_path, monkeypatch):
    db_path = tmp_path / "runs.db"
    engine, subscription, run_id = start(line, db_path, tmp_path, monkeypatch)
    files = [db_path, Path(f"{db_path}-wal")]  # not -shm: SQLite maps it, and a write to an immutable map is SIGBUS
    try:
        wait_for(lambda: poses_done(db_path) >= 3, 60, "3 poses")
        set_immutable(files, True)
        try:
            event = live_suspension(subscription)
            assert "refused a write" in event["reason"], event
            held = poses_done(db_path)
            time.sleep(0.5)
            assert poses_done(db_path) == held
            assert integrity(db_path) == "ok"
            with pytest.raises(sqlite3.OperationalError):  # really read-only, for everyone
                with closing(sqlite3.connect(db_path)) as other:
                    other.execute("INSERT INTO run_events (run_id, at, kind, detail) VALUES (?, 'x', 'note', '{}')",
                                  [run_id])
                    other.commit()
        finally:
            set_immutable(files, False)
        assert engine.wait(run_id, 120) == "completed"
    finally:
        set_immutable([f for f in files if f.exists()], False)
        engine.shutdown(5)
        subscription.close()
    check_outcome(db_path, tmp_path, run_id, "SQLITE_")


def test_a_run_whose_database_turns_read_only_before_it_starts_waits_instead_of_dying(line, tmp_path,
                                                                                   monkeypatch):
    """Between creating a run and its thread's first write, the database (file and folder) turns
    read-only: the thread could not open or journal and ended, leaving the run 'queued' with nobody
    executing it. Now it waits for the database and then runs to completion."""
    folder = tmp_path / "db"
    folder.mkdir()
    db_path = folder / "start.db"
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    engine = engine_on(line, db_path)
    original = engine._spawn
    locked = [db_path, folder]

    def spawn_read_only(run_id):
        (folder / ".rig" / "locks").mkdir(parents=True, exist_ok=True)
        set_immutable(locked, True)
        original(run_id)

    monkeypatch.setattr(engine, "_spawn", spawn_read_only)
    try:
        run_id = engine.start_run("sim-1", line.stands[0].probe.serial, "yan2017-sphere-12", operator="op",
                                  options=OPTIONS)
        time.sleep(1.0)
        assert engine.active_runs() == [run_id]  # alive, waiting for the database
        set_immutable(locked, False)
        assert engine.wait(run_id, 120) == "completed"
    finally:
        set_immutable([f for f in locked if f.exists()], False)
        engine.shutdown(5)
    assert integrity(db_path) == "ok"
