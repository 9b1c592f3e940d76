"""The stand's motion model, written once: how long a move takes, and where an axis is on its way.

One model serves three users, so they cannot disagree: the simulator moves its axes by it
(rig.sim.physics), the runner's time-left estimate adds up the plan's remaining moves with it
(rig.runner.plan), and `rig sequences order|time` plan and time sequences with it.

Each axis moves on a trapezoidal velocity profile (accelerate at ``accel_deg_s2`` up to
``speed_deg_s``, cruise, decelerate; a triangle when the move is too short to reach the speed), then
its controller's damped overshoot decays into the in-position window. The axes move together, so a
move takes as long as its slowest axis. An axis on a cable (the TX-3S toolface and azimuth tables,
0..360°) turns the long way when the target is across its end stop; an axis that ``wraps``
(a slip ring) takes the shorter way round.

A stand's numbers come from the stations file (``[stands.NAME.motion]``, docs/stations.md); without
one, the TX-3S class numbers the simulator uses (DEFAULT_PROFILE).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from rig.errors import InvalidInput

AXES = ("inclination", "toolface", "azimuth")
#: The in-position window of the stand's controller, degrees (the simulated TX-3S's).
IN_POSITION_WINDOW_DEG = 0.002
#: The largest overshoot after a move, degrees.
OVERSHOOT_MAX_DEG = 0.05
#: Where a run is assumed to start: the stand's home.
HOME_POSE = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class AxisProfile:
    """One axis: its travel, speed and acceleration, and how its overshoot settles."""

    lower_deg: float
    upper_deg: float
    speed_deg_s: float = 20.0
    accel_deg_s2: float = 40.0
    overshoot_fraction: float = 0.002  # of the move's length, at most OVERSHOOT_MAX_DEG
    settle_tau_s: float = 0.05
    wraps: bool = False  # continuous rotation: the shorter way round

    def __post_init__(self):
        if not (self.speed_deg_s > 0 and self.accel_deg_s2 > 0):
            raise InvalidInput(f"an axis needs a positive speed and acceleration, not {self.speed_deg_s!r} deg/s "
                             f"and {self.accel_deg_s2!r} deg/s²")
        if not self.lower_deg < self.upper_deg:
            raise InvalidInput(f"an axis' lower limit {self.lower_deg!r} must lie below its upper {self.upper_deg!r}")

    def distance_deg(self, start_deg: float, target_deg: float) -> float:
        """How far the axis turns from start to target: straight on a cable, the shorter way if it wraps."""
        d = abs(target_deg - start_deg)
        return min(d, 360.0 - d % 360.0) if self.wraps else d

    def travel_s(self, distance_deg: float) -> float:
        """Trapezoidal profile's duration for a move of this length."""
        return travel_time_s(distance_deg, self.speed_deg_s, self.accel_deg_s2)

    def overshoot_deg(self, distance_deg: float) -> float:
        return min(OVERSHOOT_MAX_DEG, distance_deg * self.overshoot_fraction)

    def settle_s(self, distance_deg: float) -> float:
        """Time for the overshoot ``A·e^(−t/τ)`` to decay into the in-position window after the profile ends."""
        overshoot = self.overshoot_deg(distance_deg)
        if overshoot <= IN_POSITION_WINDOW_DEG:
            return 0.0
        return self.settle_tau_s * math.log(overshoot / IN_POSITION_WINDOW_DEG)


def travel_time_s(distance_deg: float, speed_deg_s: float, accel_deg_s2: float) -> float:
    """Trapezoid: d/v + v/a; triangle (speed never reached, d < v²/a): 2·sqrt(d/a)."""
    distance = abs(distance_deg)
    v, a = speed_deg_s, accel_deg_s2
    return 2 * math.sqrt(distance / a) if distance < v * v / a else distance / v + v / a


def travelled_deg(t_s: float, distance_deg: float, speed_deg_s: float, accel_deg_s2: float) -> float:
    """Distance covered at t seconds into the profile of a move of ``distance_deg`` (0 ≤ result ≤ distance)."""
    distance = abs(distance_deg)
    v, a = speed_deg_s, accel_deg_s2
    duration = travel_time_s(distance, v, a)
    t = min(max(t_s, 0.0), duration)
    if distance < v * v / a:  # triangular
        half = duration / 2
        return 0.5 * a * t * t if t < half else distance - 0.5 * a * (duration - t) ** 2
    t_acc = v / a
    if t < t_acc:
        return 0.5 * a * t * t
    if t < duration - t_acc:
        return 0.5 * v * t_acc + v * (t - t_acc)
    return distance - 0.5 * a * (duration - t) ** 2


