"""The offline command line through a subprocess, bad inputs included: one clear line, no traceback."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from rig.calibration.simprobe import SimulatedProbe


def rig(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "rig.cli.main", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=60)


@pytest.fixture(scope="module")
def readings(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli")
    result = rig("simulate-readings", "yan2017-36", "--seed", "4", "-o", str(folder / "r.csv"))
    assert result.returncode == 0, result.stderr
    return folder / "r.csv"


def test_solve_then_correct(readings, tmp_path):
    coeffs = tmp_path / "c.json"
    result = rig("solve", str(readings), "-o", str(coeffs))
    assert result.returncode == 0, result.stderr
    assert "rms residual" in result.stdout and "outliers" in result.stdout
    data = json.loads(coeffs.read_text())
    assert data["model"] == "yan2017" and data["g0"] == 1.0 and data["unit"] == "g"
    assert len(data["coefficients"]) == 24 and data["coefficients"]["k11"]["standard_error"] > 0
    truth = SimulatedProbe.random(4).truth.coefficients
    assert abs(data["coefficients"]["b2"]["value"] - truth["b2"]) < 5 * data["coefficients"]["b2"]["standard_error"]

    out = tmp_path / "out.csv"
    result = rig("correct", str(coeffs), str(readings), "-o", str(out))
    assert result.returncode == 0, result.stderr
    rows = list(csv.DictReader(out.open()))
    assert list(rows[0])[-5:] == ["gx", "gy", "gz", "calc_inclination_deg", "calc_toolface_deg"]
    assert rows[0]["position"] == "1" and "samples" in rows[0]  # other columns carried through
    error = np.array([float(r["calc_inclination_deg"]) - float(r["inclination_deg"]) for r in rows])
    assert np.max(np.abs(error)) < 0.1


def test_solve_other_models_and_g0(readings, tmp_path):
    for model in ("linear12", "linear6"):
        result = rig("solve", str(readings), "--model", model, "-o", str(tmp_path / f"{model}.json"))
        assert result.returncode == 0, result.stderr
        assert json.loads((tmp_path / f"{model}.json").read_text())["model"] == model
    # readings in m/s²
    rows = list(csv.DictReader(readings.open()))
    with (tmp_path / "si.csv").open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({**row, **{a: float(row[a]) * 9.80665 for a in ("ax", "ay", "az")}})
    refused = rig("solve", str(tmp_path / "si.csv"), "-o", str(tmp_path / "si.json"))
    assert refused.returncode != 0 and "--g0 9.80665" in refused.stderr
    accepted = rig("solve", str(tmp_path / "si.csv"), "--g0", "9.80665", "--unit", "m/s2", "-o", str(tmp_path / "si.json"))
    assert accepted.returncode == 0, accepted.stderr


def write(path, text):
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("content, message", [
    ("", "empty"),
    ("inclination_deg,toolface_deg,ax,ay\n0,0,0,0\n", "missing column(s) az"),
    ("inclination_deg,toolface_deg,ax,ay,az\n", "no readings"),
    ("inclination_deg,toolface_deg,ax,ay,az\n0,0,0,0,1\n10,0,0,0.1,abc\n", "line 3, column az: 'abc' is not a number"),
    ("inclination_deg,toolface_deg,ax,ay,az\n0,0,0,0,1\n10,0,0,NaN,1\n", "line 3, column ay"),
    ("inclination_deg,toolface_deg,ax,ay,az\n0,0,0,0,1\n10,0,0,-0.17,0.98\n", "cannot determine"),
])
def test_solve_bad_inputs(tmp_path, content, message):
    result = rig("solve", write(tmp_path / "bad.csv", content), "-o", str(tmp_path / "c.json"))
    assert result.returncode == 1
    assert message in result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "c.json").exists()


def test_correct_bad_coefficient_file(readings, tmp_path):
    result = rig("correct", write(tmp_path / "c.json", "{not json"), str(readings), "-o", str(tmp_path / "o.csv"))
    assert result.returncode == 1 and "not a JSON coefficient file" in result.stderr
    result = rig("correct", write(tmp_path / "c.json", '{"format": "x"}'), str(readings), "-o", str(tmp_path / "o.csv"))
    assert result.returncode == 1 and "not a coefficient file" in result.stderr


def test_correct_needs_no_angles(readings, tmp_path):
    rows = list(csv.DictReader(readings.open()))
    with (tmp_path / "plain.csv").open("w") as handle:
        handle.write("ax,ay,az\n" + "".join(f"{r['ax']},{r['ay']},{r['az']}\n" for r in rows))
    assert rig("solve", str(readings), "-o", str(tmp_path / "c.json")).returncode == 0
    result = rig("correct", str(tmp_path / "c.json"), str(tmp_path / "plain.csv"), "-o", str(tmp_path / "o.csv"))
    assert result.returncode == 0, result.stderr


def test_sequences_commands():
    listing = rig("sequences")
    assert listing.returncode == 0 and "yan2017-36" in listing.stdout and "verify-fig4b" in listing.stdout
    shown = rig("sequences", "show", "yan2017-36", "--json")
    assert json.loads(shown.stdout)["pose_list"][18] == [19, 0.0, 0.0, 0.0]
    missing = rig("sequences", "show", "nope")
    assert missing.returncode == 1 and "no sequence named 'nope'" in missing.stderr


def test_demo_passes():
    result = rig("demo", "--seed", "2")
    assert result.returncode == 0, result.stderr
    assert "RESULT: PASS" in result.stdout
