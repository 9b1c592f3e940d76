"""The errors every driver raises: the runner decides what to do by their class alone.

DeviceTimeout and LinkLost are transient (the runner suspends and retries later); other DeviceErrors,
such as a stand alarm, are not. Every message names the device and what happened, so a log line
or an operator's screen says enough without a traceback.
"""

from __future__ import annotations

import errno

from rig.errors import ErrorKind, RigError

try:
    from termios import error as _TermiosError
except ImportError:  # not a POSIX system: pyserial raises OSError there
    class _TermiosError(Exception):
        pass

#: What a port itself can raise: OSError (pyserial's SerialException is one) and termios.error, which is
#: not an OSError and comes from reconfiguring a posix port (a timeout change, a flush).
PORT_ERRORS = (OSError, _TermiosError)


def interrupted(error: BaseException) -> bool:
    """A system call that a signal interrupted (EINTR): try it again, the port is fine.

    Python retries most calls itself (PEP 475) but not termios' (tcsetattr, tcflush, tcdrain); a
    signal to the process, or a debugger or profiler attaching, makes those fail once."""
    code = error.errno if isinstance(error, OSError) else (error.args[0] if error.args else None)
    return code == errno.EINTR


class DeviceError(RigError):
    """A device failed; ``device`` names it (a stand or probe name, or its URL)."""
    error_kind = ErrorKind.DEVICE

    def __init__(self, device: str, message: str):
        self.device = device
        super().__init__(f"{device}: {message}")


class DeviceTimeout(DeviceError):
    """The device gave no (valid) answer within its timeout, after every retry."""
    error_kind = ErrorKind.TRANSIENT


class LinkLost(DeviceError):
    """The port or connection dropped and reconnecting failed for now."""
    error_kind = ErrorKind.TRANSIENT
