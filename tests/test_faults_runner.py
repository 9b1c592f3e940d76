"""Faults the sequencer must survive, each ending in its documented state (docs/protocols.md, faults).

- a flapping link: the probe's TCP link dropped and refused again and again while the stand drops 30 %
  of its replies: the run suspends and resumes as often as it must, and completes with every pose
  measured exactly once;
- a stalled axis: the run fails, naming the axis, the stand is told to stop, no certificate;
- corrupt probe frames: counted in the reading's rejected_count, never averaged in.
"""

from __future__ import annotations

import random
import threading
import time
from contextlib import closing

import numpy as np
import pytest

from rig import store
from rig.sim import SimulatedLine
from tests.runner_fixtures import engine_on, wait_for

pytestmark = pytest.mark.timeout(180)
OPTIONS = {"time_scale": 50.0, "verification": "verify-smoke", "samples_per_pose": 16, "retry_interval_s": 1.0,
           "retry_interval_max_s": 4.0}
POSES = 12 + 5


@pytest.fixture(scope="module")
def line():
    with SimulatedLine(stands=3, time_scale=50.0, seed=51) as simulated:
        yield simulated


@pytest.fixture
def engine(line, tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    db_path = tmp_path / "faults.db"
    engine = engine_on(line, db_path, probe_link="probe_tcp")
    yield engine
    engine.shutdown(5)
    for stand in line.stands:
        stand.faults.clear()
        stand.reset()


def state(engine, run_id):
    with closing(store.open_db(engine.db_path)) as db:
        return store.get_run(db, run_id)


def integrity(engine) -> str:
    with closing(store.open_db(engine.db_path)) as db:
        return db.execute("PRAGMA integrity_check").fetchone()[0]


@pytest.mark.parametrize("seed", [1])  # each seed costs ~20 s of real Modbus timeouts
def test_a_flapping_link_ends_completed_with_every_pose_once(engine, line, seed):
    stand = line.stands[0]
    rng = random.Random(seed)
    stand.faults.set("drop_rate", 0.3)
    run_id = engine.start_run("sim-1", stand.probe.serial, "yan2017-sphere-12", operator="op", options=OPTIONS)
    stop = threading.Event()
    flaps = []

    def flap():  # bounded: at most 6 outages of 0.1-0.4 s, 0.2-0.6 s apart
        for _ in range(6):
            if stop.wait(rng.uniform(0.2, 0.6)):
                break
            stand.faults.set("probe_disconnect", True)
            flaps.append(time.monotonic())
            stop.wait(rng.uniform(0.1, 0.4))
            stand.faults.set("probe_disconnect", False)

    flapper = threading.Thread(target=flap, daemon=True)
    try:
        wait_for(lambda: state(engine, run_id)["poses_done"] >= 2, 60, "2 poses")
        flapper.start()
        flapper.join(30)
        assert engine.wait(run_id, 150) == "completed"
    finally:
        stop.set()
        flapper.join(5)
        stand.faults.set("probe_disconnect", False)
        stand.faults.set("drop_rate", 0.0)
    assert len(flaps) >= 3
    with closing(store.open_db(engine.db_path)) as db:
        firsts = sorted(r["pose_index"] for r in store.all_readings(db, run_id) if r["attempt"] == 1)
        committed = sorted(r["pose_index"] for r in store.committed_readings(db, run_id))
        states = [e["state"] for e in store.run_events(db, run_id, kind="state")]
        assert len(store.find_certificates(db, run_id=run_id)) == 1
    assert firsts == committed == list(range(POSES))  # every pose once: none lost, none measured twice
    assert states.count("suspended") >= 1 and states[-1] == "completed"
    for i, name in enumerate(states[:-1]):  # every suspension ends in running again
        if name == "suspended":
            assert states[i + 1] == "running"
    assert integrity(engine) == "ok"


def test_a_stalled_axis_fails_the_run_naming_the_axis(engine, line):
    stand = line.stands[1]
    run_id = engine.start_run("sim-2", stand.probe.serial, "yan2017-sphere-12", operator="op", options=OPTIONS)
    wait_for(lambda: state(engine, run_id)["poses_done"] >= 3, 60, "3 poses")
    stops_before = stand.stops
    stand.faults.set("stall", "toolface")
    assert engine.wait(run_id, 60) == "failed"
    final = state(engine, run_id)
    assert "stall" in final["reason"] and "toolface" in final["reason"], final["reason"]
    assert stand.stops > stops_before  # the stand was told to stop
    with closing(store.open_db(engine.db_path)) as db:
        assert store.find_certificates(db, run_id=run_id) == []
        assert len(store.committed_readings(db, run_id)) < POSES
    assert integrity(engine) == "ok"


def test_corrupt_probe_frames_are_counted_and_never_averaged_in(engine, line):
    stand = line.stands[2]
    run_id = engine.start_run("sim-3", stand.probe.serial, "yan2017-sphere-12", operator="op", options=OPTIONS)
    wait_for(lambda: state(engine, run_id)["poses_done"] >= 2, 60, "2 poses")
    stand.faults.set("probe_corrupt", 8)
    wait_for(lambda: stand.faults.probe_corrupt == 0, 30, "the corrupt frames to be sent")
    assert engine.wait(run_id, 90) == "completed"
    with closing(store.open_db(engine.db_path)) as db:
        rows = store.all_readings(db, run_id)
    hit = [r for r in rows if r["rejected_count"]]
    assert hit, "no reading counted a rejected frame"
    assert 1 <= sum(r["rejected_count"] for r in rows) <= 8
    for row in rows:
        raw = np.array(row["raw_samples"], dtype=float)
        assert row["count"] == OPTIONS["samples_per_pose"] == len(raw)  # the corrupt ones were replaced
        assert np.isfinite(raw).all()
        assert row["ax"] == pytest.approx(raw[:, 0].mean(), abs=1e-9)  # the mean is of accepted frames only
        assert np.abs(raw[:, :3] - raw[:, :3].mean(axis=0)).max() < 0.005  # no garbage frame among them
    for row in hit:
        kinds = row["extra"]["rejected"]
        assert kinds["checksum"] + kinds["malformed"] == row["rejected_count"] - kinds["timeout"]
        assert kinds["checksum"] + kinds["malformed"] >= 1
    assert integrity(engine) == "ok"
