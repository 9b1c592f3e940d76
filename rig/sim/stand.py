"""One simulated stand with its probe: the state behind every wire protocol the simulator serves.

The servers (Modbus TCP/RTU, ASCII, probe) only translate bytes; what the stand does lives here, in
sim time (wall time × time_scale). The register map and the command set are the drivers' own
files, so the two sides read one definition. The probe's true attitude is the stand's readback
plus a pose error drawn once per move (TX-3S: ±0.05°), so repeated samples at one pose see one
gravity, and while an axis moves the probe sees it move.

The stand stands in a local magnetic field (``field_nT``, ``dip_deg``; its azimuth scale is read as
magnetic azimuth) and in a temperature chamber (``chamber_c``): the probe's temperature follows the
chamber with a first-order lag (``thermal_tau_s``, 0: at once), and both of its sensors drift with it.
A stand made with ``magnetometer=True`` streams bx, by, bz (nT) as well; without, its probe announces
the accelerometer and temperature channels only, as before.
"""

from __future__ import annotations

import time

import numpy as np

from rig.calibration.frames import field_vector, gravity_vector
from rig.calibration.magnetic import DEFAULT_DIP_DEG, DEFAULT_FIELD_NT
from rig.calibration.simprobe import STAND_POSE_SIGMA_DEG, SimulatedProbe, perturb_pose
from rig.calibration.temperature import REFERENCE_TEMPERATURE_C
from rig.errors import InvalidInput
from rig.sim.faults import AXES, SLIP_DEG, Faults
from rig.sim.physics import AxisMotion
from rig.stand.commandset import CommandSet, load_command_set
from rig.stand.motion import DEFAULT_PROFILE, MotionProfile
from rig.stand.registermap import RegisterMap, load_register_map

MODEL_ID = 0x3353
FIRMWARE_X100 = 210
NOMINAL_PROBE_RATE_HZ = 100.0
#: Frequency of the `vibration_g` fault's swing, in sim time.
VIBRATION_HZ = 7.0
PROBE_CHANNELS = ["ax", "ay", "az", "temperature_c"]
#: The channels of a probe with a magnetometer (bx, by, bz in nT).
PROBE_CHANNELS_MAGNETIC = ["ax", "ay", "az", "bx", "by", "bz", "temperature_c"]
#: The chamber's range, °C: a calibration chamber for downhole tools.
CHAMBER_RANGE_C = (-40.0, 150.0)
#: Modbus exception codes
ILLEGAL_ADDRESS = 2
ILLEGAL_VALUE = 3


class SimClock:
    """Sim seconds since start: wall seconds × time_scale."""

    def __init__(self, time_scale: float):
        if time_scale <= 0:
            raise InvalidInput(f"time_scale must be positive, not {time_scale}")
        self.time_scale = time_scale
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return (time.monotonic() - self._t0) * self.time_scale


