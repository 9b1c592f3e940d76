"""Shared fixtures of the device tests: one simulated line per module, faults cleared around each test.

Import the fixtures into a test module with ``from tests.devices_fixtures import sim_line, sim, ...``.
A high time scale keeps motion and sampling fast; every wait in the tests has a timeout.
"""

from __future__ import annotations

import shutil

import pytest

from rig.sim import SimulatedLine

TIME_SCALE = 50.0

needs_mbpoll = pytest.mark.skipif(shutil.which("mbpoll") is None, reason="Debian mbpoll not installed (scripts/setup)")


@pytest.fixture(scope="module")
def sim_line():
    line = SimulatedLine(stands=2, time_scale=TIME_SCALE, seed=7)
    line.start()
    yield line
    line.stop()


@pytest.fixture
def sim(sim_line):
    """The module's line with every fault cleared and every alarm reset, before and after the test."""
    for stand in sim_line.stands:
        stand.faults.clear()
        stand.reset()
    yield sim_line
    for stand in sim_line.stands:
        stand.faults.clear()
        stand.reset()


def endpoint(line, key: str, stand: int = 0) -> str:
    return line.endpoints()["stands"][stand][key]
