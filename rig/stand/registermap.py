"""A stand's Modbus register map, loaded from TOML: one definition that the driver and the simulator share.

Real stands differ in addresses, data types and word order, so none of that is in code. A map
names each register field (``status``, ``inclination_deg``, ``target_toolface_deg``, ``command``…),
gives its 0-based holding-register address, its type (uint16, int16, uint32, int32, float32), a
scale for integer types (engineering value = raw / scale), and the map's word and byte order. Bits
of the status register (``moving``, ``in_position``, ``homed``, ``alarm`` and any alarm name such as
``estop``), the alarm register's bits ([alarm_bits]) or codes ([alarm_codes]), and the command codes
are named too. Parsing is strict: a key the driver does not know is an error naming the file, the
table and the key (a typo must not be silently ignored), and so are duplicate command codes, two
names on one bit or code, and overlapping registers. docs/protocols.md lists the default map
(rig/stand/maps/tx3s.toml) and the format.
"""

from __future__ import annotations

import math
import struct
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from rig.errors import InvalidInput, RigError

MAPS_DIR = Path(__file__).parent / "maps"
DEFAULT_MAP = "tx3s"

#: type name -> (struct code of the big-endian value, registers)
TYPES = {"uint16": ("H", 1), "int16": ("h", 1), "uint32": ("I", 2), "int32": ("i", 2), "float32": ("f", 2)}
REQUIRED_FIELDS = ("status", "inclination_deg", "toolface_deg", "azimuth_deg",
                   "target_inclination_deg", "target_toolface_deg", "target_azimuth_deg", "command")
REQUIRED_STATUS_BITS = ("moving", "in_position")
#: Status bits that are not alarms; every other name under [status_bits] is an alarm (``estop``...).
STATE_BITS = ("moving", "in_position", "homed", "alarm")
REQUIRED_COMMANDS = ("move", "stop", "home")
#: Commands the driver sends; ``reset`` is optional (a stand without one clears alarms on its panel).
COMMANDS = ("move", "stop", "home", "reset")
#: The keys each table may hold (registers, bits, codes and commands are names the map chooses).
TOP_KEYS = ("device", "registers", "status_bits", "alarm_bits", "alarm_codes", "commands")
DEVICE_KEYS = ("name", "unit", "word_order", "byte_order", "max_read_gap", "description")
REGISTER_KEYS = ("address", "type", "scale", "access", "unit", "description")
AXES = ("inclination", "toolface", "azimuth")
#: A read spans at most 125 registers (Modbus), so no gap can be wider.
MAX_READ_GAP = 125


class RegisterMapError(RigError, ValueError):
    """The map file is wrong; the message names the file and the field."""


@dataclass(frozen=True)
class Field:
    name: str
    address: int
    type: str
    scale: float = 1.0
    access: str = "r"
    unit: str = ""
    description: str = ""

    @property
    def count(self) -> int:
        return TYPES[self.type][1]


