"""A temperature calibration from runs in the chamber: runs at three temperatures, exported, pooled, solved."""

from __future__ import annotations

import json
from contextlib import closing

import pytest

from rig import store
from rig.sim import SimulatedLine
from tests.runner_fixtures import engine_on, rig

pytestmark = pytest.mark.timeout(180)
TIME_SCALE = 200.0  # the compensation is judged, not the runs' time: they go by fast


def test_runs_at_three_chamber_temperatures_give_a_compensated_calibration(tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    db_path = tmp_path / "chamber.db"
    with SimulatedLine(stands=1, time_scale=TIME_SCALE, seed=41) as line:
        engine = engine_on(line, db_path)
        stand = line.stands[0]
        run_ids = []
        for celsius in (-10.0, 25.0, 85.0):
            stand.set_chamber(celsius, 0.0)
            run_id = engine.start_run("sim-1", stand.probe.serial, operator="op",
                                      options={"time_scale": TIME_SCALE, "verification": "", "samples_per_pose": 16})
            assert engine.wait(run_id, 60) == "completed"
            run_ids.append(run_id)
        engine.shutdown(5)
    pooled = tmp_path / "pooled.csv"
    exported = rig("runs", "export", *map(str, run_ids), "--db", str(db_path), "-o", str(pooled))
    assert exported.returncode == 0, exported.stderr
    assert "wrote 108 readings of 3 run(s)" in exported.stdout
    coefficients = tmp_path / "t2.json"
    solved = rig("solve", str(pooled), "--temperature-model", "t2", "-o", str(coefficients))
    assert solved.returncode == 0, solved.stderr
    temperature = json.loads(coefficients.read_text())["temperature"]
    low, high = temperature["valid_range_c"]
    assert low < -5 and high > 80
    # one run's certificate states the temperatures it was made at
    with closing(store.open_db(db_path)) as db:
        cert = store.certificate_document(db, store.find_certificates(db, run_id=run_ids[2])[0]["id"])
    span = cert["validity"]["temperature_range_c"]
    assert 80 < span[0] <= span[1] < 90
    missing = rig("runs", "export", "999", "--db", str(db_path), "-o", str(tmp_path / "x.csv"))
    assert missing.returncode == 1 and "999" in missing.stderr
