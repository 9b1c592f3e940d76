"""The messages between `rig serve`'s API process and its run-engine process: JSON lines on a socket pair.

Why a process of its own for the runs: the API's request handling and the runs' device traffic
shared one interpreter lock, and under load on a slow machine the API's share doubled the tail of
every pose's software overhead (docs/benchmarks-load.md). The two processes share only the
database (each opens it itself) and these messages:

    API -> engine   {"id": 7, "op": "start_run", "args": {...}}
    engine -> API   {"id": 7, "result": 42}   or   {"id": 7, "error": {"type": "StandBusy", "message": "..."}}
    engine -> API   {"event": {...}}           a live runner event (rig.runner.events), unsolicited
    engine -> API   {"ready": {"resumed": [3, 4]}}   once, after start-up;   {"fatal": "..."} if it cannot start

An error keeps its class across the wire when it is one the API answers with a status of its own
(server/errors.py: 404, 409, 422, 503); any other arrives as EngineError (a server error, 500).
"""

from __future__ import annotations

import json

from rig.errors import ErrorKind, RigError
from rig.runner import InvalidTransition, RunLocked
from rig.plans.sequences import SequenceError
from rig.store import (CertificateConflict, NotFound, RunFinished, SchemaTooNew, StandBusy, StandCalibrationOverdue,
                       StoreError)
from rig.json_values import plain


class EngineError(RigError, RuntimeError):
    """The engine process failed in a way the API has no status of its own for."""
    error_kind = ErrorKind.INTERNAL


class EngineUnavailable(RigError, RuntimeError):
    """The engine process is not running (starting, restarting after it ended, or stopped): try again."""
    error_kind = ErrorKind.UNAVAILABLE
    code = "run_engine_unavailable"


#: Errors rebuilt as their own class on the API side, by name; order does not matter (exact names).
_CARRIED = {cls.__name__: cls for cls in (
    InvalidTransition, RunLocked, SequenceError, NotFound, StandBusy, StandCalibrationOverdue, RunFinished,
    CertificateConflict, SchemaTooNew, StoreError, ValueError, TypeError, EngineUnavailable)}


def encode(message: dict) -> bytes:
    """One line of JSON. Runner events carry numpy scalars, tuples and NaN (a missing number): rig.store's
    plain() turns them into JSON, NaN into null; a value it cannot turn raises TypeError."""
    return json.dumps(plain(message, non_finite="null"), separators=(",", ":"), allow_nan=False).encode() + b"\n"


def decode(line: bytes) -> dict:
    message = json.loads(line)
    if not isinstance(message, dict):
        raise ValueError(f"engine message is not an object: {line[:80]!r}")
    return message


def error_payload(error: BaseException) -> dict:
    name = type(error).__name__
    if name in _CARRIED and isinstance(error, _CARRIED[name]):
        return {"type": name, "message": str(error)}
    return {"type": "EngineError", "message": f"{name}: {error}"}


def error_from_payload(payload: dict) -> Exception:
    """The exception the engine raised, as the same class where the API maps it to a status."""
    cls = _CARRIED.get(str(payload.get("type")), EngineError)
    message = str(payload.get("message", "the run engine failed"))
    error = cls.__new__(cls)  # not cls(message): StandBusy and others build their message from fields
    Exception.__init__(error, message)
    return error
