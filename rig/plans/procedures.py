"""Procedures: what a calibration measures and how it is judged, as versioned TOML data owned by QA.

A procedure names the calibration sequence, the verification sequences, the error model, the decision
limits, the samples per pose, the field reference and the release rule (ISO/IEC 17025 7.2: a validated
method; 7.8.6: the decision rule). An operator picks a procedure; nothing an operator sends can change
what it decides. A procedure is never edited in place: a change is a new version, and every run and
certificate records the name, the version and the SHA-256 of the text it followed.

Shipped procedures are the files in procedures/ (and folders in RIG_PROCEDURES_PATH); the database keeps
every version it has seen (rig.store.procedures), including versions QA adds over the API.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from rig.calibration.models import MODELS
from rig.calibration.procedure import CalibrationOptions
from rig.errors import RigError
from rig.plans import sequences
from rig.plans.sequencer_options import RELEASES, SequencerOptions, calibration_and_sequencer, fixable_names
from rig.plans.sequences import SequenceError
from rig.resources import data_dir

DEFAULT_PROCEDURE = "yan2017-production"
#: A name is a bare word: no path separator, no "..", no file suffix, so no request can point at a file.
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,99}$")
#: The fewest verification poses the fit does not use (the decision needs poses the fit never saw).
MIN_VERIFICATION_POSES = 9

#: Run options that decide a result: only a procedure sets them (an API request that sends one gets 403).
DECISION_OPTIONS = ("model", "verification", "qualification", "samples_per_pose", "g0", "max_inclination_error_deg",
                    "max_toolface_error_deg", "max_azimuth_error_deg", "outlier_threshold", "remeasure_outliers",
                    "field_nT", "dip_deg", "position_tolerance_deg", "dwell_s", "settle_attempts", "release",
                    "adaptive_sampling", "sampling_target_g", "samples_min", "samples_max")
#: Run options a procedure gives in its own keys and tables ([decision], [field_reference], verification...).
_PROCEDURE_OWN_OPTIONS = {"model", "verification", "qualification", "samples_per_pose", "g0", "release",
                          "max_inclination_error_deg", "max_toolface_error_deg", "max_azimuth_error_deg",
                          "field_nT", "dip_deg"}
#: Every run option a procedure may fix (the line's own, time_scale and probe_model, are not among them).
_FIXABLE_OPTIONS = frozenset(fixable_names())

_TOP_KEYS = {"name", "version", "description", "description_zh", "calibration", "verification", "model",
             "samples_per_pose", "g0", "release", "allow_unreferenced_stand", "block_on_out_of_control", "decision",
             "field_reference", "instructions"}
_DECISION_KEYS = {"max_inclination_error_deg", "max_toolface_error_deg", "max_azimuth_error_deg"}
_FIELD_KEYS = {"field_nT", "dip_deg"}
_INSTRUCTION_KEYS = {"pass", "fail", "pass_zh", "fail_zh"}


class ProcedureError(RigError, ValueError):
    """A procedure that cannot be used; the message names the procedure (or file) and what to fix."""
    code = "procedure_invalid"
    reason_param = True


@dataclass(frozen=True)
class Procedure:
    name: str
    version: int
    description: str
    calibration: str
    verification: tuple[str, ...]
    model: str
    samples_per_pose: int
    release: str
    allow_unreferenced_stand: bool
    block_on_out_of_control: bool
    decision: dict
    field_reference: dict | None
    instructions: dict
    #: sequencer knobs the procedure fixes beyond the fields above (SequencerOptions names, e.g. adaptive sampling)
    run_options: dict = field(default_factory=dict)
    #: the description in Chinese, shown in the Chinese UI (without one, the UI says what the procedure measures)
    description_zh: str = ""
    sha256: str = ""
    text: str = ""

    def options(self) -> dict:
        """The run options this procedure fixes (CalibrationOptions and SequencerOptions names)."""
        options = {"model": self.model, "verification": list(self.verification), "samples_per_pose": self.samples_per_pose,
                   "release": self.release, **self.decision, **self.run_options}
        if self.field_reference:
            options.update(self.field_reference)
        return options

    def reference(self) -> dict:
        """What a run and its certificate record of the procedure."""
        return {"name": self.name, "version": self.version, "sha256": self.sha256}

    def summary(self) -> dict:
        return {"name": self.name, "version": self.version, "sha256": self.sha256, "description": self.description,
                "description_zh": self.description_zh,
                "calibration": self.calibration, "verification": list(self.verification), "model": self.model,
                "release": self.release, "samples_per_pose": self.samples_per_pose, "decision": dict(self.decision),
                "field_reference": self.field_reference, "allow_unreferenced_stand": self.allow_unreferenced_stand,
                "block_on_out_of_control": self.block_on_out_of_control, "instructions": dict(self.instructions),
                "run_options": dict(self.run_options)}


def is_name(text: str) -> bool:
    """True for a bare procedure or sequence name (what an API request may send)."""
    return isinstance(text, str) and bool(NAME_PATTERN.fullmatch(text))


def search_path() -> list[Path]:
    """The shipped procedures/ (checkout or wheel), then the folders in RIG_PROCEDURES_PATH (os.pathsep separated)."""
    extra = [Path(p) for p in os.environ.get("RIG_PROCEDURES_PATH", "").split(os.pathsep) if p]
    return [data_dir("procedures"), *extra]


def shipped_files() -> list[Path]:
    """Every procedure file on the search path, in search order."""
    return [path for folder in search_path() if folder.is_dir() for path in sorted(folder.glob("*.toml"))]


def parse(content: bytes | str, origin: str = "<procedure>") -> Procedure:
    """Parse and check a procedure's text. Errors name the origin and the key."""
    raw = content.encode("utf-8") if isinstance(content, str) else bytes(content)
    return _parse_cached(raw, origin)


