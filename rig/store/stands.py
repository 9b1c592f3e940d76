"""Stands and probes: the equipment a run names.

A stand carries its own reference calibration (certificate number and due date): a run may not
start on a stand whose due date has passed. The stand row is configuration, updated in place by
upsert_stand; its reference calibration is also history: every change of a reference field adds a
`stand_references` row (the old ones stay), and get_stand() names the row in force (reference_id),
which each certificate copies into its stand block (the change is worth an audit() entry by the caller).
"""

from __future__ import annotations

from datetime import date

import sqlite_utils

from rig.errors import InvalidInput
from rig.store.connection import utc_now, write_transaction
from rig.store.errors import NotFound

STAND_FIELDS = ("name", "url", "probe_url", "model", "reference_certificate", "reference_due_date",
                "reference_uncertainty_deg", "traceability")
#: The fields of a stand's reference calibration: a change of any adds a stand_references row.
REFERENCE_FIELDS = ("reference_certificate", "reference_due_date", "reference_uncertainty_deg", "traceability")


def _check_date(value: str | None) -> str | None:
    if value is None:
        return None
    try:
        return date.fromisoformat(str(value)).isoformat()
    except ValueError:
        raise InvalidInput(f"reference_due_date {value!r} is not an ISO date; write it as YYYY-MM-DD") from None


def upsert_stand(db: sqlite_utils.Database, id: str, name: str | None = None, *, by: str | None = None,
                 **fields) -> dict:
    """Create or update a stand; fields not given keep their value. Returns the stand row (get_stand).

    A new stand, or a change of its reference calibration (REFERENCE_FIELDS), adds a stand_references row
    recorded by ``by`` in the same transaction; the earlier rows stay as the stand's history.
    """
    unknown = set(fields) - set(STAND_FIELDS)
    if unknown:
        raise InvalidInput(f"unknown stand field(s) {', '.join(sorted(unknown))}; known: {', '.join(STAND_FIELDS)}")
    if "reference_due_date" in fields:
        fields["reference_due_date"] = _check_date(fields["reference_due_date"])
    now = utc_now()
    with write_transaction(db):
        existing = db.execute("SELECT 1 FROM stands WHERE id = ?", [id]).fetchone()
        if existing:
            values = dict(fields, updated_at=now)
            if name is not None:
                values["name"] = name
            before = db.execute(f"SELECT {', '.join(REFERENCE_FIELDS)} FROM stands WHERE id = ?", [id]).fetchone()
            db.table("stands").update(id, values)
            changed = any(key in fields and fields[key] != old for key, old in zip(REFERENCE_FIELDS, before))
        else:
            values = {"id": id, "name": name or id, "created_at": now, "updated_at": now}
            values.update({k: v for k, v in fields.items() if v is not None})
            db.table("stands").insert(values)
            changed = True
        if changed:
            _record_reference(db, id, now, by)
    return get_stand(db, id)


def _record_reference(db, stand_id: str, at: str, by: str | None) -> int:
    """Append the stand's reference calibration as it now stands (a stand_references row)."""
    return db.execute(
        f"INSERT INTO stand_references (stand_id, {', '.join(REFERENCE_FIELDS)}, recorded_at, recorded_by) "
        f"SELECT id, {', '.join(REFERENCE_FIELDS)}, ?, ? FROM stands WHERE id = ?", [at, by, stand_id]).lastrowid


def stand_references(db: sqlite_utils.Database, stand_id: str) -> list[dict]:
    """The stand's reference calibrations, newest first (the first row is the one in force)."""
    get_stand(db, stand_id)
    return list(db.query("SELECT * FROM stand_references WHERE stand_id = ? ORDER BY id DESC", [stand_id]))


def get_stand(db: sqlite_utils.Database, stand_id: str) -> dict:
    """The stands row, with reference_id and reference_recorded_at: the stand_references row in force."""
    rows = list(db.query(
        "SELECT s.*, r.id AS reference_id, r.recorded_at AS reference_recorded_at FROM stands s "
        "LEFT JOIN stand_references r ON r.id = (SELECT MAX(x.id) FROM stand_references x WHERE x.stand_id = s.id) "
        "WHERE s.id = ?", [stand_id]))
    if not rows:
        raise NotFound(f"no stand {stand_id!r}; add it with upsert_stand (or the stands configuration)",
                       code="stand_not_found", stand=stand_id)
    return rows[0]


def last_runs(db: sqlite_utils.Database) -> dict[str, dict]:
    """Each stand's last finished run (aborted, failed or completed): its state, when, and its first certificate.

    Why the first certificate: it is the one the run issued (a reissue names it as its predecessor); the run's
    result is its result. One indexed look-up per stand, newest run first (the stand cards ask every few s).
    """
    last = {}
    for (stand_id,) in db.execute("SELECT id FROM stands ORDER BY id").fetchall():
        rows = list(db.query(
            "SELECT r.id AS run_id, e.state, e.reason, e.at, r.probe_serial FROM runs r JOIN run_events e ON e.id = ("
            "  SELECT MAX(y.id) FROM run_events y WHERE y.run_id = r.id AND y.kind = 'state') "
            "WHERE r.stand_id = ? AND e.state IN ('aborted', 'failed', 'completed') "
            "ORDER BY r.created_at DESC, r.id DESC LIMIT 1", [stand_id]))
        if not rows:
            continue
        row = rows[0]
        certificate = db.execute("SELECT id, number, result FROM certificates WHERE run_id = ? ORDER BY id LIMIT 1",
                                 [row["run_id"]]).fetchone()
        row.update(zip(("certificate_id", "number", "result"), certificate or (None, None, None)))
        last[stand_id] = row
    return last


def list_stands(db: sqlite_utils.Database) -> list[dict]:
    """Every stand with its overdue flag and active run (view stand_status joined to stands)."""
    return list(db.query(
        "SELECT s.*, st.overdue, st.active_run_id FROM stands s JOIN stand_status st ON st.stand_id = s.id "
        "ORDER BY s.id"
    ))


def ensure_probe(db: sqlite_utils.Database, serial: str, model: str | None = None) -> dict:
    """The probe row, made on first sight (first_seen keeps the first time)."""
    serial = str(serial).strip()
    if not serial:
        raise InvalidInput("the probe serial is empty; scan or type the serial from the probe's label")
    with write_transaction(db):
        db.execute(
            "INSERT INTO probes (serial, model, first_seen) VALUES (?, ?, ?) ON CONFLICT(serial) DO NOTHING",
            [serial, model, utc_now()],
        )
        if model is not None:
            db.execute("UPDATE probes SET model = ? WHERE serial = ? AND model IS NULL", [model, serial])
    return get_probe(db, serial)


def get_probe(db: sqlite_utils.Database, serial: str) -> dict:
    rows = list(db.query("SELECT * FROM probes WHERE serial = ?", [serial]))
    if not rows:
        raise NotFound(f"no probe with serial {serial!r}", code="probe_not_found", serial=serial)
    return rows[0]


def list_probes(db: sqlite_utils.Database) -> list[dict]:
    return list(db.query(
        "SELECT p.*, (SELECT COUNT(*) FROM runs r WHERE r.probe_serial = p.serial) AS runs, "
        "(SELECT COUNT(*) FROM certificates c WHERE c.probe_serial = p.serial) AS certificates "
        "FROM probes p ORDER BY p.serial"
    ))
