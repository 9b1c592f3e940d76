"""What a certificate says: the body dict, built from a run's facts (schema: docs/certificate-schema.md).

The body holds what ISO/IEC 17025 §7.8.2 and §7.8.4 ask of a calibration certificate where it
applies (item, stand and traceability, method, dates, operator, conditions, results with units and
uncertainty, decision rule, authorisation) and enough to recompute it: the raw readings, the
coefficient file with standard errors, the residuals, the model and sequence with versions and a
hash, and the software version. It is plain JSON (no NaN: a missing number is null), so the
signature over its canonical form (signing.py) survives a round trip through any JSON tool.
"""

from __future__ import annotations

import math
from datetime import datetime, timezone

from rig import __version__
from rig.calibration.readings import VALUE_COLUMNS, PoseReading
from rig.errors import RigError
from rig.json_values import plain

CERTIFICATE_FORMAT = "rig-certificate"
#: 2: the signature covers its own block (signed_at, key_id...) too, and numbers are CODE-YYYY-NNNNNN.
CERTIFICATE_FORMAT_VERSION = 2
#: The stand's attitude accuracy when its record does not say (TX-3S: ≤ ±0.05°).
DEFAULT_STAND_ACCURACY_DEG = 0.05
COVERAGE_FACTOR = 2.0
TITLE = "Calibration certificate: triaxial accelerometer of a borehole survey probe"
UNCERTAINTY_METHOD = (
    "GUM (JCGM 100): u_c = sqrt(u_v^2 + u_s^2), U = k*u_c with k = 2 (about 95 % coverage). u_v is the RMS "
    "angle error over the verification poses (type A: probe noise, residual model error and the stand's "
    "pose error as they appear at poses the fit did not see); u_s = a/sqrt(3) is the stand's attitude "
    "accuracy ±a taken as a rectangular distribution (type B). Counting the stand's error in both terms "
    "errs on the safe side."
)
DEFAULT_STATEMENTS = [
    "The results relate only to the item calibrated, as received, under the conditions stated.",
    "This certificate shall not be reproduced except in full. Its signature covers the JSON form; "
    "the PDF is a rendering of it.",
]


class CertificateContentError(RigError, ValueError):
    """Facts that cannot make a certificate; the message says which and what to do."""
    code = "certificate_invalid"
    reason_param = True


def expanded_uncertainty_deg(rms_error_deg: float | None, stand_accuracy_deg: float = DEFAULT_STAND_ACCURACY_DEG,
                             k: float = COVERAGE_FACTOR) -> dict:
    """Expanded uncertainty of an angle: U = k·sqrt(rms² + (a/√3)²), with its parts (see UNCERTAINTY_METHOD)."""
    stand_u = stand_accuracy_deg / math.sqrt(3.0)
    if rms_error_deg is None:
        return {"expanded_deg": None, "coverage_factor": k, "standard_deg": None,
                "verification_rms_deg": None, "stand_standard_deg": stand_u,
                "note": "not evaluated: the run has no verification of this angle"}
    combined = math.hypot(rms_error_deg, stand_u)
    return {"expanded_deg": k * combined, "coverage_factor": k, "standard_deg": combined,
            "verification_rms_deg": rms_error_deg, "stand_standard_deg": stand_u}


def _pose_reading(reading: PoseReading | dict) -> PoseReading:
    return reading if isinstance(reading, PoseReading) else PoseReading.from_row(reading)


def certificate_reading(row: PoseReading | dict, include_raw_samples: bool = True) -> dict:
    """One pose reading as the certificate lists it (from a PoseReading, a pose_readings row or any dict like it):
    its value columns, its phase, and its raw samples."""
    reading = _pose_reading(row)
    entry = {**reading.values(VALUE_COLUMNS), "phase": reading.phase_name}
    if include_raw_samples:
        entry["raw_samples"] = reading.raw_samples
    return entry


def _measured_order(readings: list[PoseReading]) -> list[list[int]]:
    """[pose_index, attempt] of the readings in the order they were measured (by their time): a travel-ordered
    or designed sequence, and any pose measured again, are on the record as the stand did them."""
    timed = sorted(readings, key=lambda r: (r.at or "", r.pose_index or 0, r.attempt or 1))
    return [[int(r.pose_index or 0), int(r.attempt or 1)] for r in timed]


def _conditions(readings: list[PoseReading], extra: dict | None) -> dict:
    temperatures = [r.temperature_c for r in readings if r.temperature_c is not None]
    conditions = {
        "temperature_c": None if not temperatures else {
            "mean": sum(temperatures) / len(temperatures), "min": min(temperatures), "max": max(temperatures),
            "readings": len(temperatures), "source": "the probe's temperature sensor at each pose"},
    }
    conditions.update(extra or {})
    return conditions


