"""Users, bearer tokens and the audit log.

Passwords are kept only as scrypt hashes with a per-user random salt (`scrypt$n$r$p$salt$hash`),
at least MIN_PASSWORD_LENGTH characters; tokens only as the sha256 of the token (a token is 32
random bytes, so a fast hash is enough: no dictionary to guess from). Neither secret can be read back: `add_user` and `create_token` return
the plain value once, to be shown once.

A token is bound to its user's id (never reused), has a kind (a browser "session" or a machine's
"bearer" token, each accepted only its own way) and an expiry; disabling a user ends their sessions.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import re
import secrets
from datetime import datetime, timedelta, timezone

import sqlite_utils

from rig import json_values
from rig.errors import InvalidInput
from rig.store.connection import utc_now, write_transaction
from rig.store.errors import NotFound, StoreError
from rig.store.schema import ROLES

SCRYPT_N, SCRYPT_R, SCRYPT_P = 2**14, 8, 1
TOKEN_PREFIX = "rig_"


#: The shortest password accepted, from the CLI and the API alike.
MIN_PASSWORD_LENGTH = 10
MAX_PASSWORD_LENGTH = 200
#: A full name is printed on certificates: printable characters only, and not too long for the page.
MAX_FULL_NAME_LENGTH = 64
#: A machine token's default lifetime.
DEFAULT_TOKEN_DAYS = 365
SESSION, BEARER = "session", "bearer"
#: A user name: letters, digits and . _ @ - (the API and the CLI alike), at most 100 characters.
USER_NAME_PATTERN = re.compile(r"[A-Za-z0-9._@-]{1,100}")
_USER_COLUMNS = "id, name, role, full_name, created_at, disabled"


def hash_password(password: str) -> str:
    salt = secrets.token_bytes(16)
    digest = hashlib.scrypt(password.encode("utf-8"), salt=salt, n=SCRYPT_N, r=SCRYPT_R, p=SCRYPT_P, dklen=32)
    b64 = lambda data: base64.b64encode(data).decode("ascii")  # noqa: E731
    return f"scrypt${SCRYPT_N}${SCRYPT_R}${SCRYPT_P}${b64(salt)}${b64(digest)}"


def check_password_hash(stored: str | None, password: str) -> bool:
    """One scrypt run, whatever ``stored`` is: a missing or foreign hash is checked against a dummy.

    Why always one: the time of a failed sign-in must not tell an unknown user, a disabled one and a
    wrong password apart (each costs exactly one scrypt, as a right password does).
    """
    usable = bool(stored) and stored.startswith("scrypt$") and stored.count("$") == 5
    _, n, r, p, salt, digest = (stored if usable else _dummy_hash()).split("$")
    candidate = hashlib.scrypt(password.encode("utf-8"), salt=base64.b64decode(salt), n=int(n), r=int(r),
                               p=int(p), dklen=32)
    return usable and hmac.compare_digest(candidate, base64.b64decode(digest))


_DUMMY: list[str] = []


def _dummy_hash() -> str:
    """A hash of a random password with the current parameters, made once per process."""
    if not _DUMMY:
        _DUMMY.append(hash_password(secrets.token_urlsafe(16)))
    return _DUMMY[0]


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def check_password_rule(password: str) -> str:
    """The password if it may be used; ValueError saying what is wrong otherwise (CLI and API share this)."""
    if not isinstance(password, str) or len(password) < MIN_PASSWORD_LENGTH:
        raise InvalidInput(f"the password is too short: use at least {MIN_PASSWORD_LENGTH} characters")
    if len(password) > MAX_PASSWORD_LENGTH:
        raise InvalidInput(f"the password is too long: use at most {MAX_PASSWORD_LENGTH} characters")
    if password.strip() == "":
        raise InvalidInput("the password is only spaces; choose a real one")
    return password


def clean_full_name(full_name: str | None) -> str | None:
    """The printed name a certificate will use: trimmed, printable, at most 64 characters (None: none)."""
    if full_name is None:
        return None
    full_name = str(full_name).strip()
    if not full_name:
        return None
    if not full_name.isprintable():
        raise InvalidInput("the full name has control characters (newline, tab, escape ...); type it on one line")
    if len(full_name) > MAX_FULL_NAME_LENGTH:
        raise InvalidInput(f"the full name is longer than {MAX_FULL_NAME_LENGTH} characters; shorten it")
    return full_name


def _user_row(row: dict) -> dict:
    row["disabled"] = bool(row["disabled"])
    return row


def add_user(db: sqlite_utils.Database, name: str, role: str, password: str | None = None,
             full_name: str | None = None) -> str:
    """Create a user; returns the password (generated when none is given: show it once)."""
    if role not in ROLES:
        raise InvalidInput(f"role {role!r} is not one of {', '.join(ROLES)}")
    name = str(name).strip()
    if not name:
        raise InvalidInput("the user name is empty")
    if not USER_NAME_PATTERN.fullmatch(name):
        raise InvalidInput(f"the user name {name!r} may hold only letters, digits and . _ @ - (at most 100)")
    password = check_password_rule(password) if password is not None else secrets.token_urlsafe(12)
    full_name = clean_full_name(full_name)
    with write_transaction(db):
        if db.execute("SELECT 1 FROM users WHERE name = ?", [name]).fetchone():
            raise StoreError(f"user {name!r} already exists; choose another name")
        db.execute("INSERT INTO users (name, role, password_hash, full_name, created_at, disabled) "
                   "VALUES (?, ?, ?, ?, ?, 0)", [name, role, hash_password(password), full_name, utc_now()])
    return password


def get_user(db: sqlite_utils.Database, name: str) -> dict:
    rows = list(db.query(f"SELECT {_USER_COLUMNS} FROM users WHERE name = ?", [name]))
    if not rows:
        raise NotFound(f"no user {name!r}; add one with `rig users add NAME --role ROLE`", code="user_not_found",
                       user=name)
    return _user_row(rows[0])


def list_users(db: sqlite_utils.Database) -> list[dict]:
    return [_user_row(row) for row in db.query(f"SELECT {_USER_COLUMNS} FROM users ORDER BY name")]


def count_users(db: sqlite_utils.Database) -> int:
    return db.execute("SELECT COUNT(*) FROM users").fetchone()[0]


def verify_password(db: sqlite_utils.Database, name: str, password: str) -> dict | None:
    """The user (id, name, role, ...) if the password is right and the user enabled; else None.

    Exactly one scrypt on every path (unknown user, disabled user, wrong or right password), so the
    time it takes tells nothing about which it was.
    """
    row = db.execute("SELECT password_hash, disabled FROM users WHERE name = ?", [name]).fetchone()
    stored, disabled = (row[0], bool(row[1])) if row is not None else (None, True)
    matches = check_password_hash(stored, password)
    if row is None or disabled or not matches:
        return None
    return get_user(db, name)


def set_password(db: sqlite_utils.Database, name: str, password: str) -> None:
    """A new password; the user's browser sessions end (machine tokens stay)."""
    user = get_user(db, name)
    password_hash = hash_password(check_password_rule(password))
    with write_transaction(db):
        db.execute("UPDATE users SET password_hash = ? WHERE id = ?", [password_hash, user["id"]])
        _end_sessions(db, user["id"])