@dataclass
class RegisterMap:
    name: str
    unit_id: int
    word_order: str
    byte_order: str
    fields: dict[str, Field]
    status_bits: dict[str, int]
    alarm_bits: dict[str, int]
    commands: dict[str, int]
    source: str = ""
    #: Fields at most this many registers apart share one read (0: only adjacent ones; a device may refuse
    #: reads that span unmapped addresses, as the simulator does).
    max_read_gap: int = field(default=0)
    #: code -> alarm name, when the ``alarms`` register holds one code (0: none) instead of bits.
    alarm_codes: dict[int, str] = field(default_factory=dict)

    @property
    def status_alarm_bits(self) -> dict[str, int]:
        """The status bits that are alarms of their own (``estop = 3``), not states."""
        return {name: bit for name, bit in self.status_bits.items() if name not in STATE_BITS}

    def decode_alarms(self, status: int, alarms_register: int | None) -> list[str]:
        """Alarm names from the status register and the alarm register (bits or one code).

        An unlisted code N is the alarm ``code N``; the status ``alarm`` bit with no named alarm set
        is the alarm ``unnamed`` (the stand says it is in alarm but not which).
        """
        alarms = self.decode_bits(status, self.status_alarm_bits)
        if alarms_register is not None:
            code = int(alarms_register)
            if self.alarm_codes:
                if code:
                    alarms.append(self.alarm_codes.get(code, f"code {code}"))
            else:
                alarms += self.decode_bits(code, self.alarm_bits)
        if not alarms and "alarm" in self.status_bits and status >> self.status_bits["alarm"] & 1:
            alarms = ["unnamed"]
        return list(dict.fromkeys(alarms))

    def alarm_code_for(self, alarms: list[str]) -> int:
        """The code the alarm register shows for these alarms (the simulator's side): the first alarm
        with a code of its own (by name, else by kind: ``limit:inclination`` -> ``limit``), else 0."""
        codes = {name: code for code, name in self.alarm_codes.items()}
        for name in alarms:
            if name.startswith("code ") and name[5:].isdigit():
                return int(name[5:])
            for key in (name, name.split(":", 1)[0]):
                if key in codes:
                    return codes[key]
        return 0

    # ---- values <-> registers -------------------------------------------------------------------
    def encode(self, name: str, value: float) -> list[int]:
        """Registers that carry ``value`` of field ``name``, in the map's word and byte order."""
        f = self.fields[name]
        code, count = TYPES[f.type]
        try:
            raw = value if f.type == "float32" else int(round(value * f.scale))
            data = struct.pack(">" + code, raw)
        except (struct.error, ValueError, OverflowError, TypeError):  # too big, inf or NaN for an integer
            raise InvalidInput(f"{value} does not fit {f.type} register {name} (scale {f.scale:g})") from None
        words = [int.from_bytes(data[i: i + 2], "big") for i in range(0, 2 * count, 2)]
        if self.word_order == "little":
            words.reverse()
        if self.byte_order == "little":
            words = [((w & 0xFF) << 8) | (w >> 8) for w in words]
        return words

    def decode(self, name: str, words: list[int]) -> float:
        f = self.fields[name]
        code, count = TYPES[f.type]
        words = list(words[:count])
        if self.byte_order == "little":
            words = [((w & 0xFF) << 8) | (w >> 8) for w in words]
        if self.word_order == "little":
            words.reverse()
        (raw,) = struct.unpack(">" + code, b"".join(w.to_bytes(2, "big") for w in words))
        return float(raw) if f.type == "float32" else raw / f.scale

    def to_words(self, values: dict[str, float]) -> dict[int, int]:
        """{address: register} for several fields at once."""
        words: dict[int, int] = {}
        for name, value in values.items():
            f = self.fields[name]
            for offset, word in enumerate(self.encode(name, value)):
                words[f.address + offset] = word
        return words

    def from_words(self, names, words: dict[int, int]) -> dict[str, float]:
        return {n: self.decode(n, [words[self.fields[n].address + i] for i in range(self.fields[n].count)])
                for n in names}

    # ---- request planning ------------------------------------------------------------------------
    def read_blocks(self, names) -> list[tuple[int, int]]:
        """(start, count) reads that cover these fields; close fields share one request."""
        spans = sorted((self.fields[n].address, self.fields[n].address + self.fields[n].count) for n in names)
        blocks: list[list[int]] = []
        for start, end in spans:
            if blocks and start - blocks[-1][1] <= self.max_read_gap:
                blocks[-1][1] = max(blocks[-1][1], end)
            else:
                blocks.append([start, end])
        return [(start, end - start) for start, end in blocks]

    @staticmethod
    def write_runs(words: dict[int, int]) -> list[tuple[int, list[int]]]:
        """Contiguous (start, registers) runs: one FC 16 request each."""
        runs: list[tuple[int, list[int]]] = []
        for address in sorted(words):
            if runs and runs[-1][0] + len(runs[-1][1]) == address:
                runs[-1][1].append(words[address])
            else:
                runs.append((address, [words[address]]))
        return runs

    def decode_bits(self, value: int, bits: dict[str, int]) -> list[str]:
        return [name for name, bit in sorted(bits.items(), key=lambda kv: kv[1]) if value >> bit & 1]

    def encode_bits(self, names, bits: dict[str, int]) -> int:
        return sum(1 << bits[n] for n in names if n in bits)