def _residuals(solution: dict) -> dict:
    diagnostics = solution.get("diagnostics") or {}
    axes = diagnostics.get("axes") or {}
    positions = diagnostics.get("positions") or []
    rows = []
    if axes:
        length = len(next(iter(axes.values())).get("residuals", []))
        for i in range(length):
            rows.append({"pose_index": i, "position": positions[i] if i < len(positions) else None,
                         **{axis: axes[axis]["residuals"][i] for axis in ("x", "y", "z") if axis in axes}})
    return {
        "unit": diagnostics.get("residual_unit", solution.get("unit")),
        "definition": "measured − model(true) of the fit, per axis, at each calibration pose",
        "rms": {axis: axes[axis].get("rms_residual") for axis in axes},
        "poses": rows,
        "outliers": diagnostics.get("outliers", []),
        **({"spread": diagnostics["residual_spread"]} if diagnostics.get("residual_spread") else {}),
    }


def _validity(solution: dict, conditions: dict) -> dict:
    """The temperature range the calibration holds for, and why: the compensated range where the
    coefficients carry temperature terms, else the range the probe was at while it was calibrated."""
    terms = solution.get("temperature")
    if terms:
        low, high = terms["valid_range_c"]
        return {"temperature_range_c": [low, high],
                "basis": f"temperature compensated ({terms.get('model')}, T0 {terms.get('reference_temperature_c')} °C) "
                         "over the calibration temperatures; correction refuses readings outside this range"}
    measured = conditions.get("temperature_c")
    if not measured:
        return {"temperature_range_c": None,
                "basis": "not temperature compensated, and the probe reported no temperature"}
    return {"temperature_range_c": [measured["min"], measured["max"]],
            "basis": "not temperature compensated: the results hold at the temperatures of the calibration"}


def _procedure(run: dict) -> dict | None:
    procedure = run.get("procedure")
    return None if not procedure else {key: procedure.get(key) for key in ("name", "version", "sha256")}


def _engineering_run(run: dict) -> dict | None:
    """Why this certificate is not a production procedure's: no procedure, or one overridden (CLI runs)."""
    procedure = run.get("procedure")
    if not procedure:
        return {"note": "engineering run: no procedure", "overrides": {}}
    if procedure.get("overrides"):
        return {"note": "engineering run: procedure overridden", "overrides": dict(procedure["overrides"])}
    return None


def _day(timestamp: str | None) -> str | None:
    return None if not timestamp else str(timestamp)[:10]


