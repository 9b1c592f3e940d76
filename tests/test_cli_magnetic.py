"""rig simulate-readings / solve / correct with the magnetometer and temperature, through a subprocess, bad inputs too."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from rig.calibration.frames import angle_difference_deg


def rig(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "rig.cli.main", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=60)


def one_clear_line(result):
    assert result.returncode != 0
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    return lines[0]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("climag")
    result = rig("simulate-readings", "yan2017-36-mag", "--seed", "5", "--magnetometer", "--temperature=-10,25,60,85",
                 "-o", str(folder / "cal.csv"))
    assert result.returncode == 0, result.stderr
    result = rig("simulate-readings", "verify-azimuth", "--seed", "5", "--magnetometer", "--temperature=5,45,70",
                 "-o", str(folder / "ver.csv"))
    assert result.returncode == 0, result.stderr
    result = rig("solve", str(folder / "cal.csv"), "--field-nt", "52000", "--dip-deg", "55", "--temperature-model",
                 "t2", "-o", str(folder / "c.json"))
    assert result.returncode == 0, result.stderr
    assert "magnetometer: model mag12" in result.stdout and "holds for -10" in result.stdout
    return folder


def test_solve_writes_both_sensors_with_their_temperature_terms(files):
    data = json.loads((files / "c.json").read_text())
    assert data["model"] == "yan2017" and data["temperature"]["degree"] == 2
    low, high = data["temperature"]["valid_range_c"]
    assert -10.5 < low < -9.5 and 84.5 < high < 85.5
    assert data["magnetometer"]["model"] == "mag12" and data["magnetometer"]["temperature"]["degree"] == 2
    assert data["magnetometer"]["diagnostics"]["field_reference"] == {"field_nT": 52000.0, "dip_deg": 55.0}


def test_correct_appends_azimuth_and_quality(files, tmp_path):
    out = tmp_path / "out.csv"
    result = rig("correct", str(files / "c.json"), str(files / "ver.csv"), "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert "quality" in result.stdout and "PASS" in result.stdout
    rows = list(csv.DictReader(out.open()))
    header = list(rows[0])
    assert header[:12] == ["position", "inclination_deg", "toolface_deg", "azimuth_deg", "ax", "ay", "az", "bx", "by",
                           "bz", "temperature_c", "samples"]
    assert header[12:17] == ["gx", "gy", "gz", "calc_inclination_deg", "calc_toolface_deg"]
    assert "calc_azimuth_deg" in header and "calc_total_field_nT" in header and header[-1] == "temperature_in_range"
    error = angle_difference_deg([float(r["calc_azimuth_deg"]) for r in rows], [float(r["azimuth_deg"]) for r in rows])
    assert np.max(np.abs(error)) < 0.3
    assert all(r["quality"] == "ok" and r["temperature_in_range"] == "1" for r in rows)


def test_outside_the_range_is_refused_then_flagged(files, tmp_path):
    hot = tmp_path / "hot.csv"
    assert rig("simulate-readings", "verify-azimuth", "--magnetometer", "--temperature", "120", "-o",
               str(hot)).returncode == 0
    line = one_clear_line(rig("correct", str(files / "c.json"), str(hot), "-o", str(tmp_path / "o.csv")))
    assert "outside the calibrated range" in line
    result = rig("correct", str(files / "c.json"), str(hot), "-o", str(tmp_path / "o.csv"),
                 "--outside-temperature", "flag")
    assert result.returncode == 0, result.stderr
    assert {r["temperature_in_range"] for r in csv.DictReader((tmp_path / "o.csv").open())} == {"0"}


def test_quality_fails_against_the_wrong_site(files, tmp_path):
    result = rig("correct", str(files / "c.json"), str(files / "ver.csv"), "-o", str(tmp_path / "o.csv"),
                 "--field-nt", "53000")
    assert result.returncode == 0, result.stderr
    assert "FAIL" in result.stdout
    assert {r["quality"] for r in csv.DictReader((tmp_path / "o.csv").open())} == {"fail:total_field_nT"}


def test_without_the_field_the_magnetometer_is_left_alone(files, tmp_path):
    result = rig("solve", str(files / "cal.csv"), "--temperature-model", "t2", "-o", str(tmp_path / "a.json"))
    assert result.returncode == 0, result.stderr
    assert "give --field-nt and --dip-deg" in result.stdout
    assert "magnetometer" not in json.loads((tmp_path / "a.json").read_text())


def test_bad_inputs_give_one_clear_line(files, tmp_path):
    cal = str(files / "cal.csv")
    out = str(tmp_path / "x.json")
    assert "both --field-nt and --dip-deg" in one_clear_line(rig("solve", cal, "--field-nt", "52000", "-o", out))
    assert "µT" in one_clear_line(rig("solve", cal, "--field-nt", "52", "--dip-deg", "55", "-o", out))
    # too few temperatures for t2
    single = tmp_path / "single.csv"
    assert rig("simulate-readings", "yan2017-36-mag", "--magnetometer", "--temperature", "25", "-o",
               str(single)).returncode == 0
    assert "3 or more temperatures" in one_clear_line(rig("solve", str(single), "--temperature-model", "t2", "-o", out))
    # a temperature model without the column
    plain = tmp_path / "plain.csv"
    assert rig("simulate-readings", "yan2017-36", "-o", str(plain)).returncode == 0
    assert "needs column temperature_c" in one_clear_line(rig("solve", str(plain), "--temperature-model", "t1",
                                                              "-o", out))
    assert "lack column(s) bx, by, bz" in one_clear_line(rig("solve", str(plain), "--field-nt", "52000", "--dip-deg",
                                                             "55", "-o", out))
    # correcting with a compensated file needs the temperatures
    assert "need column temperature_c" in one_clear_line(rig("correct", str(files / "c.json"), str(plain), "-o",
                                                              str(tmp_path / "o.csv")))
    assert "no such file" in one_clear_line(rig("correct", str(tmp_path / "none.json"), str(plain), "-o",
                                                str(tmp_path / "o.csv")))
    usage = rig("simulate-readings", "--temperature", "warm", "-o", str(tmp_path / "w.csv"))  # argparse: usage + 1 line
    assert usage.returncode == 2 and "Traceback" not in usage.stderr
    assert "comma-separated" in usage.stderr.strip().splitlines()[-1]
    # a broken temperature part in the coefficient file
    data = json.loads((files / "c.json").read_text())
    data["magnetometer"]["temperature"]["valid_range_c"] = ["cold", 85]
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps(data))
    assert "not a number" in one_clear_line(rig("correct", str(broken), str(files / "ver.csv"), "-o",
                                                str(tmp_path / "o.csv")))
