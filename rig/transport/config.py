"""Device names from a stands config: the one place that turns a name into a URL and options."""

from __future__ import annotations

from rig.errors import InvalidInput


def resolve_device(url_or_name: str, config: dict | None, section: str) -> tuple[str, str, dict]:
    """(name, url, options) for a URL or a name from ``config[section]``."""
    if "://" in url_or_name:
        return url_or_name, url_or_name, {}
    entries = (config or {}).get(section, {})
    if url_or_name not in entries:
        known = ", ".join(sorted(entries)) or "none configured"
        raise InvalidInput(f"{url_or_name!r} is neither a URL nor a {section[:-1]} name in the config ({known})")
    entry = entries[url_or_name]
    if isinstance(entry, str):
        return url_or_name, entry, {}
    options = {k: v for k, v in entry.items() if k != "url"}
    return url_or_name, entry["url"], options
