"""Temperature compensation (eq. T1): recovery, correction, the calibrated range, the file, the simulated drift."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.plans import sequences
from rig.calibration.frames import field_vector, gravity_vector, inclination_deg
from rig.calibration.magnetic import fit_magnetometer_at_angles
from rig.calibration.models import YAN2017
from rig.calibration.simprobe import SimulatedProbe
from rig.calibration.solver import CalibrationError, Solution, fit, fit_at_angles
from rig.calibration.temperature import TemperatureRangeError, TemperatureTerms, temperature_levels

TEMPERATURES_C = (-10.0, 25.0, 60.0, 85.0)
FIELD_NT, DIP_DEG = 52000.0, 55.0


def _pooled(sequence_name="yan2017-36-mag", temperatures=TEMPERATURES_C):
    seq = sequences.load(sequence_name)
    n = len(seq.poses)
    return (np.tile(seq.inclinations_deg, len(temperatures)), np.tile(seq.toolfaces_deg, len(temperatures)),
            np.tile(seq.azimuths_deg, len(temperatures)), np.repeat(temperatures, n))


@pytest.mark.parametrize("seed", [1, 5])
def test_noise_free_fit_recovers_accelerometer_and_magnetometer_tempco(seed):
    probe = SimulatedProbe.random(seed)
    theta, phi, psi, temperature = _pooled()
    accel_truth = probe.accelerometer_truth
    measured = accel_truth.forward(gravity_vector(theta, phi), temperature)
    accel = fit_at_angles(YAN2017, theta, phi, measured, temperature_c=temperature, temperature_degree=2)
    for name, value in accel_truth.coefficients.items():
        assert accel.coefficients[name] == pytest.approx(value, abs=1e-9), name
    for name, value in probe.accel_tempco.coefficients.items():
        assert accel.temperature.coefficients[name] == pytest.approx(value, abs=1e-9), name
    assert accel.temperature.range_c == (-10.0, 85.0) and accel.temperature.reference_c == 25.0

    mag_truth = probe.magnetometer
    field = mag_truth.forward(field_vector(theta, phi, psi, FIELD_NT, DIP_DEG), temperature)
    mag = fit_magnetometer_at_angles(theta, phi, psi, field, field_nT=FIELD_NT, dip_deg_local=DIP_DEG,
                                     temperature_c=temperature, temperature_degree=2)
    for name, value in mag_truth.coefficients.items():
        assert mag.coefficients[name] == pytest.approx(value, abs=1e-9), name
    for name, value in mag_truth.temperature.coefficients.items():
        assert mag.temperature.coefficients[name] == pytest.approx(value, abs=1e-9), name


@settings(max_examples=80)
@given(seed=st.integers(0, 10_000), theta=st.floats(-90, 90), phi=st.floats(0, 359.9),
       temperature=st.floats(-40, 150), magnitude=st.floats(0.5, 1.5))
def test_temperature_correction_inverts_forward(seed, theta, phi, temperature, magnitude):
    truth = SimulatedProbe.random(seed).accelerometer_truth
    true = magnitude * gravity_vector(theta, phi)
    assert truth.correct(truth.forward(true, temperature), temperature) == pytest.approx(true, abs=1e-11)


def test_correction_is_vectorised_over_temperatures_and_keeps_shape():
    truth = SimulatedProbe.random(2).accelerometer_truth
    true = gravity_vector(np.linspace(-80, 80, 50), np.linspace(0, 350, 50))
    temperature = np.linspace(-10, 85, 50)
    measured = truth.forward(true, temperature)
    assert measured.shape == (50, 3)
    assert truth.correct(measured, temperature) == pytest.approx(true, abs=1e-12)
    one = truth.correct(measured[7], temperature[7])
    assert one.shape == (3,) and one == pytest.approx(true[7], abs=1e-12)


def test_outside_the_calibrated_range_is_refused_or_flagged():
    probe = SimulatedProbe.random(4)
    theta, phi, _, temperature = _pooled("yan2017-36", (0.0, 40.0, 70.0))
    solution = fit_at_angles(YAN2017, theta, phi, probe.accelerometer_truth.forward(gravity_vector(theta, phi),
                                                                                     temperature),
                             temperature_c=temperature, temperature_degree=2)
    reading = probe.accelerometer_truth.forward(gravity_vector([10.0, 10.0], [0.0, 0.0]), [50.0, 85.0])
    with pytest.raises(TemperatureRangeError, match="outside the calibrated range 0.0..70.0"):
        solution.correct(reading, [50.0, 85.0])
    corrected = solution.correct(reading, [50.0, 85.0], outside_range="flag")
    assert list(solution.temperature.outside([50.0, 85.0])) == [False, True]
    assert inclination_deg(corrected[0]) == pytest.approx(10.0, abs=1e-6)
    with pytest.raises(CalibrationError, match="needs each reading's temperature_c"):
        solution.correct(reading)


def test_too_few_temperatures_are_refused_with_what_to_do():
    theta, phi, _, temperature = _pooled("yan2017-36", (25.0, 60.0))
    measured = gravity_vector(theta, phi)
    with pytest.raises(CalibrationError, match="degree 2 needs readings at 3 or more temperatures; these are at 2"):
        fit_at_angles(YAN2017, theta, phi, measured, temperature_c=temperature, temperature_degree=2)
    with pytest.raises(CalibrationError, match="needs each reading's temperature_c"):
        fit(YAN2017, measured, measured, temperature_degree=1)
    solution = fit_at_angles(YAN2017, theta, phi, measured, temperature_c=temperature, temperature_degree=1)
    assert solution.temperature.degree == 1
    assert temperature_levels([24.9, 25.1, 59.8, 60.2, 85.0]) == [(24.9, 25.1), (59.8, 60.2), (85.0, 85.0)]


def test_temperature_terms_round_trip_through_the_coefficient_file():
    probe = SimulatedProbe.random(6)
    theta, phi, _, temperature = _pooled()
    solution = fit_at_angles(YAN2017, theta, phi, probe.accelerometer_truth.forward(gravity_vector(theta, phi),
                                                                                    temperature),
                             temperature_c=temperature, temperature_degree=2)
    data = json.loads(json.dumps(solution.to_dict()))
    assert data["temperature"]["valid_range_c"] == [-10.0, 85.0] and data["temperature"]["degree"] == 2
    assert set(data["temperature"]["coefficients"]) == set(probe.accel_tempco.coefficients)
    assert data["diagnostics"]["temperature_c"]["levels"] == [[t, t] for t in TEMPERATURES_C]
    again = Solution.from_dict(data)
    assert again.temperature.coefficients == solution.temperature.coefficients
    reading = probe.accelerometer_truth.forward(gravity_vector(33.0, 120.0), 70.0)
    assert again.correct(reading, 70.0) == pytest.approx(gravity_vector(33.0, 120.0), abs=1e-9)
    broken = json.loads(json.dumps(data))
    del broken["temperature"]["coefficients"]["b2_t2"]
    with pytest.raises(CalibrationError, match="b2_t2"):
        Solution.from_dict(broken)
    broken["temperature"] = {**data["temperature"], "degree": 4}
    with pytest.raises(CalibrationError, match="degree"):
        Solution.from_dict(broken)


def test_the_simulated_probe_drifts_realistically_and_is_unchanged_at_t0():
    probe = SimulatedProbe.random(1)
    # the accelerometer truth of a seed is what it always was (other tests compare against it)
    assert probe.truth.temperature is None and probe.truth.coefficients["k11"] == SimulatedProbe.random(1).truth.coefficients["k11"]
    tempco = probe.accel_tempco.coefficients
    for j in (1, 2, 3):
        assert 3e-5 <= abs(tempco[f"b{j}_t1"]) <= 1.5e-4  # 0.03-0.15 mg/°C
        assert 50e-6 <= abs(tempco[f"k{j}{j}_t1"]) <= 100e-6  # 50-100 ppm/°C
    g = gravity_vector(30.0, 45.0)
    assert probe.accelerometer_truth.forward(g, 25.0) == pytest.approx(probe.truth.forward(g), abs=1e-15)
    # 60 °C above T0 the uncorrected inclination moves by a tenth of a degree or more
    drift = inclination_deg(probe.accelerometer_truth.forward(g, 85.0)) - inclination_deg(probe.truth.forward(g))
    assert 0.02 < abs(drift) < 2.0
    zero = TemperatureTerms.zero(1)
    assert zero.offsets([30.0], (1, 3))[0] == pytest.approx(np.zeros((1, 3)))
