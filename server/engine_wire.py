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
import math

from rig.runner import InvalidTransition, RunLocked
from rig.sequences import SequenceError
from rig.store import (CertificateConflict, NotFound, RunFinished, SchemaTooNew, StandBusy, StandCalibrationOverdue,
                       StoreError)


class EngineError(RuntimeError):
    """The engine process failed in a way the API has no status of its own for."""


class EngineUnavailable(RuntimeError):
    """The engine process is not running (starting, restarting after it ended, or stopped): try again."""


#: Errors rebuilt as their own class on the API side, by name; order does not matter (exact names).
_CARRIED = {cls.__name__: cls for cls in (
    InvalidTransition, RunLocked, SequenceError, NotFound, StandBusy, StandCalibrationOverdue, RunFinished,
    CertificateConflict, SchemaTooNew, StoreError, ValueError, TypeError, EngineUnavailable)}


def _plain(value):
    """JSON has no numpy scalars, tuples or non-finite floats: runner events may carry all three."""
    if isinstance(value, dict):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if hasattr(value, "tolist"):  # numpy scalar or array
        return _plain(value.tolist())
    return str(value)


def encode(message: dict) -> bytes:
    return json.dumps(_plain(message), separators=(",", ":"), allow_nan=False).encode() + b"\n"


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
