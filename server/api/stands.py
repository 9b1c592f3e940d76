"""Stands: their records (GET, PUT by admin) and live status (GET /api/stands/{id}/status, /api/stands/status).

Live status comes from the runner's events while a run owns the stand (server.stand_monitor), and
from a short poll of the stand while it is idle.
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, HTTPException, Request

from rig.store import get_stand, list_stands, run_state, upsert_stand
from server.auth import Principal, record, require
from server.db import request_db
from server.errors import declared
from server.models import Stand, StandStatus, StandUpdate
from server.permissions import ADMIN, READ

router = APIRouter(tags=["stands"])


def _stand(row: dict, runtime) -> dict:
    return {**row, "overdue": bool(row.get("overdue")), "configured": row["id"] in runtime.stations}


def stand_status(db, runtime, row: dict) -> dict:
    """The live status of one stand (a list_stands() row): state, run progress, last pose, readback."""
    stand_id = row["id"]
    run_id = row.get("active_run_id")
    status = {"stand_id": stand_id, "name": row["name"], "active_run_id": run_id, "state": "idle", "run": None,
              "probe_serial_hint": runtime.probe_hints.get(stand_id), "overdue": bool(row.get("overdue")),
              "reference_due_date": row.get("reference_due_date"), "last_pose": None}
    last = runtime.monitor.last_pose(stand_id) if runtime.monitor else None
    if run_id is not None:
        run = run_state(db, run_id)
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


@router.get("/stands", response_model=list[Stand], responses=declared(401, 403), summary="List stands")
def stands(request: Request, principal: Principal = Depends(require(READ))) -> list[dict]:
    runtime = request.app.state.runtime
    with request_db(request) as db:
        return [_stand(row, runtime) for row in list_stands(db)]


@router.get("/stands/status", response_model=list[StandStatus], responses=declared(401, 403),
            summary="Live status of every stand (the operator view's cards)")
def all_status(request: Request, principal: Principal = Depends(require(READ))) -> list[dict]:
    runtime = request.app.state.runtime
    with request_db(request) as db:
        return [stand_status(db, runtime, row) for row in list_stands(db)]


def _row(db, stand_id: str) -> dict:
    for row in list_stands(db):
        if row["id"] == stand_id:
            return row
    get_stand(db, stand_id)  # raises NotFound with the store's message
    raise HTTPException(404, f"no stand {stand_id!r}")


@router.get("/stands/{stand_id}", response_model=Stand, responses=declared(401, 403, 404), summary="One stand")
def stand(stand_id: str, request: Request, principal: Principal = Depends(require(READ))) -> dict:
    with request_db(request) as db:
        return _stand(_row(db, stand_id), request.app.state.runtime)


@router.get("/stands/{stand_id}/status", response_model=StandStatus, responses=declared(401, 403, 404),
            summary="Live status of one stand")
def one_status(stand_id: str, request: Request, principal: Principal = Depends(require(READ))) -> dict:
    with request_db(request) as db:
        return stand_status(db, request.app.state.runtime, _row(db, stand_id))


@router.put("/stands/{stand_id}", response_model=Stand, responses=declared(401, 403, 404, 422),
            summary="Update a stand's record: name, reference certificate and due date (admin)")
def update(stand_id: str, body: StandUpdate, request: Request, principal: Principal = Depends(require(ADMIN))) -> dict:
    changes = body.model_dump(exclude_none=True)
    with request_db(request) as db:
        before = get_stand(db, stand_id)
        try:
            upsert_stand(db, stand_id, **changes)
        except ValueError as error:
            raise HTTPException(422, str(error)) from None
        record(db, principal, "stand.update", stand_id,
               changes={key: {"from": before.get(key), "to": value} for key, value in changes.items()})
        return _stand(_row(db, stand_id), request.app.state.runtime)
