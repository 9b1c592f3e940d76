"""The last thing each stand did, from the runner's live events: for the stand cards' live state.

Why from events: while a run executes, the stand's connection belongs to that run; asking the stand
directly would compete with it on the wire. The runner already publishes every move, readback and
reading, so the latest 'pose' event of a stand is its live status. A thread follows the event bus
of all runs and keeps one small record per stand.
"""

from __future__ import annotations

import threading


class StandMonitor:
    def __init__(self, engine):
        self._engine = engine
        self._latest: dict[str, dict] = {}
        self._stand_of_run: dict[int, str] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._subscription = engine.subscribe(None)
        self._thread = threading.Thread(target=self._follow, name="stand-monitor", daemon=True)

    def start(self) -> "StandMonitor":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._subscription.close()

    def _follow(self) -> None:
        while not self._stop.is_set():
            event = self._subscription.get(0.5)
            if event is not None:
                self.observe(event)

    def observe(self, event: dict) -> None:
        run_id = event.get("run_id")
        with self._lock:
            stand_id = event.get("stand_id") or self._stand_of_run.get(run_id)
            if stand_id is None:
                return
            if run_id is not None:
                self._stand_of_run[run_id] = stand_id
            if event.get("type") == "pose":
                previous = self._latest.get(stand_id, {})
                stand = {key: event.get(f"stand_{key}") for key in ("inclination_deg", "toolface_deg", "azimuth_deg")}
                if stand["inclination_deg"] is None and previous.get("run_id") == run_id:
                    stand = previous.get("stand")  # a 'moving' event: keep the last readback
                self._latest[stand_id] = {
                    "run_id": run_id, "pose_index": event.get("pose_index"), "position": event.get("position"),
                    "stage": event.get("stage"), "inclination_deg": event.get("inclination_deg"),
                    "toolface_deg": event.get("toolface_deg"), "stand": stand,
                    "poses_total": event.get("poses_total"), "eta_s": event.get("eta_s"), "at": event.get("time"),
                }

    def last_pose(self, stand_id: str) -> dict | None:
        with self._lock:
            latest = self._latest.get(stand_id)
            return dict(latest) if latest else None
