"""Runs: start (operator), list and filter, get, pause, resume, abort, and the live events (SSE).

Starting a run returns at once with its id and state (queued): the run executes in the engine's
thread, and its journal is the record that GET and the event stream read back.
"""

from __future__ import annotations

import re
from contextlib import closing

from anyio import to_thread
from fastapi import APIRouter, Depends, Header, HTTPException, Path, Query, Request
from fastapi.sse import EventSourceResponse

from rig.runner import RunOptions, RunPlan
from rig.sequences import SequenceError
from rig.store import (RUN_STATES, committed_values, find_certificates, list_runs, open_db, run_state,
                       superseded_values)
from server.api.certificates import date_range
from server.auth import Principal, record, require
from server.db import request_db
from server.errors import declared
from server.models import Run, RunCommandResult, RunDetail, RunStart, RunStarted
from server.permissions import READ, RUN
from server.run_stream import run_event_stream

router = APIRouter(tags=["runs"])

RunId = Path(ge=1, le=2**62, description="the run's id")


def _engine(request: Request):
    engine = request.app.state.runtime.engine
    if engine is None:
        raise HTTPException(503, "the run engine is not running")
    return engine


@router.post("/runs", response_model=RunStarted, status_code=201, responses=declared(401, 403, 404, 409, 422),
             summary="Start a run on a stand with a probe (operator, admin)")
def start(body: RunStart, request: Request, principal: Principal = Depends(require(RUN))) -> dict:
    runtime = request.app.state.runtime
    engine = _engine(request)
    if body.stand_id not in runtime.stations:
        raise HTTPException(404, f"stand {body.stand_id!r} is not connected to this server; "
                                 f"its stands: {', '.join(runtime.stations) or 'none'}")
    options = {**runtime.run_defaults(), **(body.options.model_dump(exclude_none=True) if body.options else {})}
    operator = (body.operator or "").strip() or principal.name
    try:
        run_id = engine.start_run(body.stand_id, body.probe_serial.strip(), body.sequence, operator=operator,
                                  options=options)
    except SequenceError:
        raise  # 422 with the sequence's own message (server.errors)
    except ValueError as error:  # a bad serial, operator or option: the runner's message says which
        raise HTTPException(422, str(error)) from None
    with request_db(request) as db:
        record(db, principal, "run.start", run_id, stand_id=body.stand_id, probe_serial=body.probe_serial,
               sequence=body.sequence, operator=operator, options=options)
        return {"id": run_id, "state": run_state(db, run_id)["state"]}


@router.get("/runs", response_model=list[Run], responses=declared(401, 403, 422),
            summary="List runs, newest first, filtered by stand, probe, state, operator and date")
def runs(request: Request, stand_id: str | None = Query(None, max_length=100),
         probe_serial: str | None = Query(None, max_length=64),
         state: list[str] | None = Query(None, description=f"one or more of {', '.join(RUN_STATES)}"),
         operator: str | None = Query(None, max_length=100),
         date_from: str | None = Query(None, pattern=r"^\d{4}-\d{2}-\d{2}$"),
         date_to: str | None = Query(None, pattern=r"^\d{4}-\d{2}-\d{2}$"),
         limit: int = Query(100, ge=1, le=1000), offset: int = Query(0, ge=0, le=2**62),
         principal: Principal = Depends(require(READ))) -> list[dict]:
    unknown = [s for s in state or [] if s not in RUN_STATES]
    if unknown:
        raise HTTPException(422, f"state {', '.join(unknown)} is not one of {', '.join(RUN_STATES)}")
    date_from, date_to = date_range(date_from, date_to)  # 422 for a reversed range
    with request_db(request) as db:
        return list_runs(db, stand_id=stand_id, probe_serial=probe_serial, state=state or None, operator=operator,
                         date_from=date_from, date_to=date_to, limit=limit, offset=offset)


