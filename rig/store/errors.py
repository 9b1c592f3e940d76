"""Errors of the store: each message says what is wrong and what to do."""

from __future__ import annotations

from rig.errors import ErrorKind, RigError


class StoreError(RigError):
    """Base class of every error that rig.store raises on purpose (raised itself: a name already taken)."""
    error_kind = ErrorKind.CONFLICT


class SchemaTooNew(StoreError):
    """The database was made by a newer rig than this one."""
    error_kind = ErrorKind.UNAVAILABLE
    code = "database_too_new"


class NotFound(StoreError, LookupError):
    """A stand, run, certificate or user that does not exist; its code names which (run_not_found...)."""
    error_kind = ErrorKind.NOT_FOUND
    code = "not_found"


class StandBusy(StoreError):
    """The stand already has an active run (one run per stand at a time, enforced by the database)."""
    error_kind = ErrorKind.BUSY
    code = "stand_busy"

    def __init__(self, stand_id: str, run_id: int | None):
        self.stand_id = stand_id
        self.run_id = run_id
        held = f"run {run_id}" if run_id is not None else "another run"
        super().__init__(
            f"stand {stand_id!r} is busy with {held}; wait for it to finish, or abort it "
            f"(`rig runs abort {run_id}`) before starting another",
            stand=stand_id, **({} if run_id is None else {"run_id": run_id}),
        )


class StandCalibrationOverdue(StoreError):
    """The stand's own reference calibration is past its due date: it may not calibrate probes."""
    code = "stand_calibration_overdue"

    def __init__(self, stand_id: str, due_date: str):
        self.stand_id = stand_id
        self.due_date = due_date
        super().__init__(
            f"stand {stand_id!r}: its own calibration was due on {due_date}; have the stand recalibrated and "
            "record the new reference certificate and due date (upsert_stand) before starting a run",
            stand=stand_id, due_date=due_date,
        )


class RunFinished(StoreError):
    """A state change or reading for a run that has already reached a terminal state."""
    code = "run_finished"


class DuplicateReading(StoreError):
    """A reading for a (run, pose, attempt) that is already committed: it would be measured twice."""


class CertificateConflict(StoreError):
    """A certificate that cannot be stored as given (number taken, predecessor already superseded...)."""
    code = "certificate_conflict"
    reason_param = True
