"""The audit log for QA and admin: GET /api/audit with user, action, target and date filters, newest first.

Every state-changing request writes an entry (server.auth.record); this module only searches them.
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, Query, Request

from rig.store.audit_search import audit_actions, find_audit
from server.api.certificates import date_range
from server.auth import Principal, require
from server.db import request_db
from server.errors import declared
from server.models import AuditEntry
from server.permissions import AUDIT

router = APIRouter(tags=["audit"])


@router.get("/audit", response_model=list[AuditEntry], responses=declared(401, 403, 422),
            summary="The audit log, newest first, by user, action, target and date (qa, admin)")
def audit_search(request: Request,
                 user: str | None = Query(None, max_length=100, description="who (a user name, or cli:<os user>)"),
                 action: str | None = Query(None, max_length=100,
                                            description="an action (certificate.revoke) or its family (certificate)"),
                 target: str | None = Query(None, max_length=200, description="what it was done to (a number, id)"),
                 date_from: str | None = Query(None, description="on or after (YYYY-MM-DD)"),
                 date_to: str | None = Query(None, description="on or before (YYYY-MM-DD)"),
                 limit: int = Query(100, ge=1, le=1000), offset: int = Query(0, ge=0, le=2**62),
                 principal: Principal = Depends(require(AUDIT))) -> list[dict]:
    start, end = date_range(date_from, date_to)
    with request_db(request) as db:
        return find_audit(db, user=user or None, action=action or None, target=target or None, date_from=start,
                          date_to=end, limit=limit, offset=offset)


@router.get("/audit/actions", response_model=list[str], responses=declared(401, 403),
            summary="Every action the audit log holds (the audit view's filter) (qa, admin)")
def actions(request: Request, principal: Principal = Depends(require(AUDIT))) -> list[str]:
    with request_db(request) as db:
        return audit_actions(db)
