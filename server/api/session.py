"""Signing in and out for people in the browser: POST/GET/DELETE /api/session.

A successful sign-in sets an HttpOnly, SameSite=Strict cookie holding a fresh session token (stored
only as its hash). Failed attempts are rate-limited per client address and per user name, and every
attempt, failed or not, goes to the audit log.
"""

from __future__ import annotations

import math

from fastapi import APIRouter, Depends, Request, Response

from rig.store import SESSION, create_token, revoke_token, verify_password, write_transaction
from server.auth import SESSION_COOKIE, SESSION_LABEL, Principal, current_principal, record, refuse_cross_site
from server.db import request_db
from server.errors import ApiError, declared
from server.models import Me, SignIn

router = APIRouter(tags=["session"])


def _me(principal: Principal) -> Me:
    return Me(name=principal.name, role=principal.role, full_name=principal.full_name, via=principal.via,
              permissions=sorted(principal.permissions))


def client_address(request: Request) -> str:
    """The peer's address: the socket's, or what a proxy named in `rig serve --forwarded-allow-ips` says
    (uvicorn applies X-Forwarded-For only from those addresses). The audit log and the sign-in limit
    per address both use this."""
    return request.client.host if request.client else "?"


@router.post("/session", response_model=Me, responses=declared(401, 422, 429),
             summary="Sign in with name and password; sets the session cookie")
def sign_in(body: SignIn, request: Request, response: Response) -> Me:
    refuse_cross_site(request)  # no signing a browser in to someone else's account from another site
    runtime = request.app.state.runtime
    limits = request.app.state.login_limits
    address = client_address(request)
    wait_s = max(limits["name"].retry_after_s(body.name), limits["address"].retry_after_s(address))
    if wait_s > 0:
        raise ApiError(429, "sign_in_rate_limited", headers={"Retry-After": str(math.ceil(wait_s))},
                       wait_s=math.ceil(wait_s))
    with request_db(request) as db:
        user = verify_password(db, body.name, body.password)  # one scrypt, whoever it is: no timing oracle
        if user is None:
            limits["name"].failed(body.name)
            limits["address"].failed(address)
            record(db, None, "session.sign_in_failed", body.name, address=address)
            raise ApiError(401, "sign_in_failed")
        limits["name"].succeeded(body.name)
        with write_transaction(db):  # one commit, as a failure's audit entry is: the same time either way
            token = create_token(db, user["name"], SESSION_LABEL, kind=SESSION,
                                 expires_in_s=runtime.settings.session_max_age_s)
            principal = Principal(user["name"], user["role"], "session", 0, user["id"], user["full_name"])
            record(db, principal, "session.sign_in", user["name"], address=address)
    response.set_cookie(SESSION_COOKIE, token, max_age=runtime.settings.session_max_age_s, httponly=True,
                        samesite="strict", secure=runtime.settings.secure_cookies, path="/")
    return _me(principal)


@router.get("/session", response_model=Me, responses=declared(401), summary="Who am I")
def whoami(principal: Principal = Depends(current_principal)) -> Me:
    return _me(principal)


@router.get("/me", response_model=Me, responses=declared(401),
            summary="Who am I: name, role, printed full name, permissions (session or token)")
def me(principal: Principal = Depends(current_principal)) -> Me:
    return _me(principal)


@router.delete("/session", status_code=204, responses=declared(401), summary="Sign out (ends the session)")
def sign_out(request: Request, response: Response, principal: Principal = Depends(current_principal)) -> Response:
    with request_db(request) as db:
        if principal.via == "session":
            revoke_token(db, token_id=principal.token_id)
        record(db, principal, "session.sign_out", principal.name)
    response = Response(status_code=204)
    response.delete_cookie(SESSION_COOKIE, path="/", httponly=True, samesite="strict",
                           secure=request.app.state.runtime.settings.secure_cookies)
    return response
