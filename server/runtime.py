"""What one server process runs besides HTTP: the stations (simulated or real), the run engine, the monitor.

Started by the app's lifespan and stopped with it. With `simulate=N` it starts a SimulatedLine in
this process and registers its stands; otherwise it loads the integrator's stations file. At start
it resumes the runs that a crash left unfinished (the journal says where each one stopped).
"""

from __future__ import annotations

import logging
import threading
import time
from contextlib import closing
from pathlib import Path

from rig.runner import RunEngine
from rig.stand import open_stand
from rig.stations import Station, bindings, load_stations, register_stations, simulated_stations
from rig.store import open_db, resolve_db_path
from server.config import ServerSettings
from server.stand_monitor import StandMonitor

log = logging.getLogger("rig.server")

#: How long an idle stand's polled readback stays fresh, and how long a poll may take.
IDLE_POLL_CACHE_S = 1.5
IDLE_POLL_TIMEOUT_S = 0.5


class Runtime:
    def __init__(self, settings: ServerSettings):
        self.settings = settings
        self.db_path: Path = resolve_db_path(settings.db_path)
        self.line = None
        self.stations: dict[str, Station] = {}
        self.probe_hints: dict[str, str] = {}
        self.engine: RunEngine | None = None
        self.monitor: StandMonitor | None = None
        self.resumed: list[int] = []
        self._polls: dict[str, tuple[float, dict]] = {}
        self._poll_lock = threading.Lock()

    @property
    def control_address(self) -> str | None:
        """host:port of the in-process simulator's control socket (docs/protocols.md), if simulated."""
        return self.line.endpoints()["control"] if self.line is not None else None

    @property
    def simulated(self) -> bool:
        return self.line is not None

    def start(self) -> "Runtime":
        with closing(open_db(self.db_path)):
            pass  # create and migrate before anything else touches it
        stations = self._load_stations()
        self.stations = {station.id: station for station in stations}
        with closing(open_db(self.db_path)) as db:
            register_stations(db, stations)
        self.engine = RunEngine(self.db_path, bindings(stations))
        self.monitor = StandMonitor(self.engine).start()
        if self.settings.resume_unfinished:
            self.resumed = self.engine.resume_unfinished()
            if self.resumed:
                log.warning("resumed unfinished runs: %s", ", ".join(map(str, self.resumed)))
        return self

    def _load_stations(self) -> list[Station]:
        if self.settings.simulate:
            from rig.sim import SimulatedLine
            self.line = SimulatedLine(stands=self.settings.simulate, modbus_port=0,
                                      time_scale=self.settings.time_scale, seed=self.settings.seed).start()
            endpoints = self.line.endpoints()
            self.probe_hints = {stand["id"]: stand["probe_serial"] for stand in endpoints["stands"]}
            return simulated_stations(endpoints, protocols=tuple(self.settings.sim_protocols))
        if self.settings.stations_file:
            return load_stations(self.settings.stations_file)
        return []

    def stop(self) -> None:
        """Stop the monitor, the engine (runs stay unfinished, to resume) and the simulator; idempotent."""
        monitor, engine, line = self.monitor, self.engine, self.line
        self.monitor = None
        if monitor is not None:
            monitor.stop()
        if engine is not None:
            engine.shutdown()
        if line is not None:
            line.stop()

    def run_defaults(self) -> dict:
        """Options every run of this line gets: a simulated line's clock runs time_scale times fast (also a
        simulator reached through a stations file: `rig serve --stations F --time-scale X`)."""
        return {"time_scale": self.settings.time_scale} if self.settings.time_scale != 1.0 else {}

    def poll_idle_stand(self, stand_id: str) -> dict:
        """The stand's readback, asked on a short-lived connection; only call it while no run owns the stand."""
        now = time.monotonic()
        with self._poll_lock:
            cached = self._polls.get(stand_id)
            if cached and now - cached[0] < IDLE_POLL_CACHE_S:
                return cached[1]
        station = self.stations[stand_id]
        config = {"stands": {station.id: {"url": station.stand_url, **station.options}}}
        # A Modbus port has ONE link object per process (rig.transport.modbus.modbus_link), and a timeout or
        # retry count given when opening a stand reconfigures that shared link for good: a fast poll with
        # retries=0 left the next run on the stand without retries, so one dropped reply suspended it.
        # Modbus stands are therefore polled with the line's own policy; ASCII lines are per connection.
        fast = {} if station.stand_url.startswith("modbus") else {"timeout_s": IDLE_POLL_TIMEOUT_S, "retries": 0}
        try:
            stand = open_stand(station.id, config, **fast)
            try:
                state = stand.read_state()
            finally:
                stand.close()
            result = {"reachable": True, "angles": {"inclination_deg": state.inclination_deg,
                                                     "toolface_deg": state.toolface_deg,
                                                     "azimuth_deg": state.azimuth_deg},
                      "moving": state.moving, "alarms": list(state.alarms), "error": None}
        except Exception as error:  # noqa: BLE001 - any failure to reach the stand is shown, not raised
            result = {"reachable": False, "angles": None, "moving": None, "alarms": [], "error": str(error)}
        with self._poll_lock:
            self._polls[stand_id] = (time.monotonic(), result)
        return result