def build(*, number: str, run: dict, stand: dict, solution: dict, readings: list[PoseReading | dict],
          verification: dict | None, authorised_by: str | dict, issued_at: str | None = None,
          probe_model: str | None = None, laboratory: dict | None = None, supersedes: dict | None = None,
          result: str | None = None, conditions: dict | None = None, include_raw_samples: bool = True,
          statements: list[str] | None = None) -> dict:
    """The certificate body (unsigned) for one finished run.

    run: a get_run() dict (id, probe_serial, sequence_name, sequence_sha256, model, operator,
    created_at, software_version, options); stand: a stands row; solution: Solution.to_dict();
    readings: the committed pose readings; verification: the runner's verification dict (or None,
    then ``result`` must be given); supersedes: {"id", "number", "reason"} for a reissue.
    """
    if not number:
        raise CertificateContentError("a certificate needs its number; take it from next_certificate_number")
    if not solution or solution.get("format") != "rig-coefficients":
        raise CertificateContentError("solution must be Solution.to_dict() (format 'rig-coefficients')")
    if not readings:
        raise CertificateContentError("a certificate needs the run's readings; the run has none committed")
    readings = [_pose_reading(r) for r in readings]
    if verification is not None:
        verified = verification.get("result")
        if result is not None and result != verified:
            raise CertificateContentError(f"result {result!r} contradicts the verification's {verified!r}")
        result = verified
    if result not in ("pass", "fail"):
        raise CertificateContentError("the result must be 'pass' or 'fail' (give the verification, or result=)")
    if supersedes is not None and not (supersedes.get("id") and supersedes.get("reason")):
        raise CertificateContentError("a reissue must name the certificate it supersedes (id, number) and why")
    issued_at = issued_at or datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    authoriser = {"name": authorised_by} if isinstance(authorised_by, str) else dict(authorised_by)
    authoriser.setdefault("at", issued_at)
    stand_accuracy = stand.get("reference_uncertainty_deg") or DEFAULT_STAND_ACCURACY_DEG
    unreferenced = not str(stand.get("reference_certificate") or "").strip()  # rig.runner.stations.has_reference_record
    accuracy_source = (f"assumed: the stand has no reference record (no reference certificate), so its stand "
                       f"record's accuracy is used (default ±{DEFAULT_STAND_ACCURACY_DEG:g}°, a TX-3S-class stand), "
                       "not a calibrated value") if unreferenced else "the stand's reference record"
    times = [r.at for r in readings if r.at]
    decision_rule = (verification or {}).get("decision_rule") or {
        "text": "no verification poses were measured: the result is the runner's decision (see result_basis)"}
    body = {
        "format": CERTIFICATE_FORMAT,
        "format_version": CERTIFICATE_FORMAT_VERSION,
        "title": TITLE,
        "number": number,
        "probe_serial": run["probe_serial"],
        "result": result,
        "issued_at": issued_at,
        "calibration_date": _day(max(times) if times else run.get("created_at")),
        "laboratory": laboratory or {"name": "(laboratory name not set)", "address": "(laboratory address not set)",
                                      "code": number.split("-")[0]},
        "item": {"probe_serial": run["probe_serial"], "model": probe_model,
                 "description": "triaxial MEMS accelerometer of a measurement-while-drilling survey probe"},
        "stand": {
            "id": stand["id"], "name": stand.get("name"), "model": stand.get("model"),
            "reference_certificate": stand.get("reference_certificate"),
            "reference_due_date": stand.get("reference_due_date"),
            # which of the stand's reference calibrations (its stand_references row) this certificate used
            "reference_id": stand.get("reference_id"), "reference_recorded_at": stand.get("reference_recorded_at"),
            "attitude_accuracy_deg": stand_accuracy,
            "attitude_accuracy_source": accuracy_source,
            **({"reference": "none"} if unreferenced else {}),
            "traceability": stand.get("traceability") or (
                "the stand's attitude is traceable through its own calibration certificate "
                f"{stand.get('reference_certificate') or '(not recorded)'}"),
        },
        "method": {
            "procedure": ("the probe is rolled through the sequence's poses on the stand; at each pose the mean of "
                          "the accelerometer samples is recorded; the error model's coefficients are fitted by "
                          "least squares (YAN 2017, eq. 5); the corrected angles are then verified at poses "
                          "the fit did not use"),
            "model": solution.get("model"), "model_version": solution.get("model_version"),
            "model_description": solution.get("model_description"),
            "sequence_name": run.get("sequence_name"), "sequence_sha256": run.get("sequence_sha256"),
            "verification_sequence": (verification or {}).get("sequence"),
            "software": "rig", "software_version": run.get("software_version") or __version__,
            "certificate_software_version": __version__,
            "reference": "YAN Bin, Coal Geology & Exploration 45(4) 144-148, 2017",
        },
        "run": {"id": run.get("id", run.get("run_id")), "created_at": run.get("created_at"),
                "first_reading_at": min(times) if times else None, "last_reading_at": max(times) if times else None,
                "measured_order": _measured_order(readings), "options": run.get("options") or {}},
        "operator": run.get("operator"),
        "operator_user": run.get("operator_user"),
        "procedure": _procedure(run),
        "engineering_run": _engineering_run(run),
        "authorised_by": authoriser,
        "conditions": _conditions(readings, conditions),
        "units": {"angles": "deg", "acceleration": solution.get("unit", "g"), "g0": solution.get("g0"),
                  "temperature": "degC"},
        "coefficients": solution,
        "residuals": _residuals(solution),
        "readings": [certificate_reading(r, include_raw_samples) for r in readings],
        "verification": verification,
        "uncertainty": {
            "inclination": expanded_uncertainty_deg(
                ((verification or {}).get("inclination_error_deg") or {}).get("rms"), stand_accuracy),
            "toolface": expanded_uncertainty_deg(
                ((verification or {}).get("toolface_error_deg") or {}).get("rms"), stand_accuracy),
            "method": UNCERTAINTY_METHOD,
        },
        "decision_rule": decision_rule,
        "result_basis": "the decision rule applied to the verification errors" if verification else
                        "no verification: the runner's result",
        "supersedes": supersedes,
        "statements": (statements or DEFAULT_STATEMENTS) + (
            [f"Stand reference: none. The attitude accuracy ±{stand_accuracy:g}° in the uncertainty is {accuracy_source}."]
            if unreferenced else []),
    }
    body["validity"] = _validity(solution, body["conditions"])
    if (verification or {}).get("azimuth_error_deg"):  # a survey run: the magnetometer was calibrated too
        body["uncertainty"]["azimuth"] = expanded_uncertainty_deg(verification["azimuth_error_deg"].get("rms"),
                                                                  stand_accuracy)
    return plain(body, non_finite="null")
