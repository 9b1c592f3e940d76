"""The errors every driver raises: the runner decides what to do by their class alone.

DeviceTimeout and LinkLost are transient (the runner suspends and retries later); other DeviceErrors,
such as a stand alarm, are not. Every message names the device and what happened, so a log line
or an operator's screen says enough without a traceback.
"""

from __future__ import annotations


class DeviceError(Exception):
    """A device failed; ``device`` names it (a stand or probe name, or its URL)."""

    def __init__(self, device: str, message: str):
        self.device = device
        super().__init__(f"{device}: {message}")


class DeviceTimeout(DeviceError):
    """The device gave no (valid) answer within its timeout, after every retry."""


class LinkLost(DeviceError):
    """The port or connection dropped and reconnecting failed for now."""
