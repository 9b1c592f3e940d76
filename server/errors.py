"""Errors as JSON bodies {"detail": "what is wrong and what to do"}, and their OpenAPI declarations.

Domain errors of the layers below (rig.store, rig.runner, rig.sequences) carry messages written for
people; the handlers here only choose the status code, so every endpoint answers the same way.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel

from rig.certificates.content import CertificateContentError
from rig.certificates.firmware import FirmwareFileError
from rig.procedures import ProcedureError
from rig.runner import InvalidTransition, RunLocked
from rig.sequences import SequenceError
from rig.store import (CertificateConflict, NotFound, RunFinished, SchemaTooNew, StandBusy,
                       StandCalibrationOverdue)
from rig.store.procedures import ProcedureVersionConflict
from server.engine_wire import EngineUnavailable


class ErrorBody(BaseModel):
    detail: str


_DESCRIPTIONS = {
    400: "The request cannot be carried out as given",
    401: "Not signed in: send `Authorization: Bearer TOKEN` or sign in at POST /api/session",
    403: "Signed in, but the role may not do this",
    404: "No such item",
    409: "The item's state does not allow this now (busy stand, finished run, already revoked...)",
    422: "The request's fields are invalid",
    429: "Too many failed sign-ins; wait and try again",
    503: "A device or the stations configuration is not available",
}


def declared(*codes: int) -> dict:
    """The `responses=` of a route: each code with the error body, for the OpenAPI schema."""
    return {code: {"model": ErrorBody, "description": _DESCRIPTIONS[code]} for code in codes}


#: Domain errors by status code; the first match (in order) wins, so subclasses go first.
_STATUS_OF = [
    (NotFound, 404),
    (InvalidTransition, 409),
    (StandBusy, 409),
    (StandCalibrationOverdue, 409),
    (CertificateConflict, 409),
    (RunFinished, 409),
    (RunLocked, 409),
    (ProcedureVersionConflict, 409),
    (ProcedureError, 422),
    (SequenceError, 422),
    (CertificateContentError, 422),
    (FirmwareFileError, 422),
    (SchemaTooNew, 503),
    (EngineUnavailable, 503),
]


def _validation_detail(error: RequestValidationError) -> str:
    parts = []
    for item in error.errors():
        where = ".".join(str(p) for p in item.get("loc", ()) if p != "body") or "request"
        parts.append(f"{where}: {item.get('msg', 'invalid')}")
    return "; ".join(parts) + " (see /docs for the request's schema)"


def install_error_handlers(app: FastAPI) -> None:
    for error_class, status in _STATUS_OF:
        async def handler(request: Request, error: Exception, status=status) -> JSONResponse:
            return JSONResponse({"detail": str(error)}, status_code=status)
        app.add_exception_handler(error_class, handler)

    async def validation_handler(request: Request, error: RequestValidationError) -> JSONResponse:
        return JSONResponse({"detail": _validation_detail(error)}, status_code=422)
    app.add_exception_handler(RequestValidationError, validation_handler)
