"""The one calibration procedure (rig.calibration.procedure) and the run options that carry its options."""

from __future__ import annotations

import numpy as np
import pytest

from rig.calibration.magnetic import DEFAULT_DIP_DEG, DEFAULT_FIELD_NT
from rig.calibration.procedure import CalibrationOptions, Measurements, calibrate, decide, verify
from rig.calibration.simprobe import SimulatedProbe, simulate_mean_readings, simulate_survey_readings
from rig.calibration.solver import fit_at_angles
from rig.errors import InvalidInput
from rig.plans import sequences
from rig.runner.options import RunOptions

#: The stored options' names before the calibration's options became a member: a contract (runs.options JSON).
STORED_NAMES = {
    "model", "verification", "qualification", "samples_per_pose", "g0", "max_inclination_error_deg",
    "max_toolface_error_deg", "outlier_threshold", "remeasure_outliers", "move_timeout_s", "position_tolerance_deg",
    "dwell_s", "settle_attempts", "settle_wait_s", "retry_interval_s", "retry_interval_max_s", "time_scale",
    "probe_model", "field_nT", "dip_deg", "max_azimuth_error_deg", "release", "adaptive_sampling",
    "sampling_target_g", "samples_min", "samples_max"}


def test_run_options_keep_one_flat_object_with_the_same_names():
    stored = RunOptions.from_dict({"model": "linear12", "g0": 9.81, "field_nT": 50000.0, "dip_deg": 60.0,
                                   "samples_per_pose": 16, "verification": ["verify-smoke"]}).to_dict()
    assert set(stored) == STORED_NAMES == set(RunOptions.option_names())
    again = RunOptions.from_dict(stored)
    assert again.to_dict() == stored and again.calibration.model == "linear12"
    assert again.calibration.calibrates_magnetometer and again.calibration.g0 == 9.81
    with pytest.raises(ValueError, match="unknown run option"):
        RunOptions.from_dict({"calibration": {}})


@pytest.mark.parametrize("options, message", [
    ({"g0": 0}, "option g0 must be positive"),
    ({"max_toolface_error_deg": -1}, "option max_toolface_error_deg must be positive"),
    ({"field_nT": 50000.0}, "give both field_nT and dip_deg"),
    ({"model": "cubic"}, "unknown accelerometer error model"),
])
def test_calibration_options_refuse_what_cannot_calibrate(options, message):
    with pytest.raises(ValueError, match=message):
        CalibrationOptions(**options)
    with pytest.raises(ValueError, match=message):
        RunOptions.from_dict(options)


def test_the_procedure_is_the_fit_and_the_rule():
    probe = SimulatedProbe.random(4)
    rng = np.random.default_rng(4)
    table1, check = sequences.load("yan2017-36"), sequences.load("verify-production")
    measured = simulate_mean_readings(probe, table1.inclinations_deg, table1.toolfaces_deg, rng)
    calibration = calibrate(table1.measurements(measured), CalibrationOptions())
    direct = fit_at_angles(calibration.accelerometer.model, table1.inclinations_deg, table1.toolfaces_deg, measured,
                           positions=[p.position for p in table1.poses])
    assert calibration.accelerometer.coefficients == direct.coefficients and calibration.magnetometer is None
    sweep = check.measurements(simulate_mean_readings(probe, check.inclinations_deg, check.toolfaces_deg, rng))
    record = verify(calibration, [(check.name, sweep)], CalibrationOptions())
    assert record["poses"] == len(check.poses) and decide(calibration, record) == record["result"] == "pass"
    strict = verify(calibration, [(check.name, sweep)], CalibrationOptions(max_inclination_error_deg=1e-6))
    assert strict["result"] == "fail"
    both = verify(calibration, [("a", sweep), ("b", sweep)], CalibrationOptions())
    assert both["sequence"] == "a + b" and both["poses"] == 2 * len(check.poses)
    assert [s["sequence"] for s in both["sweeps"]] == ["a", "b"]
    assert verify(calibration, [], CalibrationOptions()) is None and decide(calibration, None) == "pass"


def test_with_a_field_reference_the_magnetometer_is_calibrated_and_azimuth_verified():
    probe = SimulatedProbe.random(6)
    rng = np.random.default_rng(6)
    poses, check = sequences.load("yan2017-36-mag"), sequences.load("verify-azimuth")
    options = CalibrationOptions(field_nT=DEFAULT_FIELD_NT, dip_deg=DEFAULT_DIP_DEG)

    def measurements(sequence) -> Measurements:
        readings = simulate_survey_readings(probe, sequence.inclinations_deg, sequence.toolfaces_deg,
                                            sequence.azimuths_deg, rng, field_nT=DEFAULT_FIELD_NT,
                                            dip_deg=DEFAULT_DIP_DEG)
        return sequence.measurements(readings["accel"], readings["field_nT"])

    calibration = calibrate(measurements(poses), options)
    assert calibration.magnetometer is not None and calibration.magnetometer.reference == DEFAULT_FIELD_NT
    record = verify(calibration, [(check.name, measurements(check))], options)
    assert "azimuth_error_deg" in record and "quality" in record and record["result"] == decide(calibration, record)


@pytest.mark.parametrize("options, message", [
    ({"samples_per_pose": "abc"}, "option samples_per_pose must be a whole number, not 'abc'"),
    ({"samples_per_pose": 2.5}, "option samples_per_pose must be a whole number"),
    ({"adaptive_sampling": 1}, "option adaptive_sampling must be true or false"),
    ({"g0": True}, "option g0 must be a number"),
    ({"dwell_s": "long"}, "option dwell_s must be a number"),
    ({"model": 3}, "option model must be text"),
    ({"time_scale": "x"}, "option time_scale must be a number"),
])
def test_an_option_of_the_wrong_type_is_refused_by_its_name(options, message):
    """Not a TypeError from comparing "abc" with 2 deep inside a check: the caller's mistake, said as such."""
    with pytest.raises(InvalidInput, match=message):
        RunOptions.from_dict(options)


def test_numbers_where_numbers_are_due_pass():
    options = RunOptions.from_dict({"g0": 10, "dwell_s": 1, "field_nT": 50000, "dip_deg": 60,
                                    "verification": ["verify-smoke"], "adaptive_sampling": True})
    assert options.calibration.g0 == 10 and options.sequencer.dwell_s == 1 and options.sequencer.adaptive_sampling
