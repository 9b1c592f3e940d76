"""Stands: their records (GET, PUT by admin), live status (GET /api/stands/{id}/status, /api/stands/status),
reference history (GET /api/stands/{id}/references) and health (GET /api/stands/{id}/trend, acknowledged by QA).

Live status comes from the runner's events while a run owns the stand (server.stand_monitor), and
from a short poll of the stand while it is idle. Every record and status carries the stand's last
finished run (`last_run`) and whether its control chart is out of control (`out_of_control`).
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, HTTPException, Request
from pydantic import BaseModel, ConfigDict, Field

from rig.store import get_run, get_stand, last_runs, list_stands, stand_references, upsert_stand
from rig.store.trend import acknowledge_trend, stand_trend
from server.auth import Principal, record, require
from server.db import request_db
from server.errors import ApiError, declared
from server.models import Stand, StandStatus, StandUpdate
from server.permissions import ADMIN, CERTIFY, READ

router = APIRouter(tags=["stands"])


class LastRun(BaseModel):
    run_id: int
    state: str
    reason: str | None = None
    at: str | None = Field(default=None, description="when the run ended")
    probe_serial: str | None = None
    certificate_id: int | None = None
    number: str | None = Field(default=None, description="its certificate's number")
    result: str | None = Field(default=None, description="pass or fail (its certificate's result)")


class StandRecord(Stand):
    reference_id: int | None = Field(default=None, description="the stand_references row in force")
    reference_recorded_at: str | None = None
    last_run: LastRun | None = Field(default=None, description="the stand's last finished run")
    out_of_control: bool = Field(default=False, description="its health chart has an unacknowledged point")


class StandLiveStatus(StandStatus):
    last_run: LastRun | None = None
    out_of_control: bool = False


class StandReference(BaseModel):
    id: int
    stand_id: str
    reference_certificate: str | None = None
    reference_due_date: str | None = None
    reference_uncertainty_deg: float
    traceability: str | None = None
    recorded_at: str
    recorded_by: str | None = None


class TrendPoint(BaseModel):
    run_id: int
    certificate_id: int | None = None
    number: str | None = None
    at: str | None = None
    probe_serial: str | None = None
    result: str | None = None
    pose_error_deg: float | None = Field(default=None, description="the stand's pose error the fit estimated, 1σ")
    probe_noise: float | None = Field(default=None, description="the probe noise the fit estimated (g), 1σ")
    verification_rms_inclination_deg: float | None = None
    verification_rms_toolface_deg: float | None = None
    out_of_control: bool
    rules: list[str] = Field(description="the broken rules, as metric:rule (docs/stand-health.md)")
    acknowledged: bool = False


class Trend(BaseModel):
    stand_id: str
    points: list[TrendPoint] = Field(description="one per completed run, oldest first")
    limits: dict[str, Any]
    out_of_control: bool
    unacknowledged: list[int] = Field(description="run ids of out-of-control points QA has not acknowledged")
    acknowledgements: list[dict[str, Any]]
    blocked_reason: str | None = None


class Acknowledge(BaseModel):
    model_config = ConfigDict(extra="forbid")
    reason: str = Field(min_length=3, max_length=1000, description="what was checked or done: goes into the record")
    rebaseline: bool = Field(default=False, description="the stand was repaired or re-referenced: its baseline "
                                                        "starts again with the next runs")


def _stand(row: dict, runtime, last: dict | None = None, db=None) -> dict:
    record_ = {**row, "overdue": bool(row.get("overdue")), "configured": row["id"] in runtime.stations}
    if db is not None:
        record_["last_run"] = (last if last is not None else last_runs(db)).get(row["id"])
        record_["out_of_control"] = stand_trend(db, row["id"])["out_of_control"]
    return record_


def stand_status(db, runtime, row: dict) -> dict:
    """The live status of one stand (a list_stands() row): state, run progress, last pose, readback."""
    stand_id = row["id"]
    run_id = row.get("active_run_id")
    status = {"stand_id": stand_id, "name": row["name"], "active_run_id": run_id, "state": "idle", "run": None,
              "probe_serial_hint": runtime.probe_hints.get(stand_id), "overdue": bool(row.get("overdue")),
              "reference_due_date": row.get("reference_due_date"), "last_pose": None,
              "procedures": list(runtime.stations[stand_id].procedures) if stand_id in runtime.stations else []}
    last = runtime.monitor.last_pose(stand_id) if runtime.monitor else None
    if run_id is not None:
        run = get_run(db, run_id)
        status["state"] = run["state"]
        status["run"] = {key: run[key] for key in ("probe_serial", "operator", "sequence_name", "poses_done",
                                                   "poses_total", "reason", "created_at")}
        status["reachable"] = None
        if last and last["run_id"] == run_id:
            status["last_pose"] = last
            status["angles"] = last.get("stand")
    elif stand_id in runtime.stations:
        status.update(runtime.poll_idle_stand(stand_id))
        status["last_pose"] = last
    else:
        status.update(reachable=False, error="this server has no connection settings for the stand "
                                             "(not in its stations)")
    return status


@router.get("/stands", response_model=list[StandRecord], responses=declared(401, 403),
            summary="List stands, each with its last finished run and health")
def stands(request: Request, principal: Principal = Depends(require(READ))) -> list[dict]:
    runtime = request.app.state.runtime
    with request_db(request) as db:
        last = last_runs(db)
        return [_stand({**row, **_reference(db, row["id"])}, runtime, last, db) for row in list_stands(db)]


def _reference(db, stand_id: str) -> dict:
    row = get_stand(db, stand_id)
    return {"reference_id": row.get("reference_id"), "reference_recorded_at": row.get("reference_recorded_at")}


def _with_health(db, status: dict, last: dict) -> dict:
    return {**status, "last_run": last.get(status["stand_id"]),
            "out_of_control": stand_trend(db, status["stand_id"])["out_of_control"]}


@router.get("/stands/status", response_model=list[StandLiveStatus], responses=declared(401, 403),
            summary="Live status of every stand (the operator view's cards)")
def all_status(request: Request, principal: Principal = Depends(require(READ))) -> list[dict]:
    runtime = request.app.state.runtime
    with request_db(request) as db:
        last = last_runs(db)
        return [_with_health(db, stand_status(db, runtime, row), last) for row in list_stands(db)]


def _row(db, stand_id: str) -> dict:
    for row in list_stands(db):
        if row["id"] == stand_id:
            return row
    get_stand(db, stand_id)  # raises NotFound with the store's message
    raise ApiError(404, "stand_not_found", stand=stand_id)


@router.get("/stands/{stand_id}", response_model=StandRecord, responses=declared(401, 403, 404), summary="One stand")
def stand(stand_id: str, request: Request, principal: Principal = Depends(require(READ))) -> dict:
    with request_db(request) as db:
        return _stand({**_row(db, stand_id), **_reference(db, stand_id)}, request.app.state.runtime, None, db)


@router.get("/stands/{stand_id}/status", response_model=StandLiveStatus, responses=declared(401, 403, 404),
            summary="Live status of one stand")
def one_status(stand_id: str, request: Request, principal: Principal = Depends(require(READ))) -> dict:
    with request_db(request) as db:
        return _with_health(db, stand_status(db, request.app.state.runtime, _row(db, stand_id)), last_runs(db))


@router.get("/stands/{stand_id}/references", response_model=list[StandReference], responses=declared(401, 403, 404),
            summary="The stand's reference calibrations, newest first (the first is in force)")
def references(stand_id: str, request: Request, principal: Principal = Depends(require(READ))) -> list[dict]:
    with request_db(request) as db:
        return stand_references(db, stand_id)


@router.get("/stands/{stand_id}/trend", response_model=Trend, responses=declared(401, 403, 404),
            summary="The stand's health: one point per completed run with its control chart (docs/stand-health.md)")
def trend(stand_id: str, request: Request, principal: Principal = Depends(require(READ))) -> dict:
    with request_db(request) as db:
        return stand_trend(db, stand_id)


@router.post("/stands/{stand_id}/trend/acknowledge", response_model=Trend, responses=declared(401, 403, 404, 409, 422),
             summary="QA acknowledges the stand's out-of-control points (qa, admin); runs may start again")
def acknowledge(stand_id: str, body: Acknowledge, request: Request,
                principal: Principal = Depends(require(CERTIFY))) -> dict:
    if not body.reason.strip():
        raise HTTPException(422, "reason is empty: say what was checked or done about the stand")
    with request_db(request) as db:
        get_stand(db, stand_id)
        ack = acknowledge_trend(db, stand_id, principal.name, body.reason, body.rebaseline)  # nothing to ack: 409
        record(db, principal, "stand.trend_acknowledge", stand_id, run_id=ack["run_id"], reason=ack["reason"],
               rebaseline=ack["rebaseline"], acknowledged_run_ids=ack["acknowledged_run_ids"])
        return stand_trend(db, stand_id)


@router.put("/stands/{stand_id}", response_model=StandRecord, responses=declared(401, 403, 404, 422),
            summary="Update a stand's record: name, reference certificate and due date (admin)")
def update(stand_id: str, body: StandUpdate, request: Request, principal: Principal = Depends(require(ADMIN))) -> dict:
    changes = body.model_dump(exclude_none=True)
    with request_db(request) as db:
        before = get_stand(db, stand_id)
        after = upsert_stand(db, stand_id, by=principal.name, **changes)  # a bad date: InvalidInput (422)
        record(db, principal, "stand.update", stand_id, reference_id=after.get("reference_id"),
               changes={key: {"from": before.get(key), "to": value} for key, value in changes.items()})
        return _stand({**_row(db, stand_id), **_reference(db, stand_id)}, request.app.state.runtime, None, db)
