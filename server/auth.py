"""Who is asking: a bearer token (machines) or a session cookie (people in the browser).

Both are rig.store tokens, kept only as their sha256: a sign-in makes a token of kind "session" and
puts it in an HttpOnly, SameSite=Strict cookie; signing out revokes it. So a session can be ended
server-side, and the database never holds a usable secret. A session older than the server's
session_max_age_s is refused even if its cookie survives, and a session is never accepted as a
bearer token (nor a machine token as a cookie). Tokens expire, name their user by id, and die
with a disabled user (rig.store.users).

`require(permission)` is the dependency every endpoint declares: no credentials -> 401, a role
without the permission -> 403. Nothing under /api is anonymous except health and signing in.

A request that changes something with the session cookie (or signs in) must come from this site: a
browser names the page's origin in `Origin` (or says `Sec-Fetch-Site`) on every such request, and one
from another site is refused with 403 (`refuse_cross_site`), in case a browser or proxy on the way does
not honour SameSite. Bearer tokens are not sent by browsers on their own, so they need no such check.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone
from urllib.parse import urlsplit

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from rig.store import BEARER, SESSION, audit, user_for_token
from server.db import cached_db
from server.errors import ApiError
from server.permissions import permissions_of

SESSION_COOKIE = "rig_session"
SESSION_LABEL = "browser session"

_bearer = HTTPBearer(auto_error=False, description="a token from `rig tokens create --user NAME`")


@dataclass(frozen=True)
class Principal:
    name: str
    role: str
    via: str  # "token" or "session"
    token_id: int
    user_id: int = 0
    full_name: str | None = None

    @property
    def permissions(self) -> frozenset[str]:
        return permissions_of(self.role)


def _age_s(created_at: str) -> float:
    created = datetime.strptime(created_at, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=timezone.utc)
    return (datetime.now(timezone.utc) - created).total_seconds()


def _principal_for(db, token: str, via: str, max_session_age_s: float) -> Principal | None:
    """The principal of a live token of the right kind: a cookie must hold a session (not older than
    the server's session age), a bearer header a machine token; a session sent as a bearer token is
    refused, so it cannot skip its age limit and the Origin check."""
    user = user_for_token(db, token, kind=SESSION if via == "session" else BEARER)
    if user is None:
        return None
    if via == "session" and _age_s(user["token_created_at"]) > max_session_age_s:
        return None
    return Principal(user["name"], user["role"], via, user["token_id"], user["id"], user["full_name"])


def current_principal(request: Request,
                      credentials: HTTPAuthorizationCredentials | None = Depends(_bearer)) -> Principal:
    """The caller, from the bearer token if one is sent, else the session cookie; 401 if neither is valid."""
    runtime = request.app.state.runtime
    if credentials is not None:
        token, via = credentials.credentials, "token"
    else:
        token, via = request.cookies.get(SESSION_COOKIE), "session"
        if token and request.method not in SAFE_METHODS:
            refuse_cross_site(request)
    if not token:
        raise ApiError(401, "not_signed_in", headers={"WWW-Authenticate": "Bearer"})
    with cached_db(runtime.db_path) as db:
        principal = _principal_for(db, token, via, runtime.settings.session_max_age_s)
    if principal is None:
        raise ApiError(401, "token_invalid" if via == "token" else "session_ended",
                       headers={"WWW-Authenticate": "Bearer"})
    return principal


SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


def refuse_cross_site(request: Request) -> None:
    """403 unless the request comes from a page of this site (or from no page: curl, scripts)."""
    origin = request.headers.get("origin")
    if origin is not None:
        same = origin != "null" and urlsplit(origin).netloc.lower() == request.headers.get("host", "").lower()
    else:
        same = request.headers.get("sec-fetch-site", "same-origin") in ("same-origin", "none")
    if not same:
        raise ApiError(403, "cross_site_refused", origin=origin or "cross-site")


def require(permission: str):
    """A dependency: the caller, if their role has ``permission``; else 401 or 403."""
    def check(principal: Principal = Depends(current_principal)) -> Principal:
        if permission not in principal.permissions:
            from server.permissions import roles_with
            raise ApiError(403, "role_forbidden", user=principal.name, role=principal.role,
                           roles=list(roles_with(permission)))
        return principal
    check.__name__ = f"require_{permission}"
    return check


def record(db, principal: Principal | None, action: str, target=None, **detail) -> None:
    """Write one audit entry: who (and by which credential), what, to what, and when (the store adds it)."""
    who = principal.name if principal else None
    if principal:
        detail.setdefault("via", principal.via)
    audit(db, who, action, target, detail)
