"""The simulator's magnetometer channels and temperature chamber, over the real probe protocol and the control socket."""

from __future__ import annotations

import numpy as np
import pytest

from rig.calibration.frames import azimuth_deg, dip_deg, field_vector, gravity_vector, total_field
from rig.probe import open_probe
from rig.sim import SimulatedLine
from rig.sim.control import send
from rig.sim.stand import PROBE_CHANNELS_MAGNETIC
from rig.stand import open_stand

pytestmark = pytest.mark.timeout(60)


@pytest.fixture(scope="module")
def magnetic_line():
    line = SimulatedLine(stands=1, time_scale=50.0, seed=11, magnetometer=True, field_nT=50000.0, dip_deg=60.0)
    line.start()
    yield line
    line.stop()


def _endpoint(line, key):
    return line.endpoints()["stands"][0][key]


def test_a_magnetic_probe_announces_and_streams_bx_by_bz(magnetic_line):
    stand = magnetic_line.stands[0]
    stand.set_chamber(25.0, tau_s=0.0)
    with open_stand(f"modbus-tcp://{_endpoint(magnetic_line, 'modbus_tcp')}") as driver, \
            open_probe(f"socket://{_endpoint(magnetic_line, 'probe_tcp')}", name="mag") as probe:
        assert probe.identify().channels == PROBE_CHANNELS_MAGNETIC
        driver.move_to(30.0, 60.0, 135.0)
        driver.wait_in_position(timeout_s=10, dwell_s=0.02)
        sample = probe.sample(64)
    assert sample.stationary and len(sample.raw[0]) == 7
    inclination, toolface = stand.true_attitude_deg()
    true_field = field_vector(inclination, toolface, stand.true_azimuth_deg(), 50000.0, 60.0)
    expected = stand.probe.magnetometer.forward(np.atleast_2d(true_field), 25.0)[0]
    measured = np.array([sample.channels[c].mean for c in ("bx", "by", "bz")])
    assert np.allclose(measured, expected, atol=6 * stand.probe.field_noise_nT / 8 + 1e-3)
    # the readings' field is the site's: with the true (uncalibrated) sensors inverted, eq. 4 gives the stand's azimuth
    g = stand.probe.truth.correct(np.array(sample.accel_mean()))
    b = stand.probe.magnetometer.correct(measured, 25.0)
    assert abs(azimuth_deg(g, b) - 135.0) < 0.2 and abs(total_field(b) - 50000.0) < 30
    assert abs(dip_deg(g, b) - 60.0) < 0.1


def test_the_chamber_moves_the_probe_temperature_and_its_readings(magnetic_line):
    stand = magnetic_line.stands[0]
    address = magnetic_line.endpoints()["control"]
    reply = send(address, {"cmd": "chamber", "stand": "sim-1", "celsius": 85.0, "tau_s": 0})
    assert reply["chamber"]["sim-1"] == {"chamber_c": 85.0, "probe_temperature_c": 85.0, "thermal_tau_s": 0.0}
    assert stand.chamber_c == 85.0
    now = stand.clock.now_s()
    hot = stand.probe_readings([now])[0]
    assert hot[-1] == pytest.approx(85.0, abs=0.2)
    inclination, toolface = stand.true_attitude_deg(now)
    at_t0 = stand.probe.truth.forward(np.atleast_2d(gravity_vector(inclination, toolface)))[0]
    at_85 = stand.probe.accelerometer_truth.forward(np.atleast_2d(gravity_vector(inclination, toolface)), 85.0)[0]
    assert np.max(np.abs(at_85 - at_t0)) > 1e-3  # a few mg of drift over 60 °C
    assert np.allclose(hot[:3], at_85, atol=5 * stand.probe.noise_g)
    # a thermal lag: the probe approaches the chamber
    stand.chamber_c = 25.0
    send(address, {"cmd": "chamber", "celsius": -10.0, "tau_s": 600.0})
    lagging = send(address, {"cmd": "chamber"})["chamber"]["sim-1"]
    assert lagging["chamber_c"] == -10.0 and lagging["probe_temperature_c"] > 0.0
    assert stand.probe_temperature_c(stand.clock.now_s() + 6000.0) == pytest.approx(-10.0, abs=0.01)
    stand.set_chamber(25.0, tau_s=0.0)
    with pytest.raises(RuntimeError, match="chamber temperature must lie in"):
        send(address, {"cmd": "chamber", "celsius": 400.0})
    with pytest.raises(RuntimeError, match="celsius must be a number"):
        send(address, {"cmd": "chamber", "celsius": "hot"})
    truth = send(address, {"cmd": "truth"})
    assert truth["magnetometer"]["model"] == "mag12" and truth["field"] == {"field_nT": 50000.0, "dip_deg": 60.0}
    assert truth["accelerometer_tempco"]["degree"] == 2


def test_a_line_without_magnetometer_keeps_the_four_channels():
    line = SimulatedLine(stands=1, time_scale=50.0, seed=3)
    stand = line.stands[0]
    assert stand.channels == ["ax", "ay", "az", "temperature_c"]
    assert stand.probe_readings([0.0, 0.01]).shape == (2, 4)
