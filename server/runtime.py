"""What one server process runs besides HTTP: the stations, the run-engine process, the stand monitor.

Started before uvicorn and stopped after it. With `simulate=N` it starts a SimulatedLine in this
process (the simulated devices, as a real line's stands would be, are not part of the runs' process)
and registers its stands (with `probe_format`, the probes speak that format and their probe URLs carry
format=); otherwise it loads the integrator's stations file. The runs execute in a child process
(rig.runner.remote) that resumes, at start, the runs a crash left unfinished; the API asks it through
`engine`, a RunControl, as it would ask a RunEngine in this process.
"""

from __future__ import annotations

import logging
from contextlib import closing
from pathlib import Path

from rig.runner.stations import Station, load_stations, register_laboratory, register_stations, simulated_stations
from rig.store import open_db, resolve_db_path
from rig.store.procedures import sync_shipped
from server.config import ServerSettings
from rig.runner.remote.client import RemoteEngine
from rig.runner.remote.wire import EngineUnavailable
from rig.runner.run_control import RunControl
from server.stand_monitor import StandMonitor

log = logging.getLogger("rig.server")


class Runtime:
    def __init__(self, settings: ServerSettings):
        self.settings = settings
        self.db_path: Path = resolve_db_path(settings.db_path)
        self.line = None
        self.stations: dict[str, Station] = {}
        self.probe_hints: dict[str, str] = {}
        #: The engine process: its lifetime, pid and restarts (health); the API's requests go to `engine`.
        self.remote: RemoteEngine | None = None
        self.monitor: StandMonitor | None = None
        self.resumed: list[int] = []

    @property
    def engine(self) -> RunControl | None:
        """What the API asks to start, pause, resume and abort runs and to poll idle stands; None: not running."""
        return self.remote

    @property
    def control_address(self) -> str | None:
        """host:port of the in-process simulator's control socket (docs/protocols.md), if simulated."""
        return self.line.endpoints()["control"] if self.line is not None else None

    @property
    def simulated(self) -> bool:
        return self.line is not None

    def start(self) -> "Runtime":
        with closing(open_db(self.db_path)) as db:  # create and migrate before anything else touches it
            for problem in sync_shipped(db):  # the shipped procedures' versions, on record before any run
                log.error("procedure file refused: %s", problem)
        stations = self._load_stations()
        self.stations = {station.id: station for station in stations}
        with closing(open_db(self.db_path)) as db:
            register_stations(db, stations)
            if self.settings.stations_file:
                register_laboratory(db, self.settings.stations_file)
        remote = RemoteEngine(self.db_path, stations, self.settings.resume_unfinished)
        self.monitor = StandMonitor(remote).start()  # subscribed before the resumed runs send their first event
        try:
            self.remote = remote.start()
        except Exception:
            self.stop()
            raise
        self.resumed = self.remote.resumed
        if self.resumed:
            log.warning("resumed unfinished runs: %s", ", ".join(map(str, self.resumed)))
        return self

    def _load_stations(self) -> list[Station]:
        if self.settings.simulate:
            from rig.sim import SimulatedLine
            self.line = SimulatedLine(stands=self.settings.simulate, modbus_port=0,
                                      time_scale=self.settings.time_scale, seed=self.settings.seed,
                                      probe_format=self.settings.probe_format).start()
            endpoints = self.line.endpoints()
            self.probe_hints = {stand["id"]: stand["probe_serial"] for stand in endpoints["stands"]}
            return simulated_stations(endpoints, protocols=tuple(self.settings.sim_protocols),
                                      probe_format=self.settings.probe_format)
        if self.settings.stations_file:
            return load_stations(self.settings.stations_file)
        return []

    def stop(self) -> None:
        """Stop the monitor, the engine (runs stay unfinished, to resume) and the simulator; idempotent."""
        monitor, remote, line = self.monitor, self.remote, self.line
        self.monitor = None
        if monitor is not None:
            monitor.stop()
        if remote is not None:
            remote.stop()
        if line is not None:
            line.stop()

    def run_defaults(self) -> dict:
        """Options every run of this line gets: a simulated line's clock runs time_scale times fast (also a
        simulator reached through a stations file: `rig serve --stations F --time-scale X`)."""
        return {"time_scale": self.settings.time_scale} if self.settings.time_scale != 1.0 else {}

    def poll_idle_stand(self, stand_id: str) -> dict:
        """The stand's readback, asked by the engine process (it holds the device links); only for an idle stand."""
        try:
            return self.engine.poll_idle_stand(stand_id)
        except EngineUnavailable as error:
            return {"reachable": None, "angles": None, "moving": None, "alarms": [], "error": str(error)}
