"""The API's request and response bodies (pydantic), so the OpenAPI schema says what each answer holds.

Rows from rig.store are passed through these models: fields not declared here stay in the database.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

Role = Literal["operator", "qa", "admin"]
RunStateName = Literal["queued", "running", "paused", "suspended", "aborted", "failed", "completed"]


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
    name: str = Field(min_length=1, max_length=100)
    password: str = Field(min_length=1, max_length=200)


class User(BaseModel):
    name: str
    role: Role
    created_at: str
    disabled: bool


class Me(BaseModel):
    name: str
    role: Role
    via: Literal["session", "token"]
    permissions: list[str]


class NewUser(BaseModel):
    name: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9._@-]+$")
    role: Role
    password: str | None = Field(default=None, min_length=8, max_length=200,
                                 description="omit to have one generated (returned once)")


class UserCreated(User):
    password: str = Field(description="shown once; only its hash is stored")


class UserUpdate(BaseModel):
    disabled: bool


class NewToken(BaseModel):
    label: str | None = Field(default=None, max_length=100)


class TokenInfo(BaseModel):
    id: int
    user: str
    label: str | None
    created_at: str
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
    error: str | None = None


class StandUpdate(BaseModel):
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
    """The run options an operator may choose (docs/runner.md); the rest are the line's defaults.

    Unknown names are refused (422), never dropped: a run must not start without an option it was given.
    """

    model_config = ConfigDict(extra="forbid")

    model: Literal["yan2017", "linear12", "linear6"] | None = Field(default=None, description="error model")
    field_nT: float | None = Field(default=None, gt=1000, lt=100000,
                                   description="the site's total field, nT; with dip_deg the magnetometer is calibrated")
    dip_deg: float | None = Field(default=None, gt=-90, lt=90, description="the site's magnetic dip, degrees")
    max_azimuth_error_deg: float | None = Field(default=None, gt=0, le=10)
    probe_model: str | None = Field(default=None, max_length=100)

    verification: str | None = Field(default=None, max_length=100,
                                     description="verification sequence, '' for none")
    qualification: bool | None = Field(default=None, description="verify over the Fig. 4 sweeps")
    samples_per_pose: int | None = Field(default=None, ge=2, le=2000)
    max_inclination_error_deg: float | None = Field(default=None, gt=0, le=10)
    max_toolface_error_deg: float | None = Field(default=None, gt=0, le=10)


class RunStart(BaseModel):
    stand_id: str = Field(min_length=1, max_length=100)
    probe_serial: str = Field(min_length=1, max_length=64, description="as scanned from the probe's label")
    sequence: str = Field(default="yan2017-36", min_length=1, max_length=100)
    operator: str | None = Field(default=None, max_length=100,
                                 description="who runs it; defaults to the signed-in user")
    options: RunOptionsIn | None = None


class RunStarted(BaseModel):
    id: int
    state: RunStateName


class RunCommandResult(BaseModel):
    id: int
    state: str = Field(description="the run's state now, or the transition under way (pausing, aborting)")


class Run(BaseModel):
    id: int
    stand_id: str
    probe_serial: str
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
    plan: list[PlannedPoseOut]
    readings: list[Reading] = Field(description="the latest attempt of each measured pose: what the fit used")
    superseded_readings: list[Reading] = Field(
        default_factory=list, description="earlier attempts of poses measured again because the fit flagged them as "
                                          "outliers (attempt 1 where `readings` holds attempt 2), kept for the record")
    certificates: list[CertificateSummary]


# ----- certificates ------------------------------------------------------------------------------------
class CertificateDetail(CertificateSummary):
    certificate: dict[str, Any] = Field(description="the signed certificate exactly as issued "
                                                    "(docs/certificate-schema.md)")


class Reason(BaseModel):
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
