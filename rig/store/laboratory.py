"""The laboratory's identity (name, address, short code): the newest row of table `laboratory`.

Set by `rig lab set` or taken from a stations file's [laboratory] table; every change is a new row
(the table is append-only), so the history of the lab's identity is kept. The code starts every
certificate number (CODE-YYYY-NNNNNN); rig.runner.laboratory derives one when none is set.
"""

from __future__ import annotations

import re

import sqlite_utils

from rig.errors import InvalidInput
from rig.store.connection import utc_now, write_transaction

CODE_PATTERN = re.compile(r"^[A-Z0-9]{2,10}$")
#: Longest name or address kept (a certificate heading, not a letter).
MAX_TEXT = 200


def check_identity(name: str | None, address: str | None, code: str | None) -> dict:
    """{"name", "address", "code"} checked: printable text, a code of 2-10 capital letters and digits."""
    checked = {}
    for field, value in (("name", name), ("address", address)):
        if value is not None:
            value = " ".join(str(value).split()) if field == "name" else str(value).strip()
            if any(not ch.isprintable() and ch != "\n" for ch in value) or (field == "name" and "\n" in value):
                raise InvalidInput(f"the laboratory {field} holds control characters; write it as plain text")
            if not value or len(value) > MAX_TEXT:
                raise InvalidInput(f"the laboratory {field} must be 1 to {MAX_TEXT} characters")
        checked[field] = value
    if code is not None:
        code = str(code).strip().upper()
        if not CODE_PATTERN.match(code):
            raise InvalidInput(f"the laboratory code {code!r:.40} must be 2 to 10 letters A-Z and digits "
                             "(it starts every certificate number, e.g. NIM-2026-000001)")
    checked["code"] = code
    return checked


def laboratory_row(db: sqlite_utils.Database) -> dict | None:
    """The current identity row (name, address, code, set_at, set_by, source), or None if never set."""
    rows = list(db.query("SELECT * FROM laboratory ORDER BY id DESC LIMIT 1"))
    return rows[0] if rows else None


def set_laboratory(db: sqlite_utils.Database, *, name: str | None, address: str | None, code: str | None,
                   by: str, source: str) -> dict | None:
    """A new identity row, fields not given kept from the current one; returns it, or None if nothing changed."""
    checked = check_identity(name, address, code)
    with write_transaction(db):
        current = laboratory_row(db) or {}
        merged = {field: checked[field] if checked[field] is not None else current.get(field)
                  for field in ("name", "address", "code")}
        if current and all(merged[field] == current.get(field) for field in merged):
            return None
        db.execute("INSERT INTO laboratory (name, address, code, set_at, set_by, source) VALUES (?, ?, ?, ?, ?, ?)",
                   [merged["name"], merged["address"], merged["code"], utc_now(), by, source])
        return laboratory_row(db)
