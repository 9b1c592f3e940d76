"""The probe frame protocol: NMEA-style ASCII sentences with an XOR checksum (docs/protocols.md).

    $<TYPE>,<field>,<field>...*<CS>\r\n

CS is the XOR of every byte between '$' and '*', as two upper-case hex digits. The simulator writes
these sentences with this module; the driver reads them through their format file,
rig/probe/formats/rig-sentences.toml (tests/test_probe_formats.py checks that the two agree).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rig.errors import RigError

TERMINATOR = b"\r\n"
#: Decimal places of each channel on the wire: 1 µg for accelerations, 1 nT-ish for the field, 0.01 °C.
CHANNEL_DECIMALS = {"ax": 6, "ay": 6, "az": 6, "bx": 6, "by": 6, "bz": 6, "temperature_c": 2}


class FrameError(RigError, ValueError):
    """A line that is not a frame; ``kind`` is "checksum" or "malformed"."""

    def __init__(self, kind: str, message: str):
        self.kind = kind
        super().__init__(message)


@dataclass(frozen=True)
class Frame:
    type: str
    fields: tuple[str, ...]


def checksum(body: str) -> str:
    value = 0
    for byte in body.encode("ascii"):
        value ^= byte
    return f"{value:02X}"


def encode(frame_type: str, *fields) -> str:
    """One sentence without the terminator."""
    body = ",".join([frame_type, *map(str, fields)])
    return f"${body}*{checksum(body)}"


def decode(line: str) -> Frame:
    """Parse and check one sentence; FrameError says whether the checksum or the shape is wrong."""
    line = line.strip()
    if not line.startswith("$") or len(line) < 4 or line[-3] != "*":
        raise FrameError("malformed", f"not a frame: {line[:40]!r}")
    body, given = line[1:-3], line[-2:]
    try:
        expected = checksum(body)
    except UnicodeEncodeError:
        raise FrameError("malformed", f"non-ASCII frame: {line[:40]!r}") from None
    if given.upper() != expected:
        raise FrameError("checksum", f"checksum {given} but frame sums to {expected}: {line[:40]!r}")
    parts = body.split(",")
    if not parts[0]:
        raise FrameError("malformed", f"frame without a type: {line[:40]!r}")
    return Frame(parts[0], tuple(parts[1:]))


def encode_data(sequence: int, channel_names, values) -> str:
    return encode("D", sequence, *(f"{v:.{CHANNEL_DECIMALS.get(n, 6)}f}" for n, v in zip(channel_names, values)))


def decode_data(frame: Frame, channel_count: int) -> tuple[int, list[float]]:
    """(sequence, values) of a D frame; FrameError('malformed') if the fields are wrong."""
    if frame.type != "D" or len(frame.fields) != channel_count + 1:
        raise FrameError("malformed", f"data frame with {len(frame.fields) - 1} values, expected {channel_count}")
    try:
        sequence, values = int(frame.fields[0]), [float(v) for v in frame.fields[1:]]
    except ValueError:
        raise FrameError("malformed", f"non-numeric field in data frame {frame.fields!r:.80}") from None
    if not all(math.isfinite(v) for v in values):  # "nan" and "inf" parse as floats but are no reading
        raise FrameError("malformed", f"non-finite value in data frame {frame.fields!r:.80}")
    return sequence, values
