"""SimulatedLine: N simulated stands with probes served over every wire, in a background thread.

One asyncio loop in one thread serves every endpoint of the line; the stands compute their state
from the clock when asked, so nothing else runs. ``rig sim`` and ``rig serve --simulate N`` both
use this class. Ports: stand k (0-based) gets Modbus TCP on modbus_port + k and the probe's TCP on
probe_port + k, where probe_port defaults to modbus_port + 10·ceil(N/10) (5020 -> 5030 for up to
ten stands); port 0 picks free ports. Every stand also has its own RTU pty (unit 1) and the line
has one shared RTU bus pty where stand k answers unit k + 1.
"""

from __future__ import annotations

import asyncio
import math
import threading

from rig.calibration.simprobe import SimulatedProbe
from rig.errors import InvalidInput
from rig.probe.probe_format import DEFAULT_FORMAT, ProbeFormat, load_probe_format
from rig.sim.control import ControlServer
from rig.sim.line_servers import AsciiStandProtocol, ProbeProtocol, PtyLineServer, TcpLineServer
from rig.sim.stream_probe import FormatProbeProtocol, check_servable
from rig.sim.modbus_servers import ModbusRtuServer, ModbusTcpServer
from rig.sim.stand import PROBE_CHANNELS, PROBE_CHANNELS_MAGNETIC, SimClock, SimulatedStand
from rig.stand.commandset import load_command_set
from rig.stand.registermap import load_register_map

START_TIMEOUT_S = 10.0


async def _cancel_pending() -> None:
    """Cancel connection handlers and probe streams still running, so shutdown leaves no task behind."""
    tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
    for task in tasks:
        task.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)


def servable_probe_format(name_or_path: str | None, magnetometer: bool = False) -> ProbeFormat | None:
    """The format a simulated line's probes speak (None: the project's own sentences): ProbeFormatError for a
    missing or invalid file, InvalidInput for one the simulator cannot serve; both name the file."""
    if name_or_path in (None, "", DEFAULT_FORMAT):
        return None
    probe_format = load_probe_format(name_or_path)
    check_servable(probe_format, PROBE_CHANNELS_MAGNETIC if magnetometer else PROBE_CHANNELS)
    return probe_format


