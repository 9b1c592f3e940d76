"""Stand drivers behind one interface; ``open_stand`` turns a URL or a configured name into one.

URLs:
    modbus-tcp://HOST:PORT[?unit=1&map=NAME_OR_PATH&timeout=0.5&retries=2]
    modbus-rtu:///dev/ttyX[?baud=19200&unit=1&map=NAME_OR_PATH]
    ascii:///dev/ttyX[?baud=9600&commands=NAME_OR_PATH]
    ascii+socket://HOST:PORT[?commands=NAME_OR_PATH]
A name is looked up in ``config["stands"]``, whose entries are a URL or a table with ``url`` and
any of the query options (``map``, ``unit``, ``commands``, ``timeout``, ``retries``, ``baud``).
"""

from __future__ import annotations

from urllib.parse import parse_qsl, urlsplit

from rig.errors import InvalidInput
from rig.stand.ascii_stand import AsciiStand
from rig.stand.base import Stand, StandAlarm, StandState
from rig.stand.commandset import load_command_set
from rig.stand.modbus_stand import ModbusStand
from rig.stand.registermap import load_register_map
from rig.transport.config import resolve_device
from rig.transport.errors import DeviceError, DeviceTimeout, LinkLost
from rig.transport.plugins import open_with_plugin
from rig.transport.plugins import schemes as plugin_schemes
from rig.transport.modbus import DEFAULT_RETRIES, DEFAULT_TIMEOUT_S, ModbusEndpoint, modbus_link
from rig.transport.serial_line import SerialLine

__all__ = ["Stand", "StandState", "StandAlarm", "DeviceError", "DeviceTimeout", "LinkLost", "ModbusStand",
           "AsciiStand", "open_stand", "resolve_device"]

SCHEMES = ("modbus-tcp", "modbus-rtu", "ascii", "ascii+socket")


def open_stand(url_or_name: str, config: dict | None = None, *, name: str | None = None,
               timeout_s: float | None = None, retries: int | None = None, **options) -> Stand:
    """A connected-on-demand Stand for a URL or configured name; nothing is sent until the first call."""
    stand_name, url, configured = resolve_device(url_or_name, config, "stands")
    parts = urlsplit(url)
    query = {**configured, **dict(parse_qsl(parts.query)), **options}
    if timeout_s is None and "timeout" in query:
        timeout_s = float(query["timeout"])
    if retries is None and "retries" in query:
        retries = int(query["retries"])
    stand_name = name or query.get("name") or stand_name
    scheme = parts.scheme
    if scheme == "modbus-tcp":
        if not parts.hostname or not parts.port:
            raise InvalidInput(f"{url}: modbus-tcp needs HOST:PORT")
        register_map = load_register_map(query.get("map", "tx3s"))
        link = modbus_link(ModbusEndpoint("tcp", parts.hostname, parts.port), timeout_s, retries)
        return ModbusStand(stand_name, link, register_map, _unit(query, register_map.unit_id))
    if scheme == "modbus-rtu":
        if not parts.path:
            raise InvalidInput(f"{url}: modbus-rtu needs a device path, e.g. modbus-rtu:///dev/ttyUSB0")
        register_map = load_register_map(query.get("map", "tx3s"))
        endpoint = ModbusEndpoint("rtu", parts.path, baud=int(query.get("baud", 19200)))
        link = modbus_link(endpoint, timeout_s, retries)
        return ModbusStand(stand_name, link, register_map, _unit(query, register_map.unit_id))
    if scheme in ("ascii", "ascii+socket"):
        command_set = load_command_set(query.get("commands", "tx3s-ascii"))
        port_url = parts.path if scheme == "ascii" else f"socket://{parts.netloc}"
        if not port_url:
            raise InvalidInput(f"{url}: ascii needs a device path, e.g. ascii:///dev/ttyS0")
        line = SerialLine(port_url, stand_name, int(query.get("baud", command_set.baud)),
                          DEFAULT_TIMEOUT_S if timeout_s is None else timeout_s, command_set.terminator)
        return AsciiStand(stand_name, line, command_set, DEFAULT_RETRIES if retries is None else retries)
    stand = open_with_plugin("rig.stands", scheme, url, Stand, name=stand_name, timeout_s=timeout_s,
                             options={**query, **({"retries": retries} if retries is not None else {})})
    if stand is None:  # no driver plugin (entry-point group rig.stands) serves this scheme either
        raise InvalidInput(f"{url}: unknown stand URL scheme {scheme!r}; use one of {', '.join(SCHEMES)}"
                         f"{''.join(f', {s}' for s in plugin_schemes('rig.stands'))}")
    return stand


def _unit(query: dict, default: int) -> int:
    return int(query.get("unit", default))
