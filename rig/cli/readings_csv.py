"""READINGS.csv: the probe's averaged readings at stand angles, one pose a row, with a header.

Columns `ax`, `ay`, `az` are required; `inclination_deg` and `toolface_deg` (the stand's angles)
when fitting. Every other column is kept as text and written back unchanged, so a file can carry
position, azimuth_deg, bx.., temperature_c, samples or anything a plant adds. A column name may
appear once (two `ax` columns made the last one win silently, and `rig correct` overwrote a column
it carried through), and the file is comma-separated: a header that is semicolon- or
tab-separated is refused naming the delimiter it found.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig.calibration.readings import ACCELEROMETER, CSV_FIELDS
from rig.errors import RigError

ACCEL_COLUMNS = ACCELEROMETER
ANGLE_COLUMNS = ("inclination_deg", "toolface_deg")
#: Optional numeric columns: checked when present, carried through (a reading's fields, and `samples` its count).
OPTIONAL_NUMERIC = (*(name for name in CSV_FIELDS if name not in (*ACCEL_COLUMNS, *ANGLE_COLUMNS)), "samples")


class ReadingsError(RigError, ValueError):
    """A readings file that cannot be used; the message names the file, the line and the fix."""


@dataclass
class ReadingsTable:
    header: list[str]
    rows: list[dict[str, str]]
    path: str

    def column(self, name: str) -> np.ndarray:
        return np.array([float(row[name]) for row in self.rows])

    def has(self, name: str) -> bool:
        return name in self.header

    @property
    def accel(self) -> np.ndarray:
        return np.column_stack([self.column(name) for name in ACCEL_COLUMNS])

    @property
    def positions(self) -> list[int]:
        if self.has("position"):
            return [int(float(row["position"])) for row in self.rows]
        return list(range(1, len(self.rows) + 1))


def read(path: str | Path, *, need_angles: bool) -> ReadingsTable:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ReadingsError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise ReadingsError(f"{path}: not a UTF-8 text file; save it as CSV (UTF-8)") from None
    except OSError as error:
        raise ReadingsError(f"{path}: cannot read the file: {error.strerror or error}") from None
    try:
        return _parse(text, path, need_angles)
    except csv.Error as error:  # NUL bytes, a field over the csv module's size limit, a stray quote
        raise ReadingsError(f"{path}: not a readable CSV file ({error}); save it as plain CSV (UTF-8)") from None


#: Delimiters spreadsheets write instead of commas (by locale), and their names for the message.
OTHER_DELIMITERS = {";": "semicolons (;)", "\t": "tabs"}


def _parse(text: str, path: Path, need_angles: bool) -> ReadingsTable:
    reader = csv.DictReader(text.splitlines())
    header = [name.strip() for name in (reader.fieldnames or [])]
    if not header:
        raise ReadingsError(f"{path}: the file is empty; it needs a header line and one row per pose")
    for delimiter, name in OTHER_DELIMITERS.items():
        if any(delimiter in column for column in header) and not all(n in header for n in ACCEL_COLUMNS):
            raise ReadingsError(f"{path}: the columns are separated by {name}, not commas; save the file as "
                                "comma-separated CSV (in a spreadsheet: CSV, comma delimited)")
    repeated = sorted({name for name in header if header.count(name) > 1})
    if repeated:
        raise ReadingsError(f"{path}: column(s) {', '.join(repeated)} appear more than once in the header; "
                            "each column must have its own name (rename or remove the copies)")
    reader.fieldnames = header
    required = ACCEL_COLUMNS + (ANGLE_COLUMNS if need_angles else ())
    missing = [name for name in required if name not in header]
    if missing:
        raise ReadingsError(f"{path}: missing column(s) {', '.join(missing)}; the header has {', '.join(header)}")
    numeric = [name for name in (*required, *OPTIONAL_NUMERIC, *ANGLE_COLUMNS) if name in header]
    rows = []
    for line_number, row in enumerate(reader, start=2):
        if not any((value or "").strip() for value in row.values()):
            continue
        if None in row:
            raise ReadingsError(f"{path}: line {line_number} has more fields than the header")
        for name in numeric:
            value = (row.get(name) or "").strip()
            try:
                number = float(value)
            except ValueError:
                raise ReadingsError(f"{path}: line {line_number}, column {name}: {value!r} is not a number") from None
            if not math.isfinite(number):
                raise ReadingsError(
                    f"{path}: line {line_number}, column {name}: {value} is not a finite number; re-measure that pose"
                )
            row[name] = value
        rows.append({name: (row.get(name) or "") for name in header})
    if not rows:
        raise ReadingsError(f"{path}: the file has a header but no readings")
    return ReadingsTable(header, rows, str(path))


def write(path: str | Path, header: list[str], rows: list[dict]) -> None:
    """Write rows (values as given: strings are kept as they were read; floats in full precision)."""
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=header, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({name: _text(row.get(name, "")) for name in header})


def _text(value) -> str:
    if isinstance(value, float):
        return repr(value)
    return str(value)
