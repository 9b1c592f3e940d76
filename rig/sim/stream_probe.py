"""A simulated probe that speaks a probe format file: `rig sim --probe-format FILE`.

The format's [simulator] table gives the lines this probe writes (Python format templates: ``frame``
with the channel names and ``sequence``, ``identify`` with ``serial``, ``firmware``, ``channels``,
``rate_hz``; ``end`` with ``n`` for a request-mode probe); everything else comes from the format
itself, as the driver reads it: the identify command it answers, the line end, the checksum, the
scale and offset that turn a reading into raw counts (raw = (value - offset) / scale), the rate.

A stream-mode probe streams from the moment a client connects (TCP), or from the start (pty, which
has no connection: a serial port's bytes flow whether anyone listens or not, and what does not fit
the line's buffer is lost, cutting lines, as a UART overrun does). It answers the identify command
between its data lines. A request-mode probe sends N frames and the end line for each request.
The stand's faults apply: probe_disconnect, probe_corrupt(_rate), probe_delay_s.
"""

from __future__ import annotations

import asyncio
import re
import string

from rig.errors import InvalidInput
from rig.probe.probe_format import ProbeFormat

#: Frames are written in batches this often (a 2 kHz probe would otherwise wake the loop 2000 times a second).
TICK_S = 0.01
#: A TCP client that does not read: lines beyond this much unsent output are dropped, as a full UART buffer would.
MAX_PENDING_BYTES = 64 * 1024


def check_servable(probe_format: ProbeFormat, channels) -> None:
    """InvalidInput, naming the file, unless the simulator can serve the format for a probe with these channels:
    its [simulator] table has the lines needed, and simulator.frame uses only channels the probe has."""
    templates = probe_format.simulator
    required = ("frame", "identify") + (("end",) if probe_format.mode == "request" else ())
    missing = [key for key in required if not templates.get(key)]
    if missing:
        raise InvalidInput(f"{probe_format.source}: the simulator cannot serve this format: its [simulator] table "
                           f"needs {', '.join(f'simulator.{k}' for k in missing)} (docs/probe-formats.md)")
    fields = {name for _, name, _, _ in string.Formatter().parse(templates["frame"]) if name}
    lacking = sorted(fields - set(channels) - {"sequence"})
    if lacking:
        raise InvalidInput(f"{probe_format.source}: simulator.frame uses {', '.join(lacking)}, which the simulated "
                           f"probe does not have (it has {', '.join(channels)}; --magnetometer adds bx, by, bz)")


class FormatProbeProtocol:
    """The probe side of a format; one instance serves one stand's pty and TCP sessions."""

    def __init__(self, stand, probe_format: ProbeFormat):
        self.stand = stand
        self.format = probe_format
        self.terminator = probe_format.terminator
        check_servable(probe_format, stand.channels)
        self._request = None
        if probe_format.mode == "request":
            before, _, after = probe_format.request_command.partition("{n}")
            self._request = re.compile(re.escape(before) + r"(\d+)" + re.escape(after))
        self._streams: dict[int, asyncio.Task] = {}

    # ---- sessions ---------------------------------------------------------------------------------------
    def connected(self, session) -> None:
        """A client connected (TCP), or the pty opened: a streaming probe starts streaming."""
        if self.format.mode == "stream":
            self._streams[id(session)] = asyncio.get_running_loop().create_task(self._stream(session, None))

    def line(self, text: str, session) -> None:
        if self.stand.faults.probe_disconnect:
            return
        asyncio.get_running_loop().create_task(self._answer(text, session))

    async def _answer(self, text: str, session) -> None:
        fmt = self.format
        if self.stand.faults.probe_delay_s > 0:
            await asyncio.sleep(self.stand.faults.probe_delay_s)
        if fmt.checksum.commands:
            text, _ = fmt.checksum.strip(text)
            if text is None:
                return  # a real probe ignores a command with a bad checksum
        if text == fmt.identify_command:
            session.send(self._identity_line())
            return
        if self._request is not None:
            match = self._request.fullmatch(text)
            if match is not None and 1 <= int(match.group(1)) <= fmt.max_count:
                previous = self._streams.pop(id(session), None)
                if previous is not None:
                    previous.cancel()
                self._streams[id(session)] = asyncio.get_running_loop().create_task(
                    self._stream(session, int(match.group(1))))

    def _identity_line(self) -> str:
        probe, fmt = self.stand.probe, self.format
        return fmt.checksum.add(fmt.simulator["identify"].format(
            serial=probe.serial, firmware=probe.firmware, channels=fmt.channels_separator.join(self.stand.channels),
            rate_hz=f"{fmt.rate_hz:g}"))

    # ---- frames -----------------------------------------------------------------------------------------
    def _frame_line(self, sequence: int, row) -> str:
        fmt = self.format
        raw = {name: (value - fmt.offset.get(name, 0.0)) / fmt.scale.get(name, 1.0)
               for name, value in zip(self.stand.channels, row)}
        return fmt.checksum.add(fmt.simulator["frame"].format(sequence=sequence, **raw))

    def _corrupted(self, line: str, sequence: int) -> str:
        """Alternately a bad checksum (a digit changed; only where the format has a checksum) and a cut line."""
        if self.format.checksum.kind != "none" and sequence % 2 == 0:
            for position, char in enumerate(line):
                if char.isdigit():
                    return line[:position] + ("1" if char != "1" else "2") + line[position + 1:]
        return line[: len(line) // 2]

    async def _stream(self, session, count: int | None) -> None:
        """Frames at the format's rate in wall time (count None: for ever), written in batches every TICK_S."""
        stand = self.stand
        interval_s = 1.0 / self.format.rate_hz
        loop = asyncio.get_running_loop()
        start = loop.time()
        sent = 0
        sim_start = stand.clock.now_s()
        try:
            while count is None or sent < count:
                if session.closed:
                    return
                due = int((loop.time() - start) / interval_s) + 1
                if count is not None:
                    due = min(due, count)
                if stand.faults.probe_disconnect:
                    sent = due  # a silent probe: its frames of the meantime are never sent
                elif due > sent:
                    times = [sim_start + i * interval_s * stand.clock.time_scale for i in range(sent, due)]
                    lines = []
                    for i, row in enumerate(stand.probe_readings(times), start=sent):
                        line = self._frame_line(i, row)
                        if stand.faults.take_probe_corrupt():
                            line = self._corrupted(line, i)
                        lines.append(line)
                    if session.pending() <= MAX_PENDING_BYTES:
                        session.send_lines(lines)
                    sent = due
                if count is None or sent < count:
                    await asyncio.sleep(TICK_S)
            if not stand.faults.probe_disconnect:
                session.send(self.format.checksum.add(self.format.simulator["end"].format(n=count)))
        finally:
            if self._streams.get(id(session)) is asyncio.current_task():
                del self._streams[id(session)]
