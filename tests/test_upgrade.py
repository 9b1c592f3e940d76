"""Upgrades keep data: a schema-1 database is backed up beside itself, migrated, and its certificates verify;
a database newer than the code is refused and never modified; `rig db backup FOLDER --keep N` with the
key folder, and a restore from it.

The schema-1 database is a committed fixture (tests/fixtures/schema-v1, made by
tests/fixtures/make_schema_v1_db.py at migration 1): what an earlier rig left on a line PC.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import stat
import subprocess
import sys
import threading
from contextlib import closing
from pathlib import Path

import pytest

from rig import store
from rig.certificates import signing
from tests.certificate_demo import record_simulated_run
from rig.runner import keyring
from rig.runner.certify import issue_certificate
from rig.cli.db_commands import check_database
from rig.cli.main import main
from rig.store import migrations
from rig.store.backup import dated_backups

REPO = Path(__file__).resolve().parents[1]
FIXTURE = REPO / "tests" / "fixtures" / "schema-v1"
FIXTURE_CERTIFICATES = 3  # two runs' certificates and a reissue (make_schema_v1_db.py)


@pytest.fixture
def v1_folder(tmp_path) -> Path:
    """A copy of the schema-1 fixture: calibrations.db and its key folder .rig/ (public key only)."""
    folder = tmp_path / "data"
    shutil.copytree(FIXTURE, folder)
    return folder


def raw_certificates(db_path: Path) -> list[tuple]:
    """(id, number, body, signature) as stored, read-only: what no migration may change."""
    with closing(sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)) as conn:
        return conn.execute("SELECT id, number, body, signature FROM certificates ORDER BY id").fetchall()


def upgrade_backups(folder: Path) -> list[Path]:
    return sorted(folder.glob("calibrations.db.v*-backup-*.db"))


def verify_all(db_path: Path, public_key: Path) -> int:
    """Every certificate of the database verifies against the key folder's public key; returns the count."""
    with closing(store.open_db(db_path)) as db:
        rows = store.find_certificates(db)
        for row in rows:
            ok, reason = signing.verify(store.certificate_document(db, row["id"]), [public_key])
            assert ok, f"certificate {row['number']}: {reason}"
    return len(rows)


def with_one_more_migration(monkeypatch) -> int:
    """The code one schema version ahead of today's, with a real migration: so the backup path runs
    even while migration 1 is the latest. Returns the new latest version."""
    extra = migrations.Migration(migrations.LATEST_VERSION + 1, "test: one more table",
                                 "CREATE TABLE upgrade_test (id INTEGER PRIMARY KEY, note TEXT);")
    monkeypatch.setattr(migrations, "MIGRATIONS", [*migrations.MIGRATIONS, extra])
    monkeypatch.setattr(migrations, "LATEST_VERSION", extra.version)
    return extra.version


def test_the_fixture_is_schema_1_with_signed_certificates():
    report = check_database(FIXTURE / "calibrations.db")
    assert report["schema_version"] == 1 and report["integrity"] == "ok"
    assert report["counts"]["certificates"] == FIXTURE_CERTIFICATES
    assert (FIXTURE / ".rig" / keyring.PUBLIC_KEY_FILE).is_file()
    assert not (FIXTURE / ".rig" / keyring.PRIVATE_KEY_FILE).exists()


def test_a_schema_1_database_is_backed_up_migrated_and_every_certificate_still_verifies(v1_folder):
    db_path = v1_folder / "calibrations.db"
    before = raw_certificates(db_path)
    with closing(store.open_db(db_path)) as db:
        assert store.schema_version(db) == migrations.LATEST_VERSION
    backups = upgrade_backups(v1_folder)
    if migrations.LATEST_VERSION > 1:
        assert len(backups) == 1 and backups[0].name.startswith("calibrations.db.v1-backup-"), backups
        assert check_database(backups[0])["schema_version"] == 1
        assert raw_certificates(backups[0]) == before
    else:  # nothing to migrate, so nothing backed up and nothing changed
        assert backups == [] and raw_certificates(db_path) == before
    assert raw_certificates(db_path) == before  # the signed bytes are the same after the migrations
    assert verify_all(db_path, v1_folder / ".rig" / keyring.PUBLIC_KEY_FILE) == FIXTURE_CERTIFICATES
    assert check_database(db_path)["ok"], check_database(db_path)["problems"]


