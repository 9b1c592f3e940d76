"""A sliding-window limit on failed sign-ins; the server keeps one per user name and one per address.

Why both: per name stops many machines guessing one password; per address (with a higher limit,
as a line's browsers may share one address) stops one machine guessing many names. Only failures
count, and a success clears the name's record, so a person who mistypes once is not locked out.
The counts live in memory; at start the server replays the last window's sign-ins from the audit log
(`restore_from_audit`), so restarting the server does not give a guesser a fresh allowance.
"""

from __future__ import annotations

import json
import threading
import time
from collections import deque


class LoginRateLimiter:
    def __init__(self, max_failures: int = 5, window_s: float = 60.0, clock=time.monotonic):
        self.max_failures = max_failures
        self.window_s = window_s
        self._clock = clock
        self._failures: dict[str, deque[float]] = {}
        self._lock = threading.Lock()

    def _recent(self, key: str, now: float) -> deque[float]:
        times = self._failures.setdefault(key, deque())
        while times and now - times[0] > self.window_s:
            times.popleft()
        return times

    def retry_after_s(self, key: str) -> float:
        """0 if a sign-in may be tried now; else the seconds to wait."""
        now = self._clock()
        with self._lock:
            times = self._recent(key, now)
            return self.window_s - (now - times[0]) if len(times) >= self.max_failures else 0.0

    def failed(self, key: str, age_s: float = 0.0) -> None:
        """Count a failure that happened ``age_s`` seconds ago (0: now; more for a replayed one)."""
        now = self._clock()
        with self._lock:
            self._recent(key, now).append(now - max(0.0, age_s))

    def succeeded(self, key: str) -> None:
        with self._lock:
            self._failures.pop(key, None)


def restore_from_audit(limits: dict[str, LoginRateLimiter], db, window_s: float) -> int:
    """Replay the audit log's sign-ins of the last ``window_s`` into the "name" and "address" limiters.

    Failures count at the time they happened (mapped onto each limiter's clock); a later success
    clears its name as it did then. Returns how many failures were replayed.
    """
    rows = db.execute(  # SQLite reads the log's ISO times itself: age in seconds, newest window only
        "SELECT (julianday('now') - julianday(at)) * 86400.0, action, target, detail FROM audit_log "
        "WHERE at >= strftime('%Y-%m-%dT%H:%M:%fZ', 'now', ?) AND action IN "
        "('session.sign_in_failed', 'session.sign_in') ORDER BY id", [f"-{float(window_s)} seconds"]).fetchall()
    replayed = 0
    for age_s, action, target, detail in rows:
        if action == "session.sign_in":
            limits["name"].succeeded(target or "")
            continue
        address = (json.loads(detail or "{}") or {}).get("address")
        for kind, key in (("name", target), ("address", address)):
            if key is not None:
                limits[kind].failed(key, age_s)
        replayed += 1
    return replayed

