"""Probe format files: a probe's line protocol described in TOML, so a new probe needs no code.

A format says how the probe is identified (a command and a reply pattern), what one data line looks
like (a regular expression whose named groups are channels, with a scale and offset per channel),
whether frames stream continuously or come in bursts on request, the line end, an optional checksum
and where it sits. The driver (rig.probe.serial_probe) and the simulator's streaming probe
(rig.sim.stream_probe) both read the same file. The project's own `$ID` / `$S,n` / `$D…*CS` sentences
are one such file, rig/probe/formats/rig-sentences.toml, the default. docs/probe-formats.md is the
reference.

Parsing is strict, like the register maps: an unknown key, a missing table, a pattern without the
channels the error model needs, or a regular expression that does not compile is a ProbeFormatError
that names the file and the key.
"""

from __future__ import annotations

import math
import re
import string
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from rig.errors import RigError

FORMATS_DIR = Path(__file__).parent / "formats"
DEFAULT_FORMAT = "rig-sentences"
MODES = ("stream", "request")
CHECKSUMS = {"none": 0, "xor8-hex": 2, "crc16-modbus": 4}  # kind -> hex digits on the line
POSITIONS = ("end", "start")
PARITIES = ("none", "even", "odd", "mark", "space")
STOP_BITS = (1, 1.5, 2)
ACCEL = ("ax", "ay", "az")
MAGNETIC = ("bx", "by", "bz")
#: Group names of a frame pattern that are not channels.
NON_CHANNEL_GROUPS = ("sequence", "values")
#: Nominal rates a format (or a probe's identity) may give; outside them timeouts would be absurd.
RATE_RANGE_HZ = (0.1, 100_000.0)

#: Every key each table may hold; anything else is an error (a typo must not be silently ignored).
KEYS = {
    "": {"device", "identify", "frame", "request", "checksum", "error", "simulator"},
    "device": {"name", "mode", "line_end", "baud", "parity", "stop_bits", "start", "stop"},
    "identify": {"command", "reply", "channels_separator"},
    "frame": {"pattern", "rate_hz", "scale", "offset", "values_separator"},
    "request": {"command", "end", "max_count"},
    "checksum": {"kind", "separator", "position", "skip_prefix", "commands"},
    "error": {"reply"},
    "simulator": {"frame", "identify", "end"},
}


