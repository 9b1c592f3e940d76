"""Garbage on the simulator's wires: random bytes into every server over real sockets and ptys.

After each burst the same endpoint must still answer a good request (a fresh TCP connection; on a
serial line after a pause, as a real master would retry), the simulator's loop must be alive, and
nothing may have been logged as an unhandled error in its tasks.
"""

from __future__ import annotations

import logging
import os
import select
import socket
import struct
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rig.probe import frames
from rig.sim import SimulatedLine
from rig.sim.modbus_slave import crc16

pytestmark = pytest.mark.timeout(180)
WIRE = settings(max_examples=int(os.environ.get("RIG_FUZZ_WIRE_EXAMPLES", "20")), deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

#: Garbage: random bytes, and random bytes after a plausible start (an MBAP header, an RTU unit and
#: function, a command word, a '$' sentence), which reach deeper into each parser.
garbage = st.one_of(
    st.binary(min_size=1, max_size=300),
    st.builds(lambda head, tail: head + tail,
              st.sampled_from([b"\x00\x01\x00\x00\x00\x06\x01", b"\x00\x01\x00\x00\x00\xff\x01\x10", b"\x01\x03",
                               b"\x01\x10\x00\x0a\x00\x7f\xfe", b"\x01\x10\x00\x00\x00\x01\xff", b"MOV ", b"ST?",
                               b"$S,", b"$ID", b"$", b"\r\n" * 50, b"\xff" * 64]),
              st.binary(max_size=120)),
)


@pytest.fixture(scope="module")
def line():
    with SimulatedLine(stands=1, time_scale=50.0, seed=5) as simulated:
        yield simulated


@pytest.fixture(scope="module")
def endpoints(line):
    return line.endpoints()["stands"][0]


@pytest.fixture(autouse=True)
def no_unhandled_errors(caplog, line):
    caplog.set_level(logging.ERROR)
    yield
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR]
    assert not errors, [r.getMessage() for r in errors]
    assert line._thread is not None and line._thread.is_alive()


def address(text: str) -> tuple[str, int]:
    host, port = text.rsplit(":", 1)
    assert host == "127.0.0.1"
    return host, int(port)


def blast_tcp(endpoint: str, data: bytes) -> None:
    """Send the garbage, read what comes back for a moment, close."""
    with socket.create_connection(address(endpoint), timeout=2) as sock:
        try:
            sock.sendall(data)
            sock.shutdown(socket.SHUT_WR)
            sock.settimeout(0.05)
            deadline = time.monotonic() + 0.2
            while time.monotonic() < deadline and sock.recv(4096):
                pass
        except (socket.timeout, ConnectionError):
            pass


def read_lines_until(read, prefix: str, timeout_s: float) -> str:
    buffer = b""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        chunk = read(max(0.01, deadline - time.monotonic()))
        if chunk is None:
            continue
        if chunk == b"":
            break
        buffer += chunk
        for raw in buffer.split(b"\n")[:-1]:
            text = raw.rstrip(b"\r").decode("ascii", errors="replace")
            if text.startswith(prefix):
                return text
    raise AssertionError(f"no line starting {prefix!r} within {timeout_s} s; got {buffer[-200:]!r}")


def tcp_line_request(endpoint: str, request: str, prefix: str) -> str:
    with socket.create_connection(address(endpoint), timeout=2) as sock:
        sock.sendall(request.encode() + b"\r\n")

        def read(timeout_s):
            sock.settimeout(timeout_s)
            try:
                return sock.recv(4096)
            except socket.timeout:
                return None
        return read_lines_until(read, prefix, 2.0)


class Pty:
    """A client on the slave side of one of the simulator's ptys."""

    def __init__(self, path: str):
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        deadline = time.monotonic() + 2
        while view and time.monotonic() < deadline:
            try:
                view = view[os.write(self.fd, view):]
            except BlockingIOError:
                time.sleep(0.005)

    def read(self, timeout_s: float) -> bytes | None:
        ready, _, _ = select.select([self.fd], [], [], timeout_s)
        if not ready:
            return None
        try:
            return os.read(self.fd, 4096)
        except BlockingIOError:
            return None

    def drain(self, quiet_s: float = 0.1) -> None:
        while self.read(quiet_s):
            pass

    def close(self) -> None:
        os.close(self.fd)


# ---- Modbus TCP ------------------------------------------------------------------------------------------
def modbus_tcp_read_status(endpoint: str) -> tuple[int, int]:
    with socket.create_connection(address(endpoint), timeout=2) as sock:
        sock.sendall(struct.pack(">HHHBBHH", 0x1234, 0, 6, 1, 3, 0, 2))
        reply = b""
        while len(reply) < 13:
            chunk = sock.recv(256)
            assert chunk, "the server closed a good request's connection"
            reply += chunk
    transaction, protocol, length, unit, function, count = struct.unpack(">HHHBBB", reply[:9])
    assert (transaction, protocol, function, count) == (0x1234, 0, 3, 4), reply
    return struct.unpack(">HH", reply[9:13])


