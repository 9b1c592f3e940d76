"""Live events from running runs to whoever watches: the CLI's progress bar, the server's SSE.

The journal in the database is the record; these events are the live view of it (plus stand
angles and probe readings that are not worth a journal row). A slow watcher never slows a run:
each subscription has a bounded queue and loses its oldest events when full.
"""

from __future__ import annotations

import queue
import threading
import time


class Subscription:
    def __init__(self, bus: "EventBus", run_id: int | None, max_events: int):
        self._bus = bus
        self.run_id = run_id
        self._queue: queue.Queue = queue.Queue(max_events)

    def put(self, event: dict) -> None:
        while True:
            try:
                self._queue.put_nowait(event)
                return
            except queue.Full:
                try:
                    self._queue.get_nowait()
                except queue.Empty:
                    pass

    def get(self, timeout_s: float | None = None) -> dict | None:
        """The next event, or None after ``timeout_s``."""
        try:
            return self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return None

    def close(self) -> None:
        self._bus._remove(self)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class EventBus:
    def __init__(self):
        self._lock = threading.Lock()
        self._subscriptions: list[Subscription] = []

    def subscribe(self, run_id: int | None = None, max_events: int = 1000) -> Subscription:
        """Events of one run (or of all runs with None)."""
        subscription = Subscription(self, run_id, max_events)
        with self._lock:
            self._subscriptions.append(subscription)
        return subscription

    def publish(self, event: dict) -> None:
        event.setdefault("time", time.time())
        with self._lock:
            targets = [s for s in self._subscriptions if s.run_id is None or s.run_id == event.get("run_id")]
        for subscription in targets:
            subscription.put(event)

    def _remove(self, subscription: Subscription) -> None:
        with self._lock:
            if subscription in self._subscriptions:
                self._subscriptions.remove(subscription)
