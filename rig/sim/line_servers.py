"""Line protocols of the simulator: the stand's ASCII command set and the probe's frame protocol.

Both run on a pty (a serial port to the client) and, for the probe and optionally the ASCII stand,
on a TCP port (``socket://`` to pyserial). A session reads lines, hands each to its protocol, and
writes what the protocol sends; the transport only moves bytes.
"""

from __future__ import annotations

import asyncio

from rig.probe import frames
from rig.sim.pty import PtyPort

TERMINATOR = b"\r\n"


class LineSession:
    """Bytes in, lines to ``protocol.line(text, session)``; ``send`` writes one line out.

    A protocol may have a ``terminator`` (default CR LF) and a ``connected(session)`` method, called
    when a client connects (TCP) or the pty opens: a streaming probe starts there. ``pending``
    tells how many bytes wait unsent (TCP), so a stream can drop lines nobody reads."""

    def __init__(self, protocol, write, pending=lambda: 0):
        self.protocol = protocol
        self._write = write
        self.pending = pending
        self.terminator = getattr(protocol, "terminator", TERMINATOR)
        self._buffer = b""
        self.closed = False

    def received(self, data: bytes) -> None:
        self._buffer += data
        while b"\n" in self._buffer:
            raw, self._buffer = self._buffer.split(b"\n", 1)
            text = raw.rstrip(b"\r").decode("ascii", errors="replace")
            if text:
                self.protocol.line(text, self)
        if len(self._buffer) > 4096:
            self._buffer = b""

    def send(self, text: str) -> None:
        if not self.closed:
            self._write(text.encode("ascii", errors="replace") + self.terminator)

    def send_lines(self, lines: list[str]) -> None:
        """Several lines in one write: a batch of streamed frames."""
        if not self.closed and lines:
            self._write(b"".join(line.encode("ascii", errors="replace") + self.terminator for line in lines))

    def connected(self) -> None:
        hook = getattr(self.protocol, "connected", None)
        if hook is not None:
            hook(self)


