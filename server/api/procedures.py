"""Procedures: list, read, and (QA, admin) add a version. Operators pick one; nobody edits one in place."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request

from rig.store.procedures import add_procedure_version, get_procedure, list_procedures, procedure_versions
from server.auth import Principal, record, require
from server.db import request_db
from server.errors import declared
from server.models import NewProcedure, ProcedureDetail, ProcedureSummary
from server.permissions import PROCEDURES, READ

router = APIRouter(tags=["procedures"])


@router.get("/procedures", response_model=list[ProcedureSummary], responses=declared(401, 403),
            summary="The procedures a run can follow: each one's latest version")
def procedures(request: Request, principal: Principal = Depends(require(READ))) -> list[dict]:
    with request_db(request) as db:
        return list_procedures(db)


@router.get("/procedures/{name}", response_model=ProcedureDetail, responses=declared(401, 403, 404),
            summary="One procedure's latest version, its text and its version history")
def procedure(name: str, request: Request, principal: Principal = Depends(require(READ))) -> dict:
    with request_db(request) as db:
        found = get_procedure(db, name)
        return {**found.summary(), "toml": found.text, "versions": procedure_versions(db, found.name)}


@router.post("/procedures", response_model=ProcedureDetail, status_code=201, responses=declared(401, 403, 409, 422),
             summary="Add a procedure, or a new version of one (QA, admin; audited)")
def add_procedure(body: NewProcedure, request: Request, principal: Principal = Depends(require(PROCEDURES))) -> dict:
    with request_db(request) as db:
        added = add_procedure_version(db, body.toml, created_by=principal.name)
        record(db, principal, "procedure.add", f"{added.name} v{added.version}", sha256=added.sha256)
        return {**added.summary(), "toml": added.text, "versions": procedure_versions(db, added.name)}
