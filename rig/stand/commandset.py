"""A stand's serial ASCII command set, loaded from TOML: templates that both the driver and the simulator use.

Each command has a request template and a reply template in Python format syntax. The same
template formats a line on one side and, turned into a regular expression, parses it on the other,
so an integrator describes a stand's dialect once. The message field ``{message}`` of the error
template takes the rest of the line.

Parsing is as strict as for register maps: an unknown key anywhere is an error naming the file,
the table and the key; two commands with one request template, or a number listed twice in an
error table, are errors too. ``reset`` is optional.
"""

from __future__ import annotations

import re
import string
from dataclasses import dataclass
from pathlib import Path

from rig.stand.registermap import MAPS_DIR, RegisterMapError, _known_keys, alarm_name, integer, read_toml, table

DEFAULT_COMMAND_SET = "tx3s-ascii"
REQUIRED_COMMANDS = ("move", "state", "stop", "home")
#: Commands the driver (and the simulator) know; ``reset`` and ``identify`` are optional.
COMMANDS = ("move", "state", "stop", "home", "reset", "identify")
TOP_KEYS = ("device", "commands", "error")
DEVICE_KEYS = ("name", "terminator", "baud", "description")
COMMAND_KEYS = ("request", "reply", "description")
ERROR_KEYS = ("reply", "codes", "alarms")
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?nan|[-+]?inf"
#: Fields each template must carry, or the driver and the simulator could not fill or read it.
REQUIRED_FIELDS = {("move", "request"): ("inclination_deg", "toolface_deg", "azimuth_deg"),
                   ("state", "reply"): ("inclination_deg", "toolface_deg", "azimuth_deg", "moving", "in_position")}


@dataclass(frozen=True)
class Template:
    """One line format: ``format(**values)`` writes it, ``parse(line)`` reads it back (or None)."""

    text: str

    def format(self, **values) -> str:
        return self.text.format(**values)

    @property
    def pattern(self) -> re.Pattern:
        return _compile(self.text)

    def parse(self, line: str) -> dict | None:
        match = self.pattern.fullmatch(line.strip())
        if match is None:
            return None
        values = {}
        for name, fmt in _fields(self.text):
            raw = match.group(name)
            kind = fmt[-1:] if fmt else ""
            if kind == "d":
                values[name] = int(raw)
            elif kind == "%":
                values[name] = float(raw[:-1]) / 100.0
            elif kind and kind in "eEfFgG":
                values[name] = float(raw)
            else:
                values[name] = raw
        return values


def _fields(text: str):
    return [(name, fmt) for _, name, fmt, _ in string.Formatter().parse(text) if name]


_compiled: dict[str, re.Pattern] = {}


def _compile(text: str) -> re.Pattern:
    if text not in _compiled:
        parts = []
        for literal, name, fmt, _ in string.Formatter().parse(text):
            parts.append(re.escape(literal))
            if name:
                kind = fmt[-1:] if fmt else ""
                body = r"[-+]?\d+" if kind == "d" else f"(?:{_NUMBER})" if kind in "eEfFgG" and kind else (
                    f"(?:{_NUMBER})%" if kind == "%" else r".*" if name == "message" else r"\S+")
                parts.append(f"(?P<{name}>{body})")
        _compiled[text] = re.compile("".join(parts))
    return _compiled[text]


@dataclass
class CommandSet:
    name: str
    terminator: bytes
    baud: int
    requests: dict[str, Template]
    replies: dict[str, Template]
    error: Template
    error_codes: dict[int, str]
    alarm_codes: dict[int, str]
    source: str = ""

    def match_request(self, line: str) -> tuple[str, dict] | None:
        """Which command a line is, with its arguments (the simulator's side)."""
        for command, template in self.requests.items():
            values = template.parse(line)
            if values is not None:
                return command, values
        return None


