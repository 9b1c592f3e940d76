"""Which procedure a run request follows, and whether the stand may run it: the checks before a run exists.

A request names a procedure (or a calibration sequence that picks one) by a bare name only: anything
else is "unknown", whether or not a file of that name exists, so no answer describes the server's files.
"""

from __future__ import annotations

from server.errors import ApiError

from rig.plans import procedures as procedure_files
from rig.plans.procedures import DEFAULT_PROCEDURE, Procedure
from rig.runner.stations import has_reference_record
from rig.store import NotFound, get_stand, get_user
from rig.store.procedures import get_procedure, list_procedures
from rig.store.trend import stand_blocked


def choose_procedure(db, procedure: str | None, sequence: str | None) -> Procedure:
    """The procedure by name; else the one whose calibration is `sequence`; else the default."""
    if procedure is not None:
        found = _named(db, procedure)
        if sequence is not None and sequence != found.calibration:
            raise ApiError(422, "procedure_sequence_mismatch", procedure=found.name, calibration=found.calibration,
                           sequence=_shown(sequence))
        return found
    if sequence is None:
        return _named(db, DEFAULT_PROCEDURE)
    if not procedure_files.is_name(sequence):
        raise ApiError(422, "unknown_sequence", name=NOT_A_NAME)
    using = [row["name"] for row in list_procedures(db) if row.get("calibration") == sequence]
    if not using:
        raise ApiError(422, "unknown_sequence", name=_shown(sequence))
    if DEFAULT_PROCEDURE in using or len(using) == 1:
        return _named(db, DEFAULT_PROCEDURE if DEFAULT_PROCEDURE in using else using[0])
    raise ApiError(422, "procedure_ambiguous", sequence=sequence, procedures=using)


#: How a name that is not a bare name is shown back: never echoed, so no answer reflects a path.
NOT_A_NAME = "(not a name: letters, digits, '-' and '_' only)"


def _named(db, name: str) -> Procedure:
    if not procedure_files.is_name(name):
        raise ApiError(422, "unknown_procedure", name=NOT_A_NAME)
    try:
        return get_procedure(db, name)
    except NotFound:
        raise ApiError(422, "unknown_procedure", name=_shown(name)) from None


def _shown(text: str) -> str:
    """A name from a request as it may be echoed: printable, short."""
    cleaned = "".join(ch if ch.isprintable() else "?" for ch in str(text))[:64]
    return repr(cleaned)


def check_stand_for(db, stand_id: str, procedure: Procedure, allowed: tuple[str, ...] = ()) -> None:
    """Refuse a stand the procedure may not use: no reference calibration on record (unless allowed), or a
    stand whose control chart is out of control and not yet acknowledged by QA (when the procedure says so), or
    a procedure the stand's stations entry does not list (``allowed``; empty: any)."""
    if allowed and procedure.name not in allowed:
        raise ApiError(409, "procedure_not_allowed_on_stand", stand=stand_id, procedure=procedure.name,
                       procedures=list(allowed))
    if not procedure.allow_unreferenced_stand and not has_reference_record(get_stand(db, stand_id)):
        raise ApiError(409, "stand_unreferenced", stand=stand_id, procedure=procedure.name)
    if procedure.block_on_out_of_control:
        blocked = stand_blocked(db, stand_id)
        if blocked:
            raise ApiError(409, "stand_out_of_control", stand=stand_id, procedure=procedure.name, reason=blocked)


def printed_name(db, user: str) -> str:
    """The name a certificate prints for a signed-in user: their full name where one is recorded."""
    try:
        row = get_user(db, user)
    except NotFound:
        return user
    return (row.get("full_name") or "").strip() or user


def instructions_of(db, run: dict) -> dict:
    """The run's procedure's texts for the operator (what to do after a pass or a fail), where it has one."""
    reference = run.get("procedure")
    if not reference:
        return {}
    try:
        return dict(get_procedure(db, reference["name"], reference["version"]).instructions)
    except (NotFound, ValueError):
        return {}
