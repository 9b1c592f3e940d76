"""Checks before a run is created: the probe on the stand is the one the operator scanned.

Why before: a run created for the wrong probe fails at its first pose and leaves a failed run in the
record for every attempt. Asked first, a wrong serial is a 409 (`probe_serial_mismatch`, with the
serial found) and nothing is created: no run, no journal row, no stand lease.

The probe is asked by the run-engine process (it holds the device lines) on a short-lived
connection, as the idle-stand poll asks the stand.
"""

from __future__ import annotations

from contextlib import closing

from rig.store import StandBusy, open_db
from server.errors import ApiError
from server.messages import describe_reason, language


def check_probe_on_stand(runtime, stand_id: str, serial: str) -> None:
    """Raise ApiError unless the probe mounted on `stand_id` reports `serial` (already validated).

    404 stand_not_connected for a stand this server cannot reach; 409 stand_busy while a run holds it
    (its probe line is that run's); 503 probe_not_answering; 409 probe_serial_mismatch.
    """
    if stand_id not in runtime.stations:
        raise ApiError(404, "stand_not_connected", stand=stand_id, stands=sorted(runtime.stations) or ["-"])
    engine = runtime.engine
    if engine is None:
        return  # start() answers 503: the run engine is not running
    with closing(open_db(runtime.db_path)) as db:
        holder = db.execute("SELECT run_id FROM stand_leases WHERE stand_id = ?", [stand_id]).fetchone()
    if holder:
        raise StandBusy(stand_id, holder[0])
    answer = engine.identify_probe(stand_id)
    found = answer.get("serial")
    if found is None:
        raise ApiError(503, "probe_not_answering", stand=stand_id)
    if found != serial:
        raise ApiError(409, "probe_serial_mismatch", stand=stand_id, serial=serial, found=found)


def reason_message(request, run: dict) -> str | None:
    """The run's reason said for an operator, in the caller's language (GET /api/runs/{id} `reason_message`)."""
    return describe_reason(run.get("reason"), run.get("state"), run["stand_id"],
                           language(request.headers.get("accept-language")))