@functools.lru_cache(maxsize=64)
def _parse_cached(raw: bytes, origin: str) -> Procedure:
    try:
        text = raw.decode("utf-8")
        data = tomllib.loads(text)
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise ProcedureError(f"{origin}: not valid TOML: {error}") from None
    unknown = sorted(set(data) - _TOP_KEYS - (_FIXABLE_OPTIONS - _PROCEDURE_OWN_OPTIONS))
    if unknown:
        raise ProcedureError(f"{origin}: unknown key(s) {', '.join(unknown)}; a procedure has "
                             f"{', '.join(sorted(_TOP_KEYS))}")
    name = _required(data, "name", str, origin)
    if not is_name(name):
        raise ProcedureError(f"{origin}: name {name!r} must be letters, digits, '-' or '_' (at most 100)")
    version = _required(data, "version", int, origin)
    if isinstance(version, bool) or version < 1:
        raise ProcedureError(f"{origin}: version must be a whole number from 1 up, not {version!r}")
    calibration_name = _required(data, "calibration", str, origin)
    verification = data.get("verification", [])
    if isinstance(verification, str):
        verification = [verification]
    if not isinstance(verification, list) or not all(isinstance(v, str) for v in verification):
        raise ProcedureError(f"{origin}: verification must be a list of verification sequence names")
    model = data.get("model", "yan2017")
    if model not in MODELS:
        raise ProcedureError(f"{origin}: model {model!r} is not one of {', '.join(MODELS)}")
    samples = data.get("samples_per_pose", 64)
    if not isinstance(samples, int) or isinstance(samples, bool) or not 2 <= samples <= 2000:
        raise ProcedureError(f"{origin}: samples_per_pose must be a whole number from 2 to 2000, not {samples!r}")
    release = data.get("release", "automatic")
    if release not in RELEASES:
        raise ProcedureError(f"{origin}: release must be one of {', '.join(RELEASES)}, not {release!r}")
    decision = _table(data, "decision", _DECISION_KEYS, origin)
    for key in ("max_inclination_error_deg", "max_toolface_error_deg"):
        if key not in decision:
            raise ProcedureError(f"{origin}: [decision] needs {key}")
    for key, value in decision.items():
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0 < value <= 10:
            raise ProcedureError(f"{origin}: [decision] {key} must be a number of degrees above 0 and at most 10")
    decision = {key: float(value) for key, value in decision.items()}
    field_reference = _table(data, "field_reference", _FIELD_KEYS, origin) or None
    if field_reference is not None and set(field_reference) != _FIELD_KEYS:
        raise ProcedureError(f"{origin}: [field_reference] needs both field_nT and dip_deg")
    instructions = _table(data, "instructions", _INSTRUCTION_KEYS, origin)
    if not all(isinstance(v, str) for v in instructions.values()):
        raise ProcedureError(f"{origin}: [instructions] texts must be strings")
    run_options = {key: data[key] for key in data if key in _FIXABLE_OPTIONS and key not in _TOP_KEYS}
    if "g0" in data:
        run_options["g0"] = data["g0"]
    procedure = Procedure(
        name=name, version=version, description=str(data.get("description", "")),
        description_zh=str(data.get("description_zh", "")), calibration=calibration_name,
        verification=tuple(verification), model=model, samples_per_pose=samples, release=release,
        allow_unreferenced_stand=_bool(data, "allow_unreferenced_stand", origin),
        block_on_out_of_control=_bool(data, "block_on_out_of_control", origin), decision=decision,
        field_reference=field_reference, instructions=instructions, run_options=run_options,
        sha256=hashlib.sha256(raw).hexdigest(), text=text)
    _check_sequences(procedure, origin)
    _check_options(procedure, origin)
    return procedure


