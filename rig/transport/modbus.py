"""Modbus clients (pymodbus 3.16, synchronous): one ModbusLink per TCP endpoint or serial line.

Why one object per port: on an RS-485 line several stands (unit ids) share one wire, and pymodbus'
serial client is not safe for concurrent requests, so every request on a link takes that link's
lock. Links of different ports never share a lock, so 16 stands on 16 ports run in parallel.

Why our own retry loop (pymodbus retries=0): after a timeout we close and reopen the port before the
next try, which throws away a late reply that would otherwise be read as the answer to the next
request (possibly of another unit on the same line). A timeout on one unit therefore costs the
others nothing but the wait for the lock.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from pymodbus import FramerType
from pymodbus.client import ModbusTcpClient
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException

from rig.transport.errors import PORT_ERRORS, DeviceError, DeviceTimeout, LinkLost
from rig.transport.rtu_reply import RtuClient

DEFAULT_TIMEOUT_S = 0.5
DEFAULT_RETRIES = 2


@dataclass(frozen=True)
class ModbusEndpoint:
    """Where a link goes: ``kind`` is "tcp" (host, port) or "rtu" (device path, baud)."""

    kind: str
    address: str
    port: int = 0
    baud: int = 19200

    def __str__(self) -> str:
        return f"modbus-tcp://{self.address}:{self.port}" if self.kind == "tcp" else f"modbus-rtu://{self.address}"


class ModbusLink:
    """A Modbus master on one port: serialised requests, timeout, bounded retries, reconnection."""

    def __init__(self, endpoint: ModbusEndpoint, timeout_s: float = DEFAULT_TIMEOUT_S,
                 retries: int = DEFAULT_RETRIES):
        self.endpoint = endpoint
        self.timeout_s = timeout_s
        self.retries = retries
        self.lock = threading.Lock()
        self._client = None
        self.requests = 0
        self.failures = 0

    def configure(self, timeout_s: float | None = None, retries: int | None = None) -> None:
        with self.lock:
            if timeout_s is not None and timeout_s != self.timeout_s:
                self.timeout_s = timeout_s
                self._drop()  # the pymodbus client takes its timeout when made
            if retries is not None:
                self.retries = retries

    def _make_client(self):
        if self.endpoint.kind == "tcp":
            return ModbusTcpClient(self.endpoint.address, port=self.endpoint.port, timeout=self.timeout_s,
                                   retries=0, reconnect_delay=0, reconnect_delay_max=0)
        return RtuClient(self.endpoint.address, framer=FramerType.RTU, baudrate=self.endpoint.baud,
                         timeout=self.timeout_s, retries=0, reconnect_delay=0, reconnect_delay_max=0)

    def _connected_client(self, device: str):
        if self._client is not None and self._client.connected:
            return self._client
        self._drop()
        client = self._make_client()
        try:
            ok = client.connect()
        except Exception as error:  # pyserial raises on a vanished device path
            ok = False
            reason = str(error)
        else:
            reason = "connection refused or port not present"
        if not ok:
            client.close()
            raise LinkLost(device, f"cannot connect to {self.endpoint}: {reason}")
        self._client = client
        return client

    def _drop(self) -> None:
        if self._client is not None:
            try:
                self._client.close()
            except Exception:
                pass
            self._client = None

    def _call(self, device: str, what: str, operation, answers=None):
        """Run ``operation(client)`` under the lock with retries; return the pymodbus response.

        ``answers(response)`` says whether a reply is an answer to this request: a reply that is not (a late
        reply to an earlier request, which RTU cannot tell apart by a transaction id) counts as no reply,
        the port is reopened and the request tried again.
        """
        last_problem = "no attempt"
        with self.lock:
            for attempt in range(self.retries + 1):
                self.requests += 1
                try:
                    client = self._connected_client(device)
                except LinkLost as error:
                    last_problem = str(error)
                    lost = True
                    time.sleep(min(0.05, self.timeout_s))
                    continue
                lost = False
                try:
                    response = operation(client)
                except (ModbusIOException, ConnectionException, ModbusException, *PORT_ERRORS) as error:
                    self.failures += 1
                    last_problem = f"no valid reply to {what} ({type(error).__name__})"
                    self._drop()  # discard late replies; reconnect on the next try
                    continue
                if response.isError():
                    code = getattr(response, "exception_code", "?")
                    raise DeviceError(device, f"{what} refused by the device: Modbus exception {code}")
                if answers is not None and not answers(response):
                    self.failures += 1
                    last_problem = (f"a reply that does not answer {what} (function code "
                                    f"{getattr(response, 'function_code', '?')}; a late reply to an earlier request?)")
                    self._drop()
                    continue
                return response
        if lost:
            raise LinkLost(device, f"{what}: {last_problem} (after {self.retries + 1} tries)")
        raise DeviceTimeout(device, f"{what}: {last_problem} within {self.timeout_s:g} s, "
                                    f"{self.retries + 1} tries, on {self.endpoint}")

    def read_holding(self, device: str, unit: int, address: int, count: int) -> list[int]:
        """Read ``count`` holding registers (FC 3) from 0-based ``address`` of unit ``unit``."""
        response = self._call(device, f"read {count} registers at {address} (unit {unit})",
                              lambda c: c.read_holding_registers(address, count=count, device_id=unit),
                              answers=lambda r: r.function_code == 3 and len(r.registers) == count)
        registers = list(response.registers)
        if len(registers) != count:
            raise DeviceError(device, f"asked for {count} registers at {address}, got {len(registers)}")
        return registers

    def write_registers(self, device: str, unit: int, address: int, values: list[int]) -> None:
        """Write registers (FC 16) from 0-based ``address``; FC 6 for a single one, as simple devices want."""
        if len(values) == 1:
            self._call(device, f"write register {address} (unit {unit})",
                       lambda c: c.write_register(address, values[0], device_id=unit),
                       answers=lambda r: r.function_code == 6)
        else:
            self._call(device, f"write {len(values)} registers at {address} (unit {unit})",
                       lambda c: c.write_registers(address, values, device_id=unit),
                       answers=lambda r: r.function_code == 16)

    def close(self) -> None:
        with self.lock:
            self._drop()


_links: dict[ModbusEndpoint, ModbusLink] = {}
_links_lock = threading.Lock()  # guards the registry only, never held during I/O


def modbus_link(endpoint: ModbusEndpoint, timeout_s: float | None = None, retries: int | None = None) -> ModbusLink:
    """The one link for this port: stands with different unit ids on one RS-485 line share it.

    A timeout or retry count given here applies to the link from now on (one line, one policy).
    """
    with _links_lock:
        link = _links.get(endpoint)
        if link is None:
            link = _links[endpoint] = ModbusLink(endpoint)
    if timeout_s is not None or retries is not None:
        link.configure(timeout_s, retries)
    return link
