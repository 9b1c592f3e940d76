"""The simulator's Modbus slave: PDUs (FC 3, 4, 6, 16) and their TCP (MBAP) and RTU (CRC) frames.

Why not pymodbus' server: the simulator must fail on purpose at the frame level (drop a reply,
send it late, send it with a bad CRC) and serve RTU on the master side of a pty it made itself;
pymodbus' server opens its serial port by path and always answers correctly. The frames are small
and fixed, and mbpoll (an independent master) checks this side in the tests, while the drivers use
pymodbus as the master.
"""

from __future__ import annotations

import struct

ILLEGAL_FUNCTION = 1
ILLEGAL_ADDRESS = 2
ILLEGAL_VALUE = 3
MAX_READ = 125
MAX_WRITE = 123


def _table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
        table.append(crc)
    return table


_CRC_TABLE = _table()


def crc16(data: bytes) -> bytes:
    """Modbus RTU CRC, low byte first as it goes on the wire."""
    crc = 0xFFFF
    for byte in data:
        crc = (crc >> 8) ^ _CRC_TABLE[(crc ^ byte) & 0xFF]
    return struct.pack("<H", crc)


def exception_pdu(function: int, code: int) -> bytes:
    return bytes([function | 0x80, code])


def handle_pdu(stand, pdu: bytes) -> bytes:
    """The reply PDU for a request PDU, against a SimulatedStand's modbus_read/modbus_write."""
    function = pdu[0]
    if function in (3, 4):
        if len(pdu) != 5:
            return exception_pdu(function, ILLEGAL_VALUE)
        address, count = struct.unpack(">HH", pdu[1:5])
        if not 1 <= count <= MAX_READ:
            return exception_pdu(function, ILLEGAL_VALUE)
        result = stand.modbus_read(address, count)
        if isinstance(result, int):
            return exception_pdu(function, result)
        return bytes([function, 2 * count]) + struct.pack(f">{count}H", *result)
    if function == 6:
        if len(pdu) != 5:
            return exception_pdu(function, ILLEGAL_VALUE)
        address, value = struct.unpack(">HH", pdu[1:5])
        error = stand.modbus_write(address, [value])
        return exception_pdu(function, error) if error else pdu
    if function == 16:
        if len(pdu) < 6:
            return exception_pdu(function, ILLEGAL_VALUE)
        address, count, byte_count = struct.unpack(">HHB", pdu[1:6])
        if not 1 <= count <= MAX_WRITE or byte_count != 2 * count or len(pdu) != 6 + byte_count:
            return exception_pdu(function, ILLEGAL_VALUE)
        values = list(struct.unpack(f">{count}H", pdu[6:6 + byte_count]))
        error = stand.modbus_write(address, values)
        return exception_pdu(function, error) if error else pdu[:5]
    return exception_pdu(function, ILLEGAL_FUNCTION)


def rtu_request_length(buffer: bytes) -> int | None:
    """Length of the RTU request frame at the start of ``buffer``, or None until enough bytes are in."""
    if len(buffer) < 2:
        return None
    function = buffer[1]
    if function in (3, 4, 6):
        return 8
    if function == 16:
        return 9 + buffer[6] if len(buffer) >= 7 else None
    return 4  # unknown function: unit, function, CRC (we answer exception 1 if the CRC fits)


def corrupt(frame: bytes) -> bytes:
    """The same frame with its last byte flipped: a CRC error for RTU, a garbled value for TCP."""
    return frame[:-1] + bytes([frame[-1] ^ 0x5A]) if frame else frame
