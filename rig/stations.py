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

The simulator gives the same records for its stands (simulated_stations), so the runner, the CLI
and the server treat a simulated line and a real one alike.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from datetime import date, timedelta
from pathlib import Path
from urllib.parse import parse_qsl, urlencode

from rig.probe import open_probe
from rig.runner.engine import StandBinding
from rig.stand import open_stand
from rig.stand.motion import MotionProfile, profile_from_config
from rig.store import upsert_stand

RECORD_KEYS = ("name", "model", "reference_certificate", "reference_due_date", "reference_uncertainty_deg",
               "traceability")


class StationsError(ValueError):
    """A stations file that cannot be used; the message names the file, the stand and the fix."""


@dataclass
class Station:
    id: str
    stand_url: str
    probe_url: str
    record: dict = field(default_factory=dict)  # columns of the stands table
    options: dict = field(default_factory=dict)  # driver options (map, unit, commands, timeout...)
    motion: dict = field(default_factory=dict)  # the axes' speeds and accelerations, if not the TX-3S defaults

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
        return StandBinding(self.id, lambda: open_stand(self.id, config),
                            lambda: open_probe(self.probe_url, name=probe_name), self.motion_profile())


def load_stations(path: str | Path) -> list[Station]:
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
    entries = data.get("stands")
    if not isinstance(entries, dict) or not entries:
        raise StationsError(f"{path}: has no [stands.NAME] tables; see docs/stations.md")
    stations = []
    for stand_id, entry in entries.items():
        if not isinstance(entry, dict) or not entry.get("url") or not entry.get("probe"):
            raise StationsError(f"{path}: stand {stand_id} needs both 'url' (the stand) and 'probe' (its probe's line)")
        for key in ("url", "probe", "name", "model", "reference_certificate", "traceability"):
            if key in entry and not isinstance(entry[key], str):
                raise StationsError(f"{path}: stand {stand_id}: {key} must be a string, not {entry[key]!r:.40}")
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
        options = {k: v for k, v in entry.items() if k not in RECORD_KEYS and k not in ("url", "probe", "motion")}
        station = Station(stand_id, entry["url"], entry["probe"], record, options, entry.get("motion") or {})
        try:
            station.motion_profile()
        except ValueError as error:
            raise StationsError(f"{path}: {error}; see docs/stations.md") from None
        stations.append(station)
    return stations


def simulated_stations(endpoints: dict, protocols: tuple[str, ...] = ("modbus_tcp",),
                       probe_link: str = "probe") -> list[Station]:
    """Stations for the stands of a SimulatedLine (its endpoints()), cycling through ``protocols``.

    protocols: "modbus_tcp", "modbus_rtu" or "ascii"; probe_link: "probe" (pty) or "probe_tcp".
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
            raise ValueError(f"unknown simulated protocol {protocol!r}; use modbus_tcp, modbus_rtu or ascii")
        probe = f"socket://{stand['probe_tcp']}" if probe_link == "probe_tcp" else f"serial://{stand['probe']}"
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
