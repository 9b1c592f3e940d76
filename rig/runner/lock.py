"""One executor per run, across processes: an advisory file lock that dies with its process.

The database says which pose comes next; this makes sure only one process moves the stand for a
run. A `rig runs resume` while `rig serve` still executes the run is refused, and a process killed
with -9 leaves no stale lock, because the kernel drops flock locks of a dead process.
"""

from __future__ import annotations

import fcntl
import os

from rig.errors import ErrorKind, RigError
from rig.store.connection import resolve_db_path


class RunLocked(RigError, RuntimeError):
    """Another process executes this run now."""
    error_kind = ErrorKind.BUSY
    code = "run_locked"


class RunLock:
    def __init__(self, db_path, run_id: int):
        database = resolve_db_path(db_path).resolve()
        folder = database.parent / ".rig" / "locks"
        self.path = folder / f"{database.name}.run-{int(run_id)}.lock"
        self.run_id = run_id
        self._fd: int | None = None

    def acquire(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RunLocked(f"run {self.run_id} is being executed by another process (lock {self.path}); "
                            "stop that one first, or let it finish") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

