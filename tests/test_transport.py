"""Transport: bounded timeouts on a silent TCP peer and a silent pty, one lock per port, clear errors."""

from __future__ import annotations

import errno
import os
import socket
import termios
import threading
import time
import tty

import pytest
import serial

from rig.transport import DeviceTimeout, LinkLost, SerialLine
from rig.transport.modbus import ModbusEndpoint, ModbusLink, modbus_link

pytestmark = [pytest.mark.timeout(20), pytest.mark.serial]  # wall-clock asserts: run alone (tests/conftest.py)


@pytest.fixture
def silent_tcp_server():
    """Accepts connections and never answers."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    connections = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.05)
        while not stop.is_set():
            try:
                connections.append(server.accept()[0])
            except OSError:
                pass

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield server.getsockname()[1]
    stop.set()
    thread.join(2)
    for connection in connections:
        connection.close()
    server.close()


def test_a_silent_modbus_peer_costs_timeout_times_tries(silent_tcp_server):
    link = ModbusLink(ModbusEndpoint("tcp", "127.0.0.1", silent_tcp_server), timeout_s=0.1, retries=2)
    started = time.monotonic()
    with pytest.raises(DeviceTimeout, match=r"dev: read 2 registers at 0 \(unit 1\): no valid reply .* 3 tries"):
        link.read_holding("dev", 1, 0, 2)
    assert 0.25 < time.monotonic() - started < 1.0
    link.close()


def test_a_refused_connection_is_link_lost_quickly():
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    link = ModbusLink(ModbusEndpoint("tcp", "127.0.0.1", port), timeout_s=0.1, retries=1)
    started = time.monotonic()
    with pytest.raises(LinkLost, match="cannot connect to modbus-tcp://127.0.0.1"):
        link.write_registers("dev", 1, 0, [1])
    assert time.monotonic() - started < 0.5


def test_one_link_per_port_and_its_policy_follows_the_last_opener():
    endpoint = ModbusEndpoint("rtu", "/dev/nonexistent-rig-test", baud=19200)
    first = modbus_link(endpoint, 0.2, 1)
    second = modbus_link(endpoint)
    assert first is second and second.timeout_s == 0.2
    modbus_link(endpoint, 0.1, 3)
    assert first.timeout_s == 0.1 and first.retries == 3
    assert modbus_link(ModbusEndpoint("rtu", "/dev/other")) is not first


def test_a_vanished_serial_device_is_link_lost():
    line = SerialLine("/dev/nonexistent-rig-test", "probe-x", timeout_s=0.1)
    with pytest.raises(LinkLost, match="probe-x: cannot open /dev/nonexistent-rig-test"):
        line.exchange("ID?")


def test_a_silent_pty_is_a_timeout_with_the_partial_line():
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        line = SerialLine(os.ttyname(slave), "probe-y", timeout_s=0.1)
        os.write(master, b"$PARTIAL")  # no terminator ever comes
        started = time.monotonic()
        with pytest.raises(DeviceTimeout, match="probe-y: no reply line within 0.1 s"):
            line.read_line()
        assert time.monotonic() - started < 0.5
        os.write(master, b"OK\r\n")
        assert line.read_line() == "OK"
        line.close()
    finally:
        os.close(master)
        os.close(slave)


def test_a_socket_line_whose_peer_closes_is_link_lost():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    line = SerialLine(f"socket://127.0.0.1:{server.getsockname()[1]}", "probe-z", timeout_s=0.3)
    line.write_line("$ID*00")
    peer, _ = server.accept()
    peer.close()
    with pytest.raises((LinkLost, DeviceTimeout), match="probe-z"):
        line.read_line()
    line.close()
    server.close()


class _InterruptedPort(serial.Serial):
    """A real posix port on a pty whose termios calls fail with EINTR ``interruptions`` more times, as they do
    when a signal reaches the process (a profiler attaching made a run fail this way)."""

    interruptions = 0

    def _interrupt(self):
        if self.interruptions > 0:
            self.interruptions -= 1
            raise termios.error(errno.EINTR, "Interrupted system call")

    def _reconfigure_port(self, force_update=False):
        if self.is_open:
            self._interrupt()
        super()._reconfigure_port(force_update)

    def reset_input_buffer(self):
        self._interrupt()
        super().reset_input_buffer()


@pytest.fixture
def interrupted_line():
    peer, device = os.openpty()
    tty.setraw(device)
    port = _InterruptedPort(os.ttyname(device), timeout=0.2)
    line = SerialLine(f"interrupted://{os.ttyname(device)}", "probe-1", timeout_s=0.5)
    line._port = port  # the line's own port, as _open would have made it
    yield line, peer, port
    line.drop()
    os.close(peer)
    os.close(device)


def test_an_interrupted_system_call_is_tried_again_and_the_line_goes_on(interrupted_line):
    line, peer, port = interrupted_line
    port.interruptions = 2  # the flush before the write, then the timeout change of the read
    line.write_line("S 8")
    assert os.read(peer, 64) == b"S 8\r\n"  # written once, not twice
    os.write(peer, b"D,1\r\n")
    assert line.read_line(0.3) == "D,1"
    assert port.interruptions == 0 and line._port is port  # the same port: nothing dropped


def test_a_port_that_keeps_failing_is_a_lost_link_not_a_crash(interrupted_line):
    line, peer, port = interrupted_line
    port.interruptions = 100
    with pytest.raises(LinkLost, match=r"probe-1: write to interrupted://.* failed: .*Interrupted system call"):
        line.write_line("S 8")
    assert line._port is None  # dropped: the next exchange reopens it
