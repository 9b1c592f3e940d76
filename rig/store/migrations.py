"""Schema versions, applied in order; each migration runs in one transaction with its version row.

Add a migration by appending to MIGRATIONS (never edit an applied one): its SQL runs after every
earlier one, and `schema_version` records it. A database newer than this software is refused, so
an old rig never writes into a schema it does not understand (connect() asks before it changes
anything, even the journal mode).

Upgrades keep data: before the migrations of a database written by an earlier version run, the
database is copied beside itself, named with the version it holds
(calibrations.db.v1-backup-20261215T143000.db; rig.store.backup.backup_before_upgrade). It is
taken under the migration's write lock, so of several processes starting at once exactly one
backs up and migrates; if the backup fails, nothing is migrated.
"""

from __future__ import annotations

import logging
import sqlite3
from dataclasses import dataclass
from pathlib import Path

import sqlite_utils

from rig.errors import ErrorKind, InvalidInput
from rig.store.backup import backup_before_upgrade
from rig.store.connection import db_path_of, utc_now
from rig.store.errors import SchemaTooNew, StoreError
from rig.store.schema import SCHEMA_V1, SCHEMA_V2_KEYS_AND_LABORATORY, SCHEMA_V3_USERS_TOKENS, SCHEMA_V4, _append_only


@dataclass(frozen=True)
class Migration:
    version: int
    description: str
    sql: str


#: Migration 5 (qa): a stand's reference calibration as history, and QA's acknowledgements of its control
#: chart. The `stands` row keeps the reference in force (what runs check); each change also adds a
#: `stand_references` row, the old ones stay, and a certificate names the row it used (its stand block's
#: reference_id). The first row of each existing stand is the reference it has now.
SCHEMA_V5_STAND_HISTORY = f"""
CREATE TABLE stand_references (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    stand_id TEXT NOT NULL REFERENCES stands(id),
    reference_certificate TEXT,
    reference_due_date TEXT,
    reference_uncertainty_deg REAL NOT NULL,
    traceability TEXT,
    recorded_at TEXT NOT NULL,
    recorded_by TEXT
);
CREATE INDEX stand_references_stand ON stand_references(stand_id, id);
{_append_only("stand_references")}

INSERT INTO stand_references (stand_id, reference_certificate, reference_due_date, reference_uncertainty_deg,
                              traceability, recorded_at, recorded_by)
SELECT id, reference_certificate, reference_due_date, reference_uncertainty_deg, traceability, updated_at, NULL
FROM stands ORDER BY id;

CREATE TABLE stand_trend_acknowledgements (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    stand_id TEXT NOT NULL REFERENCES stands(id),
    run_id INTEGER REFERENCES runs(id),
    at TEXT NOT NULL,
    by TEXT NOT NULL,
    reason TEXT NOT NULL CHECK (length(trim(reason)) > 0),
    rebaseline INTEGER NOT NULL DEFAULT 0 CHECK (rebaseline IN (0, 1))
);
CREATE INDEX stand_trend_acknowledgements_stand ON stand_trend_acknowledgements(stand_id, id);
{_append_only("stand_trend_acknowledgements")}

-- a run's certificates and a stand's (the runs view, the health chart and its cache key) without a table scan
CREATE INDEX certificates_run ON certificates(run_id, id);
CREATE INDEX certificates_stand ON certificates(stand_id, id);
"""

MIGRATIONS: list[Migration] = [
    Migration(1, "initial schema: stands, probes, runs, journal, readings, solutions, certificates, users, audit",
              SCHEMA_V1),
    Migration(2, "signing keys (own: current and retired; foreign: trusted) and the laboratory's identity",
              SCHEMA_V2_KEYS_AND_LABORATORY),
    Migration(3, "users get a never-reused id and a full_name; tokens are bound to the user id, have a kind "
                 "(session or bearer) and an expiry", SCHEMA_V3_USERS_TOKENS),
    Migration(4, "procedures (versioned), each run's procedure and signed-in operator, release states "
                 "awaiting_release and rejected", SCHEMA_V4),
    Migration(5, "stand reference history (stand_references) and control-chart acknowledgements",
              SCHEMA_V5_STAND_HISTORY),
]
LATEST_VERSION = MIGRATIONS[-1].version

