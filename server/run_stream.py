"""The Server-Sent Events of one run: the journal replayed, then followed live, until the run ends.

Two kinds of event reach a browser:
- journal events ("state", "reading", "note"), each with `id:` = its journal row id. They are read
  from the database, never from memory, so a browser that connects late, or reconnects with
  Last-Event-ID, gets exactly the rows it has not seen, in order. A state event says its reason for
  people too (`reason_message`, in the stream's language): the screen that shows a suspension has its
  reason in the same event, not in a fetch that comes after it.
- live events ("progress": moving, in position, settling, with stand angles and `remaining_s`, the
  time left as GET /api/runs/{id} gives it (rig.runner.plan.remaining_s); "retry"), without an id:
  they are the runner's live view and are not replayed.

Why the journal is re-read on each live state or reading event (and once a second when quiet):
the runner publishes only after it has committed the row, so the read finds it; and a run that
another process executes (or whose live events were dropped) is still followed, one second behind.
When the journal shows a terminal state, or awaiting_release (the measuring is over and the stand is
free; QA's release comes later, and GET /api/runs/{id} shows it), the stream sends "end" and closes.
"""

from __future__ import annotations

from contextlib import closing
from typing import AsyncIterator

from anyio import to_thread
from fastapi.sse import ServerSentEvent

from rig.calibration.readings import STREAM_FIELDS, PoseReading
from rig.store import STANDLESS_STATES, all_readings, get_run, open_db, run_events
from server.messages import describe_reason

QUIET_POLL_S = 1.0


class _Journal:
    """Reads a run's journal rows after a given id, in a worker thread (one connection per read)."""

    def __init__(self, db_path, run_id: int, after_id: int, lang: str):
        self.db_path = db_path
        self.run_id = run_id
        self.last_id = after_id
        self.lang = lang
        self.stand_id: str | None = None  # read with the first rows: the reasons for people name the stand
        self.finished: dict | None = None
        self._readings: dict[int, PoseReading] = {}

    def read_new(self) -> list[ServerSentEvent]:
        with closing(open_db(self.db_path)) as db:
            if self.stand_id is None:
                self.stand_id = get_run(db, self.run_id)["stand_id"]
            rows = run_events(db, self.run_id, self.last_id)
            if any(row["kind"] == "pose" and row["detail"].get("reading_id") not in self._readings for row in rows):
                self._readings = {row["id"]: PoseReading.from_row(row) for row in all_readings(db, self.run_id)}
        events = [self._event(row) for row in rows]
        if rows:
            self.last_id = rows[-1]["id"]
        return events

    def _event(self, row: dict) -> ServerSentEvent:
        detail = row["detail"]
        data = {"run_id": self.run_id, "journal_id": row["id"], "at": row["at"]}
        if row["kind"] == "state":
            data.update(state=row["state"], reason=row["reason"], detail=detail,
                        reason_message=describe_reason(row["reason"], row["state"], self.stand_id, self.lang))
            if row["state"] in STANDLESS_STATES:  # ended, or waiting for QA with the stand free
                self.finished = {"state": row["state"], "reason": row["reason"], **detail}
            return ServerSentEvent(event="state", id=str(row["id"]), data=data)
        if row["kind"] == "pose":
            reading = self._readings.get(detail.get("reading_id"))
            data.update(pose_index=row["pose_index"], **detail,
                        **(reading.values(STREAM_FIELDS) if reading else dict.fromkeys(STREAM_FIELDS)))
            return ServerSentEvent(event="reading", id=str(row["id"]), data=data)
        data.update(kind=row["kind"], pose_index=row["pose_index"], reason=row["reason"], detail=detail)
        return ServerSentEvent(event="note", id=str(row["id"]), data=data)


def _live_event(event: dict) -> ServerSentEvent | None:
    if event.get("type") == "pose":
        return ServerSentEvent(event="progress", data={k: v for k, v in event.items() if k != "type"})
    if event.get("type") == "retry":
        return ServerSentEvent(event="retry", data={k: v for k, v in event.items() if k != "type"})
    return None


async def run_event_stream(runtime, run_id: int, after_id: int = 0, lang: str = "en"
                           ) -> AsyncIterator[ServerSentEvent]:
    """The run's events from journal row after_id on, then live ones, until the run ends; reasons for
    people in ``lang``."""
    subscription = runtime.engine.subscribe(run_id)  # before the replay, so nothing falls between the two
    journal = _Journal(runtime.db_path, run_id, after_id, lang)
    try:
        yield ServerSentEvent(comment="journal replay", retry=2000)
        for item in await to_thread.run_sync(journal.read_new):
            yield item
        while journal.finished is None:
            live = await to_thread.run_sync(subscription.get, QUIET_POLL_S)
            progress = _live_event(live) if live else None
            if progress is not None and not (live.get("stage") == "committed"):
                yield progress
                continue
            for item in await to_thread.run_sync(journal.read_new):
                yield item
            if progress is not None:
                yield progress  # a committed pose's ETA, after its reading
        yield ServerSentEvent(event="end", id=str(journal.last_id), data={"run_id": run_id, **journal.finished})
    finally:
        subscription.close()
