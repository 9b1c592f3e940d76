"""Procedure versions as the database keeps them: every version ever used, never edited, never deleted.

The shipped files (procedures/*.toml) are registered on first sight; a version QA adds over the API
exists only here. A file whose text changed while its version number did not is refused by name: the
version a certificate names must always mean the same text.
"""

from __future__ import annotations

import sqlite_utils

from rig.errors import ErrorKind
from rig.plans import procedures as procedure_files
from rig.plans.procedures import Procedure, ProcedureError
from rig.store.connection import utc_now, write_transaction
from rig.store.errors import NotFound


def sync_shipped(db: sqlite_utils.Database, created_by: str = "shipped file") -> list[str]:
    """Register the shipped procedure files' versions not yet in the database; returns the problems found.

    A problem (a file that does not parse, or whose text changed under the same version) does not stop the
    others; `get_procedure` refuses that procedure with the problem as its reason.
    """
    problems = []
    for path in procedure_files.shipped_files():
        try:
            procedure = procedure_files.parse(path.read_bytes(), path.name)
        except (ProcedureError, OSError) as error:
            problems.append(str(error))
            continue
        with write_transaction(db):
            row = db.execute("SELECT sha256 FROM procedures WHERE name = ? AND version = ?",
                             [procedure.name, procedure.version]).fetchone()
            if row is None:
                _insert(db, procedure, source=path.name, created_by=created_by)
            elif row[0] != procedure.sha256:
                problems.append(f"{path.name}: {procedure.name} version {procedure.version} was changed in place; a "
                                "changed procedure needs a new version number (the old text stays on record)")
    return problems


def _insert(db, procedure: Procedure, *, source: str, created_by: str) -> None:
    db.execute("INSERT INTO procedures (name, version, sha256, toml, source, created_by, created_at) "
               "VALUES (?, ?, ?, ?, ?, ?, ?)",
               [procedure.name, procedure.version, procedure.sha256, procedure.text, source, created_by, utc_now()])


def get_procedure(db: sqlite_utils.Database, name: str, version: int | None = None) -> Procedure:
    """A procedure's latest version (or the given one), parsed from the text on record.

    Only the latest version, the one a new run follows, is checked against its shipped file (refused when
    the file was changed in place); a given version is its recorded text, whatever the files say now, and
    reading it costs no file I/O (GET /api/runs/{id} asks for the run's version on every request).
    """
    if not procedure_files.is_name(name):
        raise NotFound(f"unknown procedure {str(name)[:100]!r}")
    if version is None:
        row = db.execute("SELECT toml, source FROM procedures WHERE name = ? ORDER BY version DESC LIMIT 1",
                         [name]).fetchone()
    else:
        row = db.execute("SELECT toml, source FROM procedures WHERE name = ? AND version = ?",
                         [name, int(version)]).fetchone()
    if row is None:
        raise NotFound(f"unknown procedure {name!r}" + (f" version {version}" if version is not None else ""))
    conflict = _changed_in_place(db, name) if version is None else None
    if conflict:
        raise ProcedureError(conflict)
    return procedure_files.parse(row[0], f"procedure {name}")


def _changed_in_place(db, name: str) -> str | None:
    """Why a shipped file of this procedure cannot be trusted (changed under its version, or broken), if so."""
    for path in procedure_files.shipped_files():
        if path.stem != name:
            continue
        try:
            shipped = procedure_files.parse(path.read_bytes(), path.name)
        except (ProcedureError, OSError) as error:
            return f"procedure {name} cannot be used: {error}"
        row = db.execute("SELECT sha256 FROM procedures WHERE name = ? AND version = ?",
                         [shipped.name, shipped.version]).fetchone()
        if row is not None and row[0] != shipped.sha256:
            return (f"procedure {name} version {shipped.version} was changed in place; QA gives a changed "
                    "procedure a new version number")
    return None


def list_procedures(db: sqlite_utils.Database) -> list[dict]:
    """The latest version of each procedure, with its version count, by name."""
    rows = list(db.query(
        "SELECT p.name, p.version, p.sha256, p.toml, p.source, p.created_by, p.created_at, "
        "(SELECT COUNT(*) FROM procedures q WHERE q.name = p.name) AS versions FROM procedures p "
        "WHERE p.version = (SELECT MAX(q.version) FROM procedures q WHERE q.name = p.name) ORDER BY p.name"))
    listed = []
    for row in rows:
        try:
            summary = procedure_files.parse(row["toml"], f"procedure {row['name']}").summary()
        except ProcedureError as error:  # a sequence it names is gone: list it, saying why it cannot run
            summary = {"name": row["name"], "version": row["version"], "sha256": row["sha256"], "problem": str(error)}
        listed.append({**summary, "versions": row["versions"], "source": row["source"],
                       "created_by": row["created_by"], "created_at": row["created_at"]})
    return listed


def procedure_versions(db: sqlite_utils.Database, name: str) -> list[dict]:
    """Every version of one procedure on record, oldest first."""
    rows = list(db.query("SELECT name, version, sha256, source, created_by, created_at FROM procedures "
                         "WHERE name = ? ORDER BY version", [name]))
    if not rows:
        raise NotFound(f"unknown procedure {str(name)[:100]!r}")
    return rows


def add_procedure_version(db: sqlite_utils.Database, text: str, created_by: str) -> Procedure:
    """Record a new procedure, or a new version of one: its version must be one more than the latest."""
    procedure = procedure_files.parse(text, "the new procedure")
    with write_transaction(db):
        row = db.execute("SELECT MAX(version) FROM procedures WHERE name = ?", [procedure.name]).fetchone()
        latest = int(row[0] or 0)
        if procedure.version != latest + 1:
            raise ProcedureVersionConflict(
                f"procedure {procedure.name} is at version {latest}; a new version must be numbered {latest + 1}"
                + (" (a new procedure starts at 1)" if latest == 0 else ""))
        _insert(db, procedure, source="api", created_by=created_by)
    return procedure


class ProcedureVersionConflict(ProcedureError):
    """A new version whose number is not the next one (someone else added a version, or a typo)."""
    error_kind = ErrorKind.CONFLICT
    code = "procedure_version_conflict"
