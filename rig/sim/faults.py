"""Faults of one simulated stand, switchable at start and at run time (CLI, control socket, or in-process).

Count faults (``drop``, ``corrupt``, ``probe_corrupt``) act on that many next replies or frames and
then clear themselves, so a test knows exactly what it provoked; rate faults act at random with
the given probability. Every fault name is listed in FAULTS and documented in docs/protocols.md.
"""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass, fields

from rig.errors import InvalidInput

AXES = ("inclination", "toolface", "azimuth")

#: name -> what it does (the control socket's and the CLI's vocabulary)
FAULTS = {
    "drop": "int: leave the next N stand replies (Modbus TCP/RTU, ASCII) unanswered",
    "drop_rate": "float: leave each stand reply unanswered with this probability",
    "delay_s": "float: answer every stand request this many wall seconds late",
    "corrupt": "int: corrupt the next N stand replies (bad CRC / garbled line)",
    "corrupt_rate": "float: corrupt each stand reply with this probability",
    "stall": "axis name or '': that axis stops following; stall alarm after 0.5 sim s",
    "following_error": "axis name or '': latch a following-error alarm on that axis",
    "estop": "bool: E-stop pressed (axes halt, moves refused, alarm latched until reset after release)",
    "stand_disconnect": "bool: the stand's cable is pulled: Modbus TCP connections dropped and refused, "
                        "RTU and ASCII replies never sent",
    "probe_disconnect": "bool: the probe goes silent (pty) and its TCP port drops and refuses connections",
    "probe_corrupt": "int: corrupt the next N probe frames (alternately a bad checksum and a truncated frame)",
    "probe_corrupt_rate": "float: corrupt each probe frame with this probability",
    "probe_delay_s": "float: answer every probe command this many wall seconds late",
    "slip": "int: the probe slips in its clamp on the next N moves: those poses land SLIP_DEG off in toolface",
    "vibration_g": "float: the stand vibrates: a 7 Hz swing of this amplitude on every probe axis (never settles)",
    "alarm_code": "int: latch alarm code N (the alarm the map's [alarm_codes] lists for it, else 'code N'); "
                  "the axes halt; cleared by reset",
    "pose_error_deg": "float: a worn stand: the standard deviation, degrees, of its per-move pose error on each "
                      "axis (0: the stand's own, STAND_POSE_SIGMA_DEG = 0.025)",
}

#: How far a slipped probe sits off its pose, degrees of toolface (a fit flags it as an outlier).
SLIP_DEG = 0.5


@dataclass
class Faults:
    drop: int = 0
    drop_rate: float = 0.0
    delay_s: float = 0.0
    corrupt: int = 0
    corrupt_rate: float = 0.0
    stall: str = ""
    following_error: str = ""
    estop: bool = False
    stand_disconnect: bool = False
    probe_disconnect: bool = False
    probe_corrupt: int = 0
    probe_corrupt_rate: float = 0.0
    probe_delay_s: float = 0.0
    slip: int = 0
    vibration_g: float = 0.0
    alarm_code: int = 0
    pose_error_deg: float = 0.0

    def __post_init__(self):
        self._rng = random.Random(0xFA17)

    def set(self, name: str, value=True) -> None:
        """Switch a fault by name; the value is converted to the fault's type (axis names are checked)."""
        kinds = {f.name: f.type for f in fields(self)}
        if name not in kinds:
            raise InvalidInput(f"unknown fault {name!r}; faults: {', '.join(FAULTS)}")
        kind = getattr(type(self), name).__class__
        if kind is bool:
            value = value if isinstance(value, bool) else str(value).lower() in ("1", "true", "on", "yes")
        elif kind is int:
            value = int(value)
        elif kind is float:
            value = float(value)
            if name == "pose_error_deg" and not 0.0 <= value <= 5.0:
                raise InvalidInput(f"fault pose_error_deg takes a standard deviation from 0 to 5 degrees, not {value}")
        else:
            value = "" if value in (None, False, "", "none", "off") else str(value)
            if value and value not in AXES:
                raise InvalidInput(f"fault {name} takes an axis ({', '.join(AXES)}), not {value!r}")
        setattr(self, name, value)

    def clear(self) -> None:
        for f in fields(self):
            setattr(self, f.name, f.default)

    def as_dict(self) -> dict:
        return asdict(self)

    def take_drop(self) -> bool:
        """Should this stand reply be dropped? Consumes one count (a pulled cable drops all, consuming none)."""
        if self.stand_disconnect:
            return True
        if self.drop > 0:
            self.drop -= 1
            return True
        return self.drop_rate > 0 and self._rng.random() < self.drop_rate

    def take_corrupt(self) -> bool:
        if self.corrupt > 0:
            self.corrupt -= 1
            return True
        return self.corrupt_rate > 0 and self._rng.random() < self.corrupt_rate

    def take_slip(self) -> bool:
        if self.slip > 0:
            self.slip -= 1
            return True
        return False

    def take_probe_corrupt(self) -> bool:
        if self.probe_corrupt > 0:
            self.probe_corrupt -= 1
            return True
        return self.probe_corrupt_rate > 0 and self._rng.random() < self.probe_corrupt_rate


def parse_fault_option(text: str) -> tuple[str | None, str, str]:
    """``[STAND:]NAME[=VALUE]`` -> (stand or None for all, name, value); e.g. ``sim-1:estop``, ``2:delay_s=0.3``."""
    stand, _, rest = text.rpartition(":") if ":" in text else (None, "", text)
    name, _, value = rest.partition("=")
    if name not in FAULTS:
        raise InvalidInput(f"unknown fault {name!r} in {text!r}; faults: {', '.join(FAULTS)}")
    return (stand or None), name, (value if value != "" else "1")
