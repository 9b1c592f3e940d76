"""Database commands: rig db backup PATH, rig db check.

`rig db backup PATH` copies the database with SQLite's online backup API (rig.store.backup): the
copy is the database as of one instant, taken while runs go on writing, checked with PRAGMA
integrity_check before it is renamed into place. The key folder (the signing key, which is not in
the database) is copied beside it as PATH.keys/, unless --no-keys. PATH a folder: the copy is named
calibrations-YYYYmmddTHHMMSS.db there, and --keep N deletes all but the newest N such copies (the
nightly backup of deploy/rig-backup.service). `rig db check` reads a database (the live one or
a backup) without changing it: integrity_check, foreign_key_check and the schema version; exit 0
if all is well, 1 with the problems listed. It also warns (without failing) when the database, its
WAL/SHM files, the key folder or a private key in it can be read by other users of the machine.
"""

from __future__ import annotations

import argparse
import json
import sqlite3
import time
from contextlib import closing
from pathlib import Path

from rig.cli.errors import CommandError
from rig.runner.keyring import default_key_dir
from rig.store import backup
from rig.store.backup import KEYS_SUFFIX, copy_key_folder, dated_backup_name, prune_backups
from rig.store.connection import BUSY_TIMEOUT_MS, file_permission_warnings, resolve_db_path
from rig.store.migrations import LATEST_VERSION

EXIT_OK, EXIT_PROBLEM = 0, 1
#: At most this many problem rows of each check are printed.
MAX_REPORTED = 20


def register(subparsers) -> None:
    db = subparsers.add_parser("db", help="back up or check the database")
    sub = db.add_subparsers(dest="db_command", metavar="ACTION", required=True)
    copy = sub.add_parser("backup", help="a consistent copy of the database while runs keep writing")
    copy.add_argument("path", help="the backup file to write, or a folder for a dated one")
    copy.add_argument("--db", default=None, help="database file (default: $RIG_DB, else calibrations.db at the "
                                                 "repository root of a checkout, else in the working directory)")
    copy.add_argument("--force", action="store_true", help="replace PATH if it exists")
    copy.add_argument("--keep", type=int, default=None, metavar="N",
                      help="PATH a folder: keep only the newest N dated backups there (with their key folders)")
    copy.add_argument("--no-keys", action="store_true",
                      help="do not copy the key folder ($RIG_KEY_DIR, else .rig/ beside the database) to PATH.keys/")
    copy.set_defaults(handler=run_backup)
    check = sub.add_parser("check", help="integrity, foreign keys and schema version (exit 0 ok, 1 not)")
    check.add_argument("path", nargs="?", default=None, help="a database or backup file (default: --db)")
    check.add_argument("--db", default=None, help="database file (default: $RIG_DB, else calibrations.db at the repo root)")
    check.add_argument("--json", action="store_true")
    check.set_defaults(handler=run_check)


def run_backup(args: argparse.Namespace) -> int:
    source = resolve_db_path(args.db)
    dest = Path(args.path)
    if not source.is_file():
        raise CommandError(f"no database at {source}; give --db or set $RIG_DB")
    folder = dest if dest.is_dir() else None
    if args.keep is not None and (folder is None or args.keep < 1):
        raise CommandError("--keep N needs PATH to be an existing folder and N to be 1 or more")
    if folder is not None:
        dest = folder / dated_backup_name(source)
    key_dir = default_key_dir(source)
    keys_dest = dest.with_name(dest.name + KEYS_SUFFIX)
    if dest.exists() and not args.force:
        raise CommandError(f"{dest} exists; choose another file or give --force to replace it")
    if not dest.parent.is_dir():
        raise CommandError(f"the folder {dest.parent} does not exist; create it first")
    started = time.monotonic()
    try:
        written = backup(source, dest)
    except sqlite3.Error as error:
        raise CommandError(f"the backup of {source} failed: {error}") from None
    except RuntimeError as error:
        raise CommandError(str(error)) from None
    report = check_database(written)
    elapsed = time.monotonic() - started
    print(f"backed up {source} to {written}: {written.stat().st_size} bytes in {elapsed:.2f} s, "
          f"integrity {report['integrity']}, schema version {report['schema_version']}, "
          f"{report['counts']['runs']} runs, {report['counts']['certificates']} certificates")
    if not args.no_keys:
        _backup_keys(key_dir, keys_dest)
    if args.keep is not None:
        for deleted in prune_backups(folder, source, args.keep):
            print(f"deleted the old backup {deleted} (--keep {args.keep})")
    return EXIT_OK


