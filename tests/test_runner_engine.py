"""The RunEngine in-process against an in-process simulated line (still over loopback TCP and ptys).

Pause and resume, one run per stand, runs in parallel, and the rule that a run completes (and
says PASS) only with its certificate committed.
"""

from __future__ import annotations

import time
from contextlib import closing

import pytest

from rig import store
from rig.runner import InvalidTransition
from rig.sim import SimulatedLine
from rig.store.errors import StandBusy
from tests.runner_fixtures import engine_on, wait_for

pytestmark = pytest.mark.timeout(120)
TIME_SCALE = 50.0
FAST = {"time_scale": TIME_SCALE}


@pytest.fixture(scope="module")
def line():
    with SimulatedLine(stands=2, time_scale=TIME_SCALE, seed=21) as simulated:
        yield simulated


@pytest.fixture
def engine(line, tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    db_path = tmp_path / "engine.db"
    engine = engine_on(line, db_path, protocols=("modbus_tcp", "ascii"))
    yield engine
    engine.shutdown(5)


def serial(line, k=0):
    return line.stands[k].probe.serial


def state_of(engine, run_id):
    with closing(store.open_db(engine.db_path)) as db:
        return store.get_run(db, run_id)


def test_pause_holds_and_resume_completes(engine, line):
    run_id = engine.start_run("sim-1", serial(line), operator="op", options=FAST)
    wait_for(lambda: state_of(engine, run_id)["poses_done"] >= 3, 30, "3 poses")
    assert engine.pause(run_id) == "pausing"
    wait_for(lambda: state_of(engine, run_id)["state"] == "paused", 30, "paused")
    held = state_of(engine, run_id)["poses_done"]
    time.sleep(0.4)
    assert state_of(engine, run_id)["poses_done"] == held
    with pytest.raises(InvalidTransition):
        engine.pause(run_id)
    assert engine.resume(run_id) == "running"
    assert engine.wait(run_id, 60) == "completed"
    with pytest.raises(InvalidTransition):
        engine.resume(run_id)


def test_one_run_per_stand_and_two_stands_in_parallel(engine, line):
    first = engine.start_run("sim-1", serial(line, 0), operator="op", options=FAST)
    with pytest.raises(StandBusy):
        engine.start_run("sim-1", serial(line, 0), operator="op", options=FAST)
    second = engine.start_run("sim-2", serial(line, 1), operator="op", options=FAST)
    assert engine.wait(first, 60) == "completed"
    assert engine.wait(second, 60) == "completed"
    with closing(store.open_db(engine.db_path)) as db:
        assert {c["run_id"] for c in store.find_certificates(db)} == {first, second}
    # the stand is free again
    third = engine.start_run("sim-1", serial(line, 0), operator="op", options=FAST)
    engine.abort(third, by="op")
    assert engine.wait(third, 30) == "aborted"


def test_no_completed_state_without_a_committed_certificate(engine, line, tmp_path, monkeypatch):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("the key folder cannot be made here")
    monkeypatch.setenv("RIG_KEY_DIR", str(blocker / "keys"))
    run_id = engine.start_run("sim-1", serial(line), operator="op", options=FAST)
    assert engine.wait(run_id, 60) == "failed"
    with closing(store.open_db(engine.db_path)) as db:
        states = [e["state"] for e in store.run_events(db, run_id, kind="state")]
        assert "completed" not in states
        assert store.find_certificates(db, run_id=run_id) == []
        assert store.committed_readings(db, run_id)  # the readings are kept: nothing is lost


def test_bad_start_requests_are_refused_before_anything_moves(engine, line):
    with pytest.raises(ValueError, match="not configured"):
        engine.start_run("sim-9", serial(line), operator="op")
    with pytest.raises(ValueError, match="serial"):
        engine.start_run("sim-1", "  ", operator="op")
    with pytest.raises(ValueError, match="unknown run option"):
        engine.start_run("sim-1", serial(line), operator="op", options={"speed": 3})
    with pytest.raises(ValueError, match="no sequence named"):
        engine.start_run("sim-1", serial(line), "nope", operator="op")
    with pytest.raises(ValueError, match="verification sequence"):
        engine.start_run("sim-1", serial(line), "verify-fig4a", operator="op")
    with pytest.raises(ValueError, match="operator"):
        engine.start_run("sim-1", serial(line), operator="")
    with closing(store.open_db(engine.db_path)) as db:
        assert store.list_runs(db) == []


def test_qualification_run_verifies_over_both_fig4_sweeps(engine, line):
    run_id = engine.start_run("sim-2", serial(line, 1), operator="op",
                              options={**FAST, "qualification": True, "samples_per_pose": 16})
    assert engine.wait(run_id, 120) == "completed"
    with closing(store.open_db(engine.db_path)) as db:
        cert = store.certificate_document(db, store.find_certificates(db, run_id=run_id)[0]["id"])
    verification = cert["verification"]
    assert verification["sequence"] == "verify-fig4a + verify-fig4b"
    assert [s["sequence"] for s in verification["sweeps"]] == ["verify-fig4a", "verify-fig4b"]
    assert verification["poses"] == 76 + 180
    assert verification["inclination_error_deg"]["max_abs"] < 0.2
    phases = [r["phase"] for r in cert["readings"]]
    assert phases == ["calibration"] * 36 + ["verify-fig4a"] * 76 + ["verify-fig4b"] * 180


def test_a_slipped_pose_is_flagged_and_measured_again_once(engine, line):
    stand = line.stands[0]
    run_id = engine.start_run("sim-1", serial(line), operator="op", options=FAST)
    try:
        wait_for(lambda: state_of(engine, run_id)["poses_done"] >= 10, 30, "10 poses")
        stand.faults.set("slip", 1)
        assert engine.wait(run_id, 60) == "completed"
    finally:
        stand.faults.clear()
    with closing(store.open_db(engine.db_path)) as db:
        again = [r for r in store.all_readings(db, run_id) if r["attempt"] == 2]
        notes = [e for e in store.run_events(db, run_id, kind="note") if "outlier" in e["detail"].get("note", "")]
        cert = store.certificate_document(db, store.find_certificates(db, run_id=run_id)[0]["id"])
    assert len(again) == 1 and 10 <= again[0]["pose_index"] < 36
    assert [n["pose_index"] for n in notes] == [again[0]["pose_index"]]
    used = {r["pose_index"]: r["attempt"] for r in cert["readings"]}
    assert used[again[0]["pose_index"]] == 2  # the certificate holds the re-measured reading
    assert cert["coefficients"]["diagnostics"]["outliers"] == []
    assert cert["result"] == "pass"


def test_a_probe_that_never_settles_fails_its_pose_with_the_reason(engine, line):
    stand = line.stands[1]
    stand.faults.set("vibration_g", 0.01)
    try:
        run_id = engine.start_run("sim-2", serial(line, 1), operator="op", options={**FAST, "settle_attempts": 3})
        assert engine.wait(run_id, 60) == "failed"
    finally:
        stand.faults.clear()
    reason = state_of(engine, run_id)["reason"]
    assert "never settled at position 1" in reason and "3 samples" in reason and "clamped" in reason
    assert stand.stops >= 1  # cleanup commanded the stand to stop


def test_a_certificate_recomputes_from_its_own_readings(engine, line):
    from rig.calibration.models import get_model
    from rig.calibration.solver import fit_at_angles
    from rig.certificates.signing import verify

    run_id = engine.start_run("sim-1", serial(line), operator="op", options=FAST)
    assert engine.wait(run_id, 60) == "completed"
    with closing(store.open_db(engine.db_path)) as db:
        cert = store.certificate_document(db, store.find_certificates(db, run_id=run_id)[0]["id"])
    assert verify(cert)[0]
    calibration = [r for r in cert["readings"] if r["phase"] == "calibration"]
    assert len(calibration) == 36 and all(len(r["raw_samples"]) == r["count"] for r in calibration)
    refit = fit_at_angles(get_model(cert["method"]["model"]), [r["inclination_deg"] for r in calibration],
                          [r["toolface_deg"] for r in calibration], [[r["ax"], r["ay"], r["az"]] for r in calibration],
                          g0=cert["coefficients"]["g0"])
    for name, entry in cert["coefficients"]["coefficients"].items():
        assert abs(refit.coefficients[name] - entry["value"]) < 1e-12, name
    temperatures = [r["temperature_c"] for r in cert["readings"]]
    assert cert["validity"]["temperature_range_c"] == [min(temperatures), max(temperatures)]
    assert "not temperature compensated" in cert["validity"]["basis"]