def test_the_backup_is_made_before_the_migrations_run_and_only_once(v1_folder, monkeypatch):
    db_path = v1_folder / "calibrations.db"
    before = raw_certificates(db_path)
    latest = with_one_more_migration(monkeypatch)
    errors: list[BaseException] = []

    def open_and_close():
        try:
            store.open_db(db_path).close()
        except BaseException as error:  # noqa: BLE001 - reported below
            errors.append(error)

    threads = [threading.Thread(target=open_and_close) for _ in range(3)]  # three processes' worth of starts
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(30)
    assert not errors, errors
    backups = upgrade_backups(v1_folder)
    assert len(backups) == 1, backups
    assert backups[0].name.startswith("calibrations.db.v1-backup-")
    copy = check_database(backups[0])
    assert copy["schema_version"] == 1 and copy["integrity"] == "ok"
    with closing(sqlite3.connect(backups[0])) as conn:  # the copy was taken before migration 2 made its table
        assert not conn.execute("SELECT name FROM sqlite_master WHERE name = 'upgrade_test'").fetchall()
    assert raw_certificates(backups[0]) == before
    with closing(store.open_db(db_path)) as db:
        assert store.schema_version(db) == latest
        assert db["upgrade_test"].exists()
    assert len(upgrade_backups(v1_folder)) == 1  # an up-to-date database is not backed up again
    assert verify_all(db_path, v1_folder / ".rig" / keyring.PUBLIC_KEY_FILE) == FIXTURE_CERTIFICATES
    # the backup is a working database for the rig it came from: a rollback is a copy
    restored = v1_folder / "rolled-back.db"
    shutil.copy(backups[0], restored)
    monkeypatch.setattr(migrations, "MIGRATIONS", migrations.MIGRATIONS[:-1])
    monkeypatch.setattr(migrations, "LATEST_VERSION", latest - 1)
    with pytest.raises(store.SchemaTooNew):
        store.open_db(db_path)
    assert verify_all(restored, v1_folder / ".rig" / keyring.PUBLIC_KEY_FILE) == FIXTURE_CERTIFICATES


def newer_database(folder: Path) -> Path:
    """The fixture as a newer rig would leave it: schema version 99, rollback journal (no WAL)."""
    db_path = folder / "calibrations.db"
    with closing(sqlite3.connect(db_path)) as conn:
        conn.execute("INSERT INTO schema_version VALUES (99, 'from a newer rig', '2030-01-01T00:00:00Z')")
        conn.commit()
    with closing(sqlite3.connect(db_path)) as conn:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    return db_path


def test_a_database_newer_than_the_code_is_refused_and_never_modified(v1_folder, capsys):
    db_path = newer_database(v1_folder)
    original = db_path.read_bytes()
    with pytest.raises(store.SchemaTooNew, match="schema version 99.*newer rig.*upgrade rig"):
        store.open_db(db_path)
    assert main(["runs", "list", "--db", str(db_path)]) == 1
    message = capsys.readouterr().err
    assert "schema version 99" in message and "upgrade rig" in message and "Traceback" not in message
    assert db_path.read_bytes() == original
    assert sorted(p.name for p in v1_folder.iterdir()) == [".rig", "calibrations.db"]  # no -wal, no backup


def test_rig_serve_refuses_a_newer_database_and_leaves_it_as_it_was(v1_folder):
    db_path = newer_database(v1_folder)
    original = db_path.read_bytes()
    env = {**os.environ, "RIG_KEY_DIR": str(v1_folder / "keys")}
    result = subprocess.run([sys.executable, "-m", "rig.cli.main", "serve", "--port", "0", "--db", str(db_path),
                             "--simulate", "1"], env=env, capture_output=True, text=True, timeout=60, cwd=v1_folder)
    assert result.returncode == 1, result.stdout + result.stderr
    assert "schema version 99" in result.stderr and "upgrade rig" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr
    assert db_path.read_bytes() == original
    assert not upgrade_backups(v1_folder)


# ----- rig db backup FOLDER --keep N, with the key folder; and a restore -------------------------
@pytest.fixture
def live_folder(tmp_path) -> Path:
    """A data folder as a line PC has it: calibrations.db with a signed certificate, and .rig/ beside it
    holding the private key and a run lock (which is not a key)."""
    folder = tmp_path / "rig-data"
    folder.mkdir()
    with closing(store.open_db(folder / "calibrations.db")) as db:
        facts = record_simulated_run(db, seed=7, serial="BKP00007")
        issue_certificate(db, facts["run"]["id"], facts["verification"], "qa-lead")
    (folder / ".rig" / "locks").mkdir()
    (folder / ".rig" / "locks" / "calibrations.db.run-1.lock").write_text("123\n")
    return folder


