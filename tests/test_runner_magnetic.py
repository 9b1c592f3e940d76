"""A survey run: accelerometer and magnetometer on one sitting, azimuth verified, on the certificate."""

from __future__ import annotations

from contextlib import closing

import pytest

from rig import store
from rig.calibration.magnetic import ProbeCalibration
from rig.sim import SimulatedLine
from tests.runner_fixtures import engine_on

pytestmark = pytest.mark.timeout(120)
FIELD_NT, DIP_DEG = 52000.0, 55.0
TIME_SCALE = 200.0  # the survey run's accuracy is judged, not its time: it goes by fast


@pytest.fixture(scope="module")
def line():
    with SimulatedLine(stands=1, time_scale=TIME_SCALE, seed=31, magnetometer=True, field_nT=FIELD_NT,
                       dip_deg=DIP_DEG) as simulated:
        yield simulated


@pytest.fixture
def engine(line, tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    engine = engine_on(line, tmp_path / "mag.db")
    yield engine
    engine.shutdown(5)


def test_survey_run_calibrates_the_magnetometer_and_verifies_azimuth(engine, line):
    run_id = engine.start_run("sim-1", line.stands[0].probe.serial, "yan2017-36-mag", operator="op",
                              options={"time_scale": TIME_SCALE, "verification": "verify-azimuth",
                                       "samples_per_pose": 16, "field_nT": FIELD_NT, "dip_deg": DIP_DEG})
    assert engine.wait(run_id, 100) == "completed"
    with closing(store.open_db(engine.db_path)) as db:
        cert = store.certificate_document(db, store.find_certificates(db, run_id=run_id)[0]["id"])
    assert cert["result"] == "pass"
    calibration = ProbeCalibration.from_dict(cert["coefficients"])
    assert calibration.magnetometer is not None and calibration.magnetometer.unit == "nT"
    verification = cert["verification"]
    assert verification["azimuth_error_deg"]["max_abs"] < 0.3
    assert verification["quality"]["result"] == "pass"
    assert "azimuth" in verification["decision_rule"]["text"]
    assert all(r["bx"] is not None for r in cert["readings"])
    assert cert["uncertainty"]["azimuth"]["expanded_deg"] > 0
    from rig.certificates.firmware import certificate_coefficient_file
    from rig.runner.certificate_files import render_pdf

    assert "MAGMODEL mag12 1" in certificate_coefficient_file(cert)
    pdf_path = engine.db_path.parent / "survey.pdf"
    render_pdf(cert, pdf_path)
    import shutil
    import subprocess

    if shutil.which("pdftotext"):
        text = subprocess.run(["pdftotext", str(pdf_path), "-"], capture_output=True, text=True, timeout=30).stdout
        assert "azimuth" in text


def test_a_field_reference_needs_both_numbers(engine, line):
    with pytest.raises(ValueError, match="both field_nT and dip_deg"):
        engine.start_run("sim-1", line.stands[0].probe.serial, operator="op", options={"field_nT": FIELD_NT})


def test_rig_sim_with_magnetometer_and_rig_calibrate_over_the_wires(tmp_path):
    from tests.runner_fixtures import calibrate_args, rig, sim_process

    extra = ("--magnetometer", "--field-nt", "50000", "--dip-deg", "60")
    with sim_process(seed=5, extra=extra) as endpoints:
        args = calibrate_args(endpoints, tmp_path / "m.db", "modbus_tcp", 0, "--sequence", "yan2017-36-mag",
                              "--option", "verification=verify-azimuth", "--option", "field_nT=50000",
                              "--option", "dip_deg=60", "--option", "samples_per_pose=16")
        result = rig(*args, env={"RIG_KEY_DIR": str(tmp_path / "keys")})
        assert result.returncode == 0, result.stdout + result.stderr
        assert "completed: PASS" in result.stdout
        read = rig("probe", "read", f"serial://{endpoints['stands'][0]['probe']}", "--count", "8")
        assert read.returncode == 0 and "bx" in read.stdout
    refused = rig("sim", "--field-nt", "50000")
    assert refused.returncode == 1 and "--magnetometer" in refused.stderr
