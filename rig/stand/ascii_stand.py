"""A stand driven by a serial ASCII command set (one command line, one reply line)."""

from __future__ import annotations

from rig.stand.base import NoResetCommand, Stand, StandAlarm, StandState, alarm_error
from rig.stand.commandset import CommandSet
from rig.transport.errors import DeviceError, DeviceTimeout
from rig.transport.serial_line import SerialLine


class AsciiStand(Stand):
    def __init__(self, name: str, line: SerialLine, command_set: CommandSet, retries: int = 2):
        super().__init__(name)
        self.line = line
        self.commands = command_set
        self.retries = retries

    def _ask(self, command: str, **values) -> dict:
        """Send one command and parse its reply; a garbled reply counts as no reply and is retried."""
        request = self.commands.requests[command].format(**values)
        problem = ""
        for _ in range(self.retries + 1):
            reply = self._exchange_once(request)
            if reply is None:
                problem = "no reply"
                continue
            parsed = self.commands.replies[command].parse(reply)
            if parsed is not None:
                return parsed
            error = self.commands.error.parse(reply)
            if error is not None:
                code = error.get("code")
                if code in self.commands.alarm_codes:
                    raise self._alarm(self.commands.alarm_codes[code])
                meaning = self.commands.error_codes.get(code, "")
                raise DeviceError(self.name, f"{request!r} refused: error {code} {error.get('message', meaning)}".rstrip())
            problem = f"unexpected reply {reply[:60]!r}"
        raise DeviceTimeout(self.name, f"{request!r}: {problem} after {self.retries + 1} tries on {self.line.url}")

    def _alarm(self, kind: str) -> StandAlarm:
        """The alarm behind a refusal, with its axis when the stand's state names one."""
        try:
            alarms = self.read_state().alarms
        except DeviceError:
            alarms = []
        return alarm_error(self.name, alarms) if alarms else StandAlarm(self.name, kind)

    def _exchange_once(self, request: str) -> str | None:
        try:
            return self.line.exchange(request, retries=0)
        except DeviceTimeout:
            return None

    def _command_move(self, inclination_deg: float, toolface_deg: float, azimuth_deg: float) -> None:
        self._ask("move", inclination_deg=inclination_deg, toolface_deg=toolface_deg, azimuth_deg=azimuth_deg)

    def _command_home(self) -> None:
        self._ask("home")

    def stop(self) -> None:
        self._ask("stop")

    def reset_alarms(self) -> None:
        if "reset" not in self.commands.requests:
            raise NoResetCommand(self.name, f"the stand has no reset command (command set {self.commands.name!r} "
                                            "lists none): clear the alarm on the stand itself")
        self._ask("reset")

    def read_state(self) -> StandState:
        values = self._ask("state")
        alarms_text = str(values.get("alarms", "-"))
        alarms = [] if alarms_text in ("-", "", "0") else alarms_text.split(",")
        return StandState(float(values["inclination_deg"]), float(values["toolface_deg"]),
                          float(values["azimuth_deg"]), bool(values["moving"]), bool(values["in_position"]), alarms)

    def close(self) -> None:
        self.line.close()

    def __repr__(self) -> str:
        return f"AsciiStand({self.name!r}, {self.line.url}, {self.commands.name!r})"
