"""Pseudo-terminals for the simulator's serial endpoints: we serve on the master fd, clients open the slave path.

The slave fd stays open in the simulator for the pty's whole life: if the last slave fd closes, the
master sees a hangup (EIO) and a client's later open can find a dead line. The slave is put in raw
mode at once, or the line discipline echoes and edits the first bytes (see STACK-NOTES).
"""

from __future__ import annotations

import asyncio
import os
import tty


class PtyPort:
    """One pty: ``path`` for clients; ``write`` from the loop; received bytes go to ``on_data``."""

    def __init__(self, on_data):
        self.master_fd, self.slave_fd = os.openpty()
        tty.setraw(self.slave_fd)
        os.set_blocking(self.master_fd, False)
        self.path = os.ttyname(self.slave_fd)
        self.on_data = on_data
        self.dropped_bytes = 0
        self._loop: asyncio.AbstractEventLoop | None = None

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        loop.add_reader(self.master_fd, self._readable)

    def _readable(self) -> None:
        try:
            data = os.read(self.master_fd, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: no slave open (cannot happen while we hold slave_fd, but be safe)
            return
        if data:
            self.on_data(data)

    def write(self, data: bytes) -> None:
        """Write what fits; a full line buffer (nobody reading) loses bytes, like a real UART."""
        try:
            written = os.write(self.master_fd, data)
        except (BlockingIOError, InterruptedError):
            written = 0
        except OSError:
            written = 0
        self.dropped_bytes += len(data) - written

    def discard_input(self) -> None:
        try:
            while os.read(self.master_fd, 4096):
                pass
        except OSError:
            pass

    def close(self) -> None:
        if self._loop is not None:
            try:
                self._loop.remove_reader(self.master_fd)
            except Exception:
                pass
        for fd in (self.master_fd, self.slave_fd):
            try:
                os.close(fd)
            except OSError:
                pass
