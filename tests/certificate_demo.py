"""Simulated run facts for the certificate tests: a probe from simprobe, fitted and verified.

Everything a certificate needs, without devices: poses from the yan2017-36 and verify-production
sequences, mean readings with stand error and noise (rig.calibration.simprobe), and the fit and the
verification record of the calibration procedure (rig.calibration.procedure), as a run makes them.
"""

from __future__ import annotations

from datetime import date, timedelta

import numpy as np

from rig.calibration.magnetic import ProbeCalibration
from rig.calibration.models import YAN2017
from rig.calibration.procedure import CalibrationOptions, calibrate, verify
from rig.calibration.simprobe import SimulatedProbe, simulate_mean_readings
from rig.plans.sequences import load as load_sequence

STAND = {"id": "SIM-1", "name": "Simulated TX-3S", "model": "TX-3S (simulated)",
         "reference_certificate": "HT-2026-0042", "reference_uncertainty_deg": 0.05,
         "traceability": "simulated stand: reference values by construction"}


def stand_record(days_valid: int = 180) -> dict:
    return dict(STAND, reference_due_date=(date.today() + timedelta(days=days_valid)).isoformat())


def simulated_readings(seed: int = 1, sequence: str = "yan2017-36", samples_per_pose: int = 8,
                       serial: str | None = None, temperature_c: float = 21.0):
    """(probe, sequence, reading dicts) for every pose, in the store's reading shape."""
    probe = SimulatedProbe.random(seed, serial)
    seq = load_sequence(sequence)
    rng = np.random.default_rng([seed, 36])
    means = simulate_mean_readings(probe, seq.inclinations_deg, seq.toolfaces_deg, rng,
                                   samples_per_pose=max(samples_per_pose, 64))
    readings = []
    for i, (pose, mean) in enumerate(zip(seq.poses, means)):
        raw = mean + rng.normal(0.0, probe.noise_g, size=(samples_per_pose, 3))
        readings.append({
            "pose_index": i, "attempt": 1, "position": pose.position,
            "inclination_deg": pose.inclination_deg, "toolface_deg": pose.toolface_deg,
            "azimuth_deg": pose.azimuth_deg, "stand_inclination_deg": pose.inclination_deg,
            "stand_toolface_deg": pose.toolface_deg,
            "ax": float(mean[0]), "ay": float(mean[1]), "az": float(mean[2]),
            "ax_std": probe.noise_g, "ay_std": probe.noise_g, "az_std": probe.noise_g,
            "count": samples_per_pose, "rejected_count": 0, "raw_samples": np.round(raw, 7).tolist(),
            "temperature_c": temperature_c + 0.1 * (i % 3),
        })
    return probe, seq, readings


def simulated_facts(seed: int = 1, serial: str | None = None, model=YAN2017) -> dict:
    """Keyword arguments for content.build (without number and authorised_by), from a simulated run."""
    probe, seq, readings = simulated_readings(seed, serial=serial)
    options = CalibrationOptions(model=model.name)
    measured = np.array([[r["ax"], r["ay"], r["az"]] for r in readings])
    solution = calibrate(seq.measurements(measured), options).accelerometer
    check = load_sequence("verify-production")
    rng = np.random.default_rng([seed, 18])
    verification_measured = simulate_mean_readings(probe, check.inclinations_deg, check.toolfaces_deg, rng)
    verification = verify(ProbeCalibration(solution), [(check.name, check.measurements(verification_measured))],
                          options)
    now = date.today().isoformat() + "T08:00:00.000000Z"
    for r in readings:
        r["at"] = now
    run = {"id": 1, "stand_id": STAND["id"], "probe_serial": probe.serial, "sequence_name": seq.name,
           "sequence_sha256": seq.sha256, "model": model.name, "operator": "demo operator",
           "created_at": now, "software_version": None, "options": {"samples_per_pose": 8}}
    return {"run": run, "stand": stand_record(), "solution": solution.to_dict(), "readings": readings,
            "verification": verification, "probe_model": "simulated MWD probe"}


def record_simulated_run(db, seed: int = 1, serial: str | None = None, stand: dict | None = None,
                         finish: bool = True) -> dict:
    """Store a simulated run (stand, run, readings, solution) in db; facts with run = get_run.

    finish: end it as completed (which frees the stand), as a runner does once the certificate is stored.
    """
    from rig import store

    facts = simulated_facts(seed, serial)
    stand = stand or facts["stand"]
    store.upsert_stand(db, stand["id"], **{k: v for k, v in stand.items() if k != "id"})
    run = facts["run"]
    run_id = store.create_run(db, stand["id"], run["probe_serial"], run["sequence_name"], run["sequence_sha256"],
                              run["model"], run["operator"], run["options"], poses_total=len(facts["readings"]),
                              probe_model=facts["probe_model"])
    store.append_event(db, run_id, "state", "running")
    for reading in facts["readings"]:
        store.record_reading(db, run_id, reading["pose_index"], reading["attempt"],
                             {k: v for k, v in reading.items() if k not in ("pose_index", "attempt")})
    store.store_solution(db, run_id, facts["solution"])
    if finish:
        store.append_event(db, run_id, "state", "completed")
    facts["run"] = store.get_run(db, run_id)
    facts["stand"] = store.get_stand(db, stand["id"])
    facts["readings"] = store.committed_readings(db, run_id)
    return facts