class ProbeFormatError(RigError, ValueError):
    """A format file that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class Checksum:
    """Where a line's checksum sits and how it is computed.

    ``position = "end"``: ``[skip_prefix]BODY<separator>CS`` (NMEA style: ``$D,1,2*5A``); the sum covers BODY.
    ``position = "start"``: ``CS<separator>BODY``. CS is the sum as upper-case hex (compared case-blind)."""

    kind: str = "none"
    separator: str = "*"
    position: str = "end"
    skip_prefix: str = ""
    commands: bool = False  # the lines we send carry one too

    @property
    def digits(self) -> int:
        return CHECKSUMS[self.kind]

    def compute(self, body: str) -> str:
        data = body.encode("ascii")
        if self.kind == "xor8-hex":
            return f"{xor8(data):02X}"
        if self.kind == "crc16-modbus":
            return f"{crc16_modbus(data):04X}"
        return ""

    def strip(self, line: str) -> tuple[str | None, str]:
        """(the line without its checksum, "") or (None, "checksum" | "malformed") when it does not check."""
        if self.kind == "none":
            return line, ""
        digits = self.digits
        if self.position == "end":
            if self.skip_prefix and not line.startswith(self.skip_prefix):
                return None, "malformed"
            cut = len(line) - digits - len(self.separator)
            if cut < len(self.skip_prefix) or line[cut:cut + len(self.separator)] != self.separator:
                return None, "malformed"
            body, given, text = line[len(self.skip_prefix):cut], line[cut + len(self.separator):], line[:cut]
        else:
            if len(line) < digits + len(self.separator) or line[digits:digits + len(self.separator)] != self.separator:
                return None, "malformed"
            given, text = line[:digits], line[digits + len(self.separator):]
            body = text
        if not _is_hex(given):
            return None, "malformed"
        try:
            expected = self.compute(body)
        except UnicodeEncodeError:
            return None, "malformed"
        return (text, "") if given.upper() == expected else (None, "checksum")

    def add(self, text: str) -> str:
        """``text`` with its checksum where this format puts it (the simulator's frames, our commands)."""
        if self.kind == "none":
            return text
        if self.position == "end":
            body = text[len(self.skip_prefix):] if self.skip_prefix and text.startswith(self.skip_prefix) else text
            return f"{text}{self.separator}{self.compute(body)}"
        return f"{self.compute(text)}{self.separator}{text}"


def xor8(data: bytes) -> int:
    """XOR of every byte (NMEA 0183's sentence checksum)."""
    value = 0
    for byte in data:
        value ^= byte
    return value


def crc16_modbus(data: bytes) -> int:
    """CRC-16/MODBUS: polynomial 0x8005 reflected (0xA001), initial 0xFFFF; b"123456789" gives 0x4B37."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def _is_hex(text: str) -> bool:
    return bool(text) and all(c in "0123456789abcdefABCDEF" for c in text)


@dataclass(slots=True)
class Parsed:
    """One received line as the format reads it: what it is and what it carries.

    kind: "frame" (values in ``channels`` order), "identify" (groups), "end" (end of a burst),
    "error" (the probe refused a command), or "rejected" (``reason`` "checksum" or "malformed")."""

    kind: str
    values: tuple[float, ...] = ()
    groups: dict = field(default_factory=dict)
    reason: str = ""
    detail: str = ""


@dataclass(frozen=True)
class ProbeFormat:
    name: str
    mode: str
    line_end: str
    identify_command: str
    identify_reply: re.Pattern
    frame_pattern: re.Pattern
    rate_hz: float
    channels: tuple[str, ...]  # from the pattern's named groups; () when they come from the identity
    scale: dict[str, float]
    offset: dict[str, float]
    checksum: Checksum
    source: str = ""
    baud: int = 115200
    parity: str = "none"
    stop_bits: float = 1
    start_command: str = ""
    stop_command: str = ""
    channels_separator: str = ";"
    values_separator: str = ","
    request_command: str = ""
    request_end: re.Pattern | None = None
    max_count: int = 100_000
    error_reply: re.Pattern | None = None
    simulator: dict = field(default_factory=dict)

    @property
    def terminator(self) -> bytes:
        return self.line_end.encode("ascii")

    def command(self, text: str, **values) -> str:
        """A command line as sent (no line end): ``{n}`` filled in, the checksum added if commands carry one."""
        line = text.format(**values) if values else text
        return self.checksum.add(line) if self.checksum.commands else line

    def parse(self, line: str, channels: tuple[str, ...] | list[str] | None = None) -> Parsed:
        """Read one line. ``channels``: the identity's channel list, for a pattern with a ``values`` group.

        A line is a reply (identify, end of burst, error) before it is a frame, so a reply is never taken
        as data; a line that matches nothing is rejected as malformed."""
        if self.line_end == "\n":
            line = line.rstrip("\r")
        text, problem = self.checksum.strip(line)
        if text is None:
            return Parsed("rejected", reason=problem, detail=f"{problem}: {line[:60]!r}")
        for kind, pattern in (("identify", self.identify_reply), ("end", self.request_end),
                              ("error", self.error_reply)):
            if pattern is not None:
                match = pattern.fullmatch(text)
                if match is not None:
                    return Parsed(kind, groups={k: v for k, v in match.groupdict().items() if v is not None})
        match = self.frame_pattern.fullmatch(text)
        if match is None:
            return Parsed("rejected", reason="malformed",
                          detail=f"matches neither the frame nor a reply: {line[:60]!r}")
        if not channels and not self.channels:  # a frame before the identity named the channels: data, unread
            return Parsed("frame", detail="a frame (its channels come from the identity)")
        return self._values(match, list(channels) if channels else list(self.channels), line)

    def _values(self, match: re.Match, channels: list[str], line: str) -> Parsed:
        groups = match.groupdict()
        if "values" in groups:
            texts = (groups["values"] or "").split(self.values_separator)
            if len(texts) != len(channels):
                return Parsed("rejected", reason="malformed",
                              detail=f"{len(texts)} values, expected {len(channels)}: {line[:60]!r}")
            raw = dict(zip(channels, texts))
        else:
            raw = {name: groups[name] for name in channels}
        values = []
        for name in channels:
            try:
                number = float(raw[name])
            except (TypeError, ValueError):
                return Parsed("rejected", reason="malformed", detail=f"{name} is not a number: {line[:60]!r}")
            if not math.isfinite(number):  # "nan" and "inf" parse as floats but are no reading
                return Parsed("rejected", reason="malformed", detail=f"{name} is not finite: {line[:60]!r}")
            values.append(number * self.scale.get(name, 1.0) + self.offset.get(name, 0.0))
        return Parsed("frame", tuple(values), {k: v for k, v in groups.items() if k in NON_CHANNEL_GROUPS[:1] and v})


# ---- loading ------------------------------------------------------------------------------------------
def format_path(name_or_path: str | Path) -> Path:
    """A shipped format by name (``vendor-c``) or a file by path; ProbeFormatError listing the shipped ones."""
    path = Path(name_or_path)
    if not path.is_file() and path.parent == Path(".") and (FORMATS_DIR / f"{path.stem}.toml").is_file() \
            and path.suffix in ("", ".toml"):
        path = FORMATS_DIR / f"{path.stem}.toml"
    if not path.is_file():
        raise ProbeFormatError(f"probe format {name_or_path!s} not found (shipped formats: "
                               f"{', '.join(shipped_formats())}; or give the path of a .toml file)")
    return path


def shipped_formats() -> list[str]:
    return sorted(p.stem for p in FORMATS_DIR.glob("*.toml"))


_cache: dict[tuple[str, float], ProbeFormat] = {}


def read_toml(path: Path) -> dict:
    """The file's tables; ProbeFormatError (naming the file) for unreadable, non-UTF-8 or invalid TOML."""
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as error:
        raise ProbeFormatError(f"{path}: the probe format is not UTF-8 text ({error.reason} at byte {error.start})") \
            from None
    except OSError as error:
        raise ProbeFormatError(f"{path}: cannot read the probe format: {error.strerror or error}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ProbeFormatError(f"{path}: not valid TOML: {error}") from None


def load_probe_format(name_or_path: str | Path = DEFAULT_FORMAT) -> ProbeFormat:
    """Load and check a format file (cached by path and modification time: a probe opens per run)."""
    path = format_path(name_or_path)
    try:
        key = (str(path.resolve()), path.stat().st_mtime)
    except OSError as error:
        raise ProbeFormatError(f"{path}: cannot read the probe format: {error.strerror or error}") from None
    if key not in _cache:
        _cache[key] = parse_probe_format(read_toml(path), str(path))
    return _cache[key]


def parse_probe_format(data: dict, source: str = "<dict>") -> ProbeFormat:
    _check_keys(data, "", source)
    device = _table(data, "device", source, required=True)
    identify = _table(data, "identify", source, required=True)
    frame = _table(data, "frame", source, required=True)
    request = _table(data, "request", source)
    checks = _table(data, "checksum", source)
    error = _table(data, "error", source)
    simulator = _table(data, "simulator", source)
    for name, values in (("device", device), ("identify", identify), ("frame", frame), ("request", request),
                         ("checksum", checks), ("error", error), ("simulator", simulator)):
        _check_keys(values, name, source)

    mode = _choice(device.get("mode"), "device.mode", MODES, source)
    line_end = _string(device.get("line_end", "\r\n"), "device.line_end", source)
    if line_end not in ("\r\n", "\n", "\r"):
        raise ProbeFormatError(f'{source}: device.line_end must be "\\r\\n", "\\n" or "\\r", not {line_end!r:.20}')
    checksum = _checksum(checks, source)

    frame_pattern = _regex(frame.get("pattern"), "frame.pattern", source, required=True)
    groups = list(frame_pattern.groupindex)
    channels = tuple(g for g in groups if g not in NON_CHANNEL_GROUPS)
    identify_reply = _regex(identify.get("reply"), "identify.reply", source, required=True)
    if "serial" not in identify_reply.groupindex:
        raise ProbeFormatError(f"{source}: identify.reply has no (?P<serial>...) group: the probe's serial is how "
                               "a run knows it has the right probe")
    if "values" in frame_pattern.groupindex:
        if channels:
            raise ProbeFormatError(f"{source}: frame.pattern has both a (?P<values>...) group and channel groups "
                                   f"({', '.join(channels)}); use one or the other")
        if "channels" not in identify_reply.groupindex:
            raise ProbeFormatError(f"{source}: frame.pattern takes its channels from the identity ((?P<values>...)), "
                                   "but identify.reply has no (?P<channels>...) group")
    else:
        _check_channels(channels, source)
    scale = _numbers(frame.get("scale", {}), "frame.scale", channels, source, nonzero=True)
    offset = _numbers(frame.get("offset", {}), "frame.offset", channels, source)

    request_command = request_end = None
    if mode == "request":
        if not request:
            raise ProbeFormatError(f"{source}: device.mode is \"request\" but there is no [request] table "
                                   "(command with {{n}}, end)")
        request_command = _string(request.get("command"), "request.command", source, required=True)
        if "{n}" not in request_command:
            raise ProbeFormatError(f"{source}: request.command must contain {{n}}, the number of frames asked for")
        _template(request_command, "request.command", {"n"}, source)
        request_end = _regex(request.get("end"), "request.end", source, required=True)
    elif request:
        raise ProbeFormatError(f"{source}: [request] is for device.mode = \"request\"; a streaming probe is not asked "
                               "for frames (remove the table, or set the mode)")
    max_count = _integer(request.get("max_count", 100_000), "request.max_count", 1, 10_000_000, source)

    rate_hz = _number(frame.get("rate_hz"), "frame.rate_hz", source, required=True)
    if not RATE_RANGE_HZ[0] <= rate_hz <= RATE_RANGE_HZ[1]:
        raise ProbeFormatError(f"{source}: frame.rate_hz must lie in {RATE_RANGE_HZ[0]:g}..{RATE_RANGE_HZ[1]:g} Hz, "
                               f"not {rate_hz:g}")
    stop_bits = device.get("stop_bits", 1)
    if isinstance(stop_bits, bool) or stop_bits not in STOP_BITS:
        raise ProbeFormatError(f"{source}: device.stop_bits must be 1, 1.5 or 2, not {stop_bits!r:.20}")
    for key in ("frame", "identify", "end"):
        if key in simulator:
            _string(simulator[key], f"simulator.{key}", source)
    if "frame" in simulator:
        _template(simulator["frame"], "simulator.frame", set(channels) | {"sequence"} if channels else None, source)
    return ProbeFormat(
        name=_string(device.get("name", Path(source).stem), "device.name", source),
        mode=mode, line_end=line_end,
        identify_command=_command(identify.get("command"), "identify.command", line_end, source),
        identify_reply=identify_reply, frame_pattern=frame_pattern, rate_hz=rate_hz, channels=channels,
        scale=scale, offset=offset, checksum=checksum, source=source,
        baud=_integer(device.get("baud", 115200), "device.baud", 50, 10_000_000, source),
        parity=_choice(device.get("parity", "none"), "device.parity", PARITIES, source),
        stop_bits=float(stop_bits),
        start_command=_command(device.get("start", ""), "device.start", line_end, source, required=False),
        stop_command=_command(device.get("stop", ""), "device.stop", line_end, source, required=False),
        channels_separator=_string(identify.get("channels_separator", ";"), "identify.channels_separator", source,
                                   required=True),
        values_separator=_string(frame.get("values_separator", ","), "frame.values_separator", source, required=True),
        request_command=_strip_line_end(request_command or "", line_end), request_end=request_end,
        max_count=max_count, error_reply=_regex(error.get("reply"), "error.reply", source),
        simulator=dict(simulator))


def _check_keys(values: dict, table_name: str, source: str) -> None:
    unknown = sorted(set(values) - KEYS[table_name])
    if unknown:
        where = f"[{table_name}]" if table_name else "the top level"
        names = ", ".join(f"{table_name}.{k}" if table_name else k for k in unknown)
        raise ProbeFormatError(f"{source}: unknown key {names} in {where}; known: {', '.join(sorted(KEYS[table_name]))}")


def _check_channels(channels, source: str) -> None:
    missing = [c for c in ACCEL if c not in channels]
    if missing:
        raise ProbeFormatError(f"{source}: frame.pattern has no group for {', '.join(missing)}: the error model needs "
                               "ax, ay, az, each a named group such as (?P<ax>-?\\d+)")
    magnetic = [c for c in MAGNETIC if c in channels]
    if magnetic and len(magnetic) < 3:
        lacking = [c for c in MAGNETIC if c not in channels]
        raise ProbeFormatError(f"{source}: frame.pattern has {', '.join(magnetic)} but not {', '.join(lacking)}: the "
                               "magnetometer's model needs bx, by, bz")


def _table(data: dict, key: str, source: str, required: bool = False) -> dict:
    value = data.get(key)
    if value is None:
        if required:
            raise ProbeFormatError(f"{source}: has no [{key}] table; see docs/probe-formats.md")
        return {}
    if not isinstance(value, dict):
        raise ProbeFormatError(f"{source}: {key} must be a table ([{key}]), not {value!r:.40}")
    return value


def _string(value, key: str, source: str, required: bool = False) -> str:
    if value is None and not required:
        return ""
    if not isinstance(value, str) or (required and not value):
        raise ProbeFormatError(f"{source}: {key} must be a non-empty string, not {value!r:.40}")
    return value


def _strip_line_end(text: str, line_end: str) -> str:
    return text[: -len(line_end)] if text.endswith(line_end) else text.rstrip("\r\n")


def _command(value, key: str, line_end: str, source: str, required: bool = True) -> str:
    text = _string(value, key, source, required=required)
    if not text:
        return ""
    text = _strip_line_end(text, line_end)
    if "\n" in text or "\r" in text:
        raise ProbeFormatError(f"{source}: {key} is one line: no line end inside it ({value!r:.40})")
    try:
        text.encode("ascii")
    except UnicodeEncodeError:
        raise ProbeFormatError(f"{source}: {key} must be ASCII text, not {value!r:.40}") from None
    return text


def _regex(value, key: str, source: str, required: bool = False) -> re.Pattern | None:
    if value is None and not required:
        return None
    text = _string(value, key, source, required=True)
    try:
        return re.compile(text)
    except re.error as error:
        raise ProbeFormatError(f"{source}: {key} is not a valid regular expression: {error} "
                               f"(in {text!r:.60}); TOML literal strings ('...') keep backslashes as written") from None


def _template(text: str, key: str, allowed: set | None, source: str) -> None:
    try:
        names = {name for _, name, _, _ in string.Formatter().parse(text) if name}
    except ValueError as error:
        raise ProbeFormatError(f"{source}: {key} is not a valid template: {error} ({text!r:.60})") from None
    if allowed is not None and names - allowed:
        raise ProbeFormatError(f"{source}: {key} has unknown fields {', '.join(sorted(names - allowed))}; "
                               f"it may use {', '.join(sorted(allowed))}")


def _choice(value, key: str, choices, source: str) -> str:
    if value not in choices:
        raise ProbeFormatError(f"{source}: {key} must be one of {', '.join(map(str, choices))}, not {value!r:.40}")
    return value


def _number(value, key: str, source: str, required: bool = False) -> float:
    if value is None:
        raise ProbeFormatError(f"{source}: {key} is missing")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ProbeFormatError(f"{source}: {key} must be a finite number, not {value!r:.40}")
    return float(value)


def _integer(value, key: str, low: int, high: int, source: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ProbeFormatError(f"{source}: {key} must be an integer {low}..{high}, not {value!r:.40}")
    return value


def _numbers(values, key: str, channels, source: str, nonzero: bool = False) -> dict[str, float]:
    if not isinstance(values, dict):
        raise ProbeFormatError(f"{source}: {key} must be a table of channel = number, not {values!r:.40}")
    numbers = {}
    for name, value in values.items():
        if channels and name not in channels:
            raise ProbeFormatError(f"{source}: {key}.{name}: frame.pattern has no channel {name} "
                                   f"(its channels: {', '.join(channels)})")
        numbers[name] = _number(value, f"{key}.{name}", source)
        if nonzero and numbers[name] == 0:
            raise ProbeFormatError(f"{source}: {key}.{name} must not be 0")
    return numbers


def _checksum(values: dict, source: str) -> Checksum:
    kind = _choice(values.get("kind", "none"), "checksum.kind", tuple(CHECKSUMS), source)
    separator = _string(values.get("separator", "*" if kind != "none" else ""), "checksum.separator", source)
    if kind != "none" and not separator:
        raise ProbeFormatError(f"{source}: checksum.separator must be a non-empty string (the text between the line "
                               "and its checksum, e.g. \"*\")")
    commands = values.get("commands", False)
    if not isinstance(commands, bool):
        raise ProbeFormatError(f"{source}: checksum.commands must be true or false, not {commands!r:.20}")
    return Checksum(kind, separator, _choice(values.get("position", "end"), "checksum.position", POSITIONS, source),
                    _string(values.get("skip_prefix", ""), "checksum.skip_prefix", source), commands)
