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

from rig.plans.procedures import DECISION_OPTIONS
from rig.runner import RunOptions, RunPlan
from rig.runner.finish import reject_run, release_run
from rig.runner.time_left import run_remaining_s
from rig.plans.sequences import SequenceError
from rig.stand.motion import DEFAULT_PROFILE
from rig.store import (RUN_STATES, committed_values, find_certificates, get_run, list_runs, open_db, run_state,
                       superseded_values)
from server.api.certificates import date_range
from server.auth import Principal, record, require
from server.db import request_db
from server.errors import ApiError, declared
from server.messages import language
from server.api.run_checks import check_probe_on_stand, reason_message
from server.api.run_procedure import check_stand_for, choose_procedure, instructions_of, printed_name
from server.models import (AbortRequest, Run, RunCommandResult, RunDetail, RunReject, RunRelease, RunStart,
                           RunStarted)
from server.permissions import READ, RELEASE, RUN
from server.run_stream import run_event_stream

router = APIRouter(tags=["runs"])

RunId = Path(ge=1, le=2**62, description="the run's id")


def _engine(request: Request):
    engine = request.app.state.runtime.engine
    if engine is None:
        raise ApiError(503, "run_engine_unavailable")
    return engine


@router.post("/runs", response_model=RunStarted, status_code=201, responses=declared(401, 403, 404, 409, 422),
             summary="Start a run of a procedure on a stand with a probe (operator, admin)")
def start(body: RunStart, request: Request, principal: Principal = Depends(require(RUN))) -> dict:
    runtime = request.app.state.runtime
    engine = _engine(request)
    if body.stand_id not in runtime.stations:
        raise ApiError(404, "stand_not_connected", stand=body.stand_id, stands=sorted(runtime.stations) or ["-"])
    requested = body.options.model_dump(exclude_none=True) if body.options else {}
    decided = sorted(set(requested) & set(DECISION_OPTIONS))
    if decided:
        raise ApiError(403, "option_set_by_procedure", options=decided)
    if body.operator not in (None, "") and body.operator.strip() != principal.name:
        raise ApiError(403, "operator_not_signed_in_user", user=principal.name)
    with request_db(request) as db:
        procedure = choose_procedure(db, body.procedure, body.sequence)
        check_stand_for(db, body.stand_id, procedure, runtime.stations[body.stand_id].procedures)
        operator = printed_name(db, principal.name)
    check_probe_on_stand(runtime, body.stand_id, body.probe_serial)  # the right probe, before any record exists
    options = {**runtime.run_defaults(), **procedure.options(), **requested}
    # A bad serial or option is the runner's InvalidInput, a bad sequence its SequenceError: 422 by their kind
    # (server.errors); any other exception is a bug, answered 500.
    run_id = engine.start_run(body.stand_id, body.probe_serial.strip(), procedure.calibration, operator=operator,
                              options=options, procedure={**procedure.reference(), "overrides": {}},
                              operator_user=principal.name)
    with request_db(request) as db:
        record(db, principal, "run.start", run_id, stand_id=body.stand_id, probe_serial=body.probe_serial,
               procedure=procedure.reference(), operator=operator, options=requested)
        return {"id": run_id, "state": run_state(db, run_id)}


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
        rows = list_runs(db, stand_id=stand_id, probe_serial=probe_serial, state=state or None, operator=operator,
                         date_from=date_from, date_to=date_to, limit=limit, offset=offset)
    return [{**row, "reason_message": reason_message(request, row)} for row in rows]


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
        row = get_run(db, run_id)
        return {**row, "plan": _plan(row), "reason_message": reason_message(request, row),
                "readings": committed_values(db, run_id),  # no JSON columns to decode
                "superseded_readings": superseded_values(db, run_id),
                "certificates": find_certificates(db, run_id=run_id), "instructions": instructions_of(db, row),
                "remaining_s": run_remaining_s(db, row, _motion(request, row["stand_id"]))}


def _motion(request: Request, stand_id: str):
    """The stand's motion profile (its stations entry's, else the TX-3S defaults the simulator uses)."""
    station = request.app.state.runtime.stations.get(stand_id)
    return station.motion_profile() if station is not None else DEFAULT_PROFILE


def _command(request: Request, principal: Principal, run_id: int, action: str, reason: str | None = None) -> dict:
    engine = _engine(request)
    with request_db(request) as db:
        run_state(db, run_id)  # 404 for an unknown run, before the engine is asked
    if action == "pause":
        state = engine.pause(run_id)
    elif action == "resume":
        state = engine.resume(run_id)
    else:
        # The journal's reason is "aborted by <by>": the operator's own reason goes into it after the name.
        state = engine.abort(run_id, by=f"{principal.name}: {reason}" if reason else principal.name)
    with request_db(request) as db:
        extra = {"reason": reason} if reason else {}
        record(db, principal, f"run.{action}", run_id, state=state, **extra)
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
             summary="Abort a run, with an optional reason for the record; the stand is commanded to stop "
                     "(operator, admin)")
def abort(request: Request, body: AbortRequest | None = None, run_id: int = RunId,
          principal: Principal = Depends(require(RUN))) -> dict:
    reason = " ".join((body.reason or "").split()) if body else ""
    return _command(request, principal, run_id, "abort", reason or None)


@router.post("/runs/{run_id}/release", response_model=RunCommandResult, responses=_COMMAND_ERRORS,
             summary="Release a run awaiting QA: its certificate is signed now, naming you (qa, admin)")
def release(request: Request, body: RunRelease | None = None, run_id: int = RunId,
            principal: Principal = Depends(require(RELEASE))) -> dict:
    with request_db(request) as db:
        _refuse_own_run(db, run_id, principal)
        authoriser = {"name": printed_name(db, principal.name), "user": principal.name, "role": principal.role}
        if body is not None and body.comment:
            authoriser["comment"] = body.comment.strip()
        summary = release_run(db, run_id, authoriser)
        record(db, principal, "run.release", run_id, certificate=summary["number"], result=summary["result"])
    return {"id": run_id, "state": "completed"}


@router.post("/runs/{run_id}/reject", response_model=RunCommandResult, responses=_COMMAND_ERRORS,
             summary="Reject a run awaiting QA, with a reason: no certificate is issued (qa, admin)")
def reject(body: RunReject, request: Request, run_id: int = RunId,
           principal: Principal = Depends(require(RELEASE))) -> dict:
    with request_db(request) as db:
        _refuse_own_run(db, run_id, principal)
        state = reject_run(db, run_id, printed_name(db, principal.name), body.reason)
        record(db, principal, "run.reject", run_id, reason=body.reason.strip())
    return {"id": run_id, "state": state}


def _refuse_own_run(db, run_id: int, principal: Principal) -> None:
    """Separation of duties: whoever started a run does not release or reject it."""
    if get_run(db, run_id).get("operator_user") == principal.name:
        raise ApiError(403, "release_own_run", run_id=run_id)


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
                 after: int | None = Query(None, ge=0, le=2**62, description="same as Last-Event-ID"),
                 lang: str | None = Query(None, pattern="^(zh|en)$",
                                          description="the language of reason_message (a browser's EventSource "
                                                      "cannot choose its Accept-Language); else Accept-Language")):
    start_after = after or 0
    if last_event_id and re.fullmatch(r"[0-9]{1,18}", last_event_id):
        start_after = int(last_event_id)
    chosen = lang or language(request.headers.get("accept-language"))
    async for item in run_event_stream(request.app.state.runtime, run_id, start_after, chosen):
        yield item
