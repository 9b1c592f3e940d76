"""Modbus RTU replies read whole by their length (rig.transport.rtu_reply), over a real pseudo-terminal."""

from __future__ import annotations

import os
import threading
import time
import tty

import pytest

from rig.transport.rtu_reply import read_rtu_reply, rtu_reply_length

READ_3_REGISTERS = bytes([0x01, 0x03, 0x06, 0, 1, 0, 2, 0, 3, 0xAA, 0xBB])  # CRC bytes are not checked here


@pytest.mark.parametrize("head, length", [
    (b"", 0), (b"\x01", 0), (b"\x01\x03", 0), (b"\x01\x03\x06", 11), (b"\x01\x04\x02", 7),
    (b"\x01\x06", 8), (b"\x01\x10\x00\x10", 8), (b"\x01\x83", 5), (b"\x01\x90\x02", 5), (b"\x01\x2b", None)])
def test_reply_length_from_the_first_bytes(head, length):
    assert rtu_reply_length(head) == length


@pytest.fixture
def pty():
    master, slave = os.openpty()
    tty.setraw(slave)  # as pyserial sets a serial port: no line editing, no echo
    yield master, slave
    os.close(master)
    os.close(slave)


def write_later(fd: int, pieces: list[tuple[float, bytes]]) -> threading.Thread:
    def run():
        for delay_s, data in pieces:
            time.sleep(delay_s)
            os.write(fd, data)
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_a_whole_reply_is_returned_without_waiting_for_what_follows(pty):
    master, slave = pty
    writer = write_later(master, [(0.0, READ_3_REGISTERS), (0.3, b"\x99\x99")])
    assert read_rtu_reply(slave, timeout_s=2.0, silence_s=0.5) == READ_3_REGISTERS  # returned before the 0x99s
    writer.join(2)
    assert os.read(slave, 16) == b"\x99\x99"  # left on the port, for pymodbus' stale-byte cleanup


def test_a_reply_split_by_a_gap_longer_than_the_silence_rule_is_read_whole_by_its_length(pty):
    master, slave = pty
    writer = write_later(master, [(0.0, READ_3_REGISTERS[:4]), (0.1, READ_3_REGISTERS[4:])])
    assert read_rtu_reply(slave, timeout_s=2.0, silence_s=0.01) == READ_3_REGISTERS
    writer.join(2)


def test_an_unknown_function_code_ends_at_the_silence(pty):
    master, slave = pty
    writer = write_later(master, [(0.0, b"\x01\x2b\x0e\x01"), (0.5, b"\x02")])
    assert read_rtu_reply(slave, timeout_s=2.0, silence_s=0.05) == b"\x01\x2b\x0e\x01"
    writer.join(2)  # the late byte is written before the pty closes


def test_no_reply_gives_nothing_after_the_timeout(pty):
    _, slave = pty
    started = time.monotonic()
    assert read_rtu_reply(slave, timeout_s=0.1, silence_s=0.01) == b""
    assert time.monotonic() - started >= 0.1


def test_a_truncated_reply_is_returned_as_it_is_at_the_timeout(pty):
    master, slave = pty
    os.write(master, READ_3_REGISTERS[:6])
    assert read_rtu_reply(slave, timeout_s=0.2, silence_s=0.01) == READ_3_REGISTERS[:6]
