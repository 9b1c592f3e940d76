"""Migration 3 on a database made before it: users and tokens keep working, bound to ids from then on."""

from __future__ import annotations

import sqlite3
from contextlib import closing

from rig import store
from rig.store.migrations import MIGRATIONS, _statements
from rig.store.users import hash_password, token_hash


def test_users_and_tokens_from_schema_1_survive_migration_3(tmp_path):
    path = tmp_path / "old.db"
    with closing(sqlite3.connect(path)) as conn:  # a database as rig made it before migration 3
        conn.execute("CREATE TABLE schema_version (version INTEGER PRIMARY KEY, description TEXT NOT NULL, "
                     "applied_at TEXT NOT NULL)")
        for statement in _statements(MIGRATIONS[0].sql):
            conn.execute(statement)
        conn.execute("INSERT INTO schema_version VALUES (1, 'initial', '2026-01-01T00:00:00.000000Z')")
        now = store.utc_now()
        conn.execute("INSERT INTO users VALUES ('ana', 'operator', ?, ?, 0)", [hash_password("ana-password-1"), now])
        conn.execute("INSERT INTO users VALUES ('qa', 'qa', ?, ?, 1)", [hash_password("qa-password-12"), now])
        conn.execute("INSERT INTO tokens (user, token_hash, label, created_at) VALUES ('ana', ?, 'MES', ?)",
                     [token_hash("rig_machine"), now])
        conn.execute("INSERT INTO tokens (user, token_hash, label, created_at) VALUES ('ana', ?, 'browser session', ?)",
                     [token_hash("rig_cookie"), now])
        conn.commit()
    with closing(store.open_db(path)) as db:
        assert store.schema_version(db) == store.LATEST_VERSION
        users = {u["name"]: u for u in store.list_users(db)}
        assert users["ana"]["id"] != users["qa"]["id"] and users["qa"]["disabled"] is True
        assert store.verify_password(db, "ana", "ana-password-1")["name"] == "ana"
        assert store.user_for_token(db, "rig_machine", kind=store.BEARER)["name"] == "ana"
        assert store.user_for_token(db, "rig_cookie", kind=store.SESSION)["name"] == "ana"
        assert store.user_for_token(db, "rig_cookie", kind=store.BEARER) is None
        tokens = {t["label"]: t for t in store.list_tokens(db, "ana")}
        assert tokens["MES"]["kind"] == "bearer" and tokens["browser session"]["kind"] == "session"
        lifetime = db.execute("SELECT julianday(?) - julianday(?)", [tokens["MES"]["expires_at"], now]).fetchone()[0]
        assert abs(lifetime - 365) < 0.01
        store.delete_user(db, "ana")
        store.add_user(db, "ana", "admin", "ana-password-2")
        assert store.user_for_token(db, "rig_machine") is None  # a new ana, a new id
        assert db.execute("PRAGMA foreign_key_check").fetchall() == []
