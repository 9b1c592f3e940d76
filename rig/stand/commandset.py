"""A stand's serial ASCII command set, loaded from TOML: templates that both the driver and the simulator use.

Each command has a request template and a reply template in Python format syntax. The same
template formats a line on one side and, turned into a regular expression, parses it on the other,
so an integrator describes a stand's dialect once. The message field ``{message}`` of the error
template takes the rest of the line.
"""

from __future__ import annotations

import re
import string
import tomllib
from dataclasses import dataclass
from pathlib import Path

from rig.stand.registermap import MAPS_DIR, RegisterMapError

DEFAULT_COMMAND_SET = "tx3s-ascii"
REQUIRED_COMMANDS = ("move", "state", "stop", "home", "reset")
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?nan|[-+]?inf"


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
            values[name] = int(raw) if kind == "d" else float(raw) if kind in "eEfFgG%" and kind else raw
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
                body = r"[-+]?\d+" if kind == "d" else _NUMBER if kind in "eEfFgG" and kind else (
                    r".*" if name == "message" else r"\S+")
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
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = MAPS_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        raise RegisterMapError(f"command set {name_or_path!s} not found")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as error:
        raise RegisterMapError(f"{path}: not valid TOML: {error}") from None
    device = data.get("device", {})
    commands = data.get("commands", {})
    missing = [c for c in REQUIRED_COMMANDS if c not in commands]
    if missing:
        raise RegisterMapError(f"{path}: commands {', '.join(missing)} are missing")
    for command, spec in commands.items():
        if "request" not in spec or "reply" not in spec:
            raise RegisterMapError(f"{path}: commands.{command} needs a request and a reply template")
    error = data.get("error", {})
    return CommandSet(device.get("name", path.stem), device.get("terminator", "\r\n").encode("ascii"),
                      int(device.get("baud", 9600)),
                      {c: Template(s["request"]) for c, s in commands.items()},
                      {c: Template(s["reply"]) for c, s in commands.items()},
                      Template(error.get("reply", "ERR {code:d} {message}")),
                      {int(k): v for k, v in error.get("codes", {}).items()},
                      {int(k): v for k, v in error.get("alarms", {}).items()}, str(path))
