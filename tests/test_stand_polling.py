"""How often wait_in_position asks a stand for its state: long intervals far from the target, short near it."""

from __future__ import annotations

import pytest

from rig.stand.base import Stand, StandState


class _Unwired(Stand):
    """Only the interval rule is under test here: no wire, so every command is refused."""

    def _command_move(self, *angles):
        raise AssertionError("no wire")

    read_state = stop = _command_home = reset_alarms = close = _command_move


def _state(inclination_deg, toolface_deg=0.0, moving=True):
    return StandState(inclination_deg, toolface_deg, 0.0, moving=moving, in_position=not moving)


@pytest.fixture
def stand():
    unwired = _Unwired("stand-1")
    unwired.target = (60.0, 90.0, 0.0)
    return unwired


def test_far_from_the_target_the_long_interval(stand):
    # 20 °/s: 40° to go is 2 s, far more than two long intervals
    assert stand._poll_interval_s((0.0, _state(19.5, 89.0)), (0.025, _state(20.0, 89.5)), 0.01) == 0.025


def test_near_the_target_at_the_observed_speed_the_short_interval(stand):
    # inclination: 0.5° to go at 0.5° per 25 ms is 25 ms; toolface already there
    assert stand._poll_interval_s((0.0, _state(59.0, 90.0)), (0.025, _state(59.5, 90.0)), 0.01) == 0.005


def test_the_slowest_axis_decides(stand):
    # inclination 25 ms from its target, toolface 10° to go at 0.5° per 25 ms: 0.5 s
    assert stand._poll_interval_s((0.0, _state(59.0, 79.5)), (0.025, _state(59.5, 80.0)), 0.01) == 0.025


def test_an_axis_that_has_not_started_counts_as_far(stand):
    assert stand._poll_interval_s((0.0, _state(59.0, 80.0)), (0.025, _state(59.5, 80.0)), 0.01) == 0.025


def test_the_first_poll_of_a_move_and_a_stopped_stand(stand):
    assert stand._poll_interval_s(None, (0.0, _state(59.99, 90.0)), 0.01) == 0.025
    assert stand._poll_interval_s((0.0, _state(59.0)), (0.025, _state(60.0, 90.0, moving=False)), 0.01) == 0.005


def test_toolface_distance_wraps_at_360(stand):
    stand.target = (60.0, 0.5, 0.0)
    # at 359.5° moving up 0.5° a poll: 1° to go through 0°, 50 ms, is not more than two long intervals
    assert stand._poll_interval_s((0.0, _state(60.0, 359.0)), (0.025, _state(60.0, 359.5)), 0.01) == 0.005
