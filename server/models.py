"""The API's request and response bodies (pydantic), so the OpenAPI schema says what each answer holds.

Rows from rig.store are passed through these models: fields not declared here stay in the database.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator
from pydantic_core import PydanticCustomError

Role = Literal["operator", "qa", "admin"]
RunStateName = Literal["queued", "running", "paused", "suspended", "awaiting_release", "aborted", "failed",
                       "rejected", "completed"]


class Health(BaseModel):
    status: Literal["ok", "degraded"] = Field(description="degraded: the run-engine process is restarting")
    version: str
    stands: int
    simulated: bool
    active_runs: int
    engine_pid: int | None = Field(default=None, description="process id of the runs' engine process")
    engine_restarts: int = Field(default=0, description="times the engine process ended and was started again")


# ----- people and machines -------------------------------------------------------------------------
class SignIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=100)
    password: str = Field(min_length=1, max_length=200)


class User(BaseModel):
    name: str
    role: Role
    full_name: str | None = Field(default=None, description="the printed name certificates use (None: the name)")
    created_at: str
    disabled: bool


class Me(BaseModel):
    name: str
    role: Role
    full_name: str | None = Field(default=None, description="the printed name certificates use (None: the name)")
    via: Literal["session", "token"]
    permissions: list[str]


class NewUser(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9._@-]+$")
    role: Role
    password: str | None = Field(default=None, min_length=10, max_length=200,
                                 description="at least 10 characters; omit to have one generated (returned once)")
    full_name: str | None = Field(default=None, max_length=64,
                                  description="the printed name certificates use, e.g. 'Olga Ivanova'")


class UserCreated(User):
    password: str = Field(description="shown once; only its hash is stored")


class UserUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")
    disabled: bool | None = Field(default=None, description="true ends the user's browser sessions for good")
    full_name: str | None = Field(default=None, max_length=64, description="the printed name; \"\" clears it")


class NewToken(BaseModel):
    model_config = ConfigDict(extra="forbid")
    label: str | None = Field(default=None, max_length=100)
    expires_days: int = Field(default=365, ge=1, le=3650, description="the token's lifetime in days")


class TokenInfo(BaseModel):
    id: int
    user: str
    kind: Literal["session", "bearer"] = Field(description="session: a browser sign-in; bearer: a machine token")
    label: str | None
    created_at: str
    expires_at: str
    revoked_at: str | None


class TokenCreated(TokenInfo):
    token: str = Field(description="shown once; only its sha256 is stored")


class AuditEntry(BaseModel):
    id: int
    at: str
    user: str | None
    action: str
    target: str | None
    detail: dict[str, Any]


# ----- stands, sequences, probes ---------------------------------------------------------------------
class Stand(BaseModel):
    id: str
    name: str
    model: str | None = None
    url: str | None = None
    reference_certificate: str | None = None
    reference_due_date: str | None = None
    reference_uncertainty_deg: float | None = None
    traceability: str | None = None
    overdue: bool = False
    active_run_id: int | None = None
    configured: bool = Field(description="this server can reach the stand (it is in its stations)")


class StandAngles(BaseModel):
    inclination_deg: float | None = None
    toolface_deg: float | None = None
    azimuth_deg: float | None = None


class LastPose(BaseModel):
    run_id: int
    pose_index: int
    position: int | None = None
    stage: str
    inclination_deg: float | None = None
    toolface_deg: float | None = None
    stand: StandAngles | None = None
    poses_total: int | None = None
    eta_s: float | None = None
    at: float | None = None


class StandStatus(BaseModel):
    stand_id: str
    name: str
    state: str = Field(description="idle, or the active run's state (running, paused, suspended, queued)")
    active_run_id: int | None
    run: dict[str, Any] | None = Field(default=None, description="the active run: probe, operator, progress")
    probe_serial_hint: str | None = Field(default=None, description="the serial of the probe mounted on the "
                                                                      "stand, where known (simulated stands)")
    overdue: bool
    reference_due_date: str | None
    last_pose: LastPose | None = None
    angles: StandAngles | None = Field(default=None, description="the stand's readback (polled while idle)")
    moving: bool | None = None
    alarms: list[str] = []
    reachable: bool | None = Field(default=None, description="None: not polled (a run owns the stand)")
    procedures: list[str] = Field(default_factory=list, description="the procedures an operator may run on this "
                                                                    "stand (its stations entry); empty: any")
    error: str | None = None


class StandUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str | None = Field(default=None, min_length=1, max_length=200)
    model: str | None = Field(default=None, max_length=200)
    reference_certificate: str | None = Field(default=None, max_length=200)
    reference_due_date: str | None = Field(default=None, pattern=r"^\d{4}-\d{2}-\d{2}$")
    reference_uncertainty_deg: float | None = Field(default=None, gt=0, le=10)
    traceability: str | None = Field(default=None, max_length=1000)


class SequenceSummary(BaseModel):
    name: str
    purpose: str
    poses: int
    description: str
    sha256: str


class SequencePose(BaseModel):
    position: int
    inclination_deg: float
    toolface_deg: float
    azimuth_deg: float


class SequenceDetail(SequenceSummary):
    source: str
    pose_list: list[SequencePose]


class Probe(BaseModel):
    serial: str
    model: str | None = None
    first_seen: str
    runs: int = 0
    certificates: int = 0


# ----- runs ------------------------------------------------------------------------------------------
class RunOptionsIn(BaseModel):
    """Run options in a request. Only `probe_model` is the operator's: every other one decides the result,
    so the procedure sets it and a request that sends it is refused (403, "set by the procedure").

    Unknown names are refused (422), never dropped: a run must not start without an option it was given.
    """

    model_config = ConfigDict(extra="forbid")

    probe_model: str | None = Field(default=None, max_length=100, description="the probe's model, for the record")
    model: str | None = Field(default=None, max_length=100, description="set by the procedure (403)")
    field_nT: float | None = Field(default=None, description="set by the procedure (403)")
    dip_deg: float | None = Field(default=None, description="set by the procedure (403)")
    max_azimuth_error_deg: float | None = Field(default=None, description="set by the procedure (403)")
    verification: str | list[str] | None = Field(default=None, description="set by the procedure (403)")
    qualification: bool | None = Field(default=None, description="set by the procedure (403)")
    samples_per_pose: int | None = Field(default=None, description="set by the procedure (403)")
    max_inclination_error_deg: float | None = Field(default=None, description="set by the procedure (403)")
    max_toolface_error_deg: float | None = Field(default=None, description="set by the procedure (403)")


PROBE_SERIAL_MAX_LENGTH = 64


def check_probe_serial(value: object) -> str:
    """The serial as scanned, without surrounding blanks (a scanner's Enter); refused, never cut, when it is
    empty, longer than 64 characters or has a control character (422, code probe_serial_invalid)."""
    if not isinstance(value, str):
        raise PydanticCustomError("probe_serial_invalid", "the probe serial is not text", {"problem": "empty"})
    serial = value.strip()
    if not serial:
        raise PydanticCustomError("probe_serial_invalid", "the probe serial is empty", {"problem": "empty"})
    if len(serial) > PROBE_SERIAL_MAX_LENGTH:
        raise PydanticCustomError("probe_serial_invalid", "the probe serial has {length} characters, more than 64",
                                  {"problem": "too_long", "length": len(serial)})
    if not serial.isprintable():
        raise PydanticCustomError("probe_serial_invalid", "the probe serial has a character that is not printable",
                                  {"problem": "control"})
    return serial


class RunStart(BaseModel):
    model_config = ConfigDict(extra="forbid")

    stand_id: str = Field(min_length=1, max_length=100)
    probe_serial: str = Field(min_length=1, max_length=PROBE_SERIAL_MAX_LENGTH,
                              description="as scanned from the probe's label: at most 64 printable characters "
                                          "(surrounding blanks are dropped; longer serials are refused, never cut)")
    procedure: str | None = Field(default=None, min_length=1, max_length=100,
                                  description="the procedure to follow (GET /api/procedures); default "
                                              "yan2017-production, or the one whose calibration is `sequence`")
    sequence: str | None = Field(default=None, min_length=1, max_length=100,
                                 description="a calibration sequence: picks the procedure that uses it")
    operator: str | None = Field(default=None, max_length=100,
                                 description="must be the signed-in user if given (the certificate names them)")
    options: RunOptionsIn | None = None

    _serial = field_validator("probe_serial", mode="before")(check_probe_serial)


class RunRelease(BaseModel):
    model_config = ConfigDict(extra="forbid")

    comment: str | None = Field(default=None, max_length=1000, description="goes into the record")


class RunReject(BaseModel):
    model_config = ConfigDict(extra="forbid")

    reason: str = Field(min_length=3, max_length=1000, description="why the run is rejected: goes into the record")


class ProcedureRef(BaseModel):
    name: str
    version: int
    sha256: str
    overrides: dict[str, Any] = {}


class RunStarted(BaseModel):
    id: int
    state: RunStateName


class AbortRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    reason: str | None = Field(default=None, max_length=1000,
                               description="why the run is aborted: goes into the run's journal and the audit")


class RunCommandResult(BaseModel):
    id: int
    state: str = Field(description="the run's state now, or the transition under way (pausing, aborting)")


class Run(BaseModel):
    id: int
    stand_id: str
    probe_serial: str
    procedure_name: str | None = None
    procedure_version: int | None = None
    sequence_name: str
    model: str
    operator: str
    created_at: str
    state: RunStateName | None
    reason: str | None = None
    state_at: str | None = None
    poses_done: int
    poses_total: int | None = None
    holds_stand: bool
    reason_message: str | None = Field(default=None, description="the reason said for people, in the caller's "
                                                                  "language (no device URLs or program names)")


class PlannedPoseOut(BaseModel):
    index: int
    phase: str
    position: int
    inclination_deg: float
    toolface_deg: float


class Reading(BaseModel):
    pose_index: int
    attempt: int
    position: int | None = None
    inclination_deg: float
    toolface_deg: float
    stand_inclination_deg: float | None = None
    stand_toolface_deg: float | None = None
    ax: float
    ay: float
    az: float
    ax_std: float | None = None
    ay_std: float | None = None
    az_std: float | None = None
    at: str


class CertificateSummary(BaseModel):
    id: int
    number: str
    run_id: int | None = None
    probe_serial: str
    stand_id: str | None = None
    issued_at: str
    result: Literal["pass", "fail"]
    status: Literal["valid", "superseded", "revoked"]
    supersedes: int | None = None
    supersede_reason: str | None = None
    supersedes_number: str | None = Field(default=None, description="number of the certificate this one supersedes")
    superseded_by: int | None = None
    superseded_by_number: str | None = Field(default=None, description="number of the certificate superseding it")
    revoked_at: str | None = None
    revoked_by: str | None = None
    revoke_reason: str | None = None


class RunDetail(Run):
    options: dict[str, Any]
    procedure: ProcedureRef | None = Field(default=None, description="the procedure the run follows (None: an "
                                                                     "engineering run of the runner alone)")
    operator_user: str | None = Field(default=None, description="the signed-in user who started it")
    instructions: dict[str, str] = Field(default_factory=dict, description="the procedure's texts: what the "
                                                                           "operator does after a pass or a fail")
    plan: list[PlannedPoseOut]
    readings: list[Reading] = Field(description="the latest attempt of each measured pose: what the fit used")
    superseded_readings: list[Reading] = Field(
        default_factory=list, description="earlier attempts of poses measured again because the fit flagged them as "
                                          "outliers (attempt 1 where `readings` holds attempt 2), kept for the record")
    certificates: list[CertificateSummary]
    remaining_s: float | None = Field(
        None, description="wall seconds left until the run ends: the plan's remaining poses by the stand's motion "
                          "model (each axis' speed and acceleration), dwell, settle and sampling, scaled by this run's "
                          "measured pose times; null while paused or suspended, or when the run failed or was "
                          "aborted; 0 once completed")


# ----- certificates ------------------------------------------------------------------------------------
class CertificateDetail(CertificateSummary):
    certificate: dict[str, Any] = Field(description="the signed certificate exactly as issued "
                                                    "(docs/certificate-schema.md)")


class Reason(BaseModel):
    model_config = ConfigDict(extra="forbid")

    reason: str = Field(min_length=3, max_length=1000, description="why: goes into the record")


class Reissued(BaseModel):
    id: int
    number: str
    supersedes: int


class Revoked(BaseModel):
    id: int
    revocation_id: int
    status: Literal["revoked"]


class Verification(BaseModel):
    id: int
    number: str
    valid_signature: bool
    trusted_key: bool
    reason: str
    status: Literal["valid", "superseded", "revoked"]


# ----- procedures ----------------------------------------------------------------------------------------
class ProcedureSummary(BaseModel):
    name: str
    version: int
    sha256: str
    description: str | None = None
    description_zh: str | None = Field(default=None, description="the description in Chinese, where the "
                                                                 "procedure gives one")
    calibration: str | None = None
    verification: list[str] = []
    model: str | None = None
    release: Literal["automatic", "qa"] | None = None
    samples_per_pose: int | None = None
    decision: dict[str, float] = {}
    field_reference: dict[str, float] | None = None
    allow_unreferenced_stand: bool = False
    block_on_out_of_control: bool = False
    instructions: dict[str, str] = {}
    run_options: dict[str, Any] = {}
    versions: int | None = None
    source: str | None = None
    created_by: str | None = None
    created_at: str | None = None
    problem: str | None = Field(default=None, description="why it cannot be used now (a sequence it names is gone)")


class ProcedureVersion(BaseModel):
    name: str
    version: int
    sha256: str
    source: str
    created_by: str
    created_at: str


class ProcedureDetail(ProcedureSummary):
    toml: str = Field(description="the procedure's text exactly as hashed")
    versions: list[ProcedureVersion]  # type: ignore[assignment]


class NewProcedure(BaseModel):
    model_config = ConfigDict(extra="forbid")

    toml: str = Field(min_length=1, max_length=100_000, description="the procedure file's text (TOML)")
class FileVerification(BaseModel):
    """POST /api/certificates/verify: the verdict on a certificate file, as `rig certificates verify` gives it."""

    valid: bool = Field(description="intact and signed by a key this installation trusts")
    intact: bool = Field(description="the signature matches the content (nothing was changed after signing)")
    trusted: bool = Field(description="the key that signed it is trusted here (a retired key: signed before its "
                                      "retirement)")
    key_id: str | None = Field(description="sha256 of the signing public key, when the signature block has one")
    reason: str
