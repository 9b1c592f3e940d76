"""A stand's health over time: one point per completed run, judged by its control chart; QA's acknowledgements.

The numbers come from each completed run's first certificate (the one the run issued): the pose error and
probe noise the fit estimated from its residuals (`residuals.spread`) and the verification RMS errors.
The chart's rule is pure math in rig.calibration.control_chart (docs/stand-health.md). An out-of-control
point stays "unacknowledged" until QA acknowledges it (a stand_trend_acknowledgements row, audited by the
API); `stand_blocked` says why new runs must wait, for a procedure that asks to block.
"""

from __future__ import annotations

import threading

import sqlite_utils

from rig.calibration.control_chart import BASELINE_RUNS, judge
from rig.errors import InvalidInput
from rig.store.connection import utc_now, write_transaction
from rig.store.errors import NotFound, StoreError
from rig.store.stands import get_stand

_POINTS_SQL = """
SELECT rs.run_id, c.id AS certificate_id, c.number, rs.state_at AS at, rs.probe_serial, c.result
FROM run_status rs
JOIN certificates c ON c.id = (SELECT MIN(x.id) FROM certificates x WHERE x.run_id = rs.run_id)
WHERE rs.stand_id = ? AND rs.state = 'completed'
ORDER BY rs.state_at, rs.run_id
"""

#: Where each charted number sits in a certificate body.
_METRIC_PATHS = {
    "pose_error_deg": "$.residuals.spread.pose_error_deg",
    "probe_noise": "$.residuals.spread.probe_noise",
    "verification_rms_inclination_deg": "$.verification.inclination_error_deg.rms",
    "verification_rms_toolface_deg": "$.verification.toolface_error_deg.rms",
}

_cache_lock = threading.Lock()
_points_cache: dict[tuple, list[dict]] = {}
_metrics_cache: dict[tuple, dict] = {}  # (database, certificate id) -> its numbers: a certificate never changes


def _metrics(db: sqlite_utils.Database, path: str, certificate_ids: list[int]) -> dict[int, dict]:
    """The charted numbers of these certificates, each read out of its body once per process."""
    with _cache_lock:
        known = {i: _metrics_cache[(path, i)] for i in certificate_ids if (path, i) in _metrics_cache}
    missing = [i for i in certificate_ids if i not in known]
    columns = ", ".join(f"json_extract(body, '{json_path}')" for json_path in _METRIC_PATHS.values())
    for start in range(0, len(missing), 500):
        chunk = missing[start:start + 500]
        rows = db.execute(f"SELECT id, {columns} FROM certificates WHERE id IN ({', '.join('?' for _ in chunk)})",
                          chunk).fetchall()
        for row_id, *values in rows:
            known[row_id] = dict(zip(_METRIC_PATHS, values))
    with _cache_lock:
        if len(_metrics_cache) > 200_000:
            _metrics_cache.clear()
        _metrics_cache.update({(path, i): known[i] for i in missing if i in known})
    return known


def _points(db: sqlite_utils.Database, stand_id: str) -> list[dict]:
    """The stand's points (before judging), cached until the stand gets another certificate.

    Why cached: the stand cards ask for every stand's health every few seconds, and each point's numbers are
    read out of a certificate body (~170 kB of JSON) — once per certificate, which never changes.
    """
    path = db.execute("PRAGMA database_list").fetchone()[2]
    newest = db.execute("SELECT MAX(id), COUNT(*) FROM certificates WHERE stand_id = ?", [stand_id]).fetchone()
    key = (path, stand_id, newest[0], newest[1])
    with _cache_lock:
        if key in _points_cache:
            return [dict(point) for point in _points_cache[key]]
    points = list(db.query(_POINTS_SQL, [stand_id]))
    metrics = _metrics(db, path, [p["certificate_id"] for p in points])
    for point in points:
        point.update(metrics.get(point["certificate_id"], dict.fromkeys(_METRIC_PATHS)))
    with _cache_lock:
        for old in [k for k in _points_cache if k[:2] == key[:2]]:
            del _points_cache[old]
        if len(_points_cache) > 256:
            _points_cache.clear()
        _points_cache[key] = points
    return [dict(point) for point in points]


