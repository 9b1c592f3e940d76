"""Opening the database: path resolution, per-connection pragmas, and the write transaction.

Connections are per thread. A sqlite-utils `Database` wraps one sqlite3 connection, which is bound
to the thread that made it: each thread, request or worker opens its own with `open_db()` and
closes it when done. `open_db` is cheap (a connect, four pragmas and one SELECT of the schema
version; see docs/database.md for the measurement), so there is no need to share one.

A database rig creates is 0600 (its WAL and SHM files follow), and rig's .rig/ folder beside it 0700:
file_permission_warnings() says what is looser (docs/security.md).

Every connection gets WAL (readers never block the writer), foreign keys ON (SQLite's default is
OFF, per connection) and a busy timeout (a writer waits for another instead of failing at once).
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import threading
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

import sqlite_utils

from rig.resources import checkout_root

#: How long a connection waits for another writer before "database is locked", in milliseconds.
BUSY_TIMEOUT_MS = 10_000
DB_ENV = "RIG_DB"
DEFAULT_DB_NAME = "calibrations.db"


def repository_root() -> Path | None:
    """The checkout's root, or None for an installed rig (rig.resources.checkout_root)."""
    return checkout_root()


def default_db_path() -> Path:
    """calibrations.db at the repository root in a checkout; installed, in the working directory.

    Never beside the installed package: an upgrade or `pip uninstall` would delete the database and,
    with it, the key folder beside it. A service sets its data folder as its WorkingDirectory
    (deploy/rig.service).
    """
    root = checkout_root()
    return (root if root is not None else Path.cwd()) / DEFAULT_DB_NAME


def resolve_db_path(path: str | os.PathLike | None = None) -> Path:
    """The database file: the explicit path, else $RIG_DB, else default_db_path()."""
    if path is not None and str(path) != "":
        return Path(path)
    from_env = os.environ.get(DB_ENV)
    if from_env:
        return Path(from_env)
    return default_db_path()


def connect(path: str | os.PathLike | None = None) -> sqlite_utils.Database:
    """A configured connection without migrating (open_db migrates; use that)."""
    db_path = resolve_db_path(path)
    if db_path.parent and not db_path.parent.exists():
        raise FileNotFoundError(
            f"the database folder {db_path.parent} does not exist; create it or choose another --db / {DB_ENV}"
        )
    _create_private(db_path)
    conn = sqlite3.connect(str(db_path), timeout=BUSY_TIMEOUT_MS / 1000)
    conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
    try:
        _refuse_newer_schema(conn, db_path)  # before any pragma below writes to the file
    except BaseException:
        _close_without_checkpoint(conn, db_path)
        raise
    db = sqlite_utils.Database(conn)
    conn.execute("PRAGMA foreign_keys = ON")
    mode = conn.execute("PRAGMA journal_mode").fetchone()[0]
    if mode.lower() != "wal":
        conn.execute("PRAGMA journal_mode = WAL")
    # NORMAL is durable across application crashes in WAL mode; FULL adds power-loss durability of
    # the last transaction, which a calibration journal wants (a lost committed pose would be re-measured
    # fine, but a lost certificate after reporting PASS would not).
    conn.execute("PRAGMA synchronous = FULL")
    db.path = db_path  # type: ignore[attr-defined]  # where it lives, for backup and the key folder
    db.writer_lock = _writer_lock(db_path)  # type: ignore[attr-defined]
    return db


def _refuse_newer_schema(conn: sqlite3.Connection, db_path: Path) -> None:
    """SchemaTooNew for a database written by a newer rig, asked with a read only, so its file stays as it was."""
    from rig.store.migrations import refuse_if_too_new

    try:
        version = conn.execute("SELECT MAX(version) FROM schema_version").fetchone()[0]
    except sqlite3.OperationalError:  # no schema_version table (a new file), or not readable yet: migrate decides
        return
    refuse_if_too_new(int(version or 0), db_path)


