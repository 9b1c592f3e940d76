"""The error of a run command that its run's state does not allow (kept apart so finish and engine share it)."""

from rig.errors import ErrorKind, RigError


class InvalidTransition(RigError, ValueError):
    """The command does not apply to the run's state (pause a completed run, release a running one, say)."""
    error_kind = ErrorKind.CONFLICT
    code = "conflict"

    def __init__(self, message: str, *, run_id: int | None = None, state: str | None = None):
        if run_id is None or state is None:
            super().__init__(message)
        else:
            super().__init__(message, code="run_state_conflict", run_id=run_id, state=state)