def _backup_keys(key_dir: Path, keys_dest: Path) -> None:
    """The key folder beside the database's copy; none yet (no certificate signed) is said, not an error."""
    if not key_dir.is_dir():
        print(f"no key folder at {key_dir} yet (it is made when the first certificate is signed); "
              "nothing to copy")
        return
    try:
        copy_key_folder(key_dir, keys_dest, replace=True)
    except OSError as error:
        raise CommandError(f"the database was backed up, but copying the key folder {key_dir} to {keys_dest} "
                           f"failed: {error}") from None
    print(f"copied the key folder {key_dir} to {keys_dest} (private: keep it as safe as the key itself)")


def check_database(path: str | Path) -> dict:
    """{"ok", "integrity", "foreign_key_violations", "schema_version", "problems", "counts"} of a database file.

    Opens the file read-only (no migration, no WAL checkpoint); a file that is not a database is a
    problem in the report, not an exception.
    """
    path = Path(path)
    report: dict = {"path": str(path), "ok": False, "integrity": None, "foreign_key_violations": [],
                    "schema_version": None, "latest_schema_version": LATEST_VERSION, "problems": [], "counts": {}}
    if not path.is_file():
        report["problems"].append(f"no database file at {path}")
        return report
    try:
        with closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=BUSY_TIMEOUT_MS / 1000)) as conn:
            rows = [row[0] for row in conn.execute("PRAGMA integrity_check")]
            report["integrity"] = rows[0] if rows == ["ok"] else "; ".join(rows[:MAX_REPORTED])
            if rows != ["ok"]:
                report["problems"].append(f"integrity_check: {report['integrity']}")
            violations = conn.execute("PRAGMA foreign_key_check").fetchall()
            report["foreign_key_violations"] = [
                {"table": table, "rowid": rowid, "parent": parent, "constraint": index}
                for table, rowid, parent, index in violations[:MAX_REPORTED]]
            if violations:
                report["problems"].append(f"foreign_key_check: {len(violations)} row(s) point at missing parents, "
                                          f"e.g. {violations[0][0]} rowid {violations[0][1]} -> {violations[0][2]}")
            try:
                version = conn.execute("SELECT MAX(version) FROM schema_version").fetchone()[0]
            except sqlite3.OperationalError:
                version = None
            report["schema_version"] = version
            if version is None:
                report["problems"].append("no schema_version table: not a rig database, or never migrated")
            elif version > LATEST_VERSION:
                report["problems"].append(f"schema version {version} is newer than this rig ({LATEST_VERSION}); "
                                          "upgrade rig")
            elif version < LATEST_VERSION:
                report["problems"].append(f"schema version {version} is older than {LATEST_VERSION}; opening it "
                                          "with rig migrates it")
            for table in ("runs", "certificates", "pose_readings", "run_events"):
                try:
                    report["counts"][table] = conn.execute(f"SELECT count(*) FROM {table}").fetchone()[0]
                except sqlite3.OperationalError:
                    report["counts"][table] = None
    except sqlite3.DatabaseError as error:  # not a database, encrypted, or damaged past reading
        report["problems"].append(f"cannot read {path} as an SQLite database: {error}")
    report["ok"] = not report["problems"]
    return report


def permission_warnings(path: Path) -> list[str]:
    """file_permission_warnings for this database and its key folder ($RIG_KEY_DIR or .rig/ beside it)."""
    return file_permission_warnings(path, default_key_dir(path))


def run_check(args: argparse.Namespace) -> int:
    path = Path(args.path) if args.path else resolve_db_path(args.db)
    report = check_database(path)
    report["warnings"] = permission_warnings(path) if path.is_file() else []
    if args.json:
        print(json.dumps(report, indent=2))
    elif report["ok"]:
        counts = ", ".join(f"{v} {k}" for k, v in report["counts"].items())
        print(f"ok: {path}: integrity ok, no foreign key violations, schema version {report['schema_version']} "
              f"({counts})")
    else:
        print(f"PROBLEMS in {path}:")
        for problem in report["problems"]:
            print(f"  - {problem}")
    if not args.json:
        for warning in report["warnings"]:
            print(f"warning: {warning}")
    return EXIT_OK if report["ok"] else EXIT_PROBLEM
