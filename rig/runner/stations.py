"""Stations: a stand, the port of the probe mounted on it, and the stand's own calibration record.

An integrator describes the line in a TOML file (docs/stations.md), with no code:

    [stands.line-1]
    url = "modbus-tcp://192.0.2.10:502?unit=1"   # or modbus-rtu:///dev/ttyUSB0?baud=19200, ascii:///dev/ttyS0
    map = "tx3s"                                 # register map (or commands = "tx3s-ascii" for ASCII stands)
    probe = "serial:///dev/ttyUSB1"              # the probe's line on this stand
    name = "Stand 1"
    reference_certificate = "NIM-2026-0042"      # the stand's own calibration
    reference_due_date = "2027-06-30"
    reference_uncertainty_deg = 0.05
    traceability = "NIM angle standard via certificate NIM-2026-0042"
    motion = { toolface = { speed_deg_s = 45, accel_deg_s2 = 90 } }   # optional: the axes' speeds (rig.stand.motion)

One format serves `rig calibrate`, `rig serve`, `rig stand` and `rig probe` (a stand's name also
names the probe mounted on it). Relative paths (``map``, ``commands``, and ``map=`` / ``commands=`` in
the URL) are taken from the stations file's folder, not the current directory. Parsing is strict: an
unknown key is an error naming the file, the stand and the key. The older devices files
(``[probes.NAME]`` tables, a stand given as a bare URL string) are refused with how to convert them.

The simulator gives the same records for its stands (simulated_stations), so the runner, the CLI
and the server treat a simulated line and a real one alike.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from datetime import date, timedelta
from pathlib import Path
from urllib.parse import parse_qsl, quote, urlencode

from rig.errors import InvalidInput, RigError
from rig.probe import open_probe
from rig.runner.engine import StandBinding
from rig.runner.idle_stands import IDLE_POLL_TIMEOUT_S
from rig.stand import open_stand
from rig.stand.motion import MotionProfile, profile_from_config
from rig.store import upsert_stand

RECORD_KEYS = ("name", "model", "reference_certificate", "reference_due_date", "reference_uncertainty_deg",
               "traceability")
#: The top-level tables of a stations file: the stands, and the laboratory's identity (rig lab).
TOP_LEVEL_KEYS = ("stands", "laboratory")
#: Driver options a stand's table may hold (rig.stand.open_stand), with the type each must have.
DRIVER_OPTIONS = {"map": str, "commands": str, "unit": int, "baud": int, "timeout": (int, float), "retries": int}
#: Driver options that name a file: a relative path is taken from the stations file's folder.
PATH_OPTIONS = ("map", "commands")
CONVERT_HINT = ("convert it to a stations file: one [stands.NAME] table per stand with url = \"...\" and the "
                "probe on that stand as probe = \"...\" (docs/stations.md)")


def has_reference_record(stand: dict) -> bool:
    """True when a stand's record (a stands row, or a Station's record) names its own calibration certificate.

    Without one, the stand's accuracy on a certificate is an assumption (the stands table's default),
    not a calibrated value: the certificate then says "stand reference: none".
    """
    return bool(str((stand or {}).get("reference_certificate") or "").strip())


class StationsError(RigError, ValueError):
    """A stations file that cannot be used; the message names the file, the stand and the fix."""


@dataclass
class Station:
    id: str
    stand_url: str
    probe_url: str
    record: dict = field(default_factory=dict)  # columns of the stands table
    options: dict = field(default_factory=dict)  # driver options (map, unit, commands, timeout...)
    motion: dict = field(default_factory=dict)  # the axes' speeds and accelerations, if not the TX-3S defaults
    #: The procedures an operator may run on this stand (names); empty: any procedure QA has recorded.
    procedures: tuple[str, ...] = ()

    def motion_profile(self) -> MotionProfile:
        return profile_from_config(self.motion, f"stand {self.id}: motion")

    def url_with_options(self) -> str:
        """The stand URL with its driver options as query parameters: enough, alone, to reconnect."""
        base, _, query_text = self.stand_url.partition("?")  # urlunsplit would drop the empty host of ascii:///dev/x
        query = dict(parse_qsl(query_text))
        query.update({key: str(value) for key, value in self.options.items() if key not in query})
        return f"{base}?{urlencode(query)}" if query else base

    def binding(self) -> StandBinding:
        config = {"stands": {self.id: {"url": self.stand_url, **self.options}}}
        probe_name = f"probe on {self.id} ({self.probe_url})"  # errors then say which device, on which stand
        # A timeout or retry count given when opening a Modbus stand reconfigures the port's shared link for
        # good: a fast poll with retries=0 left the next run on the stand without retries, so one dropped
        # reply suspended it. Modbus stands are therefore polled with the line's own policy.
        quick = {} if self.stand_url.startswith("modbus") else {"timeout_s": IDLE_POLL_TIMEOUT_S, "retries": 0}
        return StandBinding(self.id, lambda: open_stand(self.id, config),
                            lambda: open_probe(self.probe_url, name=probe_name), self.motion_profile(),
                            open_idle_stand=lambda: open_stand(self.id, config, **quick))


def load_stations(path: str | Path, *, need_probe: bool = True) -> list[Station]:
    """The stations of a file; ``need_probe`` False lets a stand go without its probe (`rig stand` needs none)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise StationsError(f"{path}: no such stations file") from None
    except UnicodeDecodeError as error:
        raise StationsError(f"{path}: not UTF-8 text ({error.reason} at byte {error.start}); save it as UTF-8") from None
    except OSError as error:
        raise StationsError(f"{path}: cannot read the stations file: {error.strerror or error}") from None
    except tomllib.TOMLDecodeError as error:
        raise StationsError(f"{path}: not valid TOML: {error}") from None
    if "probes" in data:
        raise StationsError(f"{path}: [probes] is the old devices-file format; {CONVERT_HINT}, then name the stand "
                            "to reach its probe")
    unknown = [key for key in data if key not in TOP_LEVEL_KEYS]
    if unknown:
        raise StationsError(f"{path}: unknown top-level key {unknown[0]!r}; a stations file has [stands.NAME] "
                            "tables and an optional [laboratory] table (docs/stations.md)")
    entries = data.get("stands")
    if not isinstance(entries, dict) or not entries:
        raise StationsError(f"{path}: has no [stands.NAME] tables; see docs/stations.md")
    folder = path.resolve().parent
    stations = []
    for stand_id, entry in entries.items():
        if isinstance(entry, str):
            raise StationsError(f"{path}: stand {stand_id} is a bare URL (the old devices-file format); {CONVERT_HINT}")
        if not isinstance(entry, dict) or not entry.get("url") or (need_probe and not entry.get("probe")):
            raise StationsError(f"{path}: stand {stand_id} needs both 'url' (the stand) and 'probe' (its probe's line)")
        allowed = ("url", "probe", "probe_format", "motion", "procedures", *RECORD_KEYS, *DRIVER_OPTIONS)
        for key in entry:
            if key not in allowed:
                raise StationsError(f"{path}: [stands.{stand_id}]: unknown key {key!r}; the keys are "
                                    f"{', '.join(allowed)}")
        for key in ("url", "probe", "name", "model", "reference_certificate", "traceability"):
            if key in entry and not isinstance(entry[key], str):
                raise StationsError(f"{path}: stand {stand_id}: {key} must be a string, not {entry[key]!r:.40}")
        for key, kind in DRIVER_OPTIONS.items():
            if key in entry and (isinstance(entry[key], bool) or not isinstance(entry[key], kind)):
                raise StationsError(f"{path}: stand {stand_id}: {key} must be a "
                                    f"{'string' if kind is str else 'number'}, not {entry[key]!r:.40}")
        uncertainty = entry.get("reference_uncertainty_deg")
        if uncertainty is not None and (isinstance(uncertainty, bool) or not isinstance(uncertainty, (int, float))
                                        or not 0 < uncertainty < 360):
            raise StationsError(f"{path}: stand {stand_id}: reference_uncertainty_deg must be a positive number of "
                                f"degrees, not {uncertainty!r:.40}")
        due = entry.get("reference_due_date")
        if due is not None:
            try:
                date.fromisoformat(str(due))
            except ValueError:
                raise StationsError(f"{path}: stand {stand_id}: reference_due_date {due!r} is not YYYY-MM-DD") from None
        record = {key: (str(entry[key]) if key == "reference_due_date" else entry[key])
                  for key in RECORD_KEYS if key in entry}
        options = {k: (_from_folder(v, folder) if k in PATH_OPTIONS else v)
                   for k, v in entry.items() if k in DRIVER_OPTIONS}
        probe = entry.get("probe", "")
        if "probe_format" in entry:
            probe = probe_url_with_format(path, stand_id, probe, entry["probe_format"])
        procedures = entry.get("procedures", [])
        if not isinstance(procedures, list) or not all(isinstance(name, str) and name for name in procedures):
            raise StationsError(f"{path}: stand {stand_id}: procedures must be a list of procedure names, "
                                f"not {procedures!r:.60}")
        station = Station(stand_id, _url_from_folder(entry["url"], folder), probe, record, options,
                          entry.get("motion") or {}, tuple(procedures))
        try:
            station.motion_profile()
        except ValueError as error:
            raise StationsError(f"{path}: {error}; see docs/stations.md") from None
        stations.append(station)
    return stations