def set_full_name(db: sqlite_utils.Database, name: str, full_name: str | None) -> None:
    user = get_user(db, name)
    with write_transaction(db):
        db.execute("UPDATE users SET full_name = ? WHERE id = ?", [clean_full_name(full_name), user["id"]])


def set_disabled(db: sqlite_utils.Database, name: str, disabled: bool = True) -> int:
    """Disable (or enable) a user. Disabling ends every browser session of theirs for good (enabling
    again does not revive them) and blocks their machine tokens while disabled. Returns the number
    of sessions ended."""
    user = get_user(db, name)
    with write_transaction(db):
        db.execute("UPDATE users SET disabled = ? WHERE id = ?", [int(bool(disabled)), user["id"]])
        return _end_sessions(db, user["id"]) if disabled else 0


def delete_user(db: sqlite_utils.Database, name: str) -> None:
    """Remove a user. Their tokens stay as dead rows: they name the user's id, which is never reused,
    so a new user of the same name gets nothing from them."""
    user = get_user(db, name)
    with write_transaction(db):
        db.execute("UPDATE tokens SET revoked_at = ? WHERE user_id = ? AND revoked_at IS NULL",
                   [utc_now(), user["id"]])
        db.execute("DELETE FROM users WHERE id = ?", [user["id"]])


