"""An idle stand's readback for the stand cards, and the serial its probe reports, asked by the run engine.

Why the engine asks and not the API: a Modbus port has ONE link object per process
(rig.transport.modbus.modbus_link), and an RTU line is a serial port only one process may hold; the
engine's process is the one that holds the device links, wherever it runs.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the engine imports this module
    from rig.runner.engine import StandBinding

#: How long an idle stand's polled readback stays fresh, and how long a poll may take (rig.runner.stations:
#: Station.binding's open_idle_stand, which says why a Modbus stand keeps its line's own policy), in seconds.
IDLE_POLL_CACHE_S = 1.5
IDLE_POLL_TIMEOUT_S = 0.5


class IdleStandPoller:
    """Asks an idle stand on a short-lived connection (StandBinding.open_idle_stand) and caches it briefly."""

    def __init__(self, stands: dict[str, StandBinding]):
        self.stands = stands
        self._polls: dict[str, tuple[float, dict]] = {}
        self._lock = threading.Lock()

    def poll(self, stand_id: str) -> dict:
        now = time.monotonic()
        with self._lock:
            cached = self._polls.get(stand_id)
            if cached and now - cached[0] < IDLE_POLL_CACHE_S:
                return cached[1]
        binding = self.stands[stand_id]
        try:
            stand = (binding.open_idle_stand or binding.open_stand)()
            try:
                state = stand.read_state()
            finally:
                stand.close()
            result = {"reachable": True, "angles": {"inclination_deg": state.inclination_deg,
                                                     "toolface_deg": state.toolface_deg,
                                                     "azimuth_deg": state.azimuth_deg},
                      "moving": state.moving, "alarms": list(state.alarms), "error": None}
        except Exception as error:  # noqa: BLE001 - any failure to reach the stand is shown, not raised
            result = {"reachable": False, "angles": None, "moving": None, "alarms": [], "error": str(error)}
        with self._lock:
            self._polls[stand_id] = (time.monotonic(), result)
        return result

    def identify_probe(self, stand_id: str) -> dict:
        """The serial the probe on an idle stand reports, asked before a run is created for it (the API's
        check-before-create): {"serial": ...} or {"serial": None, "error": why it did not answer}."""
        binding = self.stands[stand_id]
        try:
            probe = binding.open_probe()
            try:
                return {"serial": probe.identify().serial, "error": None}
            finally:
                probe.close()
        except Exception as error:  # noqa: BLE001 - a probe that does not answer is reported, not raised
            return {"serial": None, "error": str(error)}