def _from_folder(value: str, folder: Path) -> str:
    """A map or command-set path relative to the stations file's folder; a shipped name (tx3s) as it is."""
    candidate = Path(value).expanduser()
    if candidate.is_absolute():
        return str(candidate)
    if candidate.suffix or len(candidate.parts) > 1 or (folder / candidate).exists():
        return str(folder / candidate)
    return value


def _url_from_folder(url: str, folder: Path) -> str:
    """The URL with a relative ``map=`` / ``commands=`` query path taken from ``folder``."""
    base, sep, query_text = url.partition("?")
    pairs = parse_qsl(query_text, keep_blank_values=True)
    if not sep or not any(key in PATH_OPTIONS for key, _ in pairs):
        return url
    query = [(key, _from_folder(value, folder) if key in PATH_OPTIONS else value)
             for key, value in pairs]
    return f"{base}?{urlencode(query)}"


def devices_config(stations: list[Station]) -> dict:
    """The {"stands": ..., "probes": ...} config that open_stand / open_probe look names up in: each stand's
    name names its probe too."""
    return {"stands": {s.id: {"url": s.stand_url, **s.options} for s in stations},
            "probes": {s.id: s.probe_url for s in stations if s.probe_url}}


def probe_url_with_format(path: Path, stand_id: str, probe_url: str, probe_format) -> str:
    """The probe URL with ``format=`` the station's probe format: a file relative to the stations file, or
    a shipped format's name; loaded here, so a wrong format is refused before any run."""
    from rig.probe import ProbeFormatError

    where = f"{path}: stand {stand_id}: probe_format"
    if not isinstance(probe_format, str) or not probe_format:
        raise StationsError(f"{where} must be the name or path of a probe format file, not {probe_format!r:.40}")
    if "format=" in probe_url.partition("?")[2]:
        raise StationsError(f"{where} and a format= in the probe URL: give one of the two")
    try:
        chosen = checked_probe_format(probe_format, Path(path).parent)
    except ProbeFormatError as error:
        raise StationsError(f"{where}: {error}") from None
    return with_format_query(probe_url, chosen)


