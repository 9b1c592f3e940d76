"""Finding 7: a stand given by URL, with no reference record, got a PASS certificate quoting an assumed 0.05°
without saying so. The certificate now says "stand reference: none", the accuracy it assumed and where that
came from; a stand with a reference record says where its accuracy came from too."""

from __future__ import annotations

from contextlib import closing

import pytest

from rig import store
from rig.runner import RunEngine
from rig.sim import SimulatedLine
from rig.runner.stations import Station, bindings, has_reference_record, register_stations, simulated_stations

pytestmark = pytest.mark.timeout(120)
OPTIONS = {"time_scale": 50.0, "verification": "verify-smoke", "samples_per_pose": 16}


def certificate_of(db_path, run_id) -> dict:
    with closing(store.open_db(db_path)) as db:
        rows = store.find_certificates(db, run_id=run_id)
        assert len(rows) == 1, rows
        return store.certificate_document(db, rows[0]["id"])


def test_a_url_stand_without_a_reference_record_says_so_on_its_certificate(tmp_path, monkeypatch):
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    db_path = tmp_path / "ref.db"
    with SimulatedLine(stands=2, time_scale=50.0, seed=81) as line:
        referenced = simulated_stations(line.endpoints(), probe_link="probe_tcp")[1]
        url = referenced.stand_url.replace(line.endpoints()["stands"][1]["modbus_tcp"],
                                           line.endpoints()["stands"][0]["modbus_tcp"])
        probe = f"socket://{line.endpoints()['stands'][0]['probe_tcp']}"
        bare = Station(url, url, probe, {"name": url})  # what `rig calibrate --stand URL --probe ...` registers
        with closing(store.open_db(db_path)) as db:
            register_stations(db, [bare, referenced])
            assert not has_reference_record(store.get_stand(db, url))
            assert has_reference_record(store.get_stand(db, referenced.id))
        engine = RunEngine(db_path, bindings([bare, referenced]))
        runs = {engine.start_run(url, line.stands[0].probe.serial, "yan2017-sphere-12", "op", OPTIONS): "bare",
                engine.start_run(referenced.id, line.stands[1].probe.serial, "yan2017-sphere-12", "op", OPTIONS):
                    "referenced"}
        for run_id in runs:
            assert engine.wait(run_id, 90) == "completed"
    for run_id, kind in runs.items():
        stand = certificate_of(db_path, run_id)["stand"]
        statements = certificate_of(db_path, run_id)["statements"]
        if kind == "bare":
            assert stand["reference"] == "none" and stand["attitude_accuracy_deg"] == 0.05
            assert stand["attitude_accuracy_source"].startswith("assumed: the stand has no reference record")
            assert any(s.startswith("Stand reference: none. The attitude accuracy ±0.05°") for s in statements)
        else:
            assert "reference" not in stand and stand["attitude_accuracy_source"] == "the stand's reference record"
            assert not any("Stand reference: none" in s for s in statements)
