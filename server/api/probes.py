"""Probes: the serials seen on the stands, and each one's history of runs and certificates."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request

from rig.store import certificate_history, get_probe, list_probes, list_runs
from server.auth import Principal, require
from server.db import request_db
from server.errors import declared
from server.models import CertificateSummary, Probe, Run
from server.permissions import READ

router = APIRouter(tags=["probes"])


class ProbeHistory(Probe):
    run_list: list[Run]
    certificate_list: list[CertificateSummary]


@router.get("/probes", response_model=list[Probe], responses=declared(401, 403), summary="List probes")
def probes(request: Request, principal: Principal = Depends(require(READ))) -> list[dict]:
    with request_db(request) as db:
        return list_probes(db)


@router.get("/probes/{serial}", response_model=ProbeHistory, responses=declared(401, 403, 404),
            summary="A probe's history: its runs (newest first) and certificates (oldest first)")
def probe(serial: str, request: Request, principal: Principal = Depends(require(READ))) -> dict:
    with request_db(request) as db:
        row = get_probe(db, serial)
        runs = list_runs(db, probe_serial=serial)
        certificates = certificate_history(db, serial)
    return {**row, "runs": len(runs), "certificates": len(certificates), "run_list": runs,
            "certificate_list": certificates}
