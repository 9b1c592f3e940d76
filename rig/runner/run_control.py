"""What the API (and anyone else) may ask of a run engine: one interface, in this process or in another.

`RunEngine` (rig.runner.engine) implements it with the runs' threads in this process; `RemoteEngine`
(rig.runner.remote.client) implements it for `rig serve`, whose runs execute in a process of their own
(rig.runner.remote.host). The API holds a RunControl and cannot tell the two apart, so what it may ask is
written down once, here, and not copied by hand into the process's client.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from rig.runner.events import Subscription

#: The RunControl methods that are a request and its answer (every one but subscribe, whose events arrive
#: unsolicited): the names the remote client sends as "op" and the host dispatches to the method of that name.
REQUESTS = ("start_run", "pause", "resume", "abort", "active_runs", "poll_idle_stand", "identify_probe")


@runtime_checkable
class RunControl(Protocol):
    def start_run(self, stand_id: str, probe_serial: str, sequence: str = "yan2017-36", operator: str = "",
                  options: dict | None = None, procedure: dict | None = None,
                  operator_user: str | None = None) -> int:
        """Create the run and start it; returns its id (errors: see RunEngine.start_run)."""

    def pause(self, run_id: int) -> str:
        """Ask the run to pause at its next step; returns the state it is going to."""

    def resume(self, run_id: int) -> str:
        """Resume a paused or suspended run (or take up one no thread executes); returns its state."""

    def abort(self, run_id: int, by: str = "") -> str:
        """Ask the run to end as aborted by ``by``; returns the state it is going to."""

    def active_runs(self) -> list[int]:
        """The ids of the runs whose threads execute now."""

    def subscribe(self, run_id: int | None = None) -> Subscription:
        """Live events of one run (None: of every run), from now on."""

    def poll_idle_stand(self, stand_id: str) -> dict:
        """An idle stand's readback for the stand cards: {reachable, angles, moving, alarms, error}."""

    def identify_probe(self, stand_id: str) -> dict:
        """The serial the probe on an idle stand reports: {serial, error}."""