def _end_sessions(db, user_id: int) -> int:
    return db.execute("UPDATE tokens SET revoked_at = ? WHERE user_id = ? AND kind = ? AND revoked_at IS NULL",
                      [utc_now(), user_id, SESSION]).rowcount


def _later(seconds: float) -> str:
    return (datetime.now(timezone.utc) + timedelta(seconds=seconds)).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def create_token(db: sqlite_utils.Database, user: str, label: str | None = None, *, kind: str = BEARER,
                 expires_in_s: float | None = None) -> str:
    """A new token for the user; returns it (it is stored only as its sha256: show it once).

    kind: "bearer" (a machine's `Authorization: Bearer`) or "session" (the browser cookie); each is
    accepted only the way it was made for. expires_in_s: its lifetime (default 365 days).
    """
    if kind not in (SESSION, BEARER):
        raise InvalidInput(f"token kind {kind!r} is not session or bearer")
    lifetime_s = DEFAULT_TOKEN_DAYS * 86400.0 if expires_in_s is None else float(expires_in_s)
    if not lifetime_s > 0:
        raise InvalidInput("a token's lifetime must be positive: give --expires-days 1 or more")
    found = get_user(db, user)
    token = TOKEN_PREFIX + secrets.token_urlsafe(32)
    with write_transaction(db):
        db.execute("INSERT INTO tokens (user_id, user, kind, token_hash, label, created_at, expires_at) "
                   "VALUES (?, ?, ?, ?, ?, ?, ?)",
                   [found["id"], found["name"], kind, token_hash(token), label, utc_now(), _later(lifetime_s)])
    return token


def user_for_token(db: sqlite_utils.Database, token: str | None, kind: str | None = None) -> dict | None:
    """The enabled user whose live token this is (unrevoked, unexpired, of ``kind`` if given), else None.

    The token names its user by id, so a user deleted and added again under the same name is a
    different user to it.
    """
    if not token:
        return None
    sql = ("SELECT u.id, u.name, u.role, u.full_name, u.created_at, u.disabled, t.id AS token_id, "
           "t.kind AS token_kind, t.created_at AS token_created_at, t.expires_at AS token_expires_at "
           "FROM tokens t JOIN users u ON u.id = t.user_id "
           "WHERE t.token_hash = ? AND t.revoked_at IS NULL AND u.disabled = 0 AND t.expires_at > ?")
    params = [token_hash(token), utc_now()]
    if kind is not None:
        sql += " AND t.kind = ?"
        params.append(kind)
    rows = list(db.query(sql, params))
    return _user_row(rows[0]) if rows else None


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
    """Tokens, without their secrets; ``user``: only those of the user of that name now (by id)."""
    sql = "SELECT id, user, kind, label, created_at, expires_at, revoked_at FROM tokens"
    if user:
        return list(db.query(sql + " WHERE user_id = (SELECT id FROM users WHERE name = ?) ORDER BY id", [user]))
    return list(db.query(sql + " ORDER BY id"))


def audit(db: sqlite_utils.Database, user: str | None, action: str, target: str | None = None,
          detail: dict | None = None) -> int:
    """Append to the audit log who did what to what, and when; returns the entry id."""
    with write_transaction(db):
        return db.execute("INSERT INTO audit_log (at, user, action, target, detail) VALUES (?, ?, ?, ?, ?)",
                          [utc_now(), user, action, None if target is None else str(target),
                           json_values.dumps(detail or {})]).lastrowid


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
        row["detail"] = json_values.loads(row["detail"], {})
    return rows
