"""The Stand interface the sequencer codes against, and the in-position logic every driver shares.

A driver only knows how to command a pose and read the state over its wire; "in position" is the
same rule for all of them, so it lives here: the stand reports itself idle and in position, every
axis' readback is within tolerance of the target, and that has held for a dwell time. Alarms are
raised as StandAlarm the moment they are seen, naming the stand and the axis.
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass, field
from typing import Callable

from rig.errors import ErrorKind
from rig.transport.errors import DeviceError, DeviceTimeout

AXES = ("inclination", "toolface", "azimuth")
#: Axes that wrap at 360°: 359.99° is 0.02° from 0.01°.
WRAPPING_AXES = ("toolface", "azimuth")
ALARM_PRIORITY = ("estop", "limit", "following_error", "stall")
#: An alarm kind in words, for the operator (a map may name other alarms: their name is said as written).
ALARM_WORDS = {
    "estop": "the E-stop is pressed",
    "limit": "a soft limit was reached",
    "following_error": "following error (the axis could not follow its command)",
    "stall": "the axis stalled",
    "overtemperature": "overtemperature",
    "unnamed": "the stand reports an alarm but not which (its status alarm bit is set and no alarm bit or code is)",
}


def alarm_in_words(kind: str, axis: str | None = None) -> str:
    """``estop`` -> "the E-stop is pressed"; an unlisted code N -> "alarm code N, not listed in the map"."""
    code = kind.replace("_", " ")  # "code 9", or "code_9" as a line protocol that splits on spaces sends it
    if code.startswith("code ") and code[5:].isdigit():
        words = f"alarm code {code[5:]} (a code the register map's [alarm_codes] does not list)"
    else:
        words = ALARM_WORDS.get(kind, kind.replace("_", " "))
    return words + (f" on the {axis} axis" if axis else "")


class WaitCancelled(DeviceError):
    """wait_in_position ended because its caller cancelled it (an abort), not because of the stand."""
    error_kind = ErrorKind.STOPPED


class StandAlarm(DeviceError):
    """The stand reports an alarm; ``alarm`` is estop, limit, following_error or stall (or the map's name)."""

    def __init__(self, device: str, alarm: str, axis: str | None = None, detail: str = ""):
        self.alarm = alarm
        self.axis = axis
        where = f" on axis {axis}" if axis else ""
        super().__init__(device, f"alarm {alarm}{where}: {alarm_in_words(alarm, axis)}" + (f"; {detail}" if detail else ""))


class StandFault(DeviceError):
    """The stand answers but does something a retry will not change (idle, not in position): the run fails."""


class NoResetCommand(DeviceError):
    """The stand's register map or command set has no reset command: alarms are cleared on the stand itself."""


@dataclass
class StandState:
    inclination_deg: float
    toolface_deg: float
    azimuth_deg: float
    moving: bool
    in_position: bool
    alarms: list[str] = field(default_factory=list)  # e.g. ["estop"], ["limit:inclination"]

    def angle_deg(self, axis: str) -> float:
        return getattr(self, f"{axis}_deg")


def axis_error_deg(axis: str, actual_deg: float, target_deg: float) -> float:
    diff = actual_deg - target_deg
    if axis in WRAPPING_AXES:
        diff = (diff + 180.0) % 360.0 - 180.0
    return diff


def alarm_error(device: str, alarms: list[str]) -> StandAlarm:
    """The StandAlarm for a list of alarm names: the most serious one first, all of them in the message."""
    def rank(name: str) -> int:
        kind = name.split(":", 1)[0]
        return ALARM_PRIORITY.index(kind) if kind in ALARM_PRIORITY else len(ALARM_PRIORITY)
    first = sorted(alarms, key=rank)[0]
    kind, _, axis = first.partition(":")
    others = f"active alarms: {', '.join(alarms)}" if len(alarms) > 1 else ""
    return StandAlarm(device, kind, axis or None, others)


class Stand(abc.ABC):
    """A three-axis stand. All calls block for a bounded time; none of them is thread-safe per instance."""

    name: str
    #: How often wait_in_position reads the state; small, because the overhead per pose counts.
    poll_interval_s: float = 0.005
    #: ... and while the stand still reports itself moving and is more than two such intervals from
    #: its target at the speed it moves: a fifth of the requests on the wire (a line of 16 stands polled
    #: every 5 ms is 3,200 requests a second), without adding up to 25 ms to every pose's wait.
    moving_poll_interval_s: float = 0.025

    def __init__(self, name: str):
        self.name = name
        self.target: tuple[float, float, float] | None = None

    @abc.abstractmethod
    def _command_move(self, inclination_deg: float, toolface_deg: float, azimuth_deg: float) -> None: ...

    @abc.abstractmethod
    def read_state(self) -> StandState: ...

    @abc.abstractmethod
    def stop(self) -> None: ...

    @abc.abstractmethod
    def _command_home(self) -> None: ...

    @abc.abstractmethod
    def reset_alarms(self) -> None:
        """Clear latched alarms (an E-stop only clears once released)."""

    @abc.abstractmethod
    def close(self) -> None: ...

    def move_to(self, inclination_deg: float, toolface_deg: float, azimuth_deg: float = 0.0) -> None:
        """Command the pose and return at once; wait_in_position tells when it is there."""
        self._command_move(float(inclination_deg), float(toolface_deg), float(azimuth_deg))
        self.target = (float(inclination_deg), float(toolface_deg), float(azimuth_deg))

    def home(self) -> None:
        """Start homing (to 0, 0, 0); wait_in_position waits for it like for a move."""
        self._command_home()
        self.target = (0.0, 0.0, 0.0)

    def wait_in_position(self, timeout_s: float, tolerance_deg: float = 0.01, dwell_s: float = 0.2,
                         cancel: Callable[[], bool] | None = None) -> StandState:
        """Block until in position for ``dwell_s``; StandAlarm at once on an alarm; DeviceTimeout at ``timeout_s``.

        ``cancel`` is asked at every poll: when it returns True the wait ends with WaitCancelled, so an
        operator's abort does not wait for a long move to finish.
        """
        if self.target is None:
            raise DeviceError(self.name, "wait_in_position called before any move_to or home")
        deadline = time.monotonic() + timeout_s
        in_position_since: float | None = None
        previous: tuple[float, StandState] | None = None
        while True:
            if cancel is not None and cancel():
                raise WaitCancelled(self.name, "the wait for the stand was cancelled")
            state = self.read_state()
            if state.alarms:
                raise alarm_error(self.name, state.alarms)
            errors = {axis: axis_error_deg(axis, state.angle_deg(axis), target)
                      for axis, target in zip(AXES, self.target)}
            now = time.monotonic()
            if state.in_position and not state.moving and all(abs(e) <= tolerance_deg for e in errors.values()):
                in_position_since = in_position_since or now
                if now - in_position_since >= dwell_s:
                    return state
            else:
                in_position_since = None
            if now >= deadline:
                message = self._not_there(state, errors, timeout_s, tolerance_deg)
                if not state.moving and not state.in_position:
                    # It answers, says it is not moving and not there: asking again will not move it (an
                    # E-stop or alarm the map does not name, a drive switched off). A fault, not a transient.
                    raise StandFault(self.name, message + "; the stand stopped short of its target: check it for "
                                                          "an E-stop or alarm its register map does not name")
                raise DeviceTimeout(self.name, message)
            interval_s = self._poll_interval_s(previous, (now, state), tolerance_deg)
            if in_position_since is not None:  # the poll that ends the dwell comes when the dwell ends
                interval_s = min(interval_s, max(0.0, in_position_since + dwell_s - now))
            previous = (now, state)
            time.sleep(min(interval_s, max(0.0, deadline - now)))

    def _poll_interval_s(self, previous: tuple[float, StandState] | None, current: tuple[float, StandState],
                         tolerance_deg: float) -> float:
        """The long interval while the stand is moving and far from the target, else the short one.

        "Far" is judged from the last two readbacks: at the speed each axis moved between them, the
        slowest axis still outside the tolerance needs more than two long intervals to arrive. An axis
        that moved nothing but is outside the tolerance (not started yet) counts as far. A stand that
        decelerates arrives later than that estimate, so the short interval starts early, never late.
        """
        now, state = current
        if not state.moving:
            return self.poll_interval_s
        if previous is None:
            return self.moving_poll_interval_s
        then, before = previous
        elapsed_s = now - then
        arrival_s = 0.0
        for axis, target in zip(AXES, self.target):
            error_deg = abs(axis_error_deg(axis, state.angle_deg(axis), target))
            if error_deg <= tolerance_deg:
                continue
            moved_deg = abs(axis_error_deg(axis, state.angle_deg(axis), before.angle_deg(axis)))
            if moved_deg <= 0.0 or elapsed_s <= 0.0:
                return self.moving_poll_interval_s
            arrival_s = max(arrival_s, error_deg * elapsed_s / moved_deg)
        return self.moving_poll_interval_s if arrival_s > 2 * self.moving_poll_interval_s else self.poll_interval_s

    def _not_there(self, state: StandState, errors: dict, timeout_s: float, tolerance_deg: float) -> str:
        late = [f"{axis} at {state.angle_deg(axis):.3f} deg (target {target:.3f}, off {errors[axis]:+.3f})"
                for axis, target in zip(AXES, self.target) if abs(errors[axis]) > tolerance_deg]
        status = "moving" if state.moving else ("reports in position" if state.in_position else "idle, not in position")
        what = "; ".join(late) if late else f"every axis within {tolerance_deg:g} deg but the stand is {status}"
        return f"not in position after {timeout_s:g} s: {what}; stand {status}"

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
