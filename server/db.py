"""Database connections for request handlers: one per worker thread, kept between requests.

Why per thread: a rig.store Database (sqlite3) may only be used by the thread that opened it, and
FastAPI runs sync handlers in a pool of worker threads; it may also enter a yielding dependency in
one thread and run the endpoint in another, so each handler takes its connection with
`with request_db(request) as db:` in the thread that uses it.

Why kept: `open_db` costs about 0.9 ms of CPU and nine statements (connect, pragmas, the schema
version check), twice a request (the auth check and the handler), each of which gives up the GIL
and must win it back from the run threads; under the load of a line of stands that made up most
of a request's latency (docs/benchmarks-load.md). A kept connection is returned to its thread's
cache with no transaction open (rolled back if a handler left one); one that failed with an
sqlite3 error is closed instead, and a nested use in the same thread gets a connection of its own.
"""

from __future__ import annotations

import sqlite3
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from fastapi import Request

from rig.store import open_db

_local = threading.local()


@contextmanager
def cached_db(path: Path) -> Iterator:
    """This thread's connection to ``path`` (opened and migrated on first use), for the ``with`` block."""
    cache: dict = getattr(_local, "connections", None)
    if cache is None:
        cache = _local.connections = {}
    key = str(path)
    db = cache.pop(key, None) or open_db(path)
    healthy = True
    try:
        yield db
    except sqlite3.Error:
        healthy = False
        raise
    finally:
        try:
            if db.conn.in_transaction:
                db.conn.rollback()
        except sqlite3.Error:
            healthy = False
        if healthy and key not in cache:
            cache[key] = db
        else:
            db.close()


@contextmanager
def request_db(request: Request) -> Iterator:
    with cached_db(request.app.state.runtime.db_path) as db:
        yield db