def load_register_map(name_or_path: str | Path = DEFAULT_MAP) -> RegisterMap:
    """A shipped map by name (``tx3s``) or a TOML file by path."""
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = MAPS_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        shipped = ", ".join(sorted(p.stem for p in MAPS_DIR.glob("*.toml") if not p.stem.endswith("-ascii")))
        raise RegisterMapError(f"register map {name_or_path!s} not found (shipped maps: {shipped})")
    data = read_toml(path, "register map")
    return parse_register_map(data, str(path))


def read_toml(path: Path, what: str) -> dict:
    """A TOML file's tables; RegisterMapError (naming the file) for unreadable, non-UTF-8 or invalid TOML."""
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as error:
        raise RegisterMapError(f"{path}: the {what} is not UTF-8 text ({error.reason} at byte {error.start})") from None
    except OSError as error:
        raise RegisterMapError(f"{path}: cannot read the {what}: {error.strerror or error}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise RegisterMapError(f"{path}: not valid TOML: {error}") from None


def table(data: dict, key: str, source: str) -> dict:
    """data[key] as a table (an empty one if absent); RegisterMapError if it is something else."""
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise RegisterMapError(f"{source}: {key} must be a table ([{key}]), not {type(value).__name__} {value!r:.40}")
    return value


def integer(value, where: str, low: int, high: int) -> int:
    """An integer in low..high (TOML integer, or a whole float); RegisterMapError naming ``where`` otherwise."""
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise RegisterMapError(f"{where} must be an integer {low}..{high}, not {value!r:.40}")
    return value


def _text(value, where: str) -> str:
    if not isinstance(value, str):
        raise RegisterMapError(f"{where} must be a string, not {value!r:.40}")
    return value


def _known_keys(data: dict, allowed: tuple[str, ...], where: str) -> None:
    """RegisterMapError naming the first key that is not one of ``allowed`` (a typo, or a key no driver reads)."""
    unknown = [key for key in data if key not in allowed]
    if unknown:
        raise RegisterMapError(f"{where}: unknown key {unknown[0]!r}; the keys here are {', '.join(allowed)}")


def alarm_name(name: str, where: str) -> str:
    """An alarm name as maps write it: a word (``estop``, ``overtemperature``), optionally ``:axis``."""
    kind, colon, axis = name.partition(":")
    if not kind.replace("_", "").isalnum() or not kind.isascii() or (colon and axis not in AXES):
        raise RegisterMapError(f"{where}: {name!r} is not an alarm name: a word such as estop or overtemperature, "
                               f"optionally with an axis ({', '.join(AXES)}) as in limit:inclination")
    return name


def _unique(values: dict, where: str, what: str) -> None:
    """RegisterMapError if two names share one value (two commands with one code, two alarms on one bit)."""
    seen: dict = {}
    for name, value in values.items():
        if value in seen:
            raise RegisterMapError(f"{where}: {seen[value]} and {name} have the same {what} {value}")
        seen[value] = name


def parse_register_map(data: dict, source: str = "<dict>") -> RegisterMap:
    if not isinstance(data, dict):
        raise RegisterMapError(f"{source}: a register map is a TOML document of tables, not {type(data).__name__}")
    _known_keys(data, TOP_KEYS, f"{source}: top level")
    device = table(data, "device", source)
    _known_keys(device, DEVICE_KEYS, f"{source}: [device]")
    word_order = device.get("word_order", "big")
    byte_order = device.get("byte_order", "big")
    for label, order in (("word_order", word_order), ("byte_order", byte_order)):
        if order not in ("big", "little"):
            raise RegisterMapError(f"{source}: device.{label} must be 'big' or 'little', not {order!r:.40}")
    fields = {}
    for name, spec in table(data, "registers", source).items():
        if not isinstance(spec, dict) or "address" not in spec or "type" not in spec:
            raise RegisterMapError(f"{source}: registers.{name} needs an address and a type")
        _known_keys(spec, REGISTER_KEYS, f"{source}: [registers] {name}")
        kind = spec["type"]
        if not isinstance(kind, str) or kind not in TYPES:
            raise RegisterMapError(f"{source}: registers.{name}: type {kind!r:.40} is not one of {', '.join(TYPES)}")
        address = integer(spec["address"], f"{source}: registers.{name}.address", 0, 0x10000 - TYPES[kind][1])
        scale = spec.get("scale", 1.0)
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) or scale == 0:
            raise RegisterMapError(f"{source}: registers.{name}.scale must be a finite non-zero number, not {scale!r:.40}")
        access = spec.get("access", "r")
        if access not in ("r", "rw"):
            raise RegisterMapError(f"{source}: registers.{name}.access must be 'r' or 'rw', not {access!r:.40}")
        fields[name] = Field(name, address, kind, float(scale), access,
                             _text(spec.get("unit", ""), f"{source}: registers.{name}.unit"),
                             _text(spec.get("description", ""), f"{source}: registers.{name}.description"))
    missing = [n for n in REQUIRED_FIELDS if n not in fields]
    if missing:
        raise RegisterMapError(f"{source}: registers {', '.join(missing)} are missing")
    _check_overlaps(fields, source)
    status_bits = {k: integer(v, f"{source}: status_bits.{k}", 0, 31)
                   for k, v in table(data, "status_bits", source).items()}
    for name in status_bits:
        if name not in STATE_BITS:
            alarm_name(name, f"{source}: [status_bits]")
    alarm_bits = {alarm_name(k, f"{source}: [alarm_bits]"): integer(v, f"{source}: alarm_bits.{k}", 0, 31)
                  for k, v in table(data, "alarm_bits", source).items()}
    alarm_codes = {}
    for key, value in table(data, "alarm_codes", source).items():
        try:
            code = int(key)
        except ValueError:
            code = -1
        if not 1 <= code <= 0xFFFF or not isinstance(value, str):
            raise RegisterMapError(f"{source}: [alarm_codes] {key} = {value!r:.40}: write code = \"name\", a code "
                                   "1..65535 (0 means no alarm) and an alarm name, e.g. 1 = \"limit\"")
        if code in alarm_codes:
            raise RegisterMapError(f"{source}: [alarm_codes] code {code} is listed twice")
        alarm_codes[code] = alarm_name(value, f"{source}: [alarm_codes] {key}")
    commands = {}
    for k, v in table(data, "commands", source).items():
        if v == 0 and not isinstance(v, bool):
            raise RegisterMapError(f"{source}: commands.{k} = 0: 0 is no command (the register reads 0 once a command "
                                   f"is accepted); a stand without {k} leaves the key out")
        commands[k] = integer(v, f"{source}: commands.{k}", 1, 0xFFFF)
    _known_keys(commands, COMMANDS, f"{source}: [commands]")
    for label, names, bits in (("status_bits", REQUIRED_STATUS_BITS, status_bits),
                               ("commands", REQUIRED_COMMANDS, commands)):
        lacking = [n for n in names if n not in bits]
        if lacking:
            raise RegisterMapError(f"{source}: {label} {', '.join(lacking)} are missing")
    _unique(commands, f"{source}: [commands]", "code")
    _unique(status_bits, f"{source}: [status_bits]", "bit")
    _unique(alarm_bits, f"{source}: [alarm_bits]", "bit")
    if alarm_bits and alarm_codes:
        raise RegisterMapError(f"{source}: [alarm_bits] and [alarm_codes] both describe the alarms register; "
                               "keep the one that says how your stand writes it (bits, or one code)")
    if (alarm_bits or alarm_codes) and "alarms" not in fields:
        table_name = "[alarm_bits]" if alarm_bits else "[alarm_codes]"
        raise RegisterMapError(f"{source}: {table_name} needs the register alarms under [registers]")
    name = _text(device.get("name", Path(source).stem), f"{source}: device.name")
    _text(device.get("description", ""), f"{source}: device.description")
    return RegisterMap(name, integer(device.get("unit", 1), f"{source}: device.unit", 0, 255), word_order,
                       byte_order, fields, status_bits, alarm_bits, commands, source,
                       integer(device.get("max_read_gap", 0), f"{source}: device.max_read_gap", 0, MAX_READ_GAP),
                       alarm_codes)


def _check_overlaps(fields: dict[str, Field], source: str) -> None:
    taken: dict[int, str] = {}
    for f in fields.values():
        for address in range(f.address, f.address + f.count):
            if address in taken:
                raise RegisterMapError(f"{source}: registers {taken[address]} and {f.name} overlap at {address}")
            taken[address] = f.name
