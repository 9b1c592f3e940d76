"""Searching the audit log: by user, action, target and date, newest first (the QA and admin audit view).

Writing entries stays with rig.store.users.audit(); this module only reads (named audit_search so that
it does not shadow that function as rig.store.audit). Dates are ISO days, date_to
inclusive; ``action`` matches a whole action or a family of them ("certificate" finds certificate.revoke).
"""

from __future__ import annotations

from datetime import date, timedelta

import sqlite_utils

from rig import json_values


def find_audit(db: sqlite_utils.Database, *, user: str | None = None, action: str | None = None,
               target: str | None = None, date_from: str | None = None, date_to: str | None = None,
               limit: int = 100, offset: int = 0) -> list[dict]:
    clauses, params = [], []
    if user:
        clauses.append("user = ?")
        params.append(user)
    if action:
        clauses.append("(action = ? OR substr(action, 1, ?) = ?)")
        params += [action, len(action) + 1, action + "."]
    if target:
        clauses.append("target = ?")
        params.append(target)
    if date_from:
        clauses.append("at >= ?")
        params.append(date.fromisoformat(date_from).isoformat())
    if date_to:
        clauses.append("at < ?")
        params.append((date.fromisoformat(date_to) + timedelta(days=1)).isoformat())
    sql = "SELECT * FROM audit_log" + (" WHERE " + " AND ".join(clauses) if clauses else "")
    rows = list(db.query(sql + " ORDER BY id DESC LIMIT ? OFFSET ?", params + [int(limit), int(offset)]))
    for row in rows:
        row["detail"] = json_values.loads(row["detail"], {})
    return rows


def audit_actions(db: sqlite_utils.Database) -> list[str]:
    """Every action the log holds, for the audit view's filter."""
    return [row[0] for row in db.execute("SELECT DISTINCT action FROM audit_log ORDER BY action")]
