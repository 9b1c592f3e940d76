"""Users, their bearer tokens, and the audit log: /api/users, /api/tokens, /api/audit.

Passwords and tokens are returned once, when made; the store keeps only their hashes.
"""

from __future__ import annotations

from fastapi import APIRouter, Depends, HTTPException, Request

from rig.store import (add_user, create_token, get_user, list_tokens, list_users,
                       revoke_token, set_disabled, set_full_name, write_transaction)
from server.auth import Principal, record, require
from server.db import request_db
from server.errors import declared
from server.models import NewToken, NewUser, TokenCreated, TokenInfo, User, UserCreated, UserUpdate
from server.permissions import ADMIN

router = APIRouter(tags=["users"])


@router.get("/users", response_model=list[User], responses=declared(401, 403), summary="List users (admin)")
def users(request: Request, principal: Principal = Depends(require(ADMIN))) -> list[dict]:
    with request_db(request) as db:
        return list_users(db)


@router.post("/users", response_model=UserCreated, status_code=201, responses=declared(401, 403, 409, 422),
             summary="Add a user (admin); a generated password is returned once")
def add(body: NewUser, request: Request, principal: Principal = Depends(require(ADMIN))) -> dict:
    with request_db(request) as db:
        # a name taken is a StoreError (409), a password or full name that breaks a rule InvalidInput (422)
        password = add_user(db, body.name, body.role, body.password, full_name=body.full_name)
        record(db, principal, "user.add", body.name, role=body.role, full_name=get_user(db, body.name)["full_name"],
               password_generated=body.password is None)
        return {**get_user(db, body.name), "password": password}


@router.patch("/users/{name}", response_model=User, responses=declared(401, 403, 404, 409, 422),
              summary="Disable or enable a user, or set their printed full name (admin)")
def update(name: str, body: UserUpdate, request: Request, principal: Principal = Depends(require(ADMIN))) -> dict:
    """Disabling ends the user's browser sessions for good (enabling again does not revive them) and
    blocks their machine tokens while disabled."""
    if body.disabled is None and body.full_name is None:
        raise HTTPException(422, "nothing to change: give disabled and/or full_name")
    if name == principal.name and body.disabled:
        raise HTTPException(409, "you cannot disable yourself; ask another admin")
    with request_db(request) as db:
        get_user(db, name)
        with write_transaction(db):  # a full name that breaks a rule: InvalidInput (422)
            if body.full_name is not None:
                set_full_name(db, name, body.full_name)
                record(db, principal, "user.full_name", name, full_name=get_user(db, name)["full_name"])
            if body.disabled is not None:
                ended = set_disabled(db, name, body.disabled)
                record(db, principal, "user.disable" if body.disabled else "user.enable", name,
                       **({"sessions_ended": ended} if body.disabled else {}))
        return get_user(db, name)


@router.get("/users/{name}/tokens", response_model=list[TokenInfo], responses=declared(401, 403, 404),
            summary="A user's tokens, without their secrets (admin)")
def tokens(name: str, request: Request, principal: Principal = Depends(require(ADMIN))) -> list[dict]:
    with request_db(request) as db:
        get_user(db, name)
        return list_tokens(db, name)


@router.post("/users/{name}/tokens", response_model=TokenCreated, status_code=201,
             responses=declared(401, 403, 404, 422), summary="Make a bearer token for a user (admin); shown once")
def new_token(name: str, body: NewToken, request: Request, principal: Principal = Depends(require(ADMIN))) -> dict:
    with request_db(request) as db:
        with write_transaction(db):  # so the newest bearer token of the user is this one
            token = create_token(db, name, body.label, expires_in_s=body.expires_days * 86400.0)
            info = [t for t in list_tokens(db, name) if t["kind"] == "bearer"][-1]
            record(db, principal, "token.create", name, token_id=info["id"], label=body.label,
                   expires_at=info["expires_at"])
        return {**info, "token": token}


@router.delete("/tokens/{token_id}", status_code=204, responses=declared(401, 403, 404),
               summary="Revoke a token by its id (admin)")
def revoke(token_id: int, request: Request, principal: Principal = Depends(require(ADMIN))) -> None:
    with request_db(request) as db:
        if not revoke_token(db, token_id=token_id):
            raise HTTPException(404, f"no live token {token_id}; GET /api/users/NAME/tokens lists them")
        record(db, principal, "token.revoke", token_id)
