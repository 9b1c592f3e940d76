"""Runs, their journal and their pose readings: the record the runner writes and resumes from.

The journal (run_events) is the truth. A run's state is its last 'state' event; nothing is updated
in place. A reading and its 'pose' journal event commit together or not at all, so after a crash
the runner resumes at `next_pose_index`: no pose lost, none measured twice.

Pose indices are 0-based positions in the sequence (as the solver's pose_index); `position` is the
sequence's own 1-based number (Table 1). A pose measured again (an outlier) gets attempt 2; the
latest attempt of each pose is its committed reading.
"""

from __future__ import annotations

import sqlite3
from datetime import date

import sqlite_utils

from rig import __version__
from rig import json_values
from rig.calibration.readings import JOURNAL_FIELDS, JSON_COLUMNS, PoseReading
from rig.errors import InvalidInput
from rig.store.connection import utc_now, write_transaction
from rig.store.errors import (DuplicateReading, NotFound, RunFinished, StandBusy,
                              StandCalibrationOverdue)
from rig.store.run_states import ACTIVE_STATES, RUN_STATES, TERMINAL_STATES, check_next_state
from rig.store.stands import ensure_probe, get_stand


def _run_id(run_id) -> int:
    try:
        return int(run_id)
    except (TypeError, ValueError):
        raise NotFound(f"run id {run_id!r} is not a number; `rig runs list` shows the ids", code="run_not_found",
                       run_id=repr(run_id)) from None


def create_run(db: sqlite_utils.Database, stand_id: str, probe_serial: str, sequence_name: str,
               sequence_sha256: str, model: str, operator: str, options: dict | None = None, *,
               poses_total: int | None = None, probe_model: str | None = None,
               procedure: dict | None = None, operator_user: str | None = None,
               today: date | None = None) -> int:
    """Create a queued run holding the stand's lease; returns its id.

    Raises StandBusy when the stand has an active run (the stand_leases primary key decides, so two
    threads or processes racing for one stand cannot both win), StandCalibrationOverdue when the
    stand's reference_due_date is before today, NotFound for an unknown stand.

    procedure: {"name", "version", "sha256", "overrides"} of the procedure the run follows (None: an
    engineering run of the runner alone); operator_user: the signed-in user who started it (API runs).
    """
    today = today or date.today()
    if not operator or not str(operator).strip():
        raise InvalidInput("the operator is empty; give the name of the person running the calibration")
    with write_transaction(db):
        stand = get_stand(db, stand_id)
        due = stand.get("reference_due_date")
        if due and date.fromisoformat(due) < today:
            raise StandCalibrationOverdue(stand_id, due)
        holder = db.execute("SELECT run_id FROM stand_leases WHERE stand_id = ?", [stand_id]).fetchone()
        if holder:
            raise StandBusy(stand_id, holder[0])
        ensure_probe(db, probe_serial, probe_model)
        now = utc_now()
        cursor = db.execute(
            "INSERT INTO runs (stand_id, probe_serial, sequence_name, sequence_sha256, model, operator, "
            "poses_total, software_version, created_at, options, procedure_name, procedure_version, "
            "procedure_sha256, procedure_overrides, operator_user) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [stand_id, str(probe_serial).strip(), sequence_name, sequence_sha256, model, operator,
             poses_total, __version__, now, json_values.dumps(options or {}),
             (procedure or {}).get("name"), (procedure or {}).get("version"), (procedure or {}).get("sha256"),
             None if procedure is None else json_values.dumps(procedure.get("overrides") or {}), operator_user],
        )
        run_id = cursor.lastrowid
        try:
            db.execute("INSERT INTO stand_leases (stand_id, run_id, acquired_at) VALUES (?, ?, ?)",
                       [stand_id, run_id, now])
        except sqlite3.IntegrityError:
            holder = db.execute("SELECT run_id FROM stand_leases WHERE stand_id = ?", [stand_id]).fetchone()
            raise StandBusy(stand_id, holder[0] if holder else None) from None
        _insert_event(db, run_id, "state", "queued", None, None, {})
    return run_id


def _insert_event(db, run_id: int, kind: str, state, reason, pose_index, detail) -> int:
    cursor = db.execute(
        "INSERT INTO run_events (run_id, at, kind, state, reason, pose_index, detail) VALUES (?, ?, ?, ?, ?, ?, ?)",
        [run_id, utc_now(), kind, state, reason, pose_index, json_values.dumps(detail or {})],
    )
    return cursor.lastrowid


