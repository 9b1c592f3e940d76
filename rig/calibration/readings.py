"""One pose's reading, the one place its fields are named (the SQL schema names its columns again).

A reading is what the probe gave at one pose of a run, the means and spreads of its channels over
the samples averaged and the samples themselves, with the pose's commanded angles and the stand's
readback there. The runner makes one per pose and attempt; the store keeps it as a row of
pose_readings (`to_row`/`from_row`, rig/store/schema.py); the fit and the verification take the
arrays of several (`PoseReadings`); the certificate, the journal, the live events and the CSV export
take their field names from the groups below. So a new channel is a field here, a column in the
schema, and the code that measures it.

Pure: plain values in and out, no I/O; the store encodes the JSON columns.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Iterable, Mapping

import numpy as np

from rig.calibration.solver import CalibrationError
from rig.errors import InvalidInput

ACCELEROMETER = ("ax", "ay", "az")
MAGNETOMETER = ("bx", "by", "bz")
#: The probe's channels a reading keeps the mean of, a field each, named as the probe names the channel.
CHANNELS = (*ACCELEROMETER, *MAGNETOMETER, "temperature_c")
#: The accelerometer channels' sample standard deviations (each channel's name + "_std").
ACCELEROMETER_STD = tuple(f"{name}_std" for name in ACCELEROMETER)
#: The stand's readback of its angles when in position (also what a moving stand's progress events show).
STAND_ANGLES = ("stand_inclination_deg", "stand_toolface_deg", "stand_azimuth_deg")


@dataclass(frozen=True, kw_only=True)
class PoseReading:
    """One pose's reading at one attempt, in the order of pose_readings' columns (metadata says which are
    JSON columns, and which field lives inside `extra`)."""

    pose_index: int | None = None  # 0-based index in the run's plan
    attempt: int | None = None  # 2 for a pose measured again (a flagged outlier)
    position: int | None = None  # the sequence's own 1-based number (Table 1)
    inclination_deg: float  # the commanded stand angles
    toolface_deg: float
    azimuth_deg: float | None = None
    stand_inclination_deg: float | None = None  # the stand's readback when in position
    stand_toolface_deg: float | None = None
    stand_azimuth_deg: float | None = None
    ax: float  # means, in the probe's unit
    ay: float
    az: float
    ax_std: float | None = None  # sample standard deviations
    ay_std: float | None = None
    az_std: float | None = None
    bx: float | None = None  # magnetometer means, if the probe has one
    by: float | None = None
    bz: float | None = None
    count: int | None = None  # samples averaged
    rejected_count: int | None = None  # samples the probe's link rejected (bad checksum, malformed, timeout)
    raw_samples: list | None = field(default=None, metadata={"json": True})
    temperature_c: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict, metadata={"json": True})  # the runner's diagnostics
    at: str | None = None  # when it was committed (the store sets it)
    phase: str | None = field(default=None, metadata={"in_extra": True})  # "calibration" or a verification's name

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> PoseReading:
        """A reading from its pose_readings row (JSON columns decoded, or left out) or any dict like it; keys that
        are neither a field nor the row's own (id, run_id) go into extra. Raises ValueError naming what a
        reading cannot lack."""
        missing = [name for name in REQUIRED if row.get(name) is None]
        if missing:
            raise InvalidInput(f"the reading of pose {row.get('pose_index')} lacks {', '.join(missing)}")
        extra = {**(row.get("extra") or {}), **{k: v for k, v in row.items() if k not in _FIELDS and k not in ROW_KEYS}}
        stored_phase = extra.pop("phase", None)
        phase = row.get("phase") or stored_phase
        return cls(**{name: row[name] for name in COLUMNS if name in row and name != "extra"}, extra=extra,
                   phase=phase)

    def to_row(self) -> dict:
        """The pose_readings columns (JSON columns as values, for the store to encode), numbers as plain Python
        numbers (numpy scalars are not), counts as integers."""
        row = {name: _plain(getattr(self, name)) for name in COLUMNS}
        row["extra"] = {"phase": self.phase, **self.extra} if self.phase is not None else dict(self.extra)
        for name in INTEGER_COLUMNS:
            if row[name] is not None:
                row[name] = int(row[name])
        row["rejected_count"] = int(self.rejected_count or 0)
        return row

    def values(self, names: Iterable[str]) -> dict:
        """The named fields, in the order named (one of the groups of this module, or any)."""
        return {name: getattr(self, name) for name in names}

    @property
    def phase_name(self) -> str:
        """The phase, a reading that does not say taken as a calibration pose."""
        return self.phase or "calibration"


def _plain(value):
    return value.item() if hasattr(value, "item") else value  # numpy scalars into Python numbers


_FIELDS = frozenset(f.name for f in fields(PoseReading))
#: pose_readings' columns a reading sets, in the schema's order (the row's id and run_id are the store's).
COLUMNS = tuple(f.name for f in fields(PoseReading) if not f.metadata.get("in_extra"))
#: The columns that hold JSON; every other is a plain number or text.
JSON_COLUMNS = tuple(f.name for f in fields(PoseReading) if f.metadata.get("json"))
#: The columns a fit or a certificate entry reads: all but the JSON ones, in the schema's order.
VALUE_COLUMNS = tuple(name for name in COLUMNS if name not in JSON_COLUMNS)
INTEGER_COLUMNS = ("pose_index", "attempt", "position", "count")
#: What a reading cannot lack: the commanded angles and the accelerometer's means.
REQUIRED = ("inclination_deg", "toolface_deg", *ACCELEROMETER)
#: A stored row's own keys, which are no field of the reading.
ROW_KEYS = ("id", "run_id")
#: What the journal's 'pose' event says of its reading (beside attempt and reading_id).
JOURNAL_FIELDS = ("position", "inclination_deg", "toolface_deg", *ACCELEROMETER)
#: What the runner's live 'committed' event shows of a reading (beside attempt).
LIVE_FIELDS = (*STAND_ANGLES, *ACCELEROMETER, *ACCELEROMETER_STD)
#: What a run's event stream adds to the journal's 'pose' event from the stored reading.
STREAM_FIELDS = (*STAND_ANGLES, *ACCELEROMETER_STD, "count", "temperature_c")
#: The reading's fields in a READINGS.csv file (which adds run_id, phase, and `samples` for count).
CSV_FIELDS = ("position", "inclination_deg", "toolface_deg", "azimuth_deg", *ACCELEROMETER, *MAGNETOMETER,
              "temperature_c")


def stand_readback(inclination_deg: float, toolface_deg: float, azimuth_deg: float | None) -> dict:
    """The stand's readback angles under the reading's field names."""
    return dict(zip(STAND_ANGLES, (inclination_deg, toolface_deg, azimuth_deg)))


@dataclass(frozen=True)
class PoseReadings:
    """The readings of some poses, in pose order, as the arrays the fit and the verification take."""

    readings: tuple[PoseReading, ...]

    @classmethod
    def from_rows(cls, rows: Iterable[Mapping[str, Any]]) -> PoseReadings:
        return cls(tuple(PoseReading.from_row(row) for row in rows))

    def __len__(self) -> int:
        return len(self.readings)

    @property
    def positions(self) -> list[int]:
        return [reading.position for reading in self.readings]

    def column(self, name: str) -> np.ndarray:
        """One field of every reading (a missing one as 0: azimuth of a stand without that axis)."""
        values = [getattr(reading, name) for reading in self.readings]
        return np.array([0.0 if value is None else value for value in values], dtype=float)

    def vectors(self, names: tuple[str, str, str]) -> np.ndarray:
        """Three channels' means, one row a pose (ACCELEROMETER or MAGNETOMETER)."""
        missing = [name for name in names if any(getattr(reading, name) is None for reading in self.readings)]
        if missing:
            raise CalibrationError(f"the probe gave no {', '.join(missing)} readings; the magnetometer cannot be "
                                   "calibrated (start the run without field_nT and dip_deg)")
        return np.array([[getattr(reading, name) for name in names] for reading in self.readings], dtype=float)

    def standard_errors(self, names: tuple[str, str, str]) -> np.ndarray | None:
        """Each mean reading's standard error (spread / sqrt(samples)), or None where a pose lacks its spread."""
        stds = [getattr(reading, f"{name}_std", None) for reading in self.readings for name in names]
        counts = [reading.count for reading in self.readings]
        if any(v is None for v in stds) or any(not c for c in counts):
            return None
        spread = np.array(stds, dtype=float).reshape(len(self.readings), len(names))
        return spread / np.sqrt(np.array(counts, dtype=float))[:, None]
