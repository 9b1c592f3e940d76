"""After the last pose: fit, verify, decide, and issue the certificate together with 'completed'.

The certificate and the run's 'completed' state commit in one transaction: a run is completed,
and says PASS, only if its certificate is in the database. Everything here reads the committed
readings back from the journal, so it gives the same answer after a crash as without one.
"""

from __future__ import annotations

import numpy as np

from rig.calibration.models import get_model
from rig.calibration.solver import Solution, fit_at_angles
from rig.calibration.verification import DecisionRule, verify
from rig.certificates.issue import issue_certificate
from rig.runner.options import RunOptions
from rig.runner.plan import RunPlan
from rig.store import append_event, committed_readings, store_solution, write_transaction


def _readings_of(db, run_id: int, indices: list[int]) -> list[dict]:
    wanted = set(indices)
    rows = [row for row in committed_readings(db, run_id) if row["pose_index"] in wanted]
    missing = wanted - {row["pose_index"] for row in rows}
    if missing:
        raise RuntimeError(f"run {run_id} lacks readings of poses {sorted(missing)}; resume it to measure them")
    return sorted(rows, key=lambda row: row["pose_index"])


def _arrays(rows: list[dict]):
    inclination = np.array([row["inclination_deg"] for row in rows])
    toolface = np.array([row["toolface_deg"] for row in rows])
    measured = np.array([[row["ax"], row["ay"], row["az"]] for row in rows])
    return inclination, toolface, measured


def fit_calibration(db, run_id: int, plan: RunPlan, options: RunOptions) -> Solution:
    """Fit the run's model to its calibration readings (the latest attempt of each pose)."""
    rows = _readings_of(db, run_id, plan.indices_of("calibration"))
    inclination, toolface, measured = _arrays(rows)
    return fit_at_angles(get_model(options.model), inclination, toolface, measured, g0=options.g0,
                         positions=[row["position"] for row in rows], outlier_threshold=options.outlier_threshold)


def verification_record(db, run_id: int, plan: RunPlan, options: RunOptions, solution: Solution) -> dict | None:
    """The verification over every verification sequence of the plan (None if it has none)."""
    if not plan.verifications:
        return None
    rule = DecisionRule(options.max_inclination_error_deg, options.max_toolface_error_deg)
    indices = [i for v in plan.verifications for i in plan.indices_of(v.name)]
    rows = _readings_of(db, run_id, indices)
    inclination, toolface, measured = _arrays(rows)
    name = " + ".join(v.name for v in plan.verifications)
    record = verify(solution, name, [row["position"] for row in rows], inclination, toolface, measured, rule)
    if len(plan.verifications) > 1:
        record["sweeps"] = []
        for sequence in plan.verifications:
            part = _readings_of(db, run_id, plan.indices_of(sequence.name))
            inc, tf, meas = _arrays(part)
            sweep = verify(solution, sequence.name, [row["position"] for row in part], inc, tf, meas, rule)
            record["sweeps"].append({k: sweep[k] for k in ("sequence", "poses", "inclination_error_deg",
                                                          "toolface_error_deg", "result")})
    return record


def finish_run(db, run_id: int, plan: RunPlan, options: RunOptions, authorised_by: str = "") -> dict:
    """Fit, verify and certify; returns {"result", "certificate_id", "number", "verification"}."""
    solution = fit_calibration(db, run_id, plan, options)
    record = verification_record(db, run_id, plan, options, solution)
    result = record["result"] if record else ("pass" if not solution.diagnostics["outliers"] else "fail")
    solution_dict = solution.to_dict()
    with write_transaction(db):
        store_solution(db, run_id, solution_dict)
        issued = issue_certificate(db, run_id, record, authorised_by or "rig (automatic decision rule)",
                                   solution=solution_dict, result=None if record else result)
        summary = {
            "result": result,
            "certificate_id": issued["id"],
            "number": issued["number"],
            "inclination_error_deg": (record or {}).get("inclination_error_deg"),
            "toolface_error_deg": (record or {}).get("toolface_error_deg"),
        }
        append_event(db, run_id, "state", "completed", detail=summary)
    return summary

