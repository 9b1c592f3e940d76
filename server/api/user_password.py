"""Resetting a user's password from the admin view: POST /api/users/{name}/password (admin).

The new password is returned once (generated when the body names none); only its hash is stored.
Why here and not in users.py: the sign-in work owns that module right now; merge this route into it
(and its password rules) when both land.
"""

from __future__ import annotations

import secrets

from fastapi import APIRouter, Depends, Request
from pydantic import BaseModel, ConfigDict, Field

from rig.store import get_user, set_password
from server.auth import Principal, record, require
from server.db import request_db
from server.errors import declared
from server.permissions import ADMIN

router = APIRouter(tags=["users"])


class NewPassword(BaseModel):
    model_config = ConfigDict(extra="forbid")
    password: str | None = Field(default=None, min_length=10, max_length=200,
                                 description="omit to have one generated (returned once)")


class PasswordReset(BaseModel):
    name: str
    password: str = Field(description="shown once; only its hash is stored")


@router.post("/users/{name}/password", response_model=PasswordReset, responses=declared(401, 403, 404, 422),
             summary="Reset a user's password (admin); a generated one is returned once")
def reset_password(name: str, body: NewPassword, request: Request,
                   principal: Principal = Depends(require(ADMIN))) -> dict:
    password = body.password or secrets.token_urlsafe(12)
    with request_db(request) as db:
        get_user(db, name)
        set_password(db, name, password)
        record(db, principal, "user.reset_password", name, password_generated=body.password is None)
    return {"name": name, "password": password}
