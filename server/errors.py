"""Errors as JSON bodies {"code", "params", "detail"}, and their OpenAPI declarations.

`code` is stable (clients match on it), `params` are the facts it is about (the stand, the serial
found...), and `detail` is the message for a person in the caller's language (Accept-Language zh or
en), from the one catalogue in server/messages.py. Why not the domain errors' own messages: they are
written for the command line (they may name a `rig` command); the API speaks to operators.

- New code raises `ApiError(status, "code", stand="sim-1", ...)` with a code from the catalogue.
- Project errors (rig.errors.RigError) get their status from their kind and their code and params from the
  error itself (a class's code, or one its raiser gave: NotFound(..., code="run_not_found", run_id=3)).
- An HTTPException raised with a plain string (FastAPI's own 404 and 405, a route's one-off check) gets the
  generic code of its status; its English detail is the string as raised.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from rig.errors import REGISTRY, ErrorKind, RigError
from server.messages import CODE_OF_STATUS, DEFAULT_LANGUAGE, language, message

log = logging.getLogger("rig.server")


class ErrorBody(BaseModel):
    code: str = Field(description="stable error code (docs/api.md lists them)")
    params: dict[str, Any] = Field(default_factory=dict, description="the facts the error is about")
    detail: str = Field(description="what is wrong and what to do, in the caller's language (Accept-Language)")


class ApiError(HTTPException, RigError):
    """An HTTP error with a catalogue code and its params: the handler words it in the caller's language.

    A RigError too (the project's one root); its status is its own, and HTTPException comes first in its
    bases so that the HTTP handler, not the domain errors' one, answers it."""

    def __init__(self, status_code: int, code: str, headers: dict | None = None, **params):
        super().__init__(status_code, detail=message(code, params, DEFAULT_LANGUAGE), headers=headers)
        self.code = code
        self.params = params


_DESCRIPTIONS = {
    400: "The request cannot be carried out as given",
    401: "Not signed in: send `Authorization: Bearer TOKEN` or sign in at POST /api/session",
    403: "Signed in, but the role may not do this",
    404: "No such item",
    409: "The item's state does not allow this now (busy stand, finished run, wrong probe on the stand...)",
    422: "The request's fields are invalid",
    429: "Too many failed sign-ins; wait and try again",
    503: "A device or the stations configuration is not available",
}


def declared(*codes: int) -> dict:
    """The `responses=` of a route: each code with the error body, for the OpenAPI schema."""
    return {code: {"model": ErrorBody, "description": _DESCRIPTIONS[code]} for code in codes}


def _number(value: str):
    """A param of digits as a number, as the bodies have had it since their params were read off messages."""
    return int(value) if value.isascii() and value.isdigit() and len(value) < 19 else value  # "³" is a digit too


#: (class, status) of the project's error classes as the API answers them (the engine wire's tests compare them).
_STATUS_OF = [(error_class, error_class.error_kind.http_status) for error_class in REGISTRY.values()
              if not issubclass(error_class, HTTPException)]


def error_response(request: Request, status: int, code: str, params: dict | None = None,
                   detail_en: str | None = None, headers: dict | None = None) -> JSONResponse:
    """The error body in the caller's language. `detail_en`: the raised text, kept for English when the
    code is a generic one (it says more than the generic text)."""
    lang = language(request.headers.get("accept-language"))
    params = params or {}
    detail = detail_en if (detail_en and lang == DEFAULT_LANGUAGE) else message(code, params, lang)
    return JSONResponse({"code": code, "params": params, "detail": detail}, status_code=status, headers=headers,
                        media_type="application/json")


async def _http_handler(request: Request, error: StarletteHTTPException) -> JSONResponse:
    headers = getattr(error, "headers", None)
    if isinstance(error, ApiError):
        return error_response(request, error.status_code, error.code, error.params, headers=headers)
    text = error.detail if isinstance(error.detail, str) else ""
    code = CODE_OF_STATUS.get(error.status_code, "bad_request" if error.status_code < 500 else "server_error")
    return error_response(request, error.status_code, code, {}, detail_en=text or None, headers=headers)


def _serial_problem(item: dict) -> dict | None:
    if item.get("type") == "probe_serial_invalid":
        return dict(item.get("ctx") or {})
    return None


async def _validation_handler(request: Request, error: RequestValidationError) -> JSONResponse:
    items = error.errors()
    for item in items:
        problem = _serial_problem(item)
        if problem is not None:
            return error_response(request, 422, "probe_serial_invalid", problem)
    fields = []
    for item in items:
        where = ".".join(str(p) for p in item.get("loc", ()) if p != "body") or "request"
        fields.append(f"{where}: {item.get('msg', 'invalid')}")
    return error_response(request, 422, "invalid_request", {"fields": fields})


async def _unexpected_handler(request: Request, error: Exception) -> JSONResponse:
    log.error("unexpected error in %s %s", request.method, request.url.path, exc_info=error)
    return error_response(request, 500, "server_error")


async def _project_handler(request: Request, error: RigError) -> JSONResponse:
    """A project error: the status is its kind's; the code and params its own, else the generic code of the
    status with the error's own message as the English detail (as a plain HTTPException's)."""
    if error.error_kind is ErrorKind.INTERNAL:
        return await _unexpected_handler(request, error)
    status = error.error_kind.http_status
    params = {key: _number(value) if isinstance(value, str) else value for key, value in error.facts().items()}
    if error.code is None:
        return error_response(request, status, CODE_OF_STATUS[status], params, detail_en=str(error) or None)
    return error_response(request, status, error.code, params)


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(RigError, _project_handler)
    app.add_exception_handler(StarletteHTTPException, _http_handler)
    app.add_exception_handler(RequestValidationError, _validation_handler)
    app.add_exception_handler(Exception, _unexpected_handler)
