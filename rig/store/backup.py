"""An online backup with SQLite's backup API: a consistent copy while runs keep writing.

The copy is taken in one step (pages=-1) under a read transaction, so in WAL mode writers carry on
and the copy is the database as of one instant; copying in small steps would restart every time
another connection wrote. The destination is written beside itself and renamed into place, so a
half-made backup never looks like a good one.
"""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path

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
        raise ValueError("the backup destination is the database itself; choose another file")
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
    finally:
        source.close()
    if result != "ok":
        partial.unlink(missing_ok=True)
        raise RuntimeError(f"the backup failed its integrity check ({result}); the database may need repair")
    os.replace(partial, dest)
    return dest
