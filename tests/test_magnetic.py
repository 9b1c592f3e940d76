"""Magnetometer: the field model against eq. 4, mag12 recovery, correction, quality checks, the coefficient file."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.plans import sequences
from rig.calibration.frames import (
    angle_difference_deg,
    azimuth_deg,
    dip_deg,
    field_vector,
    gravity_vector,
    inclination_deg,
    total_field,
)
from rig.calibration.magnetic import (
    ProbeCalibration,
    QualityTolerances,
    alignment,
    fit_magnetometer_at_angles,
    survey_quality,
    verify_survey,
)
from rig.calibration.models import MAG12, YAN2017
from rig.calibration.simprobe import SimulatedProbe, simulate_survey_readings
from rig.calibration.solver import CalibrationError, Solution, UnderdeterminedError, fit_at_angles

FIELD_NT, DIP_DEG = 52000.0, 55.0
angles = dict(
    theta=st.floats(-85.0, 85.0),
    phi=st.floats(0.0, 359.999),
    psi=st.floats(0.0, 359.999),
    field=st.floats(20000.0, 70000.0),
    dip=st.floats(-85.0, 85.0),
)


@given(**angles)
def test_eq4_gives_the_stand_azimuth_of_the_field_model(theta, phi, psi, field, dip):
    g = gravity_vector(theta, phi)
    b = field_vector(theta, phi, psi, field, dip)
    assert abs(angle_difference_deg(azimuth_deg(g, b), psi)) < 1e-8
    assert total_field(b) == pytest.approx(field, rel=1e-12)
    assert dip_deg(g, b) == pytest.approx(dip, abs=1e-9)
    assert inclination_deg(g) == pytest.approx(theta, abs=1e-9)  # the field leaves eq. 2 and 3 alone


def test_field_at_the_home_pose_points_north_and_down():
    # θ = φ = ψ = 0: the tool (y) points north, z is up (G = (0, 0, 1)), x is east
    b = field_vector(0.0, 0.0, 0.0, FIELD_NT, DIP_DEG)
    horizontal, down = FIELD_NT * np.cos(np.radians(DIP_DEG)), FIELD_NT * np.sin(np.radians(DIP_DEG))
    assert b == pytest.approx([0.0, horizontal, -down], abs=1e-9)
    # tool pointing east (ψ = 90°): north lies along −x
    assert field_vector(0.0, 0.0, 90.0, FIELD_NT, DIP_DEG) == pytest.approx([-horizontal, 0.0, -down], abs=1e-9)
    # broadcasting over poses
    assert field_vector([0, 30], [0, 90], [0, 45], FIELD_NT, DIP_DEG).shape == (2, 3)


def _mag_sequence():
    return sequences.load("yan2017-36-mag")


@pytest.mark.parametrize("seed", [1, 2, 7])
def test_noise_free_fit_recovers_the_magnetometer(seed):
    seq = _mag_sequence()
    truth = SimulatedProbe.random(seed).magnetometer
    truth_at_t0 = Solution(MAG12, truth.coefficients, truth.g0, "nT", sensor="magnetometer")
    field = field_vector(seq.inclinations_deg, seq.toolfaces_deg, seq.azimuths_deg, FIELD_NT, DIP_DEG)
    solution = fit_magnetometer_at_angles(seq.inclinations_deg, seq.toolfaces_deg, seq.azimuths_deg,
                                          truth_at_t0.forward(field), field_nT=FIELD_NT, dip_deg_local=DIP_DEG)
    for name in MAG12.coefficient_names:
        assert solution.coefficients[name] == pytest.approx(truth.coefficients[name] * truth.g0 / FIELD_NT
                                                            if name.startswith("b") else truth.coefficients[name],
                                                            abs=1e-9)
    assert solution.sensor == "magnetometer" and solution.g0 == FIELD_NT and solution.unit == "nT"
    assert solution.diagnostics["field_reference"] == {"field_nT": FIELD_NT, "dip_deg": DIP_DEG}


def test_alignment_separates_the_rotation_from_the_symmetric_part():
    angle = np.radians(0.4)
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    symmetric = np.array([[1.01, 0.004, 0.0], [0.004, 0.99, -0.002], [0.0, -0.002, 1.02]])
    matrix = rotation @ symmetric
    coefficients = {f"k{j + 1}{m + 1}": matrix[j, m] for j in range(3) for m in range(3)} | {"b1": 0, "b2": 0, "b3": 0}
    result = alignment(Solution(MAG12, coefficients, FIELD_NT, "nT", sensor="magnetometer"))
    assert result["rotation_angle_deg"] == pytest.approx(0.4, abs=1e-9)
    assert result["rotation_mrad"] == pytest.approx([0.0, 0.0, angle * 1e3], abs=1e-9)
    assert result["scale"] == pytest.approx([1.01, 0.99, 1.02], abs=1e-12)
    assert result["soft_iron"] == pytest.approx({"xy": 0.004, "xz": 0.0, "yz": -0.002}, abs=1e-12)


@settings(max_examples=60)
@given(seed=st.integers(0, 10_000), theta=angles["theta"], phi=angles["phi"], psi=angles["psi"])
def test_magnetometer_correction_inverts_forward(seed, theta, phi, psi):
    truth = SimulatedProbe.random(seed).magnetometer
    field = field_vector(theta, phi, psi, FIELD_NT, DIP_DEG)
    for temperature in (-10.0, 25.0, 85.0):
        measured = truth.forward(field, temperature)
        assert truth.correct(measured, temperature) == pytest.approx(field, abs=1e-6)  # nT


def test_azimuth_poses_are_needed_and_an_empty_set_is_refused():
    # one field direction cannot determine mag12
    with pytest.raises(UnderdeterminedError):
        fit_magnetometer_at_angles(np.zeros(12), np.zeros(12), np.zeros(12),
                                   np.tile(field_vector(0, 0, 0, FIELD_NT, DIP_DEG), (12, 1)),
                                   field_nT=FIELD_NT, dip_deg_local=DIP_DEG)
    with pytest.raises(CalibrationError, match="µT"):
        seq = _mag_sequence()
        field = field_vector(seq.inclinations_deg, seq.toolfaces_deg, seq.azimuths_deg, FIELD_NT, DIP_DEG)
        fit_magnetometer_at_angles(seq.inclinations_deg, seq.toolfaces_deg, seq.azimuths_deg, field / 1000.0,
                                   field_nT=FIELD_NT, dip_deg_local=DIP_DEG)
    with pytest.raises(CalibrationError, match="dip"):
        fit_magnetometer_at_angles([0], [0], [0], [[0, 1, 0]], field_nT=FIELD_NT, dip_deg_local=95.0)


def _calibrated(seed=3, temperature_c=25.0):
    probe = SimulatedProbe.random(seed)
    rng = np.random.default_rng(seed)
    seq = _mag_sequence()
    readings = simulate_survey_readings(probe, seq.inclinations_deg, seq.toolfaces_deg, seq.azimuths_deg, rng,
                                        field_nT=FIELD_NT, dip_deg=DIP_DEG, temperature_c=temperature_c)
    accel = fit_at_angles(YAN2017, seq.inclinations_deg, seq.toolfaces_deg, readings["accel"])
    mag = fit_magnetometer_at_angles(seq.inclinations_deg, seq.toolfaces_deg, seq.azimuths_deg,
                                     readings["field_nT"], field_nT=FIELD_NT, dip_deg_local=DIP_DEG)
    return probe, rng, ProbeCalibration(accel, mag)


def test_noisy_calibration_verifies_azimuth_within_the_target():
    probe, rng, calibration = _calibrated()
    ver = sequences.load("verify-azimuth")
    readings = simulate_survey_readings(probe, ver.inclinations_deg, ver.toolfaces_deg, ver.azimuths_deg, rng,
                                        field_nT=FIELD_NT, dip_deg=DIP_DEG)
    record = verify_survey(calibration, ver.name, [p.position for p in ver.poses], ver.inclinations_deg,
                           ver.toolfaces_deg, ver.azimuths_deg, readings["accel"], readings["field_nT"],
                           field_nT=FIELD_NT, dip_deg_local=DIP_DEG)
    assert record["result"] == "pass", record["quality"]
    assert record["azimuth_error_deg"]["max_abs"] < 0.3 and record["azimuth_error_deg"]["count"] == 40
    assert record["quality"]["total_field_nT"]["max_abs"] < 100 and record["quality"]["dip_deg"]["max_abs"] < 0.1
    assert "azimuth" in record["decision_rule"]["text"] and record["decision_rule"]["max_azimuth_error_deg"] == 0.3
    assert len(record["points"]) == 40 and record["points"][0]["calc_azimuth_deg"] is not None
    # uncorrected magnetometer readings fail the azimuth and the quality checks
    raw = ProbeCalibration(calibration.accelerometer, Solution(MAG12, MAG12.identity(), FIELD_NT, "nT",
                                                               sensor="magnetometer"))
    bad = verify_survey(raw, ver.name, [p.position for p in ver.poses], ver.inclinations_deg, ver.toolfaces_deg,
                        ver.azimuths_deg, readings["accel"], readings["field_nT"], field_nT=FIELD_NT,
                        dip_deg_local=DIP_DEG)
    assert bad["result"] == "fail" and bad["azimuth_error_deg"]["max_abs"] > 1.0


def test_quality_checks_flag_a_bad_pose():
    theta, phi, psi = np.array([0.0, 30.0, 60.0, -45.0]), np.array([0.0, 90.0, 200.0, 300.0]), np.array([0, 90, 180, 270])
    g = gravity_vector(theta, phi)
    b = field_vector(theta, phi, psi, FIELD_NT, DIP_DEG)
    good = survey_quality(g, b, 1.0, FIELD_NT, DIP_DEG)
    assert good["result"] == "pass" and good["failed_positions"] == []
    assert good["total_field_nT"]["max_abs"] < 1e-6 and good["tolerances"]["field_nT"] == 300.0
    b_bad, g_bad = b.copy(), g.copy()
    b_bad[1] *= 1.01  # 520 nT too strong
    g_bad[2] *= 1.005  # 5 mg too much gravity
    b_bad[3] = field_vector(-45.0, 300.0, 270.0, FIELD_NT, DIP_DEG + 0.4)  # dip off by 0.4°
    result = survey_quality(g_bad, b_bad, 1.0, FIELD_NT, DIP_DEG, QualityTolerances(), positions=[11, 12, 13, 14])
    assert result["result"] == "fail" and result["failed_positions"] == [12, 13, 14]
    points = {p["position"]: p for p in result["points"]}
    assert not points[12]["total_field_nT_ok"] and points[12]["dip_deg_ok"] and points[12]["total_gravity_ok"]
    assert not points[13]["total_gravity_ok"] and points[13]["total_field_nT_ok"]
    assert not points[14]["dip_deg_ok"] and points[14]["total_field_nT_ok"]
    assert result["total_field_nT"]["failed"] == 1 and result["dip_deg"]["max_abs"] == pytest.approx(0.4, abs=1e-9)
    json.dumps(result)  # fit for a certificate


def test_coefficient_file_holds_both_sensors_and_old_readers_still_read_it():
    _, _, calibration = _calibrated()
    data = json.loads(json.dumps(calibration.to_dict()))
    assert data["format"] == "rig-coefficients" and data["model"] == "yan2017" and "sensor" not in data
    assert data["magnetometer"]["sensor"] == "magnetometer" and data["magnetometer"]["model"] == "mag12"
    assert data["magnetometer"]["field_nT"] == FIELD_NT and data["magnetometer"]["unit"] == "nT"
    assert len(data["magnetometer"]["coefficients"]) == 12
    # an accelerometer-only reader: the same Solution as before
    accel = Solution.from_dict(data)
    assert accel.coefficients == calibration.accelerometer.coefficients and accel.sensor == "accelerometer"
    again = ProbeCalibration.from_dict(data)
    assert again.magnetometer.coefficients == calibration.magnetometer.coefficients
    with pytest.raises(CalibrationError, match="sensor"):
        Solution.from_dict(data["magnetometer"], sensor="accelerometer")
    # an accelerometer-only file is the same file as before the magnetometer existed
    assert set(calibration.accelerometer.to_dict()) == {
        "format", "format_version", "model", "model_version", "model_description", "g0", "unit", "convention",
        "coefficients", "diagnostics", "software_version"}
    assert ProbeCalibration.from_dict(calibration.accelerometer.to_dict()).magnetometer is None