@WIRE
@given(garbage)
def test_modbus_tcp_survives_garbage(endpoints, data):
    blast_tcp(endpoints["modbus_tcp"], data)
    modbus_tcp_read_status(endpoints["modbus_tcp"])


# ---- Modbus RTU on a pty -----------------------------------------------------------------------------------
def rtu_read_status(pty: Pty, tries: int = 3) -> bytes:
    request = bytes([1, 3, 0, 0, 0, 2])
    request += crc16(request)
    for _ in range(tries):
        pty.write(request)
        reply = b""
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline and len(reply) < 9:
            chunk = pty.read(0.05)
            if chunk:
                reply += chunk
        if len(reply) >= 9 and reply[:3] == bytes([1, 3, 4]) and crc16(reply[:7]) == reply[7:9]:
            return reply[:9]
    raise AssertionError(f"no good RTU reply in {tries} tries (last {reply!r})")


@pytest.fixture(scope="module")
def rtu(endpoints):
    pty = Pty(endpoints["modbus_rtu"])
    yield pty
    pty.close()


@WIRE
@given(garbage)
def test_modbus_rtu_survives_garbage_and_resynchronises_after_a_silent_gap(rtu, data):
    rtu.write(data)
    rtu.drain()  # the line goes quiet (an RTU master waits; a slave resynchronises on silence)
    rtu_read_status(rtu)


def test_regression_rtu_partial_frame_swallowed_the_next_requests(rtu):
    """Found by fuzzing: a garbage FC 16 header announcing 255 data bytes made the simulator wait for them,
    swallowing every later request until 256 bytes had come in; a real slave drops a partial frame after
    a silent gap (Modbus over serial line, t3.5), and so does the simulator now."""
    rtu.write(b"\x01\x10\x00\x00\x00\x01\xff")
    rtu.drain()
    rtu_read_status(rtu, tries=1)


# ---- ASCII stand and probe lines, on ptys and TCP ------------------------------------------------------------
@pytest.fixture(scope="module")
def ascii_pty(endpoints):
    pty = Pty(endpoints["ascii"])
    yield pty
    pty.close()


@pytest.fixture(scope="module")
def probe_pty(endpoints):
    pty = Pty(endpoints["probe"])
    yield pty
    pty.close()


@WIRE
@given(garbage)
def test_ascii_stand_on_a_pty_survives_garbage(ascii_pty, data):
    ascii_pty.write(data)
    ascii_pty.write(b"\r\nST?\r\n")
    read_lines_until(ascii_pty.read, "ST ", 2.0)
    ascii_pty.drain(0.02)


@WIRE
@given(garbage)
def test_ascii_stand_over_tcp_survives_garbage(endpoints, data):
    blast_tcp(endpoints["ascii_tcp"], data)
    assert tcp_line_request(endpoints["ascii_tcp"], "ST?", "ST ").startswith("ST ")


IDENTIFY = frames.encode("ID")


@WIRE
@given(garbage)
def test_probe_on_a_pty_survives_garbage(probe_pty, endpoints, data):
    probe_pty.write(data)
    probe_pty.write(b"\r\n" + IDENTIFY.encode() + b"\r\n")
    reply = read_lines_until(probe_pty.read, "$ID,", 2.0)
    assert frames.decode(reply).fields[0] == endpoints["probe_serial"]
    probe_pty.write(frames.encode("X").encode() + b"\r\n")  # stop any stream the garbage started
    probe_pty.drain(0.02)


@WIRE
@given(garbage)
def test_probe_over_tcp_survives_garbage(endpoints, data):
    blast_tcp(endpoints["probe_tcp"], data)
    reply = tcp_line_request(endpoints["probe_tcp"], IDENTIFY, "$ID,")
    assert frames.decode(reply).fields[0] == endpoints["probe_serial"]


def test_the_drivers_work_after_all_that(endpoints):
    from rig.probe import open_probe
    from rig.stand import open_stand

    for url in (f"modbus-tcp://{endpoints['modbus_tcp']}", f"modbus-rtu://{endpoints['modbus_rtu']}",
                f"ascii://{endpoints['ascii']}"):
        stand = open_stand(url)
        try:
            stand.reset_alarms()  # garbage may have been a move to a forbidden target: a latched limit
            assert stand.read_state().alarms == []
        finally:
            stand.close()
    for url in (f"serial://{endpoints['probe']}", f"socket://{endpoints['probe_tcp']}"):
        probe = open_probe(url)
        try:
            assert probe.sample(8).channels["ax"].count == 8
        finally:
            probe.close()
