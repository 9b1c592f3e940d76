"""After the last pose: fit, verify, decide, and issue the certificate together with 'completed'.

The certificate and the run's 'completed' state commit in one transaction: a run is completed,
and says PASS, only if its certificate is in the database. Everything here reads the committed
readings back from the journal, so it gives the same answer after a crash as without one.

A run with a local field reference (options field_nT and dip_deg) calibrates the magnetometer
too, from the same poses, and verifies azimuth (eq. 4) and the survey quality checks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.calibration.magnetic import ProbeCalibration, SurveyDecisionRule, fit_magnetometer_at_angles, verify_survey
from rig.calibration.models import get_model
from rig.calibration.solver import DEFAULT_STAND_ACCURACY_DEG, CalibrationError, fit_at_angles
from rig.calibration.verification import DecisionRule, verify
from rig.certificates.issue import commit_certificate, prepare_certificate
from rig.runner.options import RunOptions
from rig.runner.plan import RunPlan
from rig.store import (InvalidTransition, append_event, check_operation, committed_values, get_run, get_stand,
                       run_state, store_solution, write_transaction)


@dataclass
class _Readings:
    """Committed readings of some poses, as the arrays the math wants."""

    rows: list[dict]

    @property
    def positions(self) -> list[int]:
        return [row["position"] for row in self.rows]

    def column(self, name: str) -> np.ndarray:
        return np.array([row[name] if row[name] is not None else 0.0 for row in self.rows], dtype=float)

    def vectors(self, names: tuple[str, str, str]) -> np.ndarray:
        missing = [name for name in names if any(row.get(name) is None for row in self.rows)]
        if missing:
            raise CalibrationError(f"the probe gave no {', '.join(missing)} readings; the magnetometer cannot be "
                                   "calibrated (start the run without field_nT and dip_deg)")
        return np.array([[row[name] for name in names] for row in self.rows], dtype=float)

    def standard_errors(self, names: tuple[str, str, str]) -> np.ndarray | None:
        """Each mean reading's standard error (spread / sqrt(samples)), or None where a pose lacks its spread."""
        stds = [row.get(f"{name}_std") for row in self.rows for name in names]
        counts = [row.get("count") for row in self.rows]
        if any(v is None for v in stds) or any(not c for c in counts):
            return None
        spread = np.array(stds, dtype=float).reshape(len(self.rows), len(names))
        return spread / np.sqrt(np.array(counts, dtype=float))[:, None]


def _stand_accuracy_deg(db, run_id: int) -> float:
    """The stand's attitude accuracy from its record, for the fit's plausibility check (the TX-3S ±0.05° without one)."""
    accuracy = get_stand(db, get_run(db, run_id)["stand_id"]).get("reference_uncertainty_deg")
    return float(accuracy) if accuracy else DEFAULT_STAND_ACCURACY_DEG


def _readings_of(db, run_id: int, indices: list[int]) -> _Readings:
    wanted = set(indices)
    rows = [row for row in committed_values(db, run_id) if row["pose_index"] in wanted]
    missing = wanted - {row["pose_index"] for row in rows}
    if missing:
        raise RuntimeError(f"run {run_id} lacks readings of poses {sorted(missing)}; resume it to measure them")
    return _Readings(sorted(rows, key=lambda row: row["pose_index"]))


def fit_calibration(db, run_id: int, plan: RunPlan, options: RunOptions) -> ProbeCalibration:
    """Fit the run's model to its calibration readings (the latest attempt of each pose), and the
    magnetometer's where the run has a field reference."""
    readings = _readings_of(db, run_id, plan.indices_of("calibration"))
    inclination, toolface = readings.column("inclination_deg"), readings.column("toolface_deg")
    accelerometer = fit_at_angles(get_model(options.model), inclination, toolface, readings.vectors(("ax", "ay", "az")),
                                  g0=options.g0, positions=readings.positions,
                                  outlier_threshold=options.outlier_threshold,
                                  reading_noise=readings.standard_errors(("ax", "ay", "az")),
                                  stand_accuracy_deg=_stand_accuracy_deg(db, run_id))
    magnetometer = None
    if options.calibrates_magnetometer:
        magnetometer = fit_magnetometer_at_angles(
            inclination, toolface, readings.column("azimuth_deg"), readings.vectors(("bx", "by", "bz")),
            field_nT=options.field_nT, dip_deg_local=options.dip_deg, positions=readings.positions,
            outlier_threshold=options.outlier_threshold)
    return ProbeCalibration(accelerometer, magnetometer)


def outliers(calibration: ProbeCalibration) -> list[dict]:
    """Poses either sensor's fit flags (the runner measures them once more)."""
    parts = [calibration.accelerometer, calibration.magnetometer]
    return [o for part in parts if part is not None for o in part.diagnostics["outliers"]]