class SimulatedStand:
    def __init__(self, stand_id: str, seed: int, clock: SimClock, register_map: RegisterMap | None = None,
                 command_set: CommandSet | None = None, probe: SimulatedProbe | None = None, unit_id: int | None = None,
                 *, magnetometer: bool = False, field_nT: float = DEFAULT_FIELD_NT, dip_deg: float = DEFAULT_DIP_DEG,
                 motion: MotionProfile = DEFAULT_PROFILE):
        self.id = stand_id
        self.clock = clock
        self.map = register_map or load_register_map()
        self.commands = command_set or load_command_set()
        self.unit_id = self.map.unit_id if unit_id is None else unit_id  # the map's unit, as a real stand
        self.probe = probe or SimulatedProbe.random(seed)
        self.faults = Faults()
        self.rng = np.random.default_rng([seed, 0x57A9D])
        self.motion = motion  # the one motion model's numbers for this stand (rig.stand.motion)
        self.axes = {axis: AxisMotion(axis, motion.axis(axis)) for axis in AXES}
        self.targets = {axis: 0.0 for axis in AXES}  # the target registers, written before a move command
        self.latched_alarms: set[str] = set()
        self.homed = False
        self.speed_deg_s = motion.inclination.speed_deg_s
        self.pose_error_deg = self._draw_pose_error(0.0, 0.0)
        self.moves = 0
        self.stops = 0  # stop commands received: tests check that cleanup commanded one
        self.requests = 0
        # the magnetometer and the chamber draw from a stream of their own: the accelerometer's stay as they were
        self.channels = list(PROBE_CHANNELS_MAGNETIC if magnetometer else PROBE_CHANNELS)
        self.field_nT = float(field_nT)
        self.dip_deg = float(dip_deg)
        self.magnetic_rng = np.random.default_rng([seed, 0xB0B5])
        self.azimuth_error_deg = 0.0
        self.thermal_tau_s = 0.0
        self._chamber = (REFERENCE_TEMPERATURE_C, REFERENCE_TEMPERATURE_C, 0.0)  # (from °C, to °C, since sim s)

    # ---- motion ------------------------------------------------------------------------------------
    def _draw_pose_error(self, inclination_deg: float, toolface_deg: float) -> tuple[float, float]:
        worn_sigma_deg = self.faults.pose_error_deg  # the pose_error_deg fault: a worn stand
        actual_inclination, actual_toolface = perturb_pose(inclination_deg, toolface_deg, self.rng,
                                                           *([worn_sigma_deg] if worn_sigma_deg > 0 else []))
        return float(actual_inclination) - inclination_deg, float(actual_toolface) - toolface_deg

    def _apply_faults(self, now_s: float) -> None:
        if self.faults.estop:
            if "estop" not in self.latched_alarms:
                for axis in self.axes.values():
                    axis.halt(now_s)
            self.latched_alarms.add("estop")
        for name, axis in self.axes.items():
            axis.stall(now_s, self.faults.stall == name)
            if axis.stall_alarm(now_s):
                self.latched_alarms.add(f"stall:{name}")
        if self.faults.alarm_code:  # the alarm the map lists for this code, or the bare code ("code 7")
            code = self.faults.alarm_code
            self.latched_alarms.add(self.map.alarm_codes.get(code, f"code {code}"))
            for axis in self.axes.values():
                axis.halt(now_s)
            self.faults.alarm_code = 0
        if self.faults.following_error:
            self.latched_alarms.add(f"following_error:{self.faults.following_error}")
            for axis in self.axes.values():
                axis.halt(now_s)
            self.faults.following_error = ""

    def alarms(self, now_s: float | None = None) -> list[str]:
        self._apply_faults(self.clock.now_s() if now_s is None else now_s)
        return sorted(self.latched_alarms)

    def move(self, inclination_deg: float, toolface_deg: float, azimuth_deg: float) -> str | None:
        """Start a move; returns None, or the reason it was refused (an alarm is latched for limits)."""
        now = self.clock.now_s()
        self._apply_faults(now)
        if "estop" in self.latched_alarms:
            return "estop"
        target = {"inclination": inclination_deg, "toolface": toolface_deg, "azimuth": azimuth_deg}
        outside = [axis for axis, value in target.items()
                   if not (np.isfinite(value) and self.axes[axis].within_limits(value))]
        if outside:
            self.latched_alarms.update(f"limit:{axis}" for axis in outside)
            return "limit"
        if self.latched_alarms:
            return "alarm"
        for axis, value in target.items():
            self.axes[axis].command(value, now)
        self.targets.update(target)
        self.pose_error_deg = self._draw_pose_error(inclination_deg, toolface_deg)
        self.azimuth_error_deg = float(self.magnetic_rng.normal(0.0, STAND_POSE_SIGMA_DEG))
        if self.faults.take_slip():
            self.pose_error_deg = (self.pose_error_deg[0], self.pose_error_deg[1] + SLIP_DEG)
        self.moves += 1
        return None

    def stop(self) -> None:
        self.stops += 1
        now = self.clock.now_s()
        for axis in self.axes.values():
            axis.halt(now)

    def home(self) -> str | None:
        refused = self.move(0.0, 0.0, 0.0)
        if refused is None:
            self.homed = True
        return refused

    def reset(self) -> None:
        """Clear latched alarms; an E-stop stays while the button is pressed."""
        self.latched_alarms = {"estop"} if self.faults.estop else set()

    def readback(self, now_s: float) -> dict[str, float]:
        return {axis: motion.position_deg(now_s) for axis, motion in self.axes.items()}

    def status(self, now_s: float | None = None) -> dict:
        now = self.clock.now_s() if now_s is None else now_s
        alarms = self.alarms(now)
        moving = any(a.moving(now) for a in self.axes.values())
        in_position = not alarms and all(a.settled(now) for a in self.axes.values())
        return {"positions_deg": self.readback(now), "moving": moving, "in_position": in_position,
                "alarms": alarms, "homed": self.homed}

    # ---- Modbus ------------------------------------------------------------------------------------
    def register_values(self) -> dict[str, float]:
        state = self.status()
        bits = self.map.status_bits
        flags = {"moving": state["moving"], "in_position": state["in_position"], "homed": state["homed"],
                 "alarm": bool(state["alarms"])}
        # an alarm with a status bit of its own (estop = 3) shows there, by name or by kind (limit:x -> limit)
        flags.update({name: any(a == name or a.split(":", 1)[0] == name for a in state["alarms"])
                      for name in self.map.status_alarm_bits})
        alarms_register = (self.map.alarm_code_for(state["alarms"]) if self.map.alarm_codes
                           else self.map.encode_bits(state["alarms"], self.map.alarm_bits))
        values = {
            "status": sum(1 << bits[name] for name, on in flags.items() if on and name in bits),
            "alarms": alarms_register,
            "command": 0,
            "speed_deg_s": self.speed_deg_s,
            "temperature_c": 23.5,
            "model_id": MODEL_ID,
            "firmware": FIRMWARE_X100,
        }
        for axis in AXES:
            values[f"{axis}_deg"] = state["positions_deg"][axis]
            values[f"target_{axis}_deg"] = self.targets[axis]
        return {name: value for name, value in values.items() if name in self.map.fields}

    def modbus_read(self, address: int, count: int) -> list[int] | int:
        """Registers, or a Modbus exception code for an address outside the map."""
        words = self.map.to_words(self.register_values())
        try:
            return [words[a] for a in range(address, address + count)]
        except KeyError:
            return ILLEGAL_ADDRESS

    def modbus_write(self, address: int, values: list[int]) -> int | None:
        """Write registers; a write to the command register executes it. None or an exception code."""
        writable = {a: f for f in self.map.fields.values() if f.access == "rw"
                    for a in range(f.address, f.address + f.count)}
        if any(a not in writable for a in range(address, address + len(values))):
            return ILLEGAL_ADDRESS
        current = self.map.to_words({f: v for f, v in self.register_values().items()
                                     if self.map.fields[f].access == "rw"})
        for offset, word in enumerate(values):
            current[address + offset] = word
        touched = {writable[a].name for a in range(address, address + len(values))}
        decoded = self.map.from_words(touched, current)
        for axis in AXES:
            if f"target_{axis}_deg" in decoded:
                self.targets[axis] = decoded[f"target_{axis}_deg"]
        if "speed_deg_s" in decoded:
            if not 0.1 <= decoded["speed_deg_s"] <= 60.0:
                return ILLEGAL_VALUE
            self.speed_deg_s = decoded["speed_deg_s"]
            self.motion = self.motion.with_speed(self.speed_deg_s)
            for name, axis in self.axes.items():
                axis.limits = self.motion.axis(name)
        if "command" in decoded:
            return self._execute(int(decoded["command"]))
        return None

    def _execute(self, code: int) -> int | None:
        names = {v: k for k, v in self.map.commands.items()}
        command = names.get(code)
        if command is None and code != 0:
            return ILLEGAL_VALUE
        if command == "move":
            self.move(self.targets["inclination"], self.targets["toolface"], self.targets["azimuth"])
        elif command == "stop":
            self.stop()
        elif command == "home":
            self.home()
        elif command == "reset":
            self.reset()
        return None  # a refused move shows as an alarm bit, as on a real stand

    # ---- ASCII -------------------------------------------------------------------------------------
    def ascii_reply(self, line: str) -> str:
        matched = self.commands.match_request(line)
        if matched is None:
            return self.commands.error.format(code=1, message="unknown command")
        command, values = matched
        reply = self.commands.replies[command]
        if command == "move":
            refused = self.move(values["inclination_deg"], values["toolface_deg"], values["azimuth_deg"])
            if refused == "estop":
                return self.commands.error.format(code=4, message="E-stop active")
            if refused == "limit":
                return self.commands.error.format(code=3, message="target outside soft limits")
            if refused:
                return self.commands.error.format(code=5, message="alarm active, reset first")
            return reply.format()
        if command == "state":
            state = self.status()
            positions = state["positions_deg"]
            return reply.format(inclination_deg=positions["inclination"], toolface_deg=positions["toolface"],
                                azimuth_deg=positions["azimuth"], moving=int(state["moving"]),
                                in_position=int(state["in_position"]),
                                alarms=",".join(a.replace(" ", "_") for a in state["alarms"]) or "-")
        if command == "stop":
            self.stop()
        elif command == "home":
            self.home()
        elif command == "reset":
            self.reset()
        elif command == "identify":
            return reply.format(model="TX-3S-SIM", firmware=f"{FIRMWARE_X100 / 100:.2f}")
        return reply.format()

    # ---- probe -------------------------------------------------------------------------------------
    def probe_rate_hz(self) -> float:
        return NOMINAL_PROBE_RATE_HZ * self.clock.time_scale

    def true_attitude_deg(self, now_s: float | None = None) -> tuple[float, float]:
        """(inclination, toolface) of the probe as mounted: readback plus this pose's error."""
        positions = self.readback(self.clock.now_s() if now_s is None else now_s)
        return (positions["inclination"] + self.pose_error_deg[0], positions["toolface"] + self.pose_error_deg[1])

    def true_azimuth_deg(self, now_s: float | None = None) -> float:
        """Magnetic azimuth of the probe as mounted: the azimuth readback plus this pose's error."""
        return self.readback(self.clock.now_s() if now_s is None else now_s)["azimuth"] + self.azimuth_error_deg

    # ---- chamber -----------------------------------------------------------------------------------
    @property
    def chamber_c(self) -> float:
        """The chamber's set temperature, °C; setting it starts the probe on its way there."""
        return self._chamber[1]

    @chamber_c.setter
    def chamber_c(self, celsius: float) -> None:
        self.set_chamber(celsius)

    def set_chamber(self, celsius: float, tau_s: float | None = None) -> None:
        """Set the chamber (and optionally the probe's thermal time constant, sim seconds)."""
        celsius = float(celsius)
        if not (np.isfinite(celsius) and CHAMBER_RANGE_C[0] <= celsius <= CHAMBER_RANGE_C[1]):
            raise InvalidInput(f"chamber temperature must lie in {CHAMBER_RANGE_C[0]:g}..{CHAMBER_RANGE_C[1]:g} °C, "
                             f"not {celsius!r}")
        if tau_s is not None:
            if not (np.isfinite(tau_s) and tau_s >= 0):
                raise InvalidInput(f"thermal time constant must be a non-negative number of seconds, not {tau_s!r}")
            self.thermal_tau_s = float(tau_s)
        now = self.clock.now_s()
        self._chamber = (self.probe_temperature_c(now), celsius, now)

    def probe_temperature_c(self, now_s: float | None = None) -> float:
        """The probe's true temperature: first-order approach to the chamber since it was set."""
        now = self.clock.now_s() if now_s is None else now_s
        start, target, since = self._chamber
        if self.thermal_tau_s <= 0:
            return target
        return target + (start - target) * float(np.exp(-max(0.0, now - since) / self.thermal_tau_s))

    def probe_readings(self, times_s: list[float]) -> np.ndarray:
        """Rows in ``self.channels`` order, (ax, ay, az[, bx, by, bz], temperature_c), at these sim times.

        One burst is computed in one vectorised step (the probe model over all its rows at once): at
        high time scales many stands stream thousands of frames a second from one process.
        """
        times = np.asarray(times_s, dtype=float)
        attitudes = np.array([self.true_attitude_deg(t) for t in times]).reshape(len(times), 2)
        temperatures = np.array([self.probe_temperature_c(t) for t in times])
        gravity = gravity_vector(attitudes[:, 0], attitudes[:, 1], self.probe.truth.g0)
        accel = self.probe.samples_at(gravity, self.rng, temperatures)
        if self.faults.vibration_g:
            accel = accel + self.faults.vibration_g * np.sin(2 * np.pi * VIBRATION_HZ * times)[:, None]
        sensed_c = temperatures + self.rng.normal(0.0, 0.02, len(times))
        columns = [accel]
        if "bx" in self.channels:
            azimuths = np.array([self.true_azimuth_deg(t) for t in times])
            field = field_vector(attitudes[:, 0], attitudes[:, 1], azimuths, self.field_nT, self.dip_deg)
            columns.append(self.probe.field_samples_at(field, self.magnetic_rng, temperatures))
        return np.column_stack([*columns, sensed_c])
