"""The database, its WAL/SHM files and the keys are private to their owner (issue 12, point 5: the
database file was 0644): rig makes them 0600 in a 0700 .rig/, and `rig db check` warns about what is
readable by others, with the chmod to run."""

from __future__ import annotations

import json
import os
import stat
import subprocess
from contextlib import closing

from rig import store
from tests.api_fixtures import REPO, RIG


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def rig(*args, env=None):
    return subprocess.run([*RIG, *args], capture_output=True, text=True, timeout=60, cwd=REPO,
                          env={**os.environ, **(env or {})}, stdin=subprocess.DEVNULL)


def test_a_new_database_and_its_wal_and_shm_are_0600(tmp_path):
    folder = tmp_path / "line"
    folder.mkdir(mode=0o755)
    (folder / ".rig").mkdir(mode=0o755)  # made loose by someone else: rig tightens its own folder
    os.chmod(folder / ".rig", 0o755)
    old_umask = os.umask(0o022)
    try:
        db = store.open_db(folder / "calibrations.db")
        with closing(db):
            store.add_user(db, "ana", "operator")  # a write, so the WAL exists while the connection is open
            for name in ("calibrations.db", "calibrations.db-wal", "calibrations.db-shm"):
                assert (folder / name).exists() and mode(folder / name) == 0o600, name
    finally:
        os.umask(old_umask)
    assert mode(folder / ".rig") == 0o700
    assert mode(folder) == 0o755  # the user's folder is left as it is


def test_db_check_warns_when_others_can_read_the_database_or_a_key(tmp_path):
    db_path = tmp_path / "rig.db"
    keys = tmp_path / "keys"
    env = {"RIG_KEY_DIR": str(keys)}
    made = rig("users", "add", "ana", "--role", "operator", "--db", str(db_path), env=env)
    assert made.returncode == 0, made.stderr
    clean = rig("db", "check", "--db", str(db_path), env=env)
    assert clean.returncode == 0 and "warning" not in clean.stdout, clean.stdout

    os.chmod(db_path, 0o644)
    keys.mkdir(mode=0o755)
    os.chmod(keys, 0o755)
    (keys / "signing_key.pem").write_text("-----BEGIN PRIVATE KEY-----\nMC4CAQAwBQYDK2VwBCIEIA==\n"
                                          "-----END PRIVATE KEY-----\n")
    os.chmod(keys / "signing_key.pem", 0o644)
    (keys / "signing_key.pub.pem").write_text("-----BEGIN PUBLIC KEY-----\nAAAA\n-----END PUBLIC KEY-----\n")
    os.chmod(keys / "signing_key.pub.pem", 0o644)
    os.chmod(tmp_path, 0o777)
    try:
        checked = rig("db", "check", "--db", str(db_path), env=env)
        assert checked.returncode == 0, checked.stdout + checked.stderr  # warnings, not integrity problems
        warnings = [line for line in checked.stdout.splitlines() if line.startswith("warning: ")]
        text = "\n".join(warnings)
        assert f"{db_path} is readable by other users (mode 644); run `chmod 600 {db_path}`" in text
        assert f"run `chmod 700 {keys}`" in text
        assert f"the private key {keys / 'signing_key.pem'} is readable" in text
        assert "signing_key.pub.pem" not in text  # a public key may be read by anyone
        assert f"chmod go-w {tmp_path}" in text
        as_json = json.loads(rig("db", "check", "--db", str(db_path), "--json", env=env).stdout)
        assert as_json["ok"] is True and ["warning: " + w for w in as_json["warnings"]] == warnings
        # SQLite gives the -wal/-shm it makes the database's mode: those are named too when they are loose
        assert all("readable" in w or "open to" in w or "go-w" in w for w in warnings)
    finally:
        os.chmod(tmp_path, 0o700)


def test_a_backup_is_as_private_as_the_database(tmp_path):
    db_path = tmp_path / "rig.db"
    assert rig("users", "add", "ana", "--role", "operator", "--db", str(db_path)).returncode == 0
    old_umask = os.umask(0o022)
    try:
        made = rig("db", "backup", str(tmp_path / "copy.db"), "--db", str(db_path))
    finally:
        os.umask(old_umask)
    assert made.returncode == 0, made.stderr
    assert mode(tmp_path / "copy.db") == 0o600