def acknowledgements(db: sqlite_utils.Database, stand_id: str) -> list[dict]:
    """QA's acknowledgements of the stand's chart, oldest first."""
    rows = list(db.query("SELECT * FROM stand_trend_acknowledgements WHERE stand_id = ? ORDER BY id", [stand_id]))
    for row in rows:
        row["rebaseline"] = bool(row["rebaseline"])
    return rows


def stand_trend(db: sqlite_utils.Database, stand_id: str) -> dict:
    """{"stand_id", "points": [...oldest first], "limits": {...}, "out_of_control", "unacknowledged",
    "acknowledgements", "blocked_reason"} for one stand (NotFound for an unknown stand)."""
    get_stand(db, stand_id)
    points = _points(db, stand_id)
    acks = acknowledgements(db, stand_id)
    order = {point["run_id"]: index for index, point in enumerate(points)}
    baseline_start = 0
    for ack in acks:  # a restarted baseline begins after the last point it acknowledged
        if ack["rebaseline"]:
            baseline_start = order.get(ack["run_id"], -1) + 1 if ack["run_id"] is not None else len(points)
    marked, limits = judge(points, baseline_start, BASELINE_RUNS)
    limits["baseline_start_run_id"] = marked[baseline_start]["run_id"] if baseline_start < len(marked) else None
    acknowledged_upto = max((order.get(a["run_id"], -1) for a in acks if a["run_id"] is not None), default=-1)
    unacknowledged = [p for i, p in enumerate(marked) if p["out_of_control"] and i > acknowledged_upto]
    for index, point in enumerate(marked):
        point["acknowledged"] = point["out_of_control"] and index <= acknowledged_upto
    return {"stand_id": stand_id, "points": marked, "limits": limits,
            "out_of_control": bool(unacknowledged),
            "unacknowledged": [p["run_id"] for p in unacknowledged],
            "acknowledgements": acks,
            "blocked_reason": _reason(stand_id, unacknowledged)}


def _reason(stand_id: str, unacknowledged: list[dict]) -> str | None:
    if not unacknowledged:
        return None
    first = unacknowledged[0]
    rules = ", ".join(sorted({rule for p in unacknowledged for rule in p["rules"]}))
    return (f"stand {stand_id} is out of statistical control since run {first['run_id']} ({rules}); "
            "new runs wait until QA reviews the stand's health chart and acknowledges it")


def stand_blocked(db: sqlite_utils.Database, stand_id: str) -> str | None:
    """Why new runs on the stand must wait (an unacknowledged out-of-control point), or None.

    The run start calls it when the run's procedure sets ``block_on_out_of_control = true``.
    """
    try:
        return stand_trend(db, stand_id)["blocked_reason"]
    except NotFound:
        return None


def acknowledge_trend(db: sqlite_utils.Database, stand_id: str, by: str, reason: str,
                      rebaseline: bool = False) -> dict:
    """Record QA's acknowledgement of the stand's chart up to its latest point; returns the row.

    ``rebaseline``: the stand was repaired or re-referenced, so its baseline starts again with the next
    runs. Refused without a reason (InvalidInput), or with nothing to acknowledge (StoreError: a conflict).
    """
    if not reason or not reason.strip():
        raise InvalidInput("an acknowledgement needs a reason: say what was checked or done about the stand")
    if not by or not str(by).strip():
        raise InvalidInput("an acknowledgement needs the name of who acknowledges it")
    with write_transaction(db):
        trend = stand_trend(db, stand_id)
        if not trend["points"]:
            raise StoreError(f"stand {stand_id} has no completed runs yet: there is nothing to acknowledge")
        if not trend["out_of_control"] and not rebaseline:
            raise StoreError(f"stand {stand_id} has no out-of-control point waiting for acknowledgement")
        run_id = trend["points"][-1]["run_id"]
        ack_id = db.execute(
            "INSERT INTO stand_trend_acknowledgements (stand_id, run_id, at, by, reason, rebaseline) "
            "VALUES (?, ?, ?, ?, ?, ?)", [stand_id, run_id, utc_now(), by, reason.strip(), int(bool(rebaseline))]
        ).lastrowid
    return {**[a for a in acknowledgements(db, stand_id) if a["id"] == ack_id][0],
            "acknowledged_run_ids": trend["unacknowledged"]}
