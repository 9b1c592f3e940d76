"""The sign-in limiter replays the audit log's last window, so a restart forgets nothing that still counts."""

from __future__ import annotations

from rig import store
from server.rate_limit import LoginRateLimiter, restore_from_audit


def _limits():
    return {"name": LoginRateLimiter(5, 60.0), "address": LoginRateLimiter(20, 60.0)}


def test_recent_failures_count_again_and_a_later_success_clears_its_name(tmp_path):
    db = store.open_db(tmp_path / "rig.db")
    try:
        for i in range(5):
            store.audit(db, None, "session.sign_in_failed", "guessed", {"address": "10.0.0.7"})
            store.audit(db, None, "session.sign_in_failed", "mistyped", {"address": "10.0.0.8"})
        store.audit(db, "mistyped", "session.sign_in", "mistyped", {"address": "10.0.0.8"})
        limits = _limits()
        assert restore_from_audit(limits, db, 60.0) == 10
        assert 55 < limits["name"].retry_after_s("guessed") <= 60
        assert limits["name"].retry_after_s("mistyped") == 0  # signed in after: cleared, as it was live
        assert limits["address"].retry_after_s("10.0.0.7") == 0  # 5 of the address's 20
        db.execute("INSERT INTO audit_log (at, user, action, target, detail) VALUES "
                   "('2020-01-01T00:00:00.000000Z', NULL, 'session.sign_in_failed', 'old', '{}')")
        db.conn.commit()
        later = _limits()
        restore_from_audit(later, db, 60.0)
        assert later["name"].retry_after_s("old") == 0  # outside the window: not replayed
    finally:
        db.close()
