"""An example driver plugin for rig: what a package does when a probe format file cannot describe a probe.

``demo-probe://HOST:PORT`` is a Probe written from scratch on a plain TCP socket (as a driver for a
binary protocol or a vendor SDK would be); here it happens to speak the simulator's sentences, so the
test can calibrate through it. ``demo-stand://HOST:PORT`` is a Stand that wraps rig's Modbus TCP
driver, to show the other entry-point group. Each factory is called as
``factory(url, name=..., timeout_s=..., options=...)`` and returns a driver that connects on demand.
"""

from __future__ import annotations

import socket
import time
from urllib.parse import urlsplit

from rig.probe import frames
from rig.probe.base import Probe, ProbeIdentity, summarise
from rig.transport.errors import DeviceError, DeviceTimeout, LinkLost


class DemoProbe(Probe):
    def __init__(self, name: str, host: str, port: int, timeout_s: float):
        self.name = name
        self.address = (host, port)
        self.timeout_s = timeout_s
        self._socket: socket.socket | None = None
        self._buffer = b""
        self._channels: list[str] = []

    def _connection(self) -> socket.socket:
        if self._socket is None:
            try:
                self._socket = socket.create_connection(self.address, timeout=self.timeout_s)
            except OSError as error:
                raise LinkLost(self.name, f"cannot connect to {self.address[0]}:{self.address[1]}: {error}") from None
            self._buffer = b""
        return self._socket

    def _send(self, frame_type: str, *fields) -> None:
        try:
            self._connection().sendall(frames.encode(frame_type, *fields).encode("ascii") + frames.TERMINATOR)
        except OSError as error:
            self.close()
            raise LinkLost(self.name, f"send failed: {error}") from None

    def _line(self, deadline: float) -> str:
        while frames.TERMINATOR not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise DeviceTimeout(self.name, "no reply in time")
            connection = self._connection()
            connection.settimeout(remaining)
            try:
                data = connection.recv(65536)
            except socket.timeout:
                continue
            except OSError as error:
                self.close()
                raise LinkLost(self.name, f"receive failed: {error}") from None
            if not data:
                self.close()
                raise LinkLost(self.name, "the probe closed the connection")
            self._buffer += data
        line, self._buffer = self._buffer.split(frames.TERMINATOR, 1)
        return line.decode("ascii", errors="replace")

    def identify(self) -> ProbeIdentity:
        self._send("ID")
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                frame = frames.decode(self._line(deadline))
            except frames.FrameError:
                continue
            if frame.type == "ID" and len(frame.fields) >= 3:
                self._channels = frame.fields[2].split(";")
                rate = float(frame.fields[3]) if len(frame.fields) > 3 and frame.fields[3] else None
                return ProbeIdentity(frame.fields[0], frame.fields[1], self._channels, rate)

    def sample(self, count: int):
        if not self._channels:
            self.identify()
        self._send("S", count)
        rows, rejected = [], {"checksum": 0, "malformed": 0, "timeout": 0}
        deadline = time.monotonic() + self.timeout_s + count / 10.0
        while len(rows) < count:
            try:
                frame = frames.decode(self._line(deadline))
                if frame.type == "END":
                    break
                if frame.type == "ERR":
                    raise DeviceError(self.name, f"probe refused sampling: {frame.fields}")
                rows.append(frames.decode_data(frame, len(self._channels))[1])
            except frames.FrameError as error:
                rejected[error.kind] += 1
        if len(rows) < count:
            raise DeviceTimeout(self.name, f"got {len(rows)} of {count} readings")
        return summarise(self._channels, rows, rejected)

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close()
            self._socket = None


def open_probe(url: str, *, name: str, timeout_s: float | None, options: dict) -> DemoProbe:
    parts = urlsplit(url)
    if not parts.hostname or not parts.port:
        raise ValueError(f"{url}: demo-probe needs HOST:PORT")
    return DemoProbe(name, parts.hostname, parts.port, float(timeout_s or options.get("timeout", 1.0)))


def open_stand(url: str, *, name: str, timeout_s: float | None, options: dict):
    from rig.stand import open_stand as open_builtin

    parts = urlsplit(url)
    return open_builtin(f"modbus-tcp://{parts.netloc}", name=name, timeout_s=timeout_s)