def checked_probe_format(probe_format: str, folder: Path | str = ".") -> str:
    """What a probe URL's ``format=`` names: a file's absolute path (a relative one taken from ``folder``), or
    a shipped format's name as given; loaded here, so a missing or invalid format is refused now
    (ProbeFormatError, naming the file)."""
    from rig.probe import load_probe_format

    beside = Path(folder) / probe_format
    chosen = str(beside.resolve()) if beside.is_file() else probe_format
    load_probe_format(chosen)
    return chosen


def with_format_query(probe_url: str, chosen: str) -> str:
    """The probe URL with ``format=chosen`` added, quoted for open_probe's parse_qsl: a space, ``+``, ``&``,
    ``#`` or ``%`` in a path survive the round trip."""
    return f"{probe_url}{'&' if '?' in probe_url else '?'}format={quote(chosen, safe='/')}"


def simulated_stations(endpoints: dict, protocols: tuple[str, ...] = ("modbus_tcp",),
                       probe_link: str = "probe", probe_format: str | None = None) -> list[Station]:
    """Stations for the stands of a SimulatedLine (its endpoints()), cycling through ``protocols``.

    protocols: "modbus_tcp", "modbus_rtu" or "ascii"; probe_link: "probe" (pty) or "probe_tcp";
    probe_format: the format the line's probes speak (SimulatedLine(probe_format=...), as checked_probe_format
    returns it), given to each probe URL as ``format=``; None: the project's own sentences.
    """
    stations = []
    due = (date.today() + timedelta(days=365)).isoformat()
    for k, stand in enumerate(endpoints["stands"]):
        protocol = protocols[k % len(protocols)]
        if protocol == "modbus_tcp":
            url = f"modbus-tcp://{stand['modbus_tcp']}"
        elif protocol == "modbus_rtu":
            url = f"modbus-rtu://{stand['modbus_rtu']}?unit={stand.get('unit', 1)}"
        elif protocol == "ascii":
            url = f"ascii://{stand['ascii']}"
        else:
            raise InvalidInput(f"unknown simulated protocol {protocol!r}; use modbus_tcp, modbus_rtu or ascii")
        probe = f"socket://{stand['probe_tcp']}" if probe_link == "probe_tcp" else f"serial://{stand['probe']}"
        if probe_format:
            probe = with_format_query(probe, probe_format)
        record = {"name": f"Simulated stand {k + 1} ({protocol.replace('_', ' ')})", "model": "TX-3S (simulated)",
                  "reference_certificate": f"SIM-REF-{stand['id']}", "reference_due_date": due,
                  "reference_uncertainty_deg": 0.05,
                  "traceability": "simulated stand: no traceability; for trials and tests only"}
        stations.append(Station(stand["id"], url, probe, record, {}))
    return stations