class SimulatedLine:
    def __init__(self, stands: int = 1, modbus_port: int = 0, time_scale: float = 1.0, seed: int = 1, *,
                 probe_port: int | None = None, control_port: int = 0, register_map: str = "tx3s",
                 command_set: str = "tx3s-ascii", host: str = "127.0.0.1", magnetometer: bool = False,
                 field_nT: float | None = None, dip_deg: float | None = None, probe_format: str | None = None):
        if not 1 <= stands <= 64:
            raise InvalidInput(f"a simulated line has 1 to 64 stands, not {stands}")
        self.host = host
        self.clock = SimClock(time_scale)
        self.time_scale = time_scale
        self.modbus_port = modbus_port
        if probe_port is None:
            probe_port = modbus_port + 10 * math.ceil(stands / 10) if modbus_port else 0
        self.probe_port = probe_port
        self.control_port = control_port
        map_ = load_register_map(register_map)
        commands = load_command_set(command_set)
        site = {name: value for name, value in (("field_nT", field_nT), ("dip_deg", dip_deg)) if value is not None}
        self.stands = [SimulatedStand(f"sim-{k + 1}", seed + k, self.clock, map_, commands,
                                      SimulatedProbe.random(seed + k, serial=f"SIM{seed + k:05d}"),
                                      magnetometer=magnetometer, **site)
                       for k in range(stands)]
        # the probes speak the project's own sentences, or the format file's [simulator] lines (rig.sim.stream_probe)
        self.probe_format = servable_probe_format(probe_format, magnetometer)  # refused before start
        self._servers: list = []
        self._per_stand: list[dict] = []
        self._bus = None
        self._control = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    # ---- life ----------------------------------------------------------------------------------------
    def start(self) -> "SimulatedLine":
        """Serve in a background thread; returns once every endpoint listens (or raises why not)."""
        self._thread = threading.Thread(target=self._run, name="rig-sim", daemon=True)
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT_S):
            raise RuntimeError(f"simulator did not start within {START_TIMEOUT_S:g} s")
        if self._error is not None:
            self._thread.join(2)
            raise self._error
        return self

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._start_servers())
        except BaseException as error:  # report a busy port etc. to start()
            self._error = error
            loop.run_until_complete(self._stop_servers())
            loop.close()
            self._ready.set()
            return
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            loop.run_until_complete(self._stop_servers())
            loop.run_until_complete(_cancel_pending())
            loop.close()

    async def _start(self, server):
        self._servers.append(server)
        await server.start()
        return server

    async def _start_servers(self) -> None:
        for k, stand in enumerate(self.stands):
            port = self.modbus_port + k if self.modbus_port else 0
            tcp = await self._start(ModbusTcpServer(stand, self.host, port))
            rtu = await self._start(ModbusRtuServer({stand.unit_id: stand}))
            ascii_pty = await self._start(PtyLineServer(AsciiStandProtocol(stand)))
            ascii_tcp = await self._start(TcpLineServer(AsciiStandProtocol(stand), self.host, 0))
            probe_protocol = (ProbeProtocol(stand) if self.probe_format is None
                              else FormatProbeProtocol(stand, self.probe_format))
            probe_pty = await self._start(PtyLineServer(probe_protocol))
            probe_tcp = await self._start(TcpLineServer(
                probe_protocol, self.host, self.probe_port + k if self.probe_port else 0,
                refuse=lambda s=stand: s.faults.probe_disconnect))
            self._per_stand.append({"modbus_tcp": tcp, "modbus_rtu": rtu, "ascii": ascii_pty,
                                    "ascii_tcp": ascii_tcp, "probe": probe_pty, "probe_tcp": probe_tcp})
        self._bus = await self._start(ModbusRtuServer({k + 1: s for k, s in enumerate(self.stands)}))
        self._control = await self._start(ControlServer(self, self.host, self.control_port))

    async def _stop_servers(self) -> None:
        for server in reversed(self._servers):
            try:
                await server.stop()
            except Exception:
                pass
        self._servers.clear()

    def stop(self) -> None:
        """Stop serving, close every port and pty; safe to call twice."""
        if self._loop is not None and self._thread is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(START_TIMEOUT_S)
        self._thread = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    # ---- what clients need ----------------------------------------------------------------------------
    def endpoints(self) -> dict:
        stands = []
        for stand, servers in zip(self.stands, self._per_stand):
            stands.append({
                "id": stand.id,
                "modbus_tcp": f"{self.host}:{servers['modbus_tcp'].port}",
                "modbus_rtu": servers["modbus_rtu"].path,
                "ascii": servers["ascii"].path,
                "ascii_tcp": f"{self.host}:{servers['ascii_tcp'].port}",
                "probe": servers["probe"].path,
                "probe_tcp": f"{self.host}:{servers['probe_tcp'].port}",
                "probe_serial": stand.probe.serial,
                "unit": stand.unit_id,
                "bus_unit": self.stands.index(stand) + 1,
            })
        return {"stands": stands, "modbus_rtu_bus": self._bus.path if self._bus else None,
                "control": f"{self.host}:{self._control.port}" if self._control else None,
                "time_scale": self.time_scale, "register_map": self.stands[0].map.source,
                "probe_format": self.probe_format.source if self.probe_format is not None else None}

    def stand(self, key) -> SimulatedStand:
        """A stand by id ("sim-2"), 1-based number (2 or "2"), or the only one when key is None."""
        if key is None:
            if len(self.stands) == 1:
                return self.stands[0]
            raise InvalidInput("name a stand: this line has several")
        for stand in self.stands:
            if stand.id == str(key):
                return stand
        if str(key).isdigit() and 1 <= int(key) <= len(self.stands):
            return self.stands[int(key) - 1]
        raise InvalidInput(f"no stand {key!r}; stands: {', '.join(s.id for s in self.stands)}")

    def set_fault(self, stand, name: str, value=True) -> None:
        """Switch a fault on one stand, or on all when stand is None."""
        targets = self.stands if stand is None else [self.stand(stand)]
        for target in targets:
            target.faults.set(name, value)

    def control(self, request: dict) -> dict:
        """Handle one control-socket request (runs in the loop thread)."""
        command = request.get("cmd")
        if command == "ping":
            return {}
        if command == "endpoints":
            return {"endpoints": self.endpoints()}
        if command == "fault":
            self.set_fault(request.get("stand"), request["fault"], request.get("value", True))
            return {}
        if command == "clear":
            targets = self.stands if request.get("stand") is None else [self.stand(request["stand"])]
            for target in targets:
                target.faults.clear()
                target.reset()
            return {}
        if command == "faults":
            return {"faults": {s.id: s.faults.as_dict() for s in self.stands}}
        if command == "state":
            stand = self.stand(request.get("stand"))
            return {"state": stand.status(), "targets": stand.targets, "pose_error_deg": stand.pose_error_deg,
                    "requests": stand.requests, "moves": stand.moves, "stops": stand.stops}
        if command == "truth":
            stand = self.stand(request.get("stand"))
            probe = stand.probe
            return {"serial": probe.serial, "truth": probe.truth.to_dict(),
                    "accelerometer_tempco": None if probe.accel_tempco is None else probe.accel_tempco.to_dict(),
                    "magnetometer": None if probe.magnetometer is None else probe.magnetometer.to_dict(),
                    "field": {"field_nT": stand.field_nT, "dip_deg": stand.dip_deg}}
        if command == "chamber":
            return self._chamber(request)
        raise InvalidInput(f"unknown command {command!r}; commands: ping, endpoints, fault, clear, faults, state, truth, "
                         "chamber")

    def _chamber(self, request: dict) -> dict:
        """{"cmd": "chamber", "stand": S|null, "celsius": C, "tau_s": T}: set (one stand, or all when stand is
        null and celsius is given) and report {"chamber": {stand id: {"chamber_c", "probe_temperature_c",
        "thermal_tau_s"}}}; without celsius it only reports."""
        targets = self.stands if request.get("stand") is None else [self.stand(request["stand"])]
        if "celsius" in request:
            celsius, tau_s = request["celsius"], request.get("tau_s")
            if isinstance(celsius, bool) or not isinstance(celsius, (int, float)):
                raise InvalidInput(f"chamber: celsius must be a number, not {celsius!r}")
            if tau_s is not None and (isinstance(tau_s, bool) or not isinstance(tau_s, (int, float))):
                raise InvalidInput(f"chamber: tau_s must be a number of sim seconds, not {tau_s!r}")
            for stand in targets:
                stand.set_chamber(celsius, tau_s)
        return {"chamber": {s.id: {"chamber_c": s.chamber_c, "probe_temperature_c": s.probe_temperature_c(),
                                   "thermal_tau_s": s.thermal_tau_s} for s in targets}}
