"""Finding 10: the fit accepted what cannot be a calibration. Offline `rig solve` now refuses duplicate column
names, semicolon- or tab-separated files (naming the delimiter), a reversed axis (det K <= 0 or a scale below
0.5) and an rms residual far above what the readings' spread and the stand's accuracy explain; --force writes
such a fit with a warning; in a run the same check fails the run and no certificate is issued."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from contextlib import closing

import numpy as np
import pytest

from rig import store
from rig.calibration.models import get_model
from rig.calibration.solver import RMS_REFUSAL_FACTOR, ImplausibleFit, fit_at_angles
from rig.sim import SimulatedLine
from tests.runner_fixtures import engine_on

pytestmark = pytest.mark.timeout(120)


def rig(*args):
    return subprocess.run([sys.executable, "-m", "rig.cli.main", *args], capture_output=True, text=True, timeout=60)


@pytest.fixture(scope="module")
def readings(tmp_path_factory):
    path = tmp_path_factory.mktemp("nonsense") / "r.csv"
    result = rig("simulate-readings", "yan2017-36", "--seed", "6", "-o", str(path))
    assert result.returncode == 0, result.stderr
    return path


def edited(readings, tmp_path, change) -> str:
    with open(readings, newline="") as handle:
        rows = list(csv.DictReader(handle))
    header = list(rows[0])
    header, rows = change(header, rows)
    path = tmp_path / "edited.csv"
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows([[row[name] for name in header] for row in rows] if isinstance(rows[0], dict) else rows)
    return str(path)


def test_a_good_file_still_fits(readings, tmp_path):
    result = rig("solve", str(readings), "-o", str(tmp_path / "c.json"))
    assert result.returncode == 0 and "warning" not in result.stderr, result.stderr


def test_duplicate_column_names_are_refused_naming_them(readings, tmp_path):
    def duplicate(header, rows):
        return header + ["az", "note"], [[row[n] for n in header] + [row["az"], "x"] for row in rows]
    result = rig("solve", edited(readings, tmp_path, duplicate), "-o", str(tmp_path / "c.json"))
    assert result.returncode == 1 and "column(s) az appear more than once" in result.stderr, result.stderr
    assert not (tmp_path / "c.json").exists()
    result = rig("correct", str(tmp_path / "none.json"), edited(readings, tmp_path, duplicate), "-o", "x.csv")
    assert result.returncode == 1


@pytest.mark.parametrize("delimiter, name", [(";", "semicolons (;)"), ("\t", "tabs")])
def test_a_semicolon_or_tab_separated_file_is_refused_naming_the_delimiter(readings, tmp_path, delimiter, name):
    path = tmp_path / "other.csv"
    path.write_text(readings.read_text().replace(",", delimiter))
    result = rig("solve", str(path), "-o", str(tmp_path / "c.json"))
    assert result.returncode == 1 and f"separated by {name}, not commas" in result.stderr, result.stderr


def reversed_x(header, rows):
    for row in rows:
        row["ax"] = repr(-float(row["ax"]))
    return header, rows


def test_a_reversed_axis_is_refused_and_force_writes_it_with_a_warning(readings, tmp_path):
    path = edited(readings, tmp_path, reversed_x)
    result = rig("solve", path, "-o", str(tmp_path / "c.json"))
    assert result.returncode == 1, result.stderr
    assert "axis x reads reversed" in result.stderr and "(gravity-down convention? wiring?)" in result.stderr
    assert not (tmp_path / "c.json").exists()
    forced = rig("solve", path, "--force", "-o", str(tmp_path / "c.json"))
    assert forced.returncode == 0 and "warning:" in forced.stderr and "axis x reads reversed" in forced.stderr
    assert json.loads((tmp_path / "c.json").read_text())["coefficients"]["k11"]["value"] < -0.9


def test_gravity_down_readings_name_every_axis(readings, tmp_path):
    def gravity_down(header, rows):
        for row in rows:
            for name in ("ax", "ay", "az"):
                row[name] = repr(-float(row[name]))
        return header, rows
    result = rig("solve", edited(readings, tmp_path, gravity_down), "-o", str(tmp_path / "c.json"))
    assert result.returncode == 1 and "axis x, y, z reads reversed" in result.stderr, result.stderr


def test_angles_in_radians_are_refused_with_the_rms_and_the_likely_causes(readings, tmp_path):
    def radians(header, rows):
        for row in rows:
            for name in ("inclination_deg", "toolface_deg"):
                row[name] = repr(float(np.radians(float(row[name]))))
        return header, rows
    result = rig("solve", edited(readings, tmp_path, radians), "--model", "linear12", "-o", str(tmp_path / "c.json"))
    assert result.returncode == 1, result.stderr
    assert "rms residual on axis" in result.stderr and "angles in radians" in result.stderr
    assert "wrong g0" in result.stderr and "poses out of order" in result.stderr


def test_poses_out_of_order_are_refused(readings, tmp_path):
    def shuffled(header, rows):
        readings_only = [(row["ax"], row["ay"], row["az"]) for row in rows]
        order = np.random.default_rng(3).permutation(len(rows))
        for row, k in zip(rows, order):
            row["ax"], row["ay"], row["az"] = readings_only[k]
        return header, rows
    result = rig("solve", edited(readings, tmp_path, shuffled), "-o", str(tmp_path / "c.json"))
    assert result.returncode == 1 and "rms residual" in result.stderr, result.stderr


def test_the_rms_threshold_counts_the_readings_own_spread():
    """A noisy probe's fit is explained by its own spread: the same residual passes with it, fails without."""
    from rig.plans.sequences import load

    sequence = load("yan2017-36")
    inclination = np.array([p.inclination_deg for p in sequence.poses])
    toolface = np.array([p.toolface_deg for p in sequence.poses])
    from rig.calibration.frames import gravity_vector

    rng = np.random.default_rng(1)
    noisy = gravity_vector(inclination, toolface, 1.0) + rng.normal(0, 0.02, (len(inclination), 3))
    with pytest.raises(ImplausibleFit, match=f"refused above {RMS_REFUSAL_FACTOR:g} times"):
        fit_at_angles(get_model("yan2017"), inclination, toolface, noisy)
    fit_at_angles(get_model("yan2017"), inclination, toolface, noisy, reading_noise=0.02)


def test_in_a_run_a_reversed_axis_fails_the_run_and_no_certificate_is_issued(tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    with SimulatedLine(stands=1, time_scale=50.0, seed=91) as line:
        probe = line.stands[0].probe
        for name in get_model("yan2017").axis_coefficient_names(0):  # the x axis wired reversed
            probe.truth.coefficients[name] = -probe.truth.coefficients[name]
        engine = engine_on(line, tmp_path / "runs.db", probe_link="probe_tcp")
        run_id = engine.start_run("sim-1", probe.serial, "yan2017-sphere-12", operator="op",
                                  options={"time_scale": 50.0, "verification": "verify-smoke", "samples_per_pose": 16})
        assert engine.wait(run_id, 90) == "failed"
    with closing(store.open_db(tmp_path / "runs.db")) as db:
        run = store.get_run(db, run_id)
        assert "axis x reads reversed" in run["reason"], run["reason"]
        assert store.find_certificates(db, run_id=run_id) == []
