"""The signing_keys table: which Ed25519 keys this installation signs with, signed with, and trusts.

Only public keys are here (the private key stays in the key folder, rig.runner.keyring). Rows:
- own 'current': the one key that signs now (a partial UNIQUE index allows one);
- own 'retired': a key that signed before `retired_at`, trusted for certificates signed before then;
- foreign 'trusted': another laboratory's published key, trusted for what it signs;
- 'untrusted': a key withdrawn from trust (a compromised own key, a lab no longer trusted).
Rows are never deleted (a trigger refuses), so the table is also the record of what was trusted when.
"""

from __future__ import annotations

import re

import sqlite_utils

from rig.errors import InvalidInput
from rig.store.connection import utc_now, write_transaction
from rig.store.errors import NotFound, StoreError

_KEY_ID = re.compile(r"^[0-9a-f]{64}$")
_PREFIX = re.compile(r"^[0-9a-f]{8,64}$")


class KeyStateError(StoreError):
    """A key change that cannot be made (untrusting the current key, trusting an unknown id)."""


def list_keys(db: sqlite_utils.Database) -> list[dict]:
    """Every key, own first (current, then retired newest first), then foreign ones."""
    return list(db.query(
        "SELECT * FROM signing_keys ORDER BY origin = 'foreign', state <> 'current', "
        "coalesce(retired_at, changed_at) DESC, key_id"))


def get_key(db: sqlite_utils.Database, key_id: str) -> dict | None:
    rows = list(db.query("SELECT * FROM signing_keys WHERE key_id = ?", [key_id]))
    return rows[0] if rows else None


def find_key(db: sqlite_utils.Database, id_or_prefix: str) -> dict:
    """The key whose id is, or starts with, id_or_prefix (at least 8 hex digits, unambiguous)."""
    text = str(id_or_prefix).strip().lower()
    if not _PREFIX.match(text):
        raise KeyStateError(f"{id_or_prefix!r:.80} is not a key id; give the key id (64 hex digits, or its first 8 "
                            "or more) as `rig keys list` prints it")
    rows = list(db.query("SELECT * FROM signing_keys WHERE substr(key_id, 1, ?) = ?", [len(text), text]))
    if not rows:
        raise NotFound(f"no key {text} in this installation; `rig keys list` shows the keys")
    if len(rows) > 1:
        raise KeyStateError(f"{text} is the start of {len(rows)} key ids; give more of the id")
    return rows[0]


def current_key(db: sqlite_utils.Database) -> dict | None:
    rows = list(db.query("SELECT * FROM signing_keys WHERE state = 'current'"))
    return rows[0] if rows else None


def first_own_key(db: sqlite_utils.Database) -> dict | None:
    """The installation's first signing key: the one its derived laboratory code comes from."""
    rows = list(db.query("SELECT * FROM signing_keys WHERE origin = 'own' ORDER BY created_at, rowid LIMIT 1"))
    return rows[0] if rows else None


def trusted_key_rows(db: sqlite_utils.Database) -> list[dict]:
    """The keys a certificate may be signed by: own current and retired, foreign trusted."""
    return list(db.query("SELECT * FROM signing_keys WHERE state IN ('current', 'retired', 'trusted')"))


def register_own_key(db: sqlite_utils.Database, key_id: str, public_key_pem: str, at: str | None = None) -> dict:
    """Record key_id as the current own key (the key folder's); the previous current key is retired at ``at``.

    Idempotent for a key already recorded (returns its row whatever its state: the caller decides what a
    retired key in the key folder means). Safe when two processes race (one write transaction).
    """
    if not _KEY_ID.match(key_id):
        raise InvalidInput(f"{key_id!r:.80} is not a key id (sha256 hex of the raw public key)")
    with write_transaction(db):
        row = get_key(db, key_id)
        if row is not None:
            return row
        at = at or utc_now()
        db.execute("UPDATE signing_keys SET state = 'retired', retired_at = ?, changed_at = ? "
                   "WHERE origin = 'own' AND state = 'current'", [at, at])
        db.execute("INSERT INTO signing_keys (key_id, public_key, origin, state, created_at, changed_at) "
                   "VALUES (?, ?, 'own', 'current', ?, ?)", [key_id, public_key_pem, at, at])
        return get_key(db, key_id)


def trust_key(db: sqlite_utils.Database, key_id: str, public_key_pem: str, label: str | None = None) -> tuple[dict, str]:
    """Trust a key: a foreign key is added (or trusted again), an own untrusted key is retired again.

    Returns (row, what happened): "added", "trusted again", "already trusted".
    """
    if not _KEY_ID.match(key_id):
        raise InvalidInput(f"{key_id!r:.80} is not a key id (sha256 hex of the raw public key)")
    now = utc_now()
    with write_transaction(db):
        row = get_key(db, key_id)
        if row is None:
            db.execute("INSERT INTO signing_keys (key_id, public_key, origin, state, label, created_at, changed_at) "
                       "VALUES (?, ?, 'foreign', 'trusted', ?, ?, ?)", [key_id, public_key_pem, label, now, now])
            return get_key(db, key_id), "added"
        if row["state"] != "untrusted":
            if label and label != row["label"]:
                db.execute("UPDATE signing_keys SET label = ?, changed_at = ? WHERE key_id = ?", [label, now, key_id])
            return get_key(db, key_id), "already trusted"
        state = "trusted" if row["origin"] == "foreign" else "retired"
        db.execute("UPDATE signing_keys SET state = ?, label = coalesce(?, label), changed_at = ? WHERE key_id = ?",
                   [state, label, now, key_id])
        return get_key(db, key_id), "trusted again"


def untrust_key(db: sqlite_utils.Database, id_or_prefix: str) -> dict:
    """Withdraw trust from a key (own retired or foreign): what it signed is INVALID from now on.

    The current key cannot be untrusted: rotate first, so that the installation still has a key to sign with.
    """
    with write_transaction(db):
        row = find_key(db, id_or_prefix)
        if row["state"] == "current":
            raise KeyStateError(f"key {row['key_id']} is the current signing key; rotate the keys first "
                                "(`rig keys rotate`), then untrust it")
        if row["state"] == "untrusted":
            raise KeyStateError(f"key {row['key_id']} is already untrusted")
        db.execute("UPDATE signing_keys SET state = 'untrusted', changed_at = ? WHERE key_id = ?",
                   [utc_now(), row["key_id"]])
        return get_key(db, row["key_id"])