_VERSION_TABLE = """
CREATE TABLE IF NOT EXISTS schema_version (
    version INTEGER PRIMARY KEY,
    description TEXT NOT NULL,
    applied_at TEXT NOT NULL
)
"""


def schema_version(db: sqlite_utils.Database) -> int:
    """The highest applied migration, 0 for an empty database."""
    try:
        row = db.conn.execute("SELECT MAX(version) FROM schema_version").fetchone()
    except sqlite3.OperationalError:
        return 0
    return int(row[0] or 0)


class UpgradeBackupFailed(StoreError):
    """The backup before an upgrade's migrations could not be made, so the database was left as it was."""
    error_kind = ErrorKind.UNAVAILABLE


def refuse_if_too_new(version: int, where: object = "the database") -> None:
    """Raise SchemaTooNew for a schema version above LATEST_VERSION (the message says what to do)."""
    if version > LATEST_VERSION:
        raise SchemaTooNew(
            f"{where} has schema version {version} but this rig knows only up to {LATEST_VERSION}: it was "
            "written by a newer rig, and is left unchanged; upgrade rig (docs/deploy.md, Upgrade), or open "
            "another database"
        )


def migrate(db: sqlite_utils.Database) -> int:
    """Bring the schema up to LATEST_VERSION; returns the version. Safe when several processes race.

    A database at an earlier version (1 or more) is backed up beside itself first (module docstring).
    """
    current = schema_version(db)
    refuse_if_too_new(current, db_path_of(db) or "the database")
    if current == LATEST_VERSION:
        return current
    conn = db.conn
    conn.execute("BEGIN IMMEDIATE")
    try:
        conn.execute(_VERSION_TABLE)
        current = schema_version(db)  # again, under the write lock: another process may have migrated
        if 0 < current < LATEST_VERSION:
            _backup_before_upgrade(db, current)
        for migration in MIGRATIONS:
            if migration.version <= current:
                continue
            for statement in _statements(migration.sql):
                conn.execute(statement)
            conn.execute(
                "INSERT INTO schema_version (version, description, applied_at) VALUES (?, ?, ?)",
                (migration.version, migration.description, utc_now()),
            )
        conn.execute("COMMIT")
    except BaseException:
        if conn.in_transaction:
            conn.execute("ROLLBACK")
        raise
    return schema_version(db)


def _backup_before_upgrade(db: sqlite_utils.Database, version: int) -> None:
    """The copy beside a database file before its migrations (none for an in-memory database)."""
    path = db_path_of(db)
    if path is None or not Path(path).is_file():
        return
    try:
        copy = backup_before_upgrade(path, version)
    except (OSError, sqlite3.Error, RuntimeError) as error:
        raise UpgradeBackupFailed(
            f"{path} has schema version {version} and needs upgrading to {LATEST_VERSION}, but the backup "
            f"beside it failed ({error}); nothing was changed. Free disk space or fix the folder's "
            "permissions, then start rig again"
        ) from None
    logging.getLogger(__name__).warning(
        "rig: %s has schema version %d; backed up to %s before upgrading it to %d", path, version, copy,
        LATEST_VERSION)


def _statements(sql: str):
    """Split a script into complete statements (trigger bodies keep their inner semicolons)."""
    buffer = ""
    for line in sql.splitlines(keepends=True):
        if not buffer and (not line.strip() or line.strip().startswith("--")):
            continue
        buffer += line
        if sqlite3.complete_statement(buffer):
            yield buffer.strip()
            buffer = ""
    if buffer.strip():
        raise InvalidInput(f"incomplete SQL statement in migration: {buffer[:80]!r}")
