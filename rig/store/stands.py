"""Stands and probes: the equipment a run names.

A stand carries its own reference calibration (certificate number and due date): a run may not
start on a stand whose due date has passed. The stand row is configuration, updated in place by
upsert_stand; what history needs of it is copied into each certificate at issue (and the change is
worth an audit() entry by the caller).
"""

from __future__ import annotations

from datetime import date

import sqlite_utils

from rig.store.connection import utc_now, write_transaction
from rig.store.errors import NotFound

STAND_FIELDS = ("name", "url", "probe_url", "model", "reference_certificate", "reference_due_date",
                "reference_uncertainty_deg", "traceability")


def _check_date(value: str | None) -> str | None:
    if value is None:
        return None
    try:
        return date.fromisoformat(str(value)).isoformat()
    except ValueError:
        raise ValueError(f"reference_due_date {value!r} is not an ISO date; write it as YYYY-MM-DD") from None


def upsert_stand(db: sqlite_utils.Database, id: str, name: str | None = None, **fields) -> dict:
    """Create or update a stand; fields not given keep their value. Returns the stand row."""
    unknown = set(fields) - set(STAND_FIELDS)
    if unknown:
        raise ValueError(f"unknown stand field(s) {', '.join(sorted(unknown))}; known: {', '.join(STAND_FIELDS)}")
    if "reference_due_date" in fields:
        fields["reference_due_date"] = _check_date(fields["reference_due_date"])
    now = utc_now()
    with write_transaction(db):
        existing = db.execute("SELECT 1 FROM stands WHERE id = ?", [id]).fetchone()
        if existing:
            values = dict(fields, updated_at=now)
            if name is not None:
                values["name"] = name
            db.table("stands").update(id, values)
        else:
            values = {"id": id, "name": name or id, "created_at": now, "updated_at": now}
            values.update({k: v for k, v in fields.items() if v is not None})
            db.table("stands").insert(values)
    return get_stand(db, id)


def get_stand(db: sqlite_utils.Database, stand_id: str) -> dict:
    rows = list(db.query("SELECT * FROM stands WHERE id = ?", [stand_id]))
    if not rows:
        raise NotFound(f"no stand {stand_id!r}; add it with upsert_stand (or the stands configuration)")
    return rows[0]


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
        raise ValueError("the probe serial is empty; scan or type the serial from the probe's label")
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
        raise NotFound(f"no probe with serial {serial!r}")
    return rows[0]


def list_probes(db: sqlite_utils.Database) -> list[dict]:
    return list(db.query(
        "SELECT p.*, (SELECT COUNT(*) FROM runs r WHERE r.probe_serial = p.serial) AS runs, "
        "(SELECT COUNT(*) FROM certificates c WHERE c.probe_serial = p.serial) AS certificates "
        "FROM probes p ORDER BY p.serial"
    ))
