"""Probe drivers behind one interface; ``open_probe`` turns a URL or configured name into one.

URLs: ``serial:///dev/pts/9[?baud=115200]``, ``socket://HOST:PORT``, or a plain device path.
"""

from __future__ import annotations

from urllib.parse import parse_qsl, urlsplit

from rig.probe.base import ChannelStats, Probe, ProbeIdentity, ProbeNotSettled, ProbeSample, summarise
from rig.probe.serial_probe import SerialProbe
from rig.transport.config import resolve_device
from rig.transport.errors import DeviceError, DeviceTimeout, LinkLost
from rig.transport.serial_line import SerialLine

__all__ = ["Probe", "ProbeIdentity", "ProbeSample", "ChannelStats", "ProbeNotSettled", "SerialProbe", "open_probe",
           "summarise", "DeviceError", "DeviceTimeout", "LinkLost"]


def open_probe(url_or_name: str, config: dict | None = None, *, name: str | None = None,
               timeout_s: float | None = None, **options) -> Probe:
    if url_or_name.startswith("/"):
        url_or_name = "serial://" + url_or_name
    probe_name, url, configured = resolve_device(url_or_name, config, "probes")
    parts = urlsplit(url)
    query = {**configured, **dict(parse_qsl(parts.query)), **options}
    timeout_s = float(timeout_s if timeout_s is not None else query.get("timeout", 0.5))
    if parts.scheme == "serial":
        port_url = parts.path
    elif parts.scheme == "socket":
        port_url = f"socket://{parts.netloc}"
    else:
        raise ValueError(f"{url}: unknown probe URL scheme {parts.scheme!r}; use serial:///dev/... or socket://HOST:PORT")
    line = SerialLine(port_url, name or probe_name, int(query.get("baud", 115200)), timeout_s)
    return SerialProbe(name or probe_name, line)