def _close_without_checkpoint(conn: sqlite3.Connection, db_path: Path) -> None:
    """Close a connection to a refused database so that its write-ahead log stays as it was.

    Why: the last connection to close checkpoints the log into the database file, so a database
    refused as too new would still change on disk (a newer rig stopped before it checkpointed).
    A read-only connection held open meanwhile makes conn not the last, and a read-only one cannot
    checkpoint when it closes. Only refusals pay for it; an accepted database costs nothing more.
    """
    try:
        guard = sqlite3.connect(f"{db_path.resolve().as_uri()}?mode=ro", uri=True, timeout=BUSY_TIMEOUT_MS / 1000)
    except sqlite3.Error:
        conn.close()
        return
    try:
        guard.execute("SELECT count(*) FROM sqlite_master").fetchone()  # it opens the log too
        conn.close()
    except sqlite3.Error:
        conn.close()
    finally:
        guard.close()


#: Suffixes of the files SQLite keeps beside the database in WAL mode.
SIDE_FILES = ("-wal", "-shm")
#: The folder beside the database that rig keeps its own things in (signing key, run locks).
RIG_FOLDER = ".rig"


def _create_private(db_path: Path) -> None:
    """Make a new database file 0600 before SQLite opens it, and tighten the .rig folder beside it.

    SQLite gives its -wal and -shm files the mode of the database file, so those are 0600 too. An
    existing database keeps the mode it has (a site may share it with a backup group on purpose):
    `rig db check` and `rig serve` warn when it is readable by others. The database's folder is the
    user's choice and is never changed; only rig's own .rig/ beside it is made 0700.
    """
    if str(db_path) in ("", ":memory:") or str(db_path).startswith("file:"):
        return
    create_private_file(db_path)
    private_folder(db_path.parent / RIG_FOLDER, create=False)


def create_private_file(path: str | os.PathLike) -> bool:
    """Create ``path`` empty with mode 0600 (whatever the umask) if it does not exist; True if made.

    For a database or a copy of one (rig.store.backup): SQLite would make it 0644, readable by every
    user of the machine, password hashes and all."""
    try:
        os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    except FileExistsError:
        return False
    return True


def private_folder(folder: Path, create: bool = True) -> Path:
    """``folder`` as rig's own private folder: made 0700 (with create), and tightened to 0700 if it is
    ours and looser. Returns it."""
    if create:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    try:
        info = folder.stat()
    except FileNotFoundError:
        return folder
    if info.st_mode & 0o077 and info.st_uid == os.getuid():
        os.chmod(folder, 0o700)
    return folder


def file_permission_warnings(db_path: str | os.PathLike | None = None, key_dir: str | os.PathLike | None = None
                             ) -> list[str]:
    """What others on this machine may read or change: the database and its WAL/SHM files, the key
    folder and the private keys in it (public keys may be readable), the database folder
    (if others may write there, they may replace the database). Each warning says what to run."""
    db_path = resolve_db_path(db_path)
    warnings: list[str] = []
    for path in [db_path] + [db_path.with_name(db_path.name + suffix) for suffix in SIDE_FILES]:
        mode = _mode(path)
        if mode is not None and mode & 0o077:
            warnings.append(f"{path} is {'readable' if mode & 0o044 else 'accessible'} by other users "
                            f"(mode {mode:o}); run `chmod 600 {path}`")
    folder_mode = _mode(db_path.parent)
    if folder_mode is not None and folder_mode & 0o022:
        warnings.append(f"other users may create and replace files in the database folder {db_path.parent} "
                        f"(mode {folder_mode:o}); run `chmod go-w {db_path.parent}` or move the database")
    folders = [Path(key_dir)] if key_dir is not None else []
    folders.append(db_path.parent / RIG_FOLDER)
    for folder in dict.fromkeys(folders):
        mode = _mode(folder)
        if mode is None:
            continue
        if mode & 0o077:
            warnings.append(f"the folder {folder} is open to other users (mode {mode:o}); run `chmod 700 {folder}`")
        for path in sorted(folder.rglob("*")):
            file_mode = _mode(path)
            if path.is_file() and file_mode & 0o077 and _is_private_key(path):
                warnings.append(f"the private key {path} is readable by other users (mode {file_mode:o}); "
                                f"run `chmod 600 {path}`")
    return warnings


