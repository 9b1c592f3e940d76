"""The messages between `rig serve`'s API process and its run-engine process: JSON lines on a socket pair.

Why a process of its own for the runs: the API's request handling and the runs' device traffic
shared one interpreter lock, and under load on a slow machine the API's share doubled the tail of
every pose's software overhead (docs/benchmarks-load.md). The two processes share only the
database (each opens it itself) and these messages:

    API -> engine   {"id": 7, "op": "start_run", "args": {...}}
    engine -> API   {"id": 7, "result": 42}   or   {"id": 7, "error": {"kind": "busy", "type": "StandBusy",
                                                   "message": "...", "code": "stand_busy", "params": {...}}}
    engine -> API   {"event": {...}}           a live runner event (rig.runner.events), unsolicited
    engine -> API   {"ready": {"resumed": [3, 4]}}   once, after start-up;   {"fatal": "..."} if it cannot start

A project error (rig.errors.RigError) keeps its class, kind, code and params across the wire, so the API
answers it as if it were raised there (server/errors.py); any other arrives as EngineError (a server error, 500).
"""

from __future__ import annotations

import json

from rig.errors import ErrorKind, InvalidInput, RigError
from rig.json_values import plain


class EngineError(RigError, RuntimeError):
    """The engine process failed in a way the API has no status of its own for."""
    error_kind = ErrorKind.INTERNAL


class EngineUnavailable(RigError, RuntimeError):
    """The engine process is not running (starting, restarting after it ended, or stopped): try again."""
    error_kind = ErrorKind.UNAVAILABLE
    code = "run_engine_unavailable"


#: Builtin errors carried by name: routes of the API still catch these (an unexpected one of them is a 500).
_BUILTINS = {cls.__name__: cls for cls in (ValueError, TypeError)}


def encode(message: dict) -> bytes:
    """One line of JSON. Runner events carry numpy scalars, tuples and NaN (a missing number): rig.store's
    plain() turns them into JSON, NaN into null; a value it cannot turn raises TypeError."""
    return json.dumps(plain(message, non_finite="null"), separators=(",", ":"), allow_nan=False).encode() + b"\n"


def decode(line: bytes) -> dict:
    message = json.loads(line)
    if not isinstance(message, dict):
        raise InvalidInput(f"engine message is not an object: {line[:80]!r}")
    return message


def error_payload(error: BaseException) -> dict:
    """A project error as its kind, class name, message, code and params (rig.errors); a builtin ValueError or
    TypeError by name; anything else as an EngineError naming its class (a bug: 500)."""
    name = type(error).__name__
    if isinstance(error, RigError):
        return {"kind": error.error_kind.label, "type": name, "message": str(error), "code": error.code,
                "params": dict(getattr(error, "params", {}))}
    if _BUILTINS.get(name) is type(error):
        return {"type": name, "message": str(error)}
    return {"type": "EngineError", "message": f"{name}: {error}"}


def error_from_payload(payload: dict) -> Exception:
    """The exception the engine raised: its own class, through the registry of the project's classes."""
    name = str(payload.get("type"))
    message = str(payload.get("message", "the run engine failed"))
    if "kind" in payload:
        return RigError.rebuild(name, message, str(payload["kind"]), payload.get("code"), payload.get("params") or {})
    if name in _BUILTINS:
        return _BUILTINS[name](message)
    return EngineError(message)
