"""Probe drivers behind one interface; ``open_probe`` turns a URL or configured name into one.

URLs: ``serial:///dev/pts/9[?baud=115200&format=NAME_OR_PATH]``, ``socket://HOST:PORT[?format=...]``,
or a plain device path. ``format`` is a probe format file (rig/probe/formats/*.toml by name, or a
path; default ``rig-sentences``, the project's own protocol): docs/probe-formats.md. Any other
scheme is looked up among the installed driver plugins (entry-point group ``rig.probes``).
"""

from __future__ import annotations

from urllib.parse import parse_qsl, urlsplit

from rig.errors import InvalidInput
from rig.probe.base import ChannelStats, Probe, ProbeIdentity, ProbeNotSettled, ProbeSample, summarise
from rig.probe.probe_format import DEFAULT_FORMAT, ProbeFormat, ProbeFormatError, load_probe_format
from rig.probe.serial_probe import SerialProbe
from rig.transport.config import resolve_device
from rig.transport.errors import DeviceError, DeviceTimeout, LinkLost
from rig.transport.plugins import open_with_plugin, schemes
from rig.transport.serial_line import SerialLine

__all__ = ["Probe", "ProbeIdentity", "ProbeSample", "ChannelStats", "ProbeNotSettled", "SerialProbe", "open_probe",
           "summarise", "DeviceError", "DeviceTimeout", "LinkLost", "ProbeFormat", "ProbeFormatError",
           "load_probe_format", "BUILTIN_SCHEMES", "PLUGIN_GROUP"]

BUILTIN_SCHEMES = ("serial", "socket")
PLUGIN_GROUP = "rig.probes"
PARITY_LETTERS = {"none": "N", "even": "E", "odd": "O", "mark": "M", "space": "S"}


def open_probe(url_or_name: str, config: dict | None = None, *, name: str | None = None,
               timeout_s: float | None = None, **options) -> Probe:
    if url_or_name.startswith("/"):
        url_or_name = "serial://" + url_or_name
    probe_name, url, configured = resolve_device(url_or_name, config, "probes")
    parts = urlsplit(url)
    query = {**configured, **dict(parse_qsl(parts.query)), **options}
    if parts.scheme not in BUILTIN_SCHEMES:
        probe = open_with_plugin(PLUGIN_GROUP, parts.scheme, url, Probe, name=name or probe_name, timeout_s=timeout_s,
                                 options=query)
        if probe is None:
            plugins = ", ".join(f"{s}://" for s in schemes(PLUGIN_GROUP)) or "none installed"
            raise InvalidInput(f"{url}: unknown probe URL scheme {parts.scheme!r}; use serial:///dev/... or "
                             f"socket://HOST:PORT (driver plugins: {plugins})")
        return probe
    timeout_s = float(timeout_s if timeout_s is not None else query.get("timeout", 0.5))
    port_url = parts.path if parts.scheme == "serial" else f"socket://{parts.netloc}"
    probe_format = load_probe_format(query.get("format") or DEFAULT_FORMAT)
    line = SerialLine(port_url, name or probe_name, int(query.get("baud", probe_format.baud)), timeout_s,
                      probe_format.terminator, PARITY_LETTERS[probe_format.parity], probe_format.stop_bits)
    return SerialProbe(name or probe_name, line, probe_format=probe_format)
