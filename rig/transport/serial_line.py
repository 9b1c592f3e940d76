"""A line-oriented serial port (pyserial): real ports, pty paths and ``socket://HOST:PORT`` URLs.

One SerialLine owns one port; its lock serialises whole exchanges (command out, reply or frames
in), because a reply read by the wrong caller is worse than a wait. pyserial never raises on a
read timeout, it returns a partial line, so every read here checks for the terminator and turns a
missing one into DeviceTimeout. A port error closes the port; the next exchange reopens it once,
and LinkLost says so if that fails too.
"""

from __future__ import annotations

import threading
import time

import serial

from rig.transport.errors import PORT_ERRORS, DeviceTimeout, LinkLost, interrupted

DEFAULT_TIMEOUT_S = 0.5
#: Longest single blocking read: reads take whatever has arrived (a burst of frames in one call, not
#: pyserial's byte-by-byte read_until), and the port's timeout changes only near a deadline.
READ_SLICE_S = 0.05
#: How many interrupted system calls (EINTR) in a row one read or write takes before the port counts as lost.
INTERRUPTED_TRIES = 3


class SerialLine:
    """One serial port opened lazily; ``exchange`` and ``read_line`` are the only ways to use it."""

    def __init__(self, url: str, device: str, baud: int = 115200, timeout_s: float = DEFAULT_TIMEOUT_S,
                 terminator: bytes = b"\r\n", parity: str = "N", stop_bits: float = 1):
        self.url = url
        self.device = device
        self.baud = baud
        self.parity = parity  # pyserial's letters: N, E, O, M, S
        self.stop_bits = stop_bits
        self.timeout_s = timeout_s
        self.terminator = terminator
        self.lock = threading.RLock()
        self._port: serial.SerialBase | None = None
        self._received = b""  # bytes read past the last complete line: the next frames of a stream

    def _open(self) -> serial.SerialBase:
        if self._port is not None:
            return self._port
        try:
            port = serial.serial_for_url(self.url, baudrate=self.baud, timeout=self.timeout_s,
                                         write_timeout=self.timeout_s, parity=self.parity, stopbits=self.stop_bits,
                                         do_not_open=True)
            port.open()
        except (serial.SerialException, OSError, ValueError) as error:
            raise LinkLost(self.device, f"cannot open {self.url}: {error}") from None
        self._port = port
        return port

    def drop(self) -> None:
        """Close the port; the next use reopens it."""
        with self.lock:
            if self._port is not None:
                try:
                    self._port.close()
                except Exception:
                    pass
                self._port = None
            self._received = b""

    close = drop

    def _port_call(self, what: str, call):
        """``call()`` on the port, again after an interrupted system call; LinkLost (port dropped) on an error.

        Each call is retried alone, so a line is never written twice: Python itself retries the
        write's os.write on EINTR, and what fails with EINTR here (tcflush, tcdrain, tcsetattr) can be
        repeated as it is."""
        for attempt in range(1, INTERRUPTED_TRIES + 1):
            try:
                return call()
            except PORT_ERRORS as error:
                if interrupted(error) and attempt < INTERRUPTED_TRIES:
                    continue
                self.drop()
                raise LinkLost(self.device, f"{what} {self.url} failed: {error}") from None

    def write_line(self, text: str) -> None:
        with self.lock:
            port = self._open()
            self._port_call("write to", port.reset_input_buffer)  # a late reply to an earlier request is not ours
            self._received = b""
            self._port_call("write to", lambda: port.write(text.encode("ascii") + self.terminator))
            self._port_call("write to", port.flush)

    def discard_input(self) -> None:
        """Drop what has arrived and was not read yet: a streaming device's backlog. The next line read may
        be the tail of one cut by the discard, so a caller that cares reads and drops one line."""
        with self.lock:
            port = self._open()
            self._port_call("discard input of", port.reset_input_buffer)
            self._received = b""

    def read_line(self, timeout_s: float | None = None) -> str:
        """One line without its terminator; DeviceTimeout if none completes within ``timeout_s``."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        with self.lock:
            port = self._open()
            deadline = time.monotonic() + timeout_s
            while True:
                end = self._received.find(self.terminator)
                if end >= 0:
                    line = self._received[:end]
                    self._received = self._received[end + len(self.terminator):]
                    return line.decode("ascii", errors="replace")
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                wait_s = min(remaining, READ_SLICE_S)
                if port.timeout != wait_s:  # changes only near the deadline: a posix port reconfigures on it
                    self._port_call("read from", lambda: setattr(port, "timeout", wait_s))
                self._received += self._port_call("read from", lambda: port.read(max(1, port.in_waiting)))
            buffer = self._received
            detail = f" (partial: {buffer[:40]!r})" if buffer else ""
            raise DeviceTimeout(self.device, f"no reply line within {timeout_s:g} s on {self.url}{detail}")

    def exchange(self, text: str, timeout_s: float | None = None, retries: int = 1) -> str:
        """Send one command line and return the reply line, retrying a timeout or a lost link."""
        last: Exception | None = None
        with self.lock:
            for _ in range(retries + 1):
                try:
                    self.write_line(text)
                    return self.read_line(timeout_s)
                except DeviceTimeout as error:
                    last = error
                except LinkLost as error:
                    last = error
                    self.drop()
            assert last is not None
            raise last
