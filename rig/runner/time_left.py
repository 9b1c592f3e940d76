"""A run's time left, read back from its journal: what GET /api/runs/{id} says as ``remaining_s``.

The engine says the same live in its progress events (from its own memory of the same numbers);
both call rig.runner.plan.remaining_s, so the two cannot disagree on the model. None while the run
is paused or suspended (nobody can say when an operator resumes it, or when a device answers
again) and when it ended without completing; 0 once completed.
"""

from __future__ import annotations

from datetime import datetime, timezone

from rig.runner.options import RunOptions
from rig.runner.plan import RunPlan, remaining_s
from rig.plans.sequences import SequenceError
from rig.stand.motion import DEFAULT_PROFILE, MotionProfile
from rig.store import next_pose_index

#: States whose time left is not known.
UNKNOWN_STATES = ("paused", "suspended", "failed", "aborted", "rejected")


def measured_pose_seconds(db, run_id: int) -> dict[int, float]:
    """Wall seconds of each pose's first attempt, from the move command to the reading (its timing_s)."""
    rows = db.execute(
        "SELECT pose_index, json_extract(extra, '$.timing_s.move_and_wait') + "
        "json_extract(extra, '$.timing_s.settle_and_sample') FROM pose_readings WHERE run_id = ? AND attempt = 1",
        [run_id]).fetchall()
    return {int(index): float(seconds) for index, seconds in rows if seconds is not None}


def run_remaining_s(db, run: dict, profile: MotionProfile = DEFAULT_PROFILE, now: datetime | None = None) -> float | None:
    """``run`` is a get_run() row; None where the time left is not known (see the module's note)."""
    state = run["state"]
    if state in ("completed", "awaiting_release"):  # nothing left for the stand to do
        return 0.0
    if state in UNKNOWN_STATES:
        return None
    try:
        options = RunOptions.from_dict(run["options"])
        plan = RunPlan.make(run["sequence_name"], options)
    except (SequenceError, ValueError, TypeError):
        return None  # the sequence file is gone or changed: no model of what is left
    run_id = run["id"]
    (last_at,) = db.execute("SELECT MAX(at) FROM (SELECT MAX(at) AS at FROM pose_readings WHERE run_id = ? "
                            "UNION ALL SELECT MAX(at) FROM run_events WHERE run_id = ? AND kind = 'state')",
                            [run_id, run_id]).fetchone()
    elapsed_s = 0.0
    if last_at and state == "running":
        since = datetime.strptime(last_at, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=timezone.utc)
        elapsed_s = ((now or datetime.now(timezone.utc)) - since).total_seconds()
    return remaining_s(plan, options, next_pose_index(db, run_id), measured_pose_seconds(db, run_id), elapsed_s,
                       profile)
