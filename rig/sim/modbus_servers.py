"""Modbus TCP (one port per stand) and Modbus RTU (one pty per line, several units on it) for the simulator."""

from __future__ import annotations

import asyncio
import struct
import time

from rig.sim.modbus_slave import crc16, exception_pdu, handle_pdu, rtu_request_length
from rig.sim.pty import PtyPort

GATEWAY_TARGET_FAILED = 0x0B
#: Silence after which a partial RTU frame is dropped: the spec's t3.5 is ~2 ms at 19200 baud; a pty delivers
#: a master's request in one burst, so 50 ms of silence always means the bytes before it were a broken frame.
RTU_RESYNC_GAP_S = 0.05


async def _fault_gate(stand) -> bool:
    """Apply delay; True if this reply must be dropped."""
    if stand.faults.delay_s > 0:
        await asyncio.sleep(stand.faults.delay_s)
    return stand.faults.take_drop()


class ModbusTcpServer:
    """Modbus TCP on 127.0.0.1 for one stand; answers its unit id, 0 and 255 (TCP devices mostly ignore it)."""

    def __init__(self, stand, host: str = "127.0.0.1", port: int = 0):
        self.stand = stand
        self.host = host
        self.requested_port = port
        self.port = 0
        self._server: asyncio.base_events.Server | None = None
        self._writers: set[asyncio.StreamWriter] = set()

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._serve, self.host, self.requested_port, reuse_address=True)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._writers.add(writer)
        try:
            while not self.stand.faults.stand_disconnect:  # a pulled cable: drop the connection, refuse new ones
                header = await reader.readexactly(7)
                transaction, protocol, length, unit = struct.unpack(">HHHB", header)
                if protocol != 0 or not 2 <= length <= 254:
                    break  # not Modbus: drop the connection as real devices do
                pdu = await reader.readexactly(length - 1)
                if self.stand.faults.stand_disconnect:
                    break
                self.stand.requests += 1
                if unit in (self.stand.unit_id, 0, 255):
                    reply = handle_pdu(self.stand, pdu)
                else:
                    reply = exception_pdu(pdu[0], GATEWAY_TARGET_FAILED)
                if await _fault_gate(self.stand):
                    continue
                if self.stand.faults.take_corrupt():
                    transaction ^= 0x5A5A  # an answer to nobody's request: the master must discard it
                writer.write(struct.pack(">HHHB", transaction, 0, len(reply) + 1, unit) + reply)
                await writer.drain()
        except (asyncio.IncompleteReadError, ConnectionError):
            pass
        finally:
            self._writers.discard(writer)
            writer.close()

    async def stop(self) -> None:
        if self._server is not None:
            self._server.close()
            for writer in list(self._writers):
                writer.close()
            await self._server.wait_closed()


class ModbusRtuServer:
    """Modbus RTU on a pty: several stands (unit ids) on one line, like an RS-485 bus.

    Frames are cut by function code and length and checked by CRC; a frame with a bad CRC, or for a
    unit nobody has, is met with silence, as on a real line. The line answers one request at a time.
    """

    def __init__(self, stands_by_unit: dict[int, object]):
        self.stands = stands_by_unit
        self.port = PtyPort(self._received)
        self.path = self.port.path
        self._buffer = b""
        self._last_data = 0.0
        self._queue: asyncio.Queue[bytes] | None = None
        self._task: asyncio.Task | None = None

    async def start(self) -> None:
        self._queue = asyncio.Queue()
        self.port.start(asyncio.get_running_loop())
        self._task = asyncio.create_task(self._serve())

    def _received(self, data: bytes) -> None:
        now = time.monotonic()
        if self._buffer and now - self._last_data > RTU_RESYNC_GAP_S:
            self._buffer = b""  # a silent gap ends any frame: what was left is garbage (resynchronise)
        self._last_data = now
        self._buffer += data
        while True:
            length = rtu_request_length(self._buffer)
            if length is None or len(self._buffer) < length:
                if len(self._buffer) > 256:
                    self._buffer = b""
                return
            frame, rest = self._buffer[:length], self._buffer[length:]
            if crc16(frame[:-2]) != frame[-2:]:
                self._buffer = b""  # lost sync: a real slave waits for a silent gap; we drop what we have
                return
            self._buffer = rest
            self._queue.put_nowait(frame)

    async def _serve(self) -> None:
        while True:
            frame = await self._queue.get()
            unit, pdu = frame[0], frame[1:-2]
            stand = self.stands.get(unit)
            if stand is None:
                continue
            stand.requests += 1
            reply = handle_pdu(stand, pdu)
            if await _fault_gate(stand):
                continue
            body = bytes([unit]) + reply
            wire = body + crc16(body)
            if stand.faults.take_corrupt():
                wire = wire[:-1] + bytes([wire[-1] ^ 0x5A])
            self.port.write(wire)

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except asyncio.CancelledError:
                pass
        self.port.close()
