"""A run's states and what may happen in each: the one table that the engine (pause, resume, abort), the
store (append_event), the schema (its CHECK and trigger) and the API (state filters, release) consult.

Why in the store: the journal refuses a state the table does not allow, and the store may not import the
runner; the runner and the API sit above it and read the same table. docs/runner.md draws it.
"""

from __future__ import annotations

from rig.errors import ErrorKind, RigError

#: state -> the states the journal accepts after it. Every active state may go to any other (a crash,
#: a pause or a refused write can come between any two steps; a run resumed after a crash journals
#: "running" again), never back to queued; a terminal state takes none.
NEXT_STATES: dict[str, tuple[str, ...]] = {
    "queued": ("running", "paused", "suspended", "awaiting_release", "aborted", "failed", "completed"),
    "running": ("running", "paused", "suspended", "awaiting_release", "aborted", "failed", "completed"),
    "paused": ("running", "paused", "suspended", "awaiting_release", "aborted", "failed", "completed"),
    "suspended": ("running", "paused", "suspended", "awaiting_release", "aborted", "failed", "completed"),
    "awaiting_release": ("completed", "rejected"),   # QA's release or rejection
    "aborted": (),
    "failed": (),
    "rejected": (),
    "completed": (),
}

#: operation -> the states in which an operator (pause, resume, abort) or QA (release, reject) may ask for it.
OPERATIONS: dict[str, tuple[str, ...]] = {
    "pause": ("queued", "running", "suspended"),
    "resume": ("queued", "running", "paused", "suspended"),
    "abort": ("queued", "running", "paused", "suspended"),
    "release": ("awaiting_release",),
    "reject": ("awaiting_release",),
}

RUN_STATES = tuple(NEXT_STATES)
TERMINAL_STATES = tuple(state for state, following in NEXT_STATES.items() if not following)
#: States in which the run's thread works (or will, after a crash): it holds its stand.
ACTIVE_STATES = tuple(state for state in RUN_STATES if "running" in NEXT_STATES[state])
#: States in which a run holds no stand: the probe is off the stand (awaiting_release waits for QA, not for it).
STANDLESS_STATES = tuple(state for state in RUN_STATES if state not in ACTIVE_STATES)


class InvalidTransition(RigError, ValueError):
    """The command does not apply to the run's state (pause a completed run, release a running one, say)."""
    error_kind = ErrorKind.CONFLICT
    code = "conflict"

    def __init__(self, message: str, *, run_id: int | None = None, state: str | None = None):
        if run_id is None or state is None:
            super().__init__(message)
        else:
            super().__init__(message, code="run_state_conflict", run_id=run_id, state=state)


def _either(states: tuple[str, ...]) -> str:
    return ", ".join(states[:-1]) + " or " + states[-1] if len(states) > 1 else states[0]


#: What the refusal of each operation says (the CLI prints it; the API words run_state_conflict itself).
_REFUSALS = {
    "pause": "run {run_id} is {state}; only a " + _either(OPERATIONS["pause"]) + " run can be paused",
    "resume": "run {run_id} is {state}; it cannot be resumed",
    "abort": "run {run_id} is already {state}",
    "release": "run {run_id} is {state}; only a run awaiting release can be released or rejected",
    "reject": "run {run_id} is {state}; only a run awaiting release can be released or rejected",
}


def allows(state: str, operation: str) -> bool:
    return state in OPERATIONS[operation]


def check_operation(run_id: int, state: str, operation: str) -> None:
    """Raise InvalidTransition unless `operation` applies to a run in `state`."""
    if not allows(state, operation):
        hint = "; QA releases or rejects it" if operation == "abort" and allows(state, "release") else ""
        raise InvalidTransition(_REFUSALS[operation].format(run_id=run_id, state=state) + hint,
                                run_id=run_id, state=state)


def check_next_state(run_id: int, current: str, state: str) -> None:
    """Raise InvalidTransition unless the journal may record `state` after `current`."""
    if state not in NEXT_STATES[current]:
        raise InvalidTransition(f"run {run_id} is {current}; it cannot become {state}", run_id=run_id, state=current)
