"""A sliding-window limit on failed sign-ins; the server keeps one per user name and one per address.

Why both: per name stops many machines guessing one password; per address (with a higher limit,
as a line's browsers may share one address) stops one machine guessing many names. Only failures
count, and a success clears the name's record, so a person who mistypes once is not locked out.
In memory: a restart forgets, which is fine for a line PC.
"""

from __future__ import annotations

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

    def failed(self, key: str) -> None:
        now = self._clock()
        with self._lock:
            self._recent(key, now).append(now)

    def succeeded(self, key: str) -> None:
        with self._lock:
            self._failures.pop(key, None)
