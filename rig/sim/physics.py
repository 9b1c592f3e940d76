"""Axis motion of the simulated stand: trapezoidal profiles, a damped overshoot, stalls; pure functions of sim time.

Nothing ticks: every position is computed from the move's start, so the simulator costs nothing
between requests and the answer does not depend on how often it is asked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: The in-position window of the simulated stand's controller, degrees.
IN_POSITION_WINDOW_DEG = 0.002
#: A stalled axis that should move raises its stall alarm after this long (sim seconds).
STALL_DETECT_S = 0.5


@dataclass
class AxisLimits:
    lower_deg: float
    upper_deg: float
    speed_deg_s: float = 20.0
    accel_deg_s2: float = 40.0
    overshoot_fraction: float = 0.002  # of the move's length, at most OVERSHOOT_MAX_DEG
    settle_tau_s: float = 0.05


OVERSHOOT_MAX_DEG = 0.05


class AxisMotion:
    """One axis: ``position_deg(t)``, ``settled(t)``; ``command(target, t)``, ``halt(t)``, ``stall(t)``."""

    def __init__(self, name: str, limits: AxisLimits, position_deg: float = 0.0):
        self.name = name
        self.limits = limits
        self.start_deg = position_deg
        self.target_deg = position_deg
        self.start_s = 0.0
        self.duration_s = 0.0
        self.overshoot_deg = 0.0
        self.stalled_at_s: float | None = None
        self.stalled_deg = 0.0

    def within_limits(self, target_deg: float) -> bool:
        return self.limits.lower_deg <= target_deg <= self.limits.upper_deg

    def command(self, target_deg: float, now_s: float) -> None:
        start = self.position_deg(now_s)
        self.start_deg, self.target_deg, self.start_s = start, target_deg, now_s
        distance = abs(target_deg - start)
        v, a = self.limits.speed_deg_s, self.limits.accel_deg_s2
        self.duration_s = 2 * math.sqrt(distance / a) if distance < v * v / a else distance / v + v / a
        self.overshoot_deg = math.copysign(min(OVERSHOOT_MAX_DEG, distance * self.limits.overshoot_fraction),
                                           target_deg - start)
        if self.stalled_at_s is not None:
            self.stalled_at_s, self.stalled_deg = now_s, start

    def halt(self, now_s: float) -> None:
        """Stop where the axis is (an E-stop or a stop command)."""
        here = self.position_deg(now_s)
        self.start_deg = self.target_deg = here
        self.start_s, self.duration_s, self.overshoot_deg = now_s, 0.0, 0.0
        if self.stalled_at_s is not None:
            self.stalled_at_s, self.stalled_deg = now_s, here

    def stall(self, now_s: float, stalled: bool) -> None:
        if stalled and self.stalled_at_s is None:
            self.stalled_deg = self.position_deg(now_s)
            self.stalled_at_s = now_s
        elif not stalled and self.stalled_at_s is not None:
            here = self.stalled_deg
            self.stalled_at_s = None
            self.start_deg, self.start_s, self.duration_s, self.overshoot_deg = here, now_s, 0.0, 0.0
            self.command(self.target_deg, now_s)

    def _profile_deg(self, t: float) -> float:
        d = self.target_deg - self.start_deg
        distance = abs(d)
        if distance == 0.0 or t >= self.duration_s:
            if distance == 0.0:
                return self.target_deg
            after = t - self.duration_s
            tau = self.limits.settle_tau_s
            return self.target_deg + self.overshoot_deg * math.exp(-after / tau) * math.sin(after / tau * 2.0)
        v, a = self.limits.speed_deg_s, self.limits.accel_deg_s2
        sign = math.copysign(1.0, d)
        if distance < v * v / a:  # triangular
            half = self.duration_s / 2
            s = 0.5 * a * t * t if t < half else distance - 0.5 * a * (self.duration_s - t) ** 2
        else:
            t_acc = v / a
            if t < t_acc:
                s = 0.5 * a * t * t
            elif t < self.duration_s - t_acc:
                s = 0.5 * v * t_acc + v * (t - t_acc)
            else:
                s = distance - 0.5 * a * (self.duration_s - t) ** 2
        return self.start_deg + sign * s

    def position_deg(self, now_s: float) -> float:
        if self.stalled_at_s is not None:
            return self.stalled_deg
        return self._profile_deg(max(0.0, now_s - self.start_s))

    def moving(self, now_s: float) -> bool:
        if self.stalled_at_s is not None:
            return abs(self.stalled_deg - self.target_deg) > IN_POSITION_WINDOW_DEG
        return now_s - self.start_s < self.duration_s

    def settled(self, now_s: float) -> bool:
        """Done moving and the overshoot has decayed into the in-position window."""
        if self.moving(now_s):
            return False
        if self.stalled_at_s is None and now_s - self.start_s < self.motion_time_s():
            return False
        return abs(self.position_deg(now_s) - self.target_deg) <= IN_POSITION_WINDOW_DEG

    def stall_alarm(self, now_s: float) -> bool:
        return (self.stalled_at_s is not None and self.moving(now_s)
                and now_s - self.stalled_at_s >= STALL_DETECT_S)

    def motion_time_s(self) -> float:
        """Time from command to settled, without stalls (used by the benchmark)."""
        if self.overshoot_deg == 0.0:
            return self.duration_s
        tau = self.limits.settle_tau_s
        return self.duration_s + tau * math.log(abs(self.overshoot_deg) / IN_POSITION_WINDOW_DEG) if abs(
            self.overshoot_deg) > IN_POSITION_WINDOW_DEG else self.duration_s
