"""A stand driven over Modbus (TCP or RTU), with its register map from a TOML file."""

from __future__ import annotations

from rig.stand.base import Stand, StandState
from rig.stand.registermap import RegisterMap
from rig.transport.modbus import ModbusLink

STATE_FIELDS = ("status", "alarms", "inclination_deg", "toolface_deg", "azimuth_deg")


class ModbusStand(Stand):
    """Targets and the move command go out in as few FC 16 writes as the map allows (one for TX-3S)."""

    def __init__(self, name: str, link: ModbusLink, register_map: RegisterMap, unit_id: int | None = None):
        super().__init__(name)
        self.link = link
        self.map = register_map
        self.unit_id = register_map.unit_id if unit_id is None else unit_id
        self._state_blocks = register_map.read_blocks(STATE_FIELDS)

    def _write(self, values: dict[str, float]) -> None:
        for address, words in self.map.write_runs(self.map.to_words(values)):
            self.link.write_registers(self.name, self.unit_id, address, words)

    def _command(self, command: str, **values: float) -> None:
        self._write({**values, "command": self.map.commands[command]})

    def _command_move(self, inclination_deg: float, toolface_deg: float, azimuth_deg: float) -> None:
        self._command("move", target_inclination_deg=inclination_deg, target_toolface_deg=toolface_deg,
                      target_azimuth_deg=azimuth_deg)

    def _command_home(self) -> None:
        self._command("home")

    def stop(self) -> None:
        self._command("stop")

    def reset_alarms(self) -> None:
        self._command("reset")

    def read_fields(self, names) -> dict[str, float]:
        """Any fields of the map by name, in as few reads as their addresses allow."""
        words: dict[int, int] = {}
        for start, count in self.map.read_blocks(names):
            for offset, word in enumerate(self.link.read_holding(self.name, self.unit_id, start, count)):
                words[start + offset] = word
        return self.map.from_words(names, words)

    def read_state(self) -> StandState:
        values = self.read_fields(STATE_FIELDS)
        status = int(values["status"])
        bits = self.map.status_bits
        alarms = self.map.decode_bits(int(values["alarms"]), self.map.alarm_bits)
        if not alarms and "alarm" in bits and status >> bits["alarm"] & 1:
            alarms = ["unknown"]
        return StandState(values["inclination_deg"], values["toolface_deg"], values["azimuth_deg"],
                          moving=bool(status >> bits["moving"] & 1), in_position=bool(status >> bits["in_position"] & 1),
                          alarms=alarms)

    def close(self) -> None:
        self.link.close()

    def __repr__(self) -> str:
        return f"ModbusStand({self.name!r}, {self.link.endpoint}, unit {self.unit_id}, map {self.map.name!r})"