def append_event(db: sqlite_utils.Database, run_id, kind: str, state: str | None = None,
                 pose_index: int | None = None, detail: dict | None = None, *, reason: str | None = None) -> int:
    """Append one journal row; returns its id. kind 'state' needs a state (one of RUN_STATES).

    A reason may be given as ``reason=`` or as detail["reason"]. A terminal state (aborted, failed,
    completed) releases the stand (trigger run_events_release_lease). No state change is accepted
    after a terminal state: raises RunFinished; nor one the table of run states (run_states.NEXT_STATES)
    does not allow after the current state: raises InvalidTransition.
    """
    run_id = _run_id(run_id)
    if kind == "state":
        if state not in RUN_STATES:
            raise InvalidInput(f"state {state!r} is not one of {', '.join(RUN_STATES)}")
    elif state is not None:
        raise InvalidInput(f"only kind 'state' events carry a state; this is a {kind!r} event")
    if reason is None and detail and isinstance(detail.get("reason"), str):
        reason = detail["reason"]
    with write_transaction(db):
        current = run_state(db, run_id)
        if kind == "state" and current in TERMINAL_STATES:
            raise RunFinished(f"run {run_id} is already {current}; it takes no further state changes")
        if kind == "state":
            check_next_state(run_id, current, state)
        return _insert_event(db, run_id, kind, state, reason, pose_index, detail)


def run_state(db: sqlite_utils.Database, run_id) -> str:
    """The run's state: its journal's last state event (view run_status). NotFound for an unknown run."""
    run_id = _run_id(run_id)
    row = db.execute("SELECT state FROM run_status WHERE run_id = ?", [run_id]).fetchone()
    if row is None:
        raise NotFound(f"no run {run_id}; `rig runs list` shows the runs", code="run_not_found", run_id=run_id)
    return row[0]


def get_run(db: sqlite_utils.Database, run_id) -> dict:
    """The run's row with its derived state: state, reason, state_at, poses_done, poses_total, holds_stand..."""
    run_id = _run_id(run_id)
    rows = list(db.query(
        "SELECT s.*, r.sequence_sha256, r.options, r.software_version, r.procedure_sha256, r.procedure_overrides "
        "FROM run_status s "
        "JOIN runs r ON r.id = s.run_id WHERE s.run_id = ?", [run_id]))
    if not rows:
        raise NotFound(f"no run {run_id}; `rig runs list` shows the runs", code="run_not_found", run_id=run_id)
    row = rows[0]
    row["options"] = json_values.loads(row["options"], {})
    overrides = row.pop("procedure_overrides")
    row["procedure"] = None if row["procedure_name"] is None else {
        "name": row["procedure_name"], "version": row["procedure_version"], "sha256": row["procedure_sha256"],
        "overrides": json_values.loads(overrides, {})}
    row["holds_stand"] = bool(row["holds_stand"])
    row["id"] = row["run_id"]
    return row



def run_events(db: sqlite_utils.Database, run_id, after_id: int = 0, kind: str | None = None) -> list[dict]:
    """The journal of a run in order (events with id > after_id), detail decoded: for replay and SSE."""
    sql = "SELECT * FROM run_events WHERE run_id = ? AND id > ?"
    params: list = [_run_id(run_id), after_id]
    if kind is not None:
        sql += " AND kind = ?"
        params.append(kind)
    rows = list(db.query(sql + " ORDER BY id", params))
    for row in rows:
        row["detail"] = json_values.loads(row["detail"], {})
    return rows


def record_reading(db: sqlite_utils.Database, run_id, pose_index: int, attempt: int,
                   reading: PoseReading | dict) -> int:
    """Commit one pose's reading and its 'pose' journal event in one transaction; returns the reading id.

    ``reading``: a PoseReading, or a dict of its fields (PoseReading.from_row: keys that are no field are
    kept in the row's `extra` JSON); pose_index and attempt are these arguments'. Raises DuplicateReading if
    (run, pose, attempt) is already committed and RunFinished for a finished run.
    """
    run_id = _run_id(run_id)
    if not isinstance(reading, PoseReading):
        reading = PoseReading.from_row({**reading, "pose_index": pose_index})
    row = {**reading.to_row(), "run_id": run_id, "pose_index": int(pose_index), "attempt": int(attempt)}
    for name in JSON_COLUMNS:
        row[name] = None if row[name] is None else json_values.dumps(row[name])
    if row["at"] is None:
        row["at"] = utc_now()
    columns = ", ".join(row)
    placeholders = ", ".join("?" for _ in row)
    with write_transaction(db):
        current = run_state(db, run_id)
        if current in TERMINAL_STATES:
            raise RunFinished(f"run {run_id} is {current}; it takes no more readings")
        try:
            reading_id = db.execute(f"INSERT INTO pose_readings ({columns}) VALUES ({placeholders})",
                                    list(row.values())).lastrowid
        except sqlite3.IntegrityError as error:
            if "UNIQUE" in str(error):
                raise DuplicateReading(
                    f"run {run_id} already has a reading for pose {pose_index} attempt {attempt}; the next pose "
                    f"to measure is {next_pose_index(db, run_id)}"
                ) from None
            raise
        _insert_event(db, run_id, "pose", None, None, int(pose_index), {
            "attempt": int(attempt), "reading_id": reading_id, **{name: row[name] for name in JOURNAL_FIELDS},
        })
    return reading_id


def _decode_reading(row: dict) -> dict:
    row["raw_samples"] = json_values.loads(row.get("raw_samples"))
    row["extra"] = json_values.loads(row.get("extra"), {})
    return row


