"""Reading a Modbus RTU reply as soon as it is whole, instead of pymodbus' poll-and-sleep.

pymodbus' serial client waits for a reply by asking the port how many bytes it holds every four
character times and sleeping in between, until two asks in a row see the same count: at 19200 baud
at least two 2.3 ms sleeps after the last byte, and each sleep wakes late when the machine is busy.
On a line of 16 stands that made the RTU stands' per-pose overhead tail half again the Modbus TCP
ones' (docs/benchmarks-load.md). A master can know a reply's length from its first bytes (the
function codes' reply layouts in the Modbus application protocol): so this reads with select() until
the reply has that length, and falls back to the RTU end-of-frame rule of Modbus over serial line
(3.5 character times of silence; 1.75 ms above 19200 baud) for a function code it does not know.

A partial or corrupt reply is returned as it is: pymodbus' framer checks the CRC and asks again
for the rest, as it does with its own reads.
"""

from __future__ import annotations

import os
import select
import time

from pymodbus.client import ModbusSerialClient
from pymodbus.exceptions import ConnectionException

#: Function codes whose reply is unit, code, byte count N, N bytes, CRC: 5 + N bytes.
_COUNTED = frozenset({0x01, 0x02, 0x03, 0x04, 0x17})
#: Function codes whose reply echoes address and value (or quantity): unit, code, 4 bytes, CRC.
_ECHOED = frozenset({0x05, 0x06, 0x0F, 0x10})


def rtu_reply_length(head: bytes) -> int | None:
    """The reply's whole length in bytes from its first bytes; 0: more bytes are needed to tell; None: the
    function code's reply length is not known here."""
    if len(head) < 2:
        return 0
    function = head[1]
    if function & 0x80:
        return 5  # exception reply: unit, code | 0x80, exception code, CRC
    if function in _ECHOED:
        return 8
    if function in _COUNTED:
        return 5 + head[2] if len(head) >= 3 else 0
    return None


def read_rtu_reply(fd: int, timeout_s: float, silence_s: float) -> bytes:
    """Bytes of one reply from a serial port's file descriptor: b"" if none began within timeout_s."""
    deadline = time.monotonic() + timeout_s
    buffer = bytearray()
    while True:
        expected = rtu_reply_length(buffer)
        if expected and len(buffer) >= expected:
            return bytes(buffer)
        remaining = deadline - time.monotonic()
        wait = min(remaining, silence_s) if expected is None else remaining
        if wait <= 0:
            return bytes(buffer)
        ready, _, _ = select.select([fd], [], [], wait)
        if not ready:
            return bytes(buffer)  # the timeout with nothing, or a frame ended by silence
        try:
            chunk = os.read(fd, 256)
        except BlockingIOError:
            continue
        if not chunk:
            return bytes(buffer)
        buffer += chunk


class RtuClient(ModbusSerialClient):
    """pymodbus' RTU master with replies read by read_rtu_reply; everything else is pymodbus' own."""

    def recv(self, size: int | None) -> bytes:
        if size is not None:
            return super().recv(size)
        if not self.socket:
            raise ConnectionException(str(self))
        try:
            return read_rtu_reply(self.socket.fileno(), self.comm_params.timeout_connect,
                                  silence_s=max(3.5 * self._t0, 0.00175))
        except OSError:  # the device went away (a pty whose master closed gives EIO)
            self.close()
            raise ConnectionException(str(self)) from None