def _plan(run: dict) -> list[dict]:
    try:
        plan = RunPlan.make(run["sequence_name"], RunOptions.from_dict(run["options"]))
    except (SequenceError, ValueError, TypeError):
        return []  # the sequence file is gone or changed: the readings still tell what was measured
    return [{"index": p.index, "phase": p.phase, "position": p.pose.position,
             "inclination_deg": p.pose.inclination_deg, "toolface_deg": p.pose.toolface_deg} for p in plan.poses]


@router.get("/runs/{run_id}", response_model=RunDetail, responses=declared(401, 403, 404, 422),
            summary="A run: its state, plan of poses, committed readings and certificates")
def run(request: Request, run_id: int = RunId, principal: Principal = Depends(require(READ))) -> dict:
    with request_db(request) as db:
        row = run_state(db, run_id)
        return {**row, "plan": _plan(row), "readings": committed_values(db, run_id),  # no JSON columns to decode
                "superseded_readings": superseded_values(db, run_id),
                "certificates": find_certificates(db, run_id=run_id)}


def _command(request: Request, principal: Principal, run_id: int, action: str) -> dict:
    engine = _engine(request)
    with request_db(request) as db:
        run_state(db, run_id)  # 404 for an unknown run, before the engine is asked
    if action == "pause":
        state = engine.pause(run_id)
    elif action == "resume":
        state = engine.resume(run_id)
    else:
        state = engine.abort(run_id, by=principal.name)
    with request_db(request) as db:
        record(db, principal, f"run.{action}", run_id, state=state)
    return {"id": run_id, "state": state}


_COMMAND_ERRORS = declared(401, 403, 404, 409, 422)


@router.post("/runs/{run_id}/pause", response_model=RunCommandResult, responses=_COMMAND_ERRORS,
             summary="Pause a run between poses (operator, admin)")
def pause(request: Request, run_id: int = RunId, principal: Principal = Depends(require(RUN))) -> dict:
    return _command(request, principal, run_id, "pause")


@router.post("/runs/{run_id}/resume", response_model=RunCommandResult, responses=_COMMAND_ERRORS,
             summary="Resume a paused run, or retry a suspended one now (operator, admin)")
def resume(request: Request, run_id: int = RunId, principal: Principal = Depends(require(RUN))) -> dict:
    return _command(request, principal, run_id, "resume")


@router.post("/runs/{run_id}/abort", response_model=RunCommandResult, responses=_COMMAND_ERRORS,
             summary="Abort a run; the stand is commanded to stop (operator, admin)")
def abort(request: Request, run_id: int = RunId, principal: Principal = Depends(require(RUN))) -> dict:
    return _command(request, principal, run_id, "abort")


async def existing_run(request: Request, run_id: int = RunId) -> int:
    """The run id if the run exists (checked before the stream starts, so a 404 is still a 404)."""
    _engine(request)
    runtime = request.app.state.runtime

    def check() -> None:
        with closing(open_db(runtime.db_path)) as db:
            run_state(db, run_id)
    await to_thread.run_sync(check)
    return run_id


@router.get("/runs/{run_id}/events", response_class=EventSourceResponse,
            responses={200: {"description": "text/event-stream: state, reading, note (with ids), progress, "
                                            "retry (live), end"}, **declared(401, 403, 404, 422)},
            summary="The run's events as Server-Sent Events: the journal, then live, until it ends")
async def events(request: Request, principal: Principal = Depends(require(READ)),
                 run_id: int = Depends(existing_run),
                 last_event_id: str | None = Header(None, description="resume after this journal id"),
                 after: int | None = Query(None, ge=0, le=2**62, description="same as Last-Event-ID")):
    start_after = after or 0
    if last_event_id and re.fullmatch(r"[0-9]{1,18}", last_event_id):
        start_after = int(last_event_id)
    async for item in run_event_stream(request.app.state.runtime, run_id, start_after):
        yield item
