"""Axis motion of the simulated stand: trapezoidal profiles, a damped overshoot, stalls; pure functions of sim time.

Nothing ticks: every position is computed from the move's start, so the simulator costs nothing
between requests and the answer does not depend on how often it is asked. The profile, its duration
and the overshoot's settle are the one motion model's (rig.stand.motion), which the runner's time-left
estimate and `rig sequences order|time` use too; this module adds what only a simulator needs
(positions while moving, the overshoot's swing, halts and stalls).
"""

from __future__ import annotations

import math

from rig.stand.motion import IN_POSITION_WINDOW_DEG, OVERSHOOT_MAX_DEG, AxisProfile, travelled_deg

__all__ = ["AxisLimits", "AxisMotion", "IN_POSITION_WINDOW_DEG", "OVERSHOOT_MAX_DEG", "STALL_DETECT_S"]

#: A stalled axis that should move raises its stall alarm after this long (sim seconds).
STALL_DETECT_S = 0.5
#: An axis' limits, speed and acceleration: the motion model's axis profile.
AxisLimits = AxisProfile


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
        self.duration_s = self.limits.travel_s(distance)
        self.overshoot_deg = math.copysign(self.limits.overshoot_deg(distance), target_deg - start)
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
        s = travelled_deg(t, distance, self.limits.speed_deg_s, self.limits.accel_deg_s2)
        return self.start_deg + math.copysign(s, d)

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
        """Time from command to settled, without stalls: the motion model's travel plus settle."""
        distance = abs(self.target_deg - self.start_deg)
        return self.duration_s + (self.limits.settle_s(distance) if self.overshoot_deg != 0.0 else 0.0)
