"""An online backup with SQLite's backup API: a consistent copy while runs keep writing.

The copy is taken in one step (pages=-1) under a read transaction, so in WAL mode writers carry on
and the copy is the database as of one instant; copying in small steps would restart every time
another connection wrote. The destination is written beside itself and renamed into place, so a
half-made backup never looks like a good one.

Also here: the backup taken beside the database before an upgrade's migrations run
(backup_before_upgrade, called by rig.store.migrations), and what `rig db backup FOLDER --keep N`
needs: dated names, retention, and the copy of the key folder (docs/deploy.md).
"""

from __future__ import annotations

import os
import re
import shutil
import sqlite3
import time
from pathlib import Path

from rig.errors import InvalidInput
from rig.store.connection import BUSY_TIMEOUT_MS, create_private_file, resolve_db_path


def backup(db_path: str | os.PathLike | None, dest_path: str | os.PathLike) -> Path:
    """Copy the database at db_path (None: the default one) to dest_path; returns dest_path.

    Checks the copy with PRAGMA integrity_check and raises RuntimeError if it is not "ok".
    """
    source_path = resolve_db_path(db_path)
    if not source_path.exists():
        raise FileNotFoundError(f"no database at {source_path} to back up")
    dest = Path(dest_path)
    if dest.resolve() == source_path.resolve():
        raise InvalidInput("the backup destination is the database itself; choose another file")
    partial = dest.with_name(dest.name + ".partial")
    partial.unlink(missing_ok=True)
    create_private_file(partial)  # a copy of the database is as private as the database (0600)
    source = sqlite3.connect(str(source_path), timeout=BUSY_TIMEOUT_MS / 1000)
    try:
        target = sqlite3.connect(str(partial))
        try:
            source.backup(target, pages=-1)
            target.execute("PRAGMA journal_mode = DELETE")  # a single self-contained file
            result = target.execute("PRAGMA integrity_check").fetchone()[0]
        finally:
            target.close()
    except BaseException:
        partial.unlink(missing_ok=True)  # a disk that filled up gets its space back
        raise
    finally:
        source.close()
    if result != "ok":
        partial.unlink(missing_ok=True)
        raise RuntimeError(f"the backup failed its integrity check ({result}); the database may need repair")
    os.chmod(partial, 0o600)  # it holds the users' password and token hashes, as the database does
    os.replace(partial, dest)
    return dest


#: How an upgrade backup is named, beside the database: calibrations.db.v1-backup-20261215T143000.db
UPGRADE_BACKUP_FORMAT = "{name}.v{version}-backup-{stamp}.db"
#: How a backup in a backup folder is named: calibrations-20261215T020000.db (time of day, local).
STAMP_FORMAT = "%Y%m%dT%H%M%S"
#: The key folder's copy sits beside its database copy: calibrations-20261215T020000.db.keys/
KEYS_SUFFIX = ".keys"
#: Inside a key folder, what is not part of the keys: the run locks (rig/runner/lock.py).
NOT_KEYS = ("locks",)


def backup_before_upgrade(db_path: str | os.PathLike, version: int) -> Path:
    """Back the database up beside itself before migrations change it; returns the backup's path.

    Named with the schema version it holds (UPGRADE_BACKUP_FORMAT), so a rig that is rolled back after
    an upgrade can be given its own database again: `cp calibrations.db.v1-backup-... calibrations.db`.
    Only the database: migrations never touch the key folder.
    """
    source = Path(db_path)
    stamp = time.strftime(STAMP_FORMAT)
    dest = source.with_name(UPGRADE_BACKUP_FORMAT.format(name=source.name, version=version, stamp=stamp))
    for extra in range(1, 100):  # two upgrades in one second (tests): never overwrite an earlier backup
        if not dest.exists():
            break
        dest = source.with_name(UPGRADE_BACKUP_FORMAT.format(name=source.name, version=version,
                                                             stamp=f"{stamp}-{extra}"))
    return backup(source, dest)


def dated_backup_name(db_path: str | os.PathLike) -> str:
    """The name of a backup of db_path taken now in a backup folder: calibrations-20261215T020000.db."""
    source = Path(db_path)
    return f"{source.stem}-{time.strftime(STAMP_FORMAT)}{source.suffix or '.db'}"


def dated_backups(folder: str | os.PathLike, db_path: str | os.PathLike) -> list[Path]:
    """The dated backups of db_path in folder (dated_backup_name's form only), oldest first."""
    source = Path(db_path)
    pattern = re.compile(re.escape(source.stem) + r"-\d{8}T\d{6}" + re.escape(source.suffix or ".db") + r"\Z")
    return sorted(path for path in Path(folder).iterdir() if path.is_file() and pattern.match(path.name))


def prune_backups(folder: str | os.PathLike, db_path: str | os.PathLike, keep: int) -> list[Path]:
    """Delete all but the newest `keep` dated backups of db_path in folder (and their key folders).

    Only files of dated_backup_name's exact form are candidates, so nothing else kept in the folder is
    ever deleted. Returns the backups deleted.
    """
    if keep < 1:
        raise InvalidInput("keep at least 1 backup")
    found = dated_backups(folder, db_path)
    doomed = found[:-keep]
    for path in doomed:
        keys = path.with_name(path.name + KEYS_SUFFIX)
        if keys.is_dir():
            shutil.rmtree(keys)
        path.unlink()
    return doomed


def copy_key_folder(key_dir: str | os.PathLike, dest: str | os.PathLike, replace: bool = False) -> Path:
    """Copy the key folder (the signing key: private) to dest, mode 0700 and the files' modes kept.

    The run locks inside it are left out. Written beside dest and renamed, as the database copy is.
    """
    source, target = Path(key_dir), Path(dest)
    if not source.is_dir():
        raise FileNotFoundError(f"no key folder at {source}")
    partial = target.with_name(target.name + ".partial")
    if partial.exists():
        shutil.rmtree(partial)
    shutil.copytree(source, partial, ignore=shutil.ignore_patterns(*NOT_KEYS), copy_function=shutil.copy2)
    os.chmod(partial, 0o700)
    if target.exists():
        if not replace:
            shutil.rmtree(partial)
            raise FileExistsError(f"{target} exists")
        shutil.rmtree(target)
    os.replace(partial, target)
    return target