def test_nightly_backup_keeps_n_copies_with_their_key_folders(live_folder, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("RIG_KEY_DIR", raising=False)
    backups = tmp_path / "backups"
    backups.mkdir()
    (backups / "notes.txt").write_text("not a backup: never deleted")
    (backups / "calibrations-before-move.db").write_text("not of the dated form: never deleted")
    db = str(live_folder / "calibrations.db")
    made = []
    for night in ("20261201T020000", "20261202T020000", None):
        assert main(["db", "backup", str(backups), "--db", db, "--keep", "2"]) == 0, capsys.readouterr()
        newest = max(dated_backups(backups, db))
        if night:  # as if it had been made that night: rename the copy and its key folder
            older = backups / f"calibrations-{night}.db"
            newest.rename(older)
            newest.with_name(newest.name + ".keys").rename(older.with_name(older.name + ".keys"))
            newest = older
        made.append(newest)
    out = capsys.readouterr().out
    assert "deleted the old backup" in out and "copied the key folder" in out
    kept = dated_backups(backups, db)
    assert kept == sorted(made[1:]), kept  # the oldest night is gone, with its key folder
    assert not made[0].exists() and not made[0].with_name(made[0].name + ".keys").exists()
    assert (backups / "notes.txt").exists() and (backups / "calibrations-before-move.db").exists()
    for copy in kept:
        keys = copy.with_name(copy.name + ".keys")
        assert stat.S_IMODE(keys.stat().st_mode) == 0o700
        assert stat.S_IMODE((keys / keyring.PRIVATE_KEY_FILE).stat().st_mode) == 0o600
        assert (keys / keyring.PRIVATE_KEY_FILE).read_bytes() == \
            (live_folder / ".rig" / keyring.PRIVATE_KEY_FILE).read_bytes()
        assert not (keys / "locks").exists()
        assert check_database(copy)["ok"]
        assert stat.S_IMODE(copy.stat().st_mode) == 0o600

    # restore on a new PC: the copy becomes calibrations.db, its key folder .rig/ beside it
    new_pc = tmp_path / "new-pc"
    new_pc.mkdir()
    shutil.copy(kept[-1], new_pc / "calibrations.db")
    shutil.copytree(kept[-1].with_name(kept[-1].name + ".keys"), new_pc / ".rig")
    assert main(["db", "check", "--db", str(new_pc / "calibrations.db")]) == 0
    assert verify_all(new_pc / "calibrations.db", new_pc / ".rig" / keyring.PUBLIC_KEY_FILE) == 1
    with closing(store.open_db(new_pc / "calibrations.db")) as restored:  # it signs with the same key again
        facts = record_simulated_run(restored, seed=8, serial="BKP00008")
        issued = issue_certificate(restored, facts["run"]["id"], facts["verification"], "qa-lead")
    assert issued["certificate"]["signature"]["key_id"] == signing.key_id(
        keyring.load_or_create_key(live_folder / ".rig").public_key())


def test_backup_options_are_checked(live_folder, tmp_path, capsys):
    db = str(live_folder / "calibrations.db")
    assert main(["db", "backup", str(tmp_path / "one.db"), "--db", db, "--keep", "2"]) == 1
    assert "--keep N needs PATH to be an existing folder" in capsys.readouterr().err
    assert main(["db", "backup", str(tmp_path), "--db", db, "--keep", "0"]) == 1
    capsys.readouterr()
    assert main(["db", "backup", str(tmp_path / "two.db"), "--db", db, "--no-keys"]) == 0
    assert not (tmp_path / "two.db.keys").exists()
    assert main(["db", "backup", str(tmp_path / "three.db"), "--db", db]) == 0
    assert (tmp_path / "three.db.keys" / keyring.PRIVATE_KEY_FILE).is_file()


def test_a_failed_upgrade_backup_leaves_the_database_unmigrated(tmp_path, monkeypatch):
    """A disk too small for the copy (a real tmpfs): the migration is refused, the database stays as it was."""
    small = tmp_path / "small"
    small.mkdir()
    size_kib = (FIXTURE / "calibrations.db").stat().st_size // 1024 + 120  # the database fits, its copy not
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs", str(small)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here (needs root): {mounted.stderr.strip()}")
    try:
        shutil.copy(FIXTURE / "calibrations.db", small / "calibrations.db")
        with_one_more_migration(monkeypatch)
        with pytest.raises(migrations.UpgradeBackupFailed, match="schema version 1.*nothing was changed"):
            store.open_db(small / "calibrations.db")
        with closing(sqlite3.connect(f"file:{small / 'calibrations.db'}?mode=ro", uri=True)) as conn:
            assert conn.execute("SELECT MAX(version) FROM schema_version").fetchone()[0] == 1
            assert not conn.execute("SELECT name FROM sqlite_master WHERE name = 'upgrade_test'").fetchall()
        assert raw_certificates(small / "calibrations.db") == raw_certificates(FIXTURE / "calibrations.db")
        assert not list(small.glob("*backup*"))  # no half-made copy left on the full disk
    finally:
        subprocess.run(["umount", str(small)], capture_output=True)


def test_a_newer_database_with_its_write_ahead_log_left_is_not_touched_either(v1_folder):
    """A newer rig killed before it checkpointed leaves a -wal; refusing must not checkpoint it into the file."""
    db_path = v1_folder / "calibrations.db"
    script = (f"import sqlite3, os\nconn = sqlite3.connect({str(db_path)!r})\nconn.execute('PRAGMA journal_mode = WAL')\n"
              "conn.execute(\"INSERT INTO schema_version VALUES (99, 'from a newer rig', 'x')\")\nconn.commit()\n"
              "os._exit(0)  # as if killed: no checkpoint, the log stays\n")
    subprocess.run([sys.executable, "-c", script], check=True, timeout=30)
    wal = v1_folder / "calibrations.db-wal"
    assert wal.stat().st_size > 0
    files = {path.name: path.read_bytes() for path in (db_path, wal)}
    with pytest.raises(store.SchemaTooNew, match="schema version 99"):
        store.open_db(db_path)
    assert {path.name: path.read_bytes() for path in (db_path, wal)} == files