def _is_private_key(path: Path) -> bool:
    """A PEM private key (public keys and lock files may be readable by all)."""
    try:
        with open(path, "rb") as handle:
            return b"PRIVATE KEY" in handle.read(65536)
    except OSError:
        return False


def _mode(path: Path) -> int | None:
    try:
        return path.stat().st_mode & 0o777
    except OSError:
        return None


_writer_locks: dict[str, threading.Lock] = {}
_writer_locks_guard = threading.Lock()


def _writer_lock(db_path: Path) -> threading.Lock:
    """The one lock this process's writers of this database file queue on before BEGIN IMMEDIATE.

    Why, when SQLite has its own lock: a writer that finds SQLite's lock taken sleeps in the busy
    handler, 1, 2, 5 ... then 100 ms at a time, and meanwhile newer writers take the lock; with 16
    runs finishing at once a pose's commit waited 0.7 s behind their certificates. Threads blocked
    on this lock wake the moment it is released. Writers in other processes still meet SQLite's lock
    and its busy timeout.
    """
    key = os.path.realpath(db_path)
    with _writer_locks_guard:
        return _writer_locks.setdefault(key, threading.Lock())


def open_db(path: str | os.PathLike | None = None) -> sqlite_utils.Database:
    """Open (creating and migrating if needed) the calibration database for this thread.

    Path: the explicit ``path``, else the RIG_DB environment variable, else default_db_path()
    (``calibrations.db`` at the repository root of a checkout, in the working directory when
    installed). The returned Database may only be used by the calling thread; close it with
    ``db.close()`` (or use ``with closing(open_db()) as db``).
    """
    from rig.store.migrations import migrate

    db = connect(path)
    try:
        migrate(db)
    except BaseException:
        db.close()
        raise
    return db


def db_path_of(db: sqlite_utils.Database) -> Path | None:
    """The file behind a Database opened by open_db (None for others)."""
    path = getattr(db, "path", None)
    if path is not None:
        return Path(path)
    row = db.conn.execute("PRAGMA database_list").fetchone()
    return Path(row[2]) if row and row[2] else None


@contextlib.contextmanager
def write_transaction(db: sqlite_utils.Database) -> Iterator[sqlite_utils.Database]:
    """One atomic write: BEGIN IMMEDIATE at the outermost level, a savepoint when nested.

    Why not db.atomic() alone: it starts with a deferred BEGIN, and a deferred transaction that reads
    and then writes can fail with SQLITE_BUSY at once (no busy wait) when another connection wrote in
    between. IMMEDIATE takes the write lock first, so check-then-insert (is the stand free? next
    certificate number?) is serialised across threads and processes, and waits up to busy_timeout.
    """
    if db.conn.in_transaction:
        with db.atomic():
            yield db
        return
    writer_lock = getattr(db, "writer_lock", None) or _writer_lock(db_path_of(db) or Path(":memory:"))
    if not writer_lock.acquire(timeout=BUSY_TIMEOUT_MS / 1000):
        raise sqlite3.OperationalError(f"database is locked: another writer of this process held it for "
                                       f"{BUSY_TIMEOUT_MS / 1000:g} s")
    try:
        db.conn.execute("BEGIN IMMEDIATE")
        try:
            yield db
        except BaseException:
            if db.conn.in_transaction:
                db.conn.execute("ROLLBACK")
            raise
        else:
            try:
                db.conn.execute("COMMIT")
            except BaseException:
                if db.conn.in_transaction:
                    db.conn.execute("ROLLBACK")
                raise
    finally:
        writer_lock.release()


def utc_now() -> str:
    """Now as an ISO 8601 UTC timestamp with microseconds and a Z: sorts as text."""
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
