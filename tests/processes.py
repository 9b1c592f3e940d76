"""Ending a process a test started: politely first, as a user or a service manager would, then for sure."""

from __future__ import annotations

import signal
import subprocess


def stop_process(process: subprocess.Popen, sig: int = signal.SIGINT, wait_s: float = 10.0) -> None:
    """Send sig and wait up to wait_s for the process to end; kill it if it has not (a test never hangs on it)."""
    if process.poll() is not None:
        return
    process.send_signal(sig)
    try:
        process.wait(wait_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(5)
