"""The project's root error and its kinds: what the CLI's exit code, the API's HTTP status and the run
engine's wire derive from, in this one place.

Why a kind rather than a builtin base: a `ValueError` from a bug and a `ValueError` from a serial the
operator mistyped looked the same to the CLI and the API, so real bugs came out as polite messages.
Now an error the project raises on purpose is a `RigError` whose error_kind says what the caller can do about
it; anything else is unexpected (exit code INTERNAL_EXIT_CODE, HTTP 500 with a log line).

Classes keep a builtin second base where code catches them by it (SequenceError is still a ValueError,
NotFound a LookupError). A class names its kind; an instance may carry a catalogue `code` and `params`
(the facts the code's message is worded from: the API's body, server/messages.py).
"""

from __future__ import annotations

from enum import Enum
from typing import ClassVar

#: The CLI's exit code for an unexpected exception (a bug): distinct from a user error's 1 (sysexits EX_SOFTWARE).
INTERNAL_EXIT_CODE = 70


class ErrorKind(Enum):
    """What the caller can do about an error. Value: (name, HTTP status, CLI exit code)."""

    INVALID = ("invalid", 422, 1)            # the input breaks a rule: fix it and try again
    NOT_FOUND = ("not_found", 404, 1)        # no such run, stand, certificate, user, file...
    CONFLICT = ("conflict", 409, 1)          # the item's state does not allow this now
    BUSY = ("busy", 409, 1)                  # held by another run or process: wait, or control it there
    REFUSED = ("refused", 403, 1)            # not allowed, whatever the state: ask who decides
    TRANSIENT = ("transient", 503, 1)        # a device does not answer for now: the run retries
    DEVICE = ("device", 503, 1)              # a device fault a retry does not fix (alarm, wrong probe...)
    UNAVAILABLE = ("unavailable", 503, 1)    # a service or the database cannot serve now (restarting, too new)
    STOPPED = ("stopped", 409, 1)            # a run stopped on purpose (an abort): not a fault
    INTERNAL = ("internal", 500, INTERNAL_EXIT_CODE)  # the software failed: a bug, logged with its trace

    def __init__(self, label: str, http_status: int, exit_code: int):
        self.label = label
        self.http_status = http_status
        self.exit_code = exit_code

    @classmethod
    def of_label(cls, label: str) -> "ErrorKind":
        return next((kind for kind in cls if kind.label == label), cls.INTERNAL)


#: Every project error class by name: how an error that crossed the engine's wire becomes its class again.
REGISTRY: dict[str, type["RigError"]] = {}


class RigError(Exception):
    """The root of every error the project raises on purpose; the message says what is wrong and what to do.

    error_kind: what the caller can do (class attribute; one instance may carry another, see rebuild()).
    (Not `kind`: FrameError's `kind` is its own, "checksum" or "malformed".)
    code: the API's catalogue code for people (server/messages.py), or None for the generic code of the
    kind's HTTP status, whose English detail is then the message itself.
    params: the facts the code's message is worded from (stand, run_id...).
    """

    error_kind: ClassVar[ErrorKind] = ErrorKind.INVALID
    code: str | None = None
    #: True where the code's message quotes the error's own message as {reason}.
    reason_param: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        REGISTRY[cls.__name__] = cls

    def __init__(self, message: str = "", *, code: str | None = None, **params):
        super().__init__(message)
        if code is not None:
            self.code = code
        self.params = params

    def facts(self) -> dict:
        """The params the code's message needs (with {reason} where the class quotes its message)."""
        params = dict(getattr(self, "params", {}))
        if self.reason_param:
            params.setdefault("reason", str(self))
        return params

    @classmethod
    def rebuild(cls, name: str, message: str, kind_label: str, code: str | None, params: dict) -> "RigError":
        """The error named `name` again, from what crossed a wire: its class if the registry knows it (its own
        constructor is not called: StandBusy and others build their message from fields), else a RigError
        of the same kind."""
        known = REGISTRY.get(name)
        error_class = known if known is not None else RigError
        error = error_class.__new__(error_class)
        RigError.__init__(error, message, code=code, **dict(params or {}))
        if known is None:
            error.error_kind = ErrorKind.of_label(kind_label)
        return error


REGISTRY[RigError.__name__] = RigError


class InvalidInput(RigError, ValueError):
    """A value given by a person or a caller breaks a rule (a serial, an option, a stand not configured here).
    Still a ValueError: code written before the root catches it so."""


def kind_of(error: BaseException) -> ErrorKind:
    """The kind of any exception: a project error's own, else INTERNAL (an unexpected exception is a bug)."""
    return error.error_kind if isinstance(error, RigError) else ErrorKind.INTERNAL
