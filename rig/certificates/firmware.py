"""The coefficient file the probe's firmware loads: fixed-order text lines with a CRC32 (docs/formats.md).

Why this shape: a probe's microcontroller parses it with fgets/strtod in a few lines of C, always
finds the 24 coefficients of eq. 5 in the same order, and can tell a truncated or corrupted upload
by its CRC. A linear model (linear12, linear6) is written as eq. 5 with its missing terms 0, which
is the same map, so the firmware needs one loader.

    RIGCOEF 1
    SERIAL SIM00001
    CERTIFICATE RIG-2026-000001
    MODEL yan2017 1
    G0 1
    UNIT g
    K11 0.9754957408106589
    ... (24 lines: k11 k12 k13 b1 k14 k15 k16 k17, then axis 2, then axis 3)
    CRC32 89ABCDEF

Values are the shortest decimal that reads back as the same IEEE double (Python repr, at most 17
significant digits; strtod reads it exactly), so the file round-trips bit for bit.
The CRC32 (zlib, IEEE 802.3) covers every byte before the CRC32 line, LF line endings, ASCII only.
"""

from __future__ import annotations

import re
import zlib

from rig.errors import RigError

FIRMWARE_FORMAT = "RIGCOEF"
FIRMWARE_FORMAT_VERSION = 1  # the accelerometer-only layout; version 2 appends temperature and magnetometer lines
#: Eq. 5's coefficients in the order the firmware reads them: per axis k_j1 k_j2 k_j3 b_j k_j4..k_j7.
ORDER = [name for j in (1, 2, 3) for name in (f"k{j}1", f"k{j}2", f"k{j}3", f"b{j}", f"k{j}4", f"k{j}5", f"k{j}6",
                                              f"k{j}7")]
_TOKEN = re.compile(r"^[A-Za-z0-9._:/+-]{1,64}$")


class FirmwareFileError(RigError, ValueError):
    """A coefficient file the firmware would refuse; the message says why."""
    code = "firmware_file_invalid"
    reason_param = True


def _token(value, what: str) -> str:
    text = str(value if value is not None else "-")
    if not _TOKEN.match(text):
        raise FirmwareFileError(f"{what} {text!r} cannot go into the firmware file: use letters, digits and ._:/+- "
                                "only, at most 64 characters")
    return text


def _part_lines(part: dict, prefix: str, order: list[str]) -> list[str]:
    """A calibration part's coefficient lines, then its temperature terms (if compensated), prefixed."""
    values = {name: entry["value"] for name, entry in part["coefficients"].items()}
    unknown = set(values) - set(order)
    if unknown:
        raise FirmwareFileError(f"coefficients {', '.join(sorted(unknown))} are not part of model {part['model']}")
    lines = [f"{prefix}{name.upper()} {float(values.get(name, 0.0))!r}" for name in order]
    temperature = part.get("temperature")
    if temperature:
        low, high = temperature["valid_range_c"]
        lines += [f"{prefix}TEMPMODEL {_token(temperature['model'], 'temperature model')} {int(temperature['degree'])}",
                  f"{prefix}TREF {float(temperature['reference_temperature_c'])!r}",
                  f"{prefix}TRANGE {float(low)!r} {float(high)!r}"]
        lines += [f"{prefix}{name.upper()} {float(entry['value'])!r}"
                  for name, entry in temperature["coefficients"].items()]
    return lines


