"""After the last pose: fit, verify, decide (rig.calibration.procedure, on the journal's readings), and
issue the certificate (rig.runner.certify) together with 'completed'.

The certificate and the run's 'completed' state commit in one transaction: a run is completed,
and says PASS, only if its certificate is in the database. Everything here reads the committed
readings back from the journal, so it gives the same answer after a crash as without one.

A run with a local field reference (options field_nT and dip_deg) calibrates the magnetometer
too, from the same poses, and verifies azimuth (eq. 4) and the survey quality checks.
"""

from __future__ import annotations

from rig.calibration.magnetic import ProbeCalibration
from rig.calibration.procedure import Measurements, calibrate, decide, outliers, verify
from rig.calibration.readings import ACCELEROMETER, MAGNETOMETER, PoseReadings
from rig.calibration.solver import DEFAULT_STAND_ACCURACY_DEG
from rig.errors import InvalidInput
from rig.runner.certify import commit_certificate, prepare_certificate
from rig.runner.options import RunOptions
from rig.runner.plan import RunPlan
from rig.store import (InvalidTransition, append_event, check_operation, committed_values, get_run, get_stand,
                       run_state, store_solution, write_transaction)


def _stand_accuracy_deg(db, run_id: int) -> float:
    """The stand's attitude accuracy from its record, for the fit's plausibility check (the TX-3S ±0.05° without one)."""
    accuracy = get_stand(db, get_run(db, run_id)["stand_id"]).get("reference_uncertainty_deg")
    return float(accuracy) if accuracy else DEFAULT_STAND_ACCURACY_DEG


def _readings_of(db, run_id: int, indices: list[int]) -> PoseReadings:
    wanted = set(indices)
    rows = [row for row in committed_values(db, run_id) if row["pose_index"] in wanted]
    missing = wanted - {row["pose_index"] for row in rows}
    if missing:
        raise RuntimeError(f"run {run_id} lacks readings of poses {sorted(missing)}; resume it to measure them")
    return PoseReadings.from_rows(sorted(rows, key=lambda row: row["pose_index"]))


def _measurements(readings: PoseReadings, options: RunOptions) -> Measurements:
    """The readings as the calibration procedure takes them (the magnetometer's only where it is calibrated)."""
    field = options.calibration.calibrates_magnetometer
    return Measurements(readings.positions, readings.column("inclination_deg"), readings.column("toolface_deg"),
                        readings.vectors(ACCELEROMETER),
                        azimuth_deg=readings.column("azimuth_deg") if field else None,
                        field_nT=readings.vectors(MAGNETOMETER) if field else None,
                        gravity_noise=readings.standard_errors(ACCELEROMETER))


def fit_calibration(db, run_id: int, plan: RunPlan, options: RunOptions) -> ProbeCalibration:
    """Fit the run's model to its calibration readings (the latest attempt of each pose), and the
    magnetometer's where the run has a field reference."""
    readings = _readings_of(db, run_id, plan.indices_of("calibration"))
    return calibrate(_measurements(readings, options), options.calibration,
                     stand_accuracy_deg=_stand_accuracy_deg(db, run_id))


def verification_record(db, run_id: int, plan: RunPlan, options: RunOptions,
                        calibration: ProbeCalibration) -> dict | None:
    """The verification over every verification sequence of the plan (None if it has none)."""
    sweeps = [(sequence.name, _measurements(_readings_of(db, run_id, plan.indices_of(sequence.name)), options))
              for sequence in plan.verifications]
    return verify(calibration, sweeps, options.calibration)


def _decide(db, run_id: int, plan: RunPlan, options: RunOptions) -> tuple[ProbeCalibration, dict | None, str]:
    """Fit, verify and apply the decision rule, from the committed readings alone (the same answer every time)."""
    calibration = fit_calibration(db, run_id, plan, options)
    record = verification_record(db, run_id, plan, options, calibration)
    return calibration, record, decide(calibration, record)


def _summary(result: str, record: dict | None) -> dict:
    return {"result": result, **{key: (record or {}).get(key) for key in (
        "inclination_error_deg", "toolface_error_deg", "azimuth_error_deg") if key in (record or {})}}


def finish_run(db, run_id: int, plan: RunPlan, options: RunOptions, authorised_by: str = "") -> dict:
    """Fit, verify and certify; returns {"result", "certificate_id", "number", ...error summaries}.

    A run whose procedure wants QA's release (options.sequencer.release == "qa") stores its solution and ends
    awaiting_release instead, with the decision in the journal; `release_run` signs it later.
    """
    calibration, record, result = _decide(db, run_id, plan, options)
    solution_dict = calibration.to_dict()
    if options.sequencer.release == "qa":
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
        raise InvalidInput("a rejection needs a reason; say what is wrong with the run")
    with write_transaction(db):
        _awaiting(db, run_id)
        append_event(db, run_id, "state", "rejected", reason=f"rejected by {by}: {reason.strip()}",
                     detail={"by": by, "reason": reason.strip()})
    return "rejected"