def _required(data: dict, key: str, kind: type, origin: str):
    value = data.get(key)
    if not isinstance(value, kind) or (kind is str and not value.strip()):
        raise ProcedureError(f"{origin}: needs {key!r} ({'a name' if kind is str else 'a whole number'})")
    return value


def _table(data: dict, key: str, allowed: set[str], origin: str) -> dict:
    table = data.get(key, {})
    if not isinstance(table, dict):
        raise ProcedureError(f"{origin}: {key} must be a table ([{key}])")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ProcedureError(f"{origin}: [{key}] has unknown key(s) {', '.join(unknown)}; it takes "
                             f"{', '.join(sorted(allowed))}")
    return dict(table)


def _bool(data: dict, key: str, origin: str) -> bool:
    value = data.get(key, False)
    if not isinstance(value, bool):
        raise ProcedureError(f"{origin}: {key} must be true or false")
    return value


def _check_sequences(procedure: Procedure, origin: str) -> None:
    """The sequences exist, have the right purpose, and the verification has enough poses the fit never saw."""
    try:
        calibration = sequences.load_named(procedure.calibration)
        verifications = [sequences.load_named(name) for name in procedure.verification]
    except SequenceError as error:
        raise ProcedureError(f"{origin}: {error}") from None
    if calibration.purpose != "calibration":
        raise ProcedureError(f"{origin}: calibration {procedure.calibration!r} is a {calibration.purpose} sequence")
    fitted = {(p.inclination_deg, p.toolface_deg, p.azimuth_deg) for p in calibration.poses}
    unseen = set()
    for sequence in verifications:
        if sequence.purpose != "verification":
            raise ProcedureError(f"{origin}: verification {sequence.name!r} is a {sequence.purpose} sequence")
        unseen |= {(p.inclination_deg, p.toolface_deg, p.azimuth_deg) for p in sequence.poses} - fitted
    if len(unseen) < MIN_VERIFICATION_POSES:
        raise ProcedureError(f"{origin}: the verification has {len(unseen)} poses the fit does not use; a procedure "
                             f"needs at least {MIN_VERIFICATION_POSES}, or the decision would judge the fit on its own "
                             "poses")


def _check_options(procedure: Procedure, origin: str) -> None:
    """Every value the procedure fixes passes the checks a run's options do (the same two types)."""
    try:
        calibration_and_sequencer(procedure.options())
    except (ValueError, TypeError) as error:
        raise ProcedureError(f"{origin}: {error}") from None


def overrides(procedure: Procedure, options: dict, sequence: str | None = None) -> dict:
    """The options (and calibration sequence) of a run that differ from what its procedure fixes.

    A run with overrides is an engineering run: its certificate says so and lists them.
    """
    fixed = procedure.options()
    changed = {}
    for key, value in options.items():
        if key in DECISION_OPTIONS or key in fixed:
            expected = fixed.get(key, _default_option(key))
            given = value
            if key == "verification":
                given, expected = _as_list(value), _as_list(expected)
            if _normalise(given) != _normalise(expected):
                changed[key] = value
    if sequence is not None and sequence != procedure.calibration:
        changed["sequence"] = sequence
    return changed


def _as_list(value) -> list:
    if isinstance(value, str):
        return [value] if value else []
    return list(value or [])


def _default_option(key: str):
    return {**CalibrationOptions().to_dict(), **SequencerOptions().to_dict()}.get(key)


def _normalise(value):
    if isinstance(value, str) and value == "":
        return []
    if isinstance(value, (list, tuple)):
        return [_normalise(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    return value
