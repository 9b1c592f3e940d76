"""Driver plugins: an installed package adds a URL scheme and its driver through an entry point.

What a format file or a register map cannot say (a binary protocol, a vendor's SDK) goes into a
driver of its own, in its own package, registered under the entry-point group ``rig.probes`` (a
Probe, rig/probe/base.py) or ``rig.stands`` (a Stand, rig/stand/base.py). The entry point's name is
the URL scheme, its object a factory called as

    factory(url, name=NAME, timeout_s=SECONDS_OR_NONE, options=QUERY_AND_CONFIG_OPTIONS)

that returns the driver, connected on demand like the built-in ones. Built-in schemes come first:
a plugin cannot take over ``serial://`` or ``modbus-tcp://``. docs/probe-formats.md shows a plugin.
"""

from __future__ import annotations

from importlib.metadata import EntryPoint, entry_points

from rig.errors import RigError

GROUPS = ("rig.probes", "rig.stands")


class PluginError(RigError, ValueError):
    """A plugin that cannot be loaded or that returned something other than a driver."""


def installed(group: str) -> dict[str, EntryPoint]:
    """scheme -> entry point of every installed plugin of ``group`` (the first of a duplicated name wins)."""
    found: dict[str, EntryPoint] = {}
    for entry in entry_points(group=group):
        found.setdefault(entry.name, entry)
    return found


def describe(entry: EntryPoint) -> dict:
    """What `rig probe drivers` says about one plugin: scheme, object, and the package it comes from."""
    dist = getattr(entry, "dist", None)
    return {"scheme": entry.name, "object": entry.value,
            "package": dist.metadata["Name"] if dist is not None else "",
            "version": dist.version if dist is not None else ""}


def open_with_plugin(group: str, scheme: str, url: str, kind: type, **arguments):
    """The driver a plugin makes for ``url``; None when no plugin serves ``scheme``."""
    entry = installed(group).get(scheme)
    if entry is None:
        return None
    package = describe(entry)["package"] or entry.value
    try:
        factory = entry.load()
    except Exception as error:  # noqa: BLE001 - a broken plugin is reported, not raised as its own class
        raise PluginError(f"{url}: the {scheme}:// driver plugin ({package}) cannot be loaded: "
                          f"{type(error).__name__}: {error}") from None
    driver = factory(url, **arguments)
    if not isinstance(driver, kind):
        raise PluginError(f"{url}: the {scheme}:// driver plugin ({package}) returned {type(driver).__name__}, "
                          f"not a {kind.__name__}")
    return driver


def schemes(group: str) -> list[str]:
    return sorted(installed(group))