def register_stations(db, stations: list[Station]) -> None:
    """Keep each station's stand record in the database (the certificate quotes it)."""
    for station in stations:
        upsert_stand(db, station.id, url=station.url_with_options(), probe_url=station.probe_url, **station.record)


def bindings(stations: list[Station]) -> dict[str, StandBinding]:
    return {station.id: station.binding() for station in stations}


# ----- the laboratory ([laboratory] table: name, address, code), for the certificates -----------------------------
def load_laboratory(path: str | Path) -> dict | None:
    """The stations file's [laboratory] table (name, address, code; each optional), checked; None if it has none.

        [laboratory]
        name = "Survey Tools Ltd calibration laboratory"
        address = "12 Drill Road, Xi'an"
        code = "STL"        # certificate numbers STL-2026-000001
    """
    from rig.store.laboratory import check_identity

    try:
        table = tomllib.loads(Path(path).read_bytes().decode("utf-8")).get("laboratory")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None  # load_stations reports what is wrong with the file itself
    if table is None:
        return None
    unknown = sorted(set(table) - {"name", "address", "code"}) if isinstance(table, dict) else None
    if unknown is None or unknown:
        raise StationsError(f"{path}: [laboratory] takes name, address and code only"
                            + (f", not {', '.join(unknown)}" if unknown else ""))
    if any(not isinstance(value, str) for value in table.values()):
        raise StationsError(f"{path}: [laboratory] name, address and code must be strings")
    try:
        return check_identity(table.get("name"), table.get("address"), table.get("code"))
    except ValueError as error:
        raise StationsError(f"{path}: [laboratory]: {error}") from None


def register_laboratory(db, path: str | Path) -> bool:
    """Adopt the stations file's [laboratory] as the laboratory identity (a new, audited row) if it differs."""
    from rig.store import audit
    from rig.store.laboratory import set_laboratory

    identity = load_laboratory(path)
    if not identity:
        return False
    row = set_laboratory(db, **identity, by=f"stations file {path}", source=f"stations file {path}")
    if row is not None:
        audit(db, "stations-file", "laboratory.set", row["code"] or "",
              {"file": str(path), "name": row["name"], "address": row["address"], "code": row["code"]})
    return row is not None