def coefficient_file(solution: dict, serial: str, certificate_number: str | None = None) -> str:
    """The firmware text for a coefficient dict (Solution.to_dict() or ProbeCalibration.to_dict()).

    Version 1 when the file holds the accelerometer's 24 coefficients only (the original layout, byte
    for byte); version 2 when it also carries temperature terms or a magnetometer part, appended after
    the 24 lines as KEY VALUE lines (docs/formats.md), so a version-1 loader never misreads one.
    """
    magnetometer = solution.get("magnetometer")
    extended = bool(solution.get("temperature") or magnetometer)
    lines = [
        f"{FIRMWARE_FORMAT} {2 if extended else FIRMWARE_FORMAT_VERSION}",
        f"SERIAL {_token(serial, 'serial')}",
        f"CERTIFICATE {_token(certificate_number, 'certificate number')}",
        f"MODEL {_token(solution['model'], 'model')} {int(solution.get('model_version') or 1)}",
        f"G0 {float(solution.get('g0', 1.0))!r}",
        f"UNIT {_token(solution.get('unit', 'g'), 'unit')}",
    ]
    lines += _part_lines(solution, "", ORDER)
    if magnetometer:
        lines += [f"MAGMODEL {_token(magnetometer['model'], 'model')} {int(magnetometer.get('model_version') or 1)}",
                  f"FIELD_NT {float(magnetometer['field_nT'])!r}",
                  f"MUNIT {_token(magnetometer.get('unit', 'nT'), 'unit')}"]
        lines += _part_lines(magnetometer, "M", list(magnetometer["coefficients"]))
    text = "\n".join(lines) + "\n"
    return text + f"CRC32 {zlib.crc32(text.encode('ascii')):08X}\n"


def certificate_coefficient_file(certificate: dict) -> str:
    """The firmware file of a certificate: its coefficients, its probe serial and its number."""
    return coefficient_file(certificate["coefficients"], certificate["probe_serial"], certificate["number"])


def parse_coefficient_file(text: str) -> dict:
    """Read a firmware file back: {"serial", "certificate", "model", "model_version", "g0", "unit",
    "coefficients": {name: value}}; raises FirmwareFileError on any defect (CRC, order, count)."""
    if "\r" in text:
        raise FirmwareFileError("the file has CR line endings; the format uses LF only")
    body, separator, crc_line = text.rstrip("\n").rpartition("\n")
    if not separator or not crc_line.startswith("CRC32 "):
        raise FirmwareFileError("the last line must be 'CRC32 XXXXXXXX'; the file is truncated or not a coefficient file")
    expected = f"{zlib.crc32((body + chr(10)).encode('ascii')):08X}"
    if crc_line.split(" ", 1)[1].strip().upper() != expected:
        raise FirmwareFileError(f"CRC32 mismatch (file says {crc_line[6:]}, content gives {expected}): the file is corrupt")
    lines = body.split("\n")
    header = [line.split(" ") for line in lines[:6]]
    keys = [fields[0] for fields in header]
    if keys != [FIRMWARE_FORMAT, "SERIAL", "CERTIFICATE", "MODEL", "G0", "UNIT"]:
        raise FirmwareFileError(f"unexpected header {keys}; is this a {FIRMWARE_FORMAT} file?")
    if header[0][1] not in ("1", "2"):
        raise FirmwareFileError(f"format version {header[0][1]} is not supported (this reads 1 and 2)")
    coefficient_lines = lines[6:6 + len(ORDER)]
    names = [line.split(" ")[0] for line in coefficient_lines]
    if names != [name.upper() for name in ORDER]:
        raise FirmwareFileError("the coefficient lines are not the 24 of eq. 5 in the fixed order (docs/formats.md)")
    extra_lines = lines[6 + len(ORDER):]
    if extra_lines and header[0][1] == "1":
        raise FirmwareFileError("a version 1 file ends after the 24 coefficients; this one has more lines")
    extra = {}
    for line in extra_lines:
        key, _, value = line.partition(" ")
        if not key or key in extra:
            raise FirmwareFileError(f"line {line!r} is empty or repeats a key")
        extra[key] = value
    return {
        "format_version": int(header[0][1]),
        "serial": header[1][1],
        "certificate": None if header[2][1] == "-" else header[2][1],
        "model": header[3][1],
        "model_version": int(header[3][2]),
        "g0": float(header[4][1]),
        "unit": header[5][1],
        "coefficients": {name: float(line.split(" ")[1]) for name, line in zip(ORDER, coefficient_lines)},
        "extra": extra,  # version 2: temperature terms and the magnetometer part, KEY -> value text
    }