@dataclass(frozen=True)
class MoveTime:
    travel_s: float  # the slowest axis' profile
    settle_s: float  # after it: until every axis is in its window

    @property
    def total_s(self) -> float:
        return self.travel_s + self.settle_s


@dataclass(frozen=True)
class MotionProfile:
    """The three axes of one stand."""

    inclination: AxisProfile
    toolface: AxisProfile
    azimuth: AxisProfile

    def axis(self, name: str) -> AxisProfile:
        return getattr(self, name)

    def move(self, start: tuple[float, float, float], target: tuple[float, float, float]) -> MoveTime:
        """The time of one move, all axes together: the slowest axis' travel plus its settle."""
        best = MoveTime(0.0, 0.0)
        for name, a, b in zip(AXES, start, target):
            axis = self.axis(name)
            distance = axis.distance_deg(a, b)
            if distance == 0.0:
                continue
            candidate = MoveTime(axis.travel_s(distance), axis.settle_s(distance))
            if candidate.total_s > best.total_s:
                best = candidate
        return best

    def move_s(self, start: tuple[float, float, float], target: tuple[float, float, float]) -> float:
        return self.move(start, target).total_s

    def path_s(self, poses: list[tuple[float, float, float]], start=HOME_POSE) -> float:
        """Motion time of visiting ``poses`` in order from ``start``."""
        total, here = 0.0, tuple(start)
        for pose in poses:
            total += self.move_s(here, tuple(pose))
            here = tuple(pose)
        return total

    def with_speed(self, speed_deg_s: float) -> "MotionProfile":
        """The simulated TX-3S's speed register: inclination at that speed, the tables 1.5 times it."""
        return MotionProfile(replace(self.inclination, speed_deg_s=speed_deg_s),
                             replace(self.toolface, speed_deg_s=1.5 * speed_deg_s),
                             replace(self.azimuth, speed_deg_s=1.5 * speed_deg_s))

    def to_dict(self) -> dict:
        return {name: {"speed_deg_s": self.axis(name).speed_deg_s, "accel_deg_s2": self.axis(name).accel_deg_s2,
                       "lower_deg": self.axis(name).lower_deg, "upper_deg": self.axis(name).upper_deg,
                       "wraps": self.axis(name).wraps} for name in AXES}


#: The TX-3S class stand the simulator is (its speed register's default, 20°/s): inclination −90..90°,
#: toolface and azimuth tables 0..360° on cables, 1.5 times as fast.
DEFAULT_PROFILE = MotionProfile(
    AxisProfile(-90.0, 90.0, speed_deg_s=20.0, accel_deg_s2=40.0),
    AxisProfile(0.0, 360.0, speed_deg_s=30.0, accel_deg_s2=60.0),
    AxisProfile(0.0, 360.0, speed_deg_s=30.0, accel_deg_s2=60.0),
)

AXIS_KEYS = {"speed_deg_s", "accel_deg_s2", "lower_deg", "upper_deg", "wraps", "settle_tau_s", "overshoot_fraction"}


def profile_from_config(config: dict | None, origin: str = "motion") -> MotionProfile:
    """A stand's profile from its stations-file table, e.g. ``{toolface = {speed_deg_s = 45, wraps = true}}``:
    any axis or key not given keeps the default's value."""
    if not config:
        return DEFAULT_PROFILE
    if not isinstance(config, dict):
        raise InvalidInput(f"{origin}: must be a table of axes ({', '.join(AXES)}), not {config!r:.40}")
    unknown = sorted(set(config) - set(AXES))
    if unknown:
        raise InvalidInput(f"{origin}: unknown axis {', '.join(unknown)}; the axes are {', '.join(AXES)}")
    axes = {}
    for name in AXES:
        values = config.get(name, {})
        if not isinstance(values, dict):
            raise InvalidInput(f"{origin}.{name}: must be a table such as {{speed_deg_s = 20, accel_deg_s2 = 40}}")
        bad = sorted(set(values) - AXIS_KEYS)
        if bad:
            raise InvalidInput(f"{origin}.{name}: unknown key {', '.join(bad)}; known: {', '.join(sorted(AXIS_KEYS))}")
        for key, value in values.items():
            wanted_bool = key == "wraps"
            if isinstance(value, bool) != wanted_bool or not isinstance(value, (int, float)) or (
                    not wanted_bool and not math.isfinite(value)):
                raise InvalidInput(f"{origin}.{name}.{key}: must be {'true or false' if wanted_bool else 'a number'}, "
                                 f"not {value!r:.40}")
        try:
            axes[name] = replace(DEFAULT_PROFILE.axis(name), **values)
        except ValueError as error:
            raise InvalidInput(f"{origin}.{name}: {error}") from None
    return MotionProfile(**axes)
