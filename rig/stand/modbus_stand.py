"""A stand driven over Modbus (TCP or RTU), with its register map from a TOML file."""

from __future__ import annotations

from rig.stand.base import NoResetCommand, Stand, StandState
from rig.stand.registermap import RegisterMap
from rig.transport.modbus import ModbusLink

STATE_FIELDS = ("status", "alarms", "inclination_deg", "toolface_deg", "azimuth_deg")


class ModbusStand(Stand):
    """Targets and the move command go out in as few FC 16 writes as the map allows (one for TX-3S).

    The command register is always written last (in the same request when it follows the targets'
    registers, else in a request of its own after theirs), so a stand never starts a move to the old
    targets. The driver does not wait for the command register to read back 0: the stand's status
    (moving, in position, alarms) is what wait_in_position watches.
    """

    def __init__(self, name: str, link: ModbusLink, register_map: RegisterMap, unit_id: int | None = None):
        super().__init__(name)
        self.link = link
        self.map = register_map
        self.unit_id = register_map.unit_id if unit_id is None else unit_id
        self.state_fields = tuple(name for name in STATE_FIELDS if name in register_map.fields)

    def _write(self, values: dict[str, float]) -> None:
        for address, words in self.map.write_runs(self.map.to_words(values)):
            self.link.write_registers(self.name, self.unit_id, address, words)

    def _command(self, command: str, **values: float) -> None:
        everything = {**values, "command": self.map.commands[command]}
        runs = self.map.write_runs(self.map.to_words(everything))
        command_address = self.map.fields["command"].address
        if values and runs[-1][0] > command_address:  # the command sits before a target: targets first, then it
            self._write(values)
            self._write({"command": self.map.commands[command]})
            return
        for address, words in runs:
            self.link.write_registers(self.name, self.unit_id, address, words)

    def _command_move(self, inclination_deg: float, toolface_deg: float, azimuth_deg: float) -> None:
        self._command("move", target_inclination_deg=inclination_deg, target_toolface_deg=toolface_deg,
                      target_azimuth_deg=azimuth_deg)

    def _command_home(self) -> None:
        self._command("home")

    def stop(self) -> None:
        self._command("stop")

    def reset_alarms(self) -> None:
        if "reset" not in self.map.commands:
            raise NoResetCommand(self.name, f"the stand has no reset command (register map {self.map.name!r} lists "
                                            "none): clear the alarm on the stand itself")
        self._command("reset")

    def read_fields(self, names) -> dict[str, float]:
        """Any fields of the map by name, in as few reads as their addresses allow."""
        words: dict[int, int] = {}
        for start, count in self.map.read_blocks(names):
            for offset, word in enumerate(self.link.read_holding(self.name, self.unit_id, start, count)):
                words[start + offset] = word
        return self.map.from_words(names, words)

    def read_state(self) -> StandState:
        values = self.read_fields(self.state_fields)
        status = int(values["status"])
        bits = self.map.status_bits
        alarms = self.map.decode_alarms(status, int(values["alarms"]) if "alarms" in values else None)
        return StandState(values["inclination_deg"], values["toolface_deg"], values["azimuth_deg"],
                          moving=bool(status >> bits["moving"] & 1), in_position=bool(status >> bits["in_position"] & 1),
                          alarms=alarms)

    def close(self) -> None:
        self.link.close()

    def __repr__(self) -> str:
        return f"ModbusStand({self.name!r}, {self.link.endpoint}, unit {self.unit_id}, map {self.map.name!r})"

