"""Transport: serial lines and Modbus clients, one owner per port, bounded timeouts and retries.

Drivers in rig.stand and rig.probe reach devices only through these classes, so that locking,
reconnection and retry policy live in one place.
"""

from rig.transport.errors import DeviceError, DeviceTimeout, LinkLost
from rig.transport.modbus import ModbusLink, modbus_link
from rig.transport.serial_line import SerialLine

__all__ = ["DeviceError", "DeviceTimeout", "LinkLost", "ModbusLink", "modbus_link", "SerialLine"]
