"""Users, bearer tokens and the audit log.

Passwords are kept only as scrypt hashes with a per-user random salt (`scrypt$n$r$p$salt$hash`);
tokens only as the sha256 of the token (a token is 32 random bytes, so a fast hash is enough: no
dictionary to guess from). Neither secret can be read back: `add_user` and `create_token` return
the plain value once, to be shown once.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import secrets

import sqlite_utils

from rig.store import _json
from rig.store.connection import utc_now, write_transaction
from rig.store.errors import NotFound, StoreError
from rig.store.schema import ROLES

SCRYPT_N, SCRYPT_R, SCRYPT_P = 2**14, 8, 1
TOKEN_PREFIX = "rig_"


def hash_password(password: str) -> str:
    salt = secrets.token_bytes(16)
    digest = hashlib.scrypt(password.encode("utf-8"), salt=salt, n=SCRYPT_N, r=SCRYPT_R, p=SCRYPT_P, dklen=32)
    b64 = lambda data: base64.b64encode(data).decode("ascii")  # noqa: E731
    return f"scrypt${SCRYPT_N}${SCRYPT_R}${SCRYPT_P}${b64(salt)}${b64(digest)}"


def check_password_hash(stored: str | None, password: str) -> bool:
    if not stored or not stored.startswith("scrypt$"):
        return False
    _, n, r, p, salt, digest = stored.split("$")
    candidate = hashlib.scrypt(password.encode("utf-8"), salt=base64.b64decode(salt), n=int(n), r=int(r),
                               p=int(p), dklen=32)
    return hmac.compare_digest(candidate, base64.b64decode(digest))


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def add_user(db: sqlite_utils.Database, name: str, role: str, password: str | None = None) -> str:
    """Create a user; returns the password (generated when none is given: show it once)."""
    if role not in ROLES:
        raise ValueError(f"role {role!r} is not one of {', '.join(ROLES)}")
    name = str(name).strip()
    if not name:
        raise ValueError("the user name is empty")
    password = password if password is not None else secrets.token_urlsafe(12)
    with write_transaction(db):
        if db.execute("SELECT 1 FROM users WHERE name = ?", [name]).fetchone():
            raise StoreError(f"user {name!r} already exists; choose another name")
        db.execute("INSERT INTO users (name, role, password_hash, created_at, disabled) VALUES (?, ?, ?, ?, 0)",
                   [name, role, hash_password(password), utc_now()])
    return password


def get_user(db: sqlite_utils.Database, name: str) -> dict:
    rows = list(db.query("SELECT name, role, created_at, disabled FROM users WHERE name = ?", [name]))
    if not rows:
        raise NotFound(f"no user {name!r}; add one with `rig users add NAME --role ROLE`")
    row = rows[0]
    row["disabled"] = bool(row["disabled"])
    return row


def list_users(db: sqlite_utils.Database) -> list[dict]:
    return [dict(row, disabled=bool(row["disabled"]))
            for row in db.query("SELECT name, role, created_at, disabled FROM users ORDER BY name")]


def count_users(db: sqlite_utils.Database) -> int:
    return db.execute("SELECT COUNT(*) FROM users").fetchone()[0]


def verify_password(db: sqlite_utils.Database, name: str, password: str) -> dict | None:
    """The user (name, role, ...) if the password is right and the user enabled; else None."""
    row = db.execute("SELECT password_hash, disabled FROM users WHERE name = ?", [name]).fetchone()
    if row is None:
        check_password_hash(hash_password("x"), password)  # same cost for unknown users: no timing oracle
        return None
    if row[1] or not check_password_hash(row[0], password):
        return None
    return get_user(db, name)


def set_password(db: sqlite_utils.Database, name: str, password: str) -> None:
    get_user(db, name)
    with write_transaction(db):
        db.execute("UPDATE users SET password_hash = ? WHERE name = ?", [hash_password(password), name])


def set_disabled(db: sqlite_utils.Database, name: str, disabled: bool = True) -> None:
    get_user(db, name)
    with write_transaction(db):
        db.execute("UPDATE users SET disabled = ? WHERE name = ?", [int(bool(disabled)), name])


def create_token(db: sqlite_utils.Database, user: str, label: str | None = None) -> str:
    """A new bearer token for the user; returns it (it is stored only as its sha256: show it once)."""
    get_user(db, user)
    token = TOKEN_PREFIX + secrets.token_urlsafe(32)
    with write_transaction(db):
        db.execute("INSERT INTO tokens (user, token_hash, label, created_at) VALUES (?, ?, ?, ?)",
                   [user, token_hash(token), label, utc_now()])
    return token


def user_for_token(db: sqlite_utils.Database, token: str | None) -> dict | None:
    """The enabled user whose unrevoked token this is, else None."""
    if not token:
        return None
    rows = list(db.query(
        "SELECT u.name, u.role, u.created_at, u.disabled, t.id AS token_id FROM tokens t "
        "JOIN users u ON u.name = t.user WHERE t.token_hash = ? AND t.revoked_at IS NULL AND u.disabled = 0",
        [token_hash(token)]))
    if not rows:
        return None
    row = rows[0]
    row["disabled"] = bool(row["disabled"])
    return row


def revoke_token(db: sqlite_utils.Database, token: str | None = None, *, token_id: int | None = None) -> bool:
    """Revoke by the token itself or by its id; True if a live token was revoked."""
    with write_transaction(db):
        if token is not None:
            cursor = db.execute("UPDATE tokens SET revoked_at = ? WHERE token_hash = ? AND revoked_at IS NULL",
                                [utc_now(), token_hash(token)])
        else:
            cursor = db.execute("UPDATE tokens SET revoked_at = ? WHERE id = ? AND revoked_at IS NULL",
                                [utc_now(), token_id])
    return cursor.rowcount > 0


def list_tokens(db: sqlite_utils.Database, user: str | None = None) -> list[dict]:
    sql = "SELECT id, user, label, created_at, revoked_at FROM tokens"
    return list(db.query(sql + (" WHERE user = ? ORDER BY id" if user else " ORDER BY id"), [user] if user else []))


def audit(db: sqlite_utils.Database, user: str | None, action: str, target: str | None = None,
          detail: dict | None = None) -> int:
    """Append to the audit log who did what to what, and when; returns the entry id."""
    with write_transaction(db):
        return db.execute("INSERT INTO audit_log (at, user, action, target, detail) VALUES (?, ?, ?, ?, ?)",
                          [utc_now(), user, action, None if target is None else str(target),
                           _json.dumps(detail or {})]).lastrowid


def audit_entries(db: sqlite_utils.Database, *, user: str | None = None, action: str | None = None,
                  target: str | None = None, limit: int = 100) -> list[dict]:
    clauses, params = [], []
    for column, value in (("user", user), ("action", action), ("target", target)):
        if value is not None:
            clauses.append(f"{column} = ?")
            params.append(value)
    sql = "SELECT * FROM audit_log" + (" WHERE " + " AND ".join(clauses) if clauses else "")
    rows = list(db.query(sql + " ORDER BY id DESC LIMIT ?", params + [int(limit)]))
    for row in rows:
        row["detail"] = _json.loads(row["detail"], {})
    return rows