def _verify_one(calibration: ProbeCalibration, name: str, readings: _Readings, options: RunOptions) -> dict:
    inclination, toolface = readings.column("inclination_deg"), readings.column("toolface_deg")
    gravity = readings.vectors(("ax", "ay", "az"))
    if calibration.magnetometer is None:
        rule = DecisionRule(options.max_inclination_error_deg, options.max_toolface_error_deg)
        return verify(calibration.accelerometer, name, readings.positions, inclination, toolface, gravity, rule)
    rule = SurveyDecisionRule(options.max_inclination_error_deg, options.max_toolface_error_deg,
                              options.max_azimuth_error_deg)
    return verify_survey(calibration, name, readings.positions, inclination, toolface, readings.column("azimuth_deg"),
                         gravity, readings.vectors(("bx", "by", "bz")), field_nT=options.field_nT,
                         dip_deg_local=options.dip_deg, rule=rule)


def verification_record(db, run_id: int, plan: RunPlan, options: RunOptions,
                        calibration: ProbeCalibration) -> dict | None:
    """The verification over every verification sequence of the plan (None if it has none)."""
    if not plan.verifications:
        return None
    indices = [i for v in plan.verifications for i in plan.indices_of(v.name)]
    name = " + ".join(v.name for v in plan.verifications)
    record = _verify_one(calibration, name, _readings_of(db, run_id, indices), options)
    if len(plan.verifications) > 1:
        record["sweeps"] = []
        for sequence in plan.verifications:
            sweep = _verify_one(calibration, sequence.name, _readings_of(db, run_id, plan.indices_of(sequence.name)),
                                options)
            record["sweeps"].append({k: v for k, v in sweep.items() if k not in ("points", "decision_rule")})
    return record


def _decide(db, run_id: int, plan: RunPlan, options: RunOptions) -> tuple[ProbeCalibration, dict | None, str]:
    """Fit, verify and apply the decision rule, from the committed readings alone (the same answer every time)."""
    calibration = fit_calibration(db, run_id, plan, options)
    record = verification_record(db, run_id, plan, options, calibration)
    result = record["result"] if record else ("pass" if not outliers(calibration) else "fail")
    return calibration, record, result


def _summary(result: str, record: dict | None) -> dict:
    return {"result": result, **{key: (record or {}).get(key) for key in (
        "inclination_error_deg", "toolface_error_deg", "azimuth_error_deg") if key in (record or {})}}


def finish_run(db, run_id: int, plan: RunPlan, options: RunOptions, authorised_by: str = "") -> dict:
    """Fit, verify and certify; returns {"result", "certificate_id", "number", ...error summaries}.

    A run whose procedure wants QA's release (options.release == "qa") stores its solution and ends
    awaiting_release instead, with the decision in the journal; `release_run` signs it later.
    """
    calibration, record, result = _decide(db, run_id, plan, options)
    solution_dict = calibration.to_dict()
    if options.release == "qa":
        summary = {**_summary(result, record), "awaiting_release": True}
        with write_transaction(db):
            store_solution(db, run_id, solution_dict)
            append_event(db, run_id, "state", "awaiting_release", detail=summary,
                         reason="measured and decided; a QA user releases or rejects the certificate")
        return summary
    return _certify(db, run_id, record, result, solution_dict, authorised_by or "rig (automatic decision rule)")


def _certify(db, run_id: int, record: dict | None, result: str, solution_dict: dict, authorised_by,
             *, store: bool = True, expected_state: str | None = None) -> dict:
    prepared = prepare_certificate(db, run_id, record, authorised_by, solution=solution_dict,
                                   result=None if record else result)
    with write_transaction(db):  # short: the body is built; number, signature, rows and state commit together
        if expected_state is not None:
            state = run_state(db, run_id)
            if state != expected_state:
                raise InvalidTransition(f"run {run_id} is {state}, not {expected_state}", run_id=run_id, state=state)
        if store:
            store_solution(db, run_id, solution_dict)
        issued = commit_certificate(db, prepared)
        summary = {**_summary(result, record), "certificate_id": issued["id"], "number": issued["number"]}
        append_event(db, run_id, "state", "completed", detail=summary)
    return summary


def _awaiting(db, run_id: int) -> dict:
    run = get_run(db, run_id)
    check_operation(run_id, run["state"], "release")  # release and reject apply to the same states
    return run


def release_run(db, run_id: int, authorised_by: dict) -> dict:
    """QA's release of a run awaiting it: the certificate is signed now, naming them in authorised_by.

    The decision is made again from the committed readings (it is deterministic), so what is signed is
    exactly what the readings say, not a copy kept aside.
    """
    run = _awaiting(db, run_id)
    options = RunOptions.from_dict(run["options"])
    plan = RunPlan.make(run["sequence_name"], options, run["sequence_sha256"])
    calibration, record, result = _decide(db, run_id, plan, options)
    return _certify(db, run_id, record, result, calibration.to_dict(), authorised_by, store=False,
                    expected_state="awaiting_release")


def reject_run(db, run_id: int, by: str, reason: str) -> str:
    """QA's rejection of a run awaiting release: no certificate; the run ends rejected with the reason."""
    if not reason or not reason.strip():
        raise ValueError("a rejection needs a reason; say what is wrong with the run")
    with write_transaction(db):
        _awaiting(db, run_id)
        append_event(db, run_id, "state", "rejected", reason=f"rejected by {by}: {reason.strip()}",
                     detail={"by": by, "reason": reason.strip()})
    return "rejected"