class AsciiStandProtocol:
    """One command line, one reply line, with the stand's delay/drop/corrupt faults applied."""

    def __init__(self, stand):
        self.stand = stand

    def line(self, text: str, session: LineSession) -> None:
        asyncio.get_running_loop().create_task(self._answer(text, session))

    async def _answer(self, text: str, session: LineSession) -> None:
        stand = self.stand
        stand.requests += 1
        reply = stand.ascii_reply(text)
        if stand.faults.delay_s > 0:
            await asyncio.sleep(stand.faults.delay_s)
        if stand.faults.take_drop():
            return
        if stand.faults.take_corrupt():
            reply = reply[: len(reply) // 2] + "#" + reply[len(reply) // 2 + 1:]
        session.send(reply)


class ProbeProtocol:
    """$ID and $S,n (stream n data frames at the probe's rate, then $END,n); $X stops a stream.

    $ID announces the stand's channels (stand.channels): ax;ay;az;temperature_c, or with a magnetometer
    ax;ay;az;bx;by;bz;temperature_c; every D frame carries the values in that order.
    """

    def __init__(self, stand):
        self.stand = stand
        self._streams: dict[int, asyncio.Task] = {}

    def line(self, text: str, session: LineSession) -> None:
        if self.stand.faults.probe_disconnect:
            return
        asyncio.get_running_loop().create_task(self._answer(text, session))

    async def _answer(self, text: str, session: LineSession) -> None:
        if self.stand.faults.probe_delay_s > 0:
            await asyncio.sleep(self.stand.faults.probe_delay_s)
        try:
            frame = frames.decode(text)
        except frames.FrameError as error:
            session.send(frames.encode("ERR", error.kind, str(error)[:40].replace(",", ";").replace("*", "")))
            return
        self._cancel(session)
        if frame.type == "ID":
            probe = self.stand.probe
            session.send(frames.encode("ID", probe.serial, probe.firmware, ";".join(self.stand.channels),
                                       f"{self.stand.probe_rate_hz():g}"))
        elif frame.type == "S":
            try:
                count = int(frame.fields[0])
            except (IndexError, ValueError):
                session.send(frames.encode("ERR", "malformed", "S needs a count"))
                return
            if not 1 <= count <= 100000:
                session.send(frames.encode("ERR", "range", "count 1..100000"))
                return
            self._streams[id(session)] = asyncio.get_running_loop().create_task(self._stream(count, session))
        elif frame.type == "X":
            session.send(frames.encode("END", 0))
        else:
            session.send(frames.encode("ERR", "unknown", frame.type))

    def _cancel(self, session: LineSession) -> None:
        task = self._streams.pop(id(session), None)
        if task is not None:
            task.cancel()

    async def _stream(self, count: int, session: LineSession) -> None:
        """Frames at the probe's scaled rate; batches of those due by now keep up at high rates."""
        stand = self.stand
        interval_s = 1.0 / stand.probe_rate_hz()
        loop = asyncio.get_running_loop()
        start = loop.time()
        sent = 0
        sim_start = stand.clock.now_s()
        while sent < count:
            if stand.faults.probe_disconnect or session.closed:
                return
            due = min(count, int((loop.time() - start) / interval_s) + 1)
            if due > sent:
                times = [sim_start + i * interval_s * stand.clock.time_scale for i in range(sent, due)]
                rows = stand.probe_readings(times)
                for i, row in enumerate(rows, start=sent):
                    line = frames.encode_data(i, stand.channels, row)
                    if stand.faults.take_probe_corrupt():
                        line = _corrupt_frame(line, i)
                    session.send(line)
                sent = due
            if sent < count:
                await asyncio.sleep(max(0.0, start + sent * interval_s - loop.time()))
        session.send(frames.encode("END", count))


def _corrupt_frame(line: str, sequence: int) -> str:
    """Alternately a checksum failure (a digit changed) and a malformed frame (cut short)."""
    if sequence % 2 == 0:
        position = line.index(",") + 1
        digit = line[position]
        return line[:position] + ("1" if digit != "1" else "2") + line[position + 1:]
    return line[: len(line) // 2]


class PtyLineServer:
    """A line protocol on a pty: one session, since a serial port has one client."""

    def __init__(self, protocol):
        self.port = PtyPort(lambda data: self.session.received(data))
        self.session = LineSession(protocol, self.port.write)
        self.path = self.port.path

    async def start(self) -> None:
        self.port.start(asyncio.get_running_loop())
        self.session.connected()

    async def stop(self) -> None:
        self.session.closed = True
        self.port.close()


class TcpLineServer:
    """A line protocol on 127.0.0.1:port; ``refuse`` (a callable) drops and refuses clients while true."""

    def __init__(self, protocol, host: str = "127.0.0.1", port: int = 0, refuse=lambda: False):
        self.protocol = protocol
        self.host = host
        self.requested_port = port
        self.port = 0
        self.refuse = refuse
        self._server = None
        self._writers: set[asyncio.StreamWriter] = set()
        self._watch: asyncio.Task | None = None

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._serve, self.host, self.requested_port, reuse_address=True)
        self.port = self._server.sockets[0].getsockname()[1]
        self._watch = asyncio.get_running_loop().create_task(self._watch_refuse())

    async def _watch_refuse(self) -> None:
        """Drop open connections as soon as the disconnect fault is switched on."""
        while True:
            await asyncio.sleep(0.02)
            if self.refuse():
                for writer in list(self._writers):
                    writer.close()

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self.refuse():
            writer.close()
            return
        self._writers.add(writer)
        session = LineSession(self.protocol, writer.write, writer.transport.get_write_buffer_size)
        session.connected()
        try:
            while not self.refuse():
                data = await reader.read(4096)
                if not data:
                    break
                session.received(data)
        except ConnectionError:
            pass
        finally:
            session.closed = True
            self._writers.discard(writer)
            writer.close()

    async def stop(self) -> None:
        if self._watch is not None:
            self._watch.cancel()
        if self._server is not None:
            self._server.close()
            for writer in list(self._writers):
                writer.close()
            await self._server.wait_closed()
