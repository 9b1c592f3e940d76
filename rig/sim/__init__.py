"""The simulated stand line: stands with probes, served over Modbus TCP/RTU, ASCII and the probe protocol.

    from rig.sim import SimulatedLine
    with SimulatedLine(stands=2, time_scale=20.0, seed=1) as line:
        line.endpoints()            # what `rig sim` prints
        line.stands[0].faults.set("estop", True)
"""

from rig.sim.control import send
from rig.sim.faults import FAULTS, Faults, parse_fault_option
from rig.sim.line import SimulatedLine
from rig.sim.stand import SimulatedStand

__all__ = ["SimulatedLine", "SimulatedStand", "Faults", "FAULTS", "parse_fault_option", "send"]