def committed_readings(db: sqlite_utils.Database, run_id) -> list[dict]:
    """The latest attempt of each measured pose, in pose order, JSON columns decoded."""
    rows = db.query("SELECT * FROM committed_pose_readings WHERE run_id = ? ORDER BY pose_index",
                    [_run_id(run_id)])
    return [_decode_reading(row) for row in rows]


def _value_columns(db: sqlite_utils.Database) -> str:
    return ", ".join(c.name for c in db["pose_readings"].columns if c.name not in JSON_COLUMNS)


def committed_values(db: sqlite_utils.Database, run_id) -> list[dict]:
    """committed_readings without the JSON columns: what a fit needs, without decoding every raw sample
    (that decoding was nine tenths of a 36-pose fit's time)."""
    rows = db.query(f"SELECT {_value_columns(db)} FROM committed_pose_readings WHERE run_id = ? ORDER BY pose_index",
                    [_run_id(run_id)])
    return list(rows)


def superseded_values(db: sqlite_utils.Database, run_id) -> list[dict]:
    """The earlier attempts of poses measured again (flagged outliers), without the JSON columns: no fit or
    certificate uses them, but the record keeps them, so QA can see what the re-measurement replaced."""
    rows = db.query(
        f"SELECT {_value_columns(db)} FROM pose_readings p WHERE run_id = ? AND attempt < "
        "(SELECT MAX(q.attempt) FROM pose_readings q WHERE q.run_id = p.run_id AND q.pose_index = p.pose_index) "
        "ORDER BY pose_index, attempt", [_run_id(run_id)])
    return list(rows)


def attempts_by_pose(db: sqlite_utils.Database, run_id) -> dict[int, int]:
    """The highest attempt committed at each pose index of the run."""
    return dict(db.execute("SELECT pose_index, MAX(attempt) FROM pose_readings WHERE run_id = ? GROUP BY pose_index",
                           [_run_id(run_id)]).fetchall())


def all_readings(db: sqlite_utils.Database, run_id) -> list[dict]:
    """Every attempt of every pose (superseded attempts too), in commit order."""
    rows = db.query("SELECT * FROM pose_readings WHERE run_id = ? ORDER BY id", [_run_id(run_id)])
    return [_decode_reading(row) for row in rows]


def next_pose_index(db: sqlite_utils.Database, run_id) -> int:
    """The first pose index (0-based) without a committed reading: where a resumed run continues."""
    done = {row[0] for row in db.execute(
        "SELECT DISTINCT pose_index FROM pose_readings WHERE run_id = ?", [_run_id(run_id)])}
    index = 0
    while index in done:
        index += 1
    return index


def unfinished_runs(db: sqlite_utils.Database) -> list[int]:
    """Ids of runs whose state is queued, running, paused or suspended: what a restart resumes."""
    placeholders = ", ".join("?" for _ in ACTIVE_STATES)
    return [row[0] for row in db.execute(
        f"SELECT run_id FROM run_status WHERE state IN ({placeholders}) ORDER BY run_id", list(ACTIVE_STATES))]


def list_runs(db: sqlite_utils.Database, *, stand_id: str | None = None, probe_serial: str | None = None,
              state: str | list[str] | None = None, operator: str | None = None,
              date_from: str | None = None, date_to: str | None = None,
              limit: int | None = None, offset: int = 0) -> list[dict]:
    """Runs from view run_status, newest first, filtered. Dates are ISO (date_to inclusive).

    probe_serial and operator match any part of the serial / of the operator's printed or user name, in any
    case (QA searches with what the label or the person said: "sim0" finds SIM00001); stand_id is exact.
    """
    clauses, params = [], []
    if stand_id is not None:
        clauses.append("stand_id = ?")
        params.append(stand_id)
    if probe_serial is not None:
        clauses.append("instr(lower(probe_serial), lower(?)) > 0")
        params.append(probe_serial)
    if operator is not None:
        clauses.append("(instr(lower(operator), lower(?)) > 0 OR instr(lower(coalesce(operator_user, '')), lower(?)) > 0)")
        params += [operator, operator]
    if state is not None:
        states = [state] if isinstance(state, str) else list(state)
        clauses.append(f"state IN ({', '.join('?' for _ in states)})")
        params += states
    if date_from:
        clauses.append("created_at >= ?")
        params.append(str(date_from))
    if date_to:
        clauses.append("substr(created_at, 1, 10) <= ?")
        params.append(str(date_to)[:10])
    sql = "SELECT * FROM run_status" + (" WHERE " + " AND ".join(clauses) if clauses else "")
    sql += " ORDER BY run_id DESC"
    if limit is not None:
        sql += " LIMIT ? OFFSET ?"
        params += [int(limit), int(offset)]
    rows = list(db.query(sql, params))
    for row in rows:
        row["holds_stand"] = bool(row["holds_stand"])
        row["id"] = row["run_id"]
    return rows
