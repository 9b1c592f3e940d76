"""Database connections for request handlers: opened and closed in the thread that uses them.

Why not a yielding FastAPI dependency: FastAPI enters such a dependency in one worker thread and
may run the endpoint in another, and a rig.store Database (sqlite3) may only be used by the thread
that opened it. So each sync handler opens its own with `with request_db(request) as db:` (cheap:
rig.store measures it in milliseconds), and the auth check opens its own for the token look-up.
"""

from __future__ import annotations

from contextlib import closing, contextmanager
from typing import Iterator

from fastapi import Request

from rig.store import open_db


@contextmanager
def request_db(request: Request) -> Iterator:
    with closing(open_db(request.app.state.runtime.db_path)) as db:
        yield db
