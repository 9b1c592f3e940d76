"""The one typed reading (rig.calibration.readings): its row form, and that the schema and the API name the same fields."""

from __future__ import annotations

import numpy as np
import pytest

from rig import store
from rig.calibration.readings import (ACCELEROMETER, COLUMNS, JSON_COLUMNS, ROW_KEYS, PoseReading, PoseReadings,
                                      stand_readback)
from rig.calibration.solver import CalibrationError


def engine_like(**changes) -> PoseReading:
    fields = dict(pose_index=2, attempt=1, position=3, inclination_deg=-60.0, toolface_deg=90.0, azimuth_deg=0.0,
                  **stand_readback(-60.01, 90.02, None), ax=np.float64(0.5), ay=np.float64(-0.86), az=0.001,
                  ax_std=2e-4, ay_std=3e-4, az_std=1e-4, count=np.int64(64), rejected_count=1,
                  raw_samples=[[0.5, -0.86, 0.001]], temperature_c=21.5, phase="calibration",
                  extra={"settle_attempts": 1, "timing_s": {"move_and_wait": 1.5}})
    return PoseReading(**{**fields, **changes})


def test_the_row_form_round_trips_with_plain_numbers():
    reading = engine_like()
    row = reading.to_row()
    assert tuple(row) == COLUMNS
    assert type(row["ax"]) is float and type(row["count"]) is int
    assert row["extra"] == {"phase": "calibration", "settle_attempts": 1, "timing_s": {"move_and_wait": 1.5}}
    again = PoseReading.from_row(row)
    assert again.phase == "calibration" and again.extra == reading.extra
    assert again.to_row() == row


def test_a_dict_keeps_what_is_no_field_in_extra_and_must_have_angles_and_accelerometer():
    reading = PoseReading.from_row({"id": 7, "run_id": 1, "inclination_deg": 0, "toolface_deg": 0, "ax": 0, "ay": 1,
                                    "az": 0, "settle_s": 2.5})
    assert reading.extra == {"settle_s": 2.5} and reading.phase is None and reading.phase_name == "calibration"
    assert reading.to_row()["rejected_count"] == 0
    with pytest.raises(ValueError, match="pose 4 lacks ax, az"):
        PoseReading.from_row({"pose_index": 4, "inclination_deg": 0, "toolface_deg": 0, "ay": 1})


def test_pose_readings_give_the_fit_its_arrays():
    readings = PoseReadings((engine_like(), engine_like(position=4, azimuth_deg=None, count=16)))
    assert readings.positions == [3, 4]
    assert readings.column("azimuth_deg").tolist() == [0.0, 0.0]
    assert readings.vectors(ACCELEROMETER).shape == (2, 3)
    assert readings.standard_errors(ACCELEROMETER)[1, 0] == pytest.approx(2e-4 / 4)
    with pytest.raises(CalibrationError, match="no bx, by, bz readings"):
        readings.vectors(("bx", "by", "bz"))


def test_the_schema_and_the_api_name_the_readings_fields(tmp_path):
    db = store.open_db(tmp_path / "rig.db")
    try:
        assert tuple(c.name for c in db["pose_readings"].columns) == (*ROW_KEYS, *COLUMNS)
    finally:
        db.close()
    from server.models import Reading

    assert set(Reading.model_fields) <= set(COLUMNS) - set(JSON_COLUMNS)