def load_command_set(name_or_path: str | Path = DEFAULT_COMMAND_SET) -> CommandSet:
    """A shipped command set by name (``tx3s-ascii``) or a TOML file; RegisterMapError naming the file and field."""
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = MAPS_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise RegisterMapError(f"command set {name_or_path!s} not found")
    data = read_toml(path, "command set")
    _known_keys(data, TOP_KEYS, f"{path}: top level")
    device = table(data, "device", str(path))
    _known_keys(device, DEVICE_KEYS, f"{path}: [device]")
    commands = table(data, "commands", str(path))
    _known_keys(commands, COMMANDS, f"{path}: [commands]")
    missing = [c for c in REQUIRED_COMMANDS if c not in commands]
    if missing:
        raise RegisterMapError(f"{path}: commands {', '.join(missing)} are missing")
    requests, replies = {}, {}
    for command, spec in commands.items():
        if not isinstance(spec, dict) or "request" not in spec or "reply" not in spec:
            raise RegisterMapError(f"{path}: commands.{command} needs a request and a reply template")
        _known_keys(spec, COMMAND_KEYS, f"{path}: [commands.{command}]")
        same = [other for other, template in requests.items() if template.text == spec["request"]]
        if same:
            raise RegisterMapError(f"{path}: commands {same[0]} and {command} have the same request "
                                   f"{spec['request']!r:.40}: the stand could not tell them apart")
        requests[command] = _template(spec["request"], f"{path}: commands.{command}.request",
                                      REQUIRED_FIELDS.get((command, "request"), ()))
        replies[command] = _template(spec["reply"], f"{path}: commands.{command}.reply",
                                     REQUIRED_FIELDS.get((command, "reply"), ()))
    error = table(data, "error", str(path))
    _known_keys(error, ERROR_KEYS, f"{path}: [error]")
    terminator = device.get("terminator", "\r\n")
    if not isinstance(terminator, str) or not 1 <= len(terminator) <= 4 or not terminator.isascii():
        raise RegisterMapError(f"{path}: device.terminator must be 1 to 4 ASCII characters such as \"\\r\\n\", "
                               f"not {terminator!r:.40}")
    name = device.get("name", path.stem)
    if not isinstance(device.get("description", ""), str):
        raise RegisterMapError(f"{path}: device.description must be a string")
    if not isinstance(name, str):
        raise RegisterMapError(f"{path}: device.name must be a string, not {name!r:.40}")
    return CommandSet(name, terminator.encode("ascii"),
                      integer(device.get("baud", 9600), f"{path}: device.baud", 1, 10_000_000),
                      requests, replies,
                      _template(error.get("reply", "ERR {code:d} {message}"), f"{path}: error.reply", ("code",)),
                      _codes(table(error, "codes", f"{path}: error"), f"{path}: error.codes"),
                      {code: alarm_name(kind, f"{path}: error.alarms")
                       for code, kind in _codes(table(error, "alarms", f"{path}: error"), f"{path}: error.alarms").items()},
                      str(path))


def _template(text, where: str, required: tuple[str, ...] = ()) -> Template:
    """A template checked now (format syntax, field names, the fields the driver needs), not at first use."""
    if not isinstance(text, str) or not text.strip():
        raise RegisterMapError(f"{where} must be a non-empty string, not {text!r:.40}")
    try:
        names = [name for _, name, _, _ in string.Formatter().parse(text) if name is not None]
        bad = [name for name in names if not name.isidentifier()]
        if bad:
            raise RegisterMapError(f"{where}: field {{{bad[0]}}} must be a name such as {{inclination_deg}}, "
                                   f"in {text!r:.60}")
        _compile(text)
    except (ValueError, re.error) as error:
        if isinstance(error, RegisterMapError):
            raise
        raise RegisterMapError(f"{where}: not a usable template ({error}): {text!r:.60}") from None
    lacking = [name for name in required if name not in names]
    if lacking:
        raise RegisterMapError(f"{where}: needs the field(s) {', '.join('{' + n + '}' for n in lacking)}: {text!r:.60}")
    return Template(text)


def _codes(codes: dict, where: str) -> dict[int, str]:
    result = {}
    for key, meaning in codes.items():
        try:
            code = int(key)
        except ValueError:
            raise RegisterMapError(f"{where}: key {key!r:.20} must be an error number") from None
        if code in result:
            raise RegisterMapError(f"{where}: error number {code} is listed twice ({key!r})")
        if not isinstance(meaning, str):
            raise RegisterMapError(f"{where}.{key} must be a string, not {meaning!r:.40}")
        result[code] = meaning
    return result
