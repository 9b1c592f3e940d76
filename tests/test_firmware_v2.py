"""The firmware file's version 2: temperature terms and a magnetometer part after the 24 lines."""

import numpy as np
import pytest

from rig.plans import sequences
from rig.calibration.frames import gravity_vector
from rig.calibration.magnetic import ProbeCalibration, fit_magnetometer_at_angles
from rig.calibration.models import YAN2017
from rig.calibration.simprobe import random_truth
from rig.calibration.solver import fit, fit_at_angles
from rig.certificates.firmware import FirmwareFileError, coefficient_file, parse_coefficient_file

TABLE1 = sequences.load("yan2017-36")


def accelerometer(temperature=False):
    truth = random_truth(np.random.default_rng(4))
    true_g = gravity_vector(TABLE1.inclinations_deg, TABLE1.toolfaces_deg)
    if not temperature:
        return fit(YAN2017, true_g, truth.forward(true_g))
    temperatures = np.repeat([-10.0, 25.0, 85.0], len(true_g))
    tiled = np.tile(true_g, (3, 1))
    measured = truth.forward(tiled) * (1 + 50e-6 * (temperatures - 25))[:, None]
    incl, tf = np.tile(TABLE1.inclinations_deg, 3), np.tile(TABLE1.toolfaces_deg, 3)
    return fit_at_angles(YAN2017, incl, tf, measured, temperature_c=temperatures, temperature_degree=1)


def test_an_accelerometer_only_file_stays_version_1():
    text = coefficient_file(accelerometer().to_dict(), "P1", "RIG-2026-000001")
    assert text.startswith("RIGCOEF 1\n") and "MAGMODEL" not in text
    assert parse_coefficient_file(text)["extra"] == {}


def test_temperature_terms_make_a_version_2_file_that_round_trips():
    solution = accelerometer(temperature=True).to_dict()
    text = coefficient_file(solution, "P1", "RIG-2026-000002")
    parsed = parse_coefficient_file(text)
    assert parsed["format_version"] == 2
    assert parsed["extra"]["TEMPMODEL"] == "poly1 1" and parsed["extra"]["TRANGE"] == "-10.0 85.0"
    for name, entry in solution["temperature"]["coefficients"].items():
        assert float(parsed["extra"][name.upper()]) == entry["value"]


def test_a_magnetometer_part_makes_a_version_2_file():
    incl = [0, 0, 0, 30, -30, 60, -60, 45, 10, 80, -45, 20]
    tf = [0, 90, 180, 270, 45, 135, 225, 315, 10, 200, 100, 300]
    az = [0, 45, 90, 135, 180, 225, 270, 315, 30, 60, 120, 240]
    from rig.calibration.frames import field_vector

    field = field_vector(incl, tf, az, 50000.0, 60.0)
    mag = fit_magnetometer_at_angles(incl, tf, az, field * 1.01 + 100.0, field_nT=50000.0, dip_deg_local=60.0)
    calibration = ProbeCalibration(accelerometer(), mag).to_dict()
    parsed = parse_coefficient_file(coefficient_file(calibration, "P1", None))
    assert parsed["format_version"] == 2 and parsed["extra"]["MAGMODEL"] == "mag12 1"
    assert float(parsed["extra"]["FIELD_NT"]) == 50000.0
    assert float(parsed["extra"]["MB1"]) == calibration["magnetometer"]["coefficients"]["b1"]["value"]


def test_a_version_1_file_with_extra_lines_is_refused():
    text = coefficient_file(accelerometer().to_dict(), "P1", None).rsplit("CRC32", 1)[0] + "MAGMODEL mag12 1\n"
    import zlib

    with pytest.raises(FirmwareFileError, match="version 1 file ends"):
        parse_coefficient_file(text + f"CRC32 {zlib.crc32(text.encode()):08X}\n")
