"""The serial probe driver against the simulated probe on a pty and over TCP: statistics, settle, faults."""

from __future__ import annotations

import numpy as np
import pytest
from tests.devices_fixtures import endpoint, sim, sim_line  # noqa: F401
from hypothesis import given
from hypothesis import strategies as st

from rig.calibration.frames import gravity_vector
from rig.probe import DeviceTimeout, LinkLost, open_probe, summarise
from rig.probe import frames
from rig.stand import open_stand

pytestmark = [pytest.mark.timeout(30), pytest.mark.serial]  # wall-clock asserts: run alone (tests/conftest.py)


def pty_probe(line, **options):
    return open_probe(f"serial://{endpoint(line, 'probe')}", name="probe-1", **options)


def tcp_probe(line, **options):
    return open_probe(f"socket://{endpoint(line, 'probe_tcp')}", name="probe-tcp", **options)


@given(st.lists(st.floats(-2, 2, allow_nan=False), min_size=3, max_size=3), st.integers(0, 10**6))
def test_data_frames_round_trip(values, sequence):
    line = frames.encode_data(sequence, ["ax", "ay", "az"], values)
    decoded_sequence, decoded = frames.decode_data(frames.decode(line), 3)
    assert decoded_sequence == sequence
    assert decoded == pytest.approx(values, abs=1e-6)


def test_a_changed_character_fails_the_checksum_and_a_cut_frame_is_malformed():
    line = frames.encode_data(3, ["ax", "ay", "az"], [0.1, -0.2, 0.97])
    with pytest.raises(frames.FrameError) as caught:
        frames.decode(line.replace("0.1", "0.2", 1))
    assert caught.value.kind == "checksum"
    with pytest.raises(frames.FrameError) as caught:
        frames.decode(line[:12])
    assert caught.value.kind == "malformed"


def test_identify_on_pty_and_tcp(sim):
    for probe in (pty_probe(sim), tcp_probe(sim)):
        with probe:
            identity = probe.identify()
        assert identity.serial == sim.stands[0].probe.serial
        assert identity.channels == ["ax", "ay", "az", "temperature_c"]


def test_a_settled_sample_matches_the_probe_model_at_the_stands_actual_pose(sim):
    simulated = sim.stands[0]
    with open_stand(f"modbus-tcp://{endpoint(sim, 'modbus_tcp')}") as stand, pty_probe(sim) as probe:
        stand.move_to(30.0, 60.0)
        stand.wait_in_position(timeout_s=5, dwell_s=0.02)
        first = probe.sample(128)
        second = probe.sample(128)
    assert first.stationary and first.rejected == {"checksum": 0, "malformed": 0, "timeout": 0}
    assert first.channels["ax"].count == 128 and len(first.raw) == 128 and len(first.raw[0]) == 4
    inclination, toolface = simulated.true_attitude_deg()
    expected = simulated.probe.truth.forward(np.atleast_2d(gravity_vector(inclination, toolface)))[0]
    noise = simulated.probe.noise_g / np.sqrt(128)
    assert np.allclose(first.accel_mean(), expected, atol=6 * noise)
    assert np.allclose(first.accel_mean(), second.accel_mean(), atol=8 * noise)  # one pose, one gravity
    assert first.channels["ax"].std == pytest.approx(simulated.probe.noise_g, rel=0.3)
    assert 20 < first.channels["temperature_c"].mean < 30


def test_a_sample_while_the_stand_moves_is_not_stationary(sim):
    with open_stand(f"modbus-tcp://{endpoint(sim, 'modbus_tcp')}") as stand, tcp_probe(sim) as probe:
        stand.move_to(-90.0, 0.0)
        stand.wait_in_position(timeout_s=5, dwell_s=0)
        stand.move_to(90.0, 0.0)
        moving = probe.sample(64)
        stand.wait_in_position(timeout_s=5, dwell_s=0)
    assert not moving.stationary and moving.drift_g > 0.01


def test_corrupt_frames_are_counted_rejected_and_replaced(sim):
    sim.stands[0].faults.set("probe_corrupt", 4)
    with pty_probe(sim) as probe:
        sample = probe.sample(32)
    assert sample.rejected == {"checksum": 2, "malformed": 2, "timeout": 0}
    assert sample.channels["ax"].count == 32 and len(sample.raw) == 32
    assert sample.stationary  # nothing garbled was averaged in


def test_a_silent_probe_on_a_pty_is_a_timeout(sim):
    sim.stands[0].faults.set("probe_disconnect", True)
    with pty_probe(sim, timeout_s=0.1) as probe:
        with pytest.raises(DeviceTimeout, match="probe-1: ID request"):
            probe.identify()
    sim.stands[0].faults.set("probe_disconnect", False)
    with pty_probe(sim) as probe:
        assert probe.sample(8).channels["az"].count == 8


def test_a_disconnected_probe_on_tcp_is_link_lost_and_recovers(sim):
    probe = tcp_probe(sim, timeout_s=0.2)
    probe.identify()
    sim.stands[0].faults.set("probe_disconnect", True)
    with pytest.raises((LinkLost, DeviceTimeout), match="probe-tcp"):
        probe.sample(16)
    sim.stands[0].faults.set("probe_disconnect", False)
    assert probe.sample(16).channels["ax"].count == 16
    probe.close()


def test_a_probe_whose_every_frame_is_garbled_is_a_timeout_with_the_tally(sim):
    sim.stands[0].faults.set("probe_corrupt_rate", 1.0)
    with pty_probe(sim, timeout_s=0.2) as probe:
        with pytest.raises(DeviceTimeout, match=r"got 0 of 16 good readings in 3 requests \(rejected: checksum"):
            probe.sample(16)


def test_summarise_spread_and_drift():
    rng = np.random.default_rng(1)
    still = rng.normal(0, 3e-4, (60, 3)) + [0, 0, 1]
    assert summarise(["ax", "ay", "az"], still.tolist(), {}).stationary
    ramp = still + np.linspace(0, 0.01, 60)[:, None]
    swinging = summarise(["ax", "ay", "az"], ramp.tolist(), {})
    assert not swinging.stationary and swinging.drift_g == pytest.approx(0.0067, abs=0.001)


@pytest.mark.timeout(20)
@pytest.mark.parametrize("rate", ["fast", "1e-300", "nan", "-5", "inf"])
def test_an_identity_with_an_absurd_sample_rate_is_a_device_error(rate):
    """A peer on loopback TCP that answers ?ID with a bad rate field: refused by name, never a hang."""
    import socket
    import threading

    from rig.probe import frames, open_probe
    from rig.transport.errors import DeviceError

    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]

    def answer_once():
        connection, _ = server.accept()
        with connection:
            connection.recv(1024)
            connection.sendall(frames.encode("ID", "P1", "fw", "ax;ay;az", rate).encode() + frames.TERMINATOR)
            connection.recv(1024)

    thread = threading.Thread(target=answer_once, daemon=True)
    thread.start()
    probe = open_probe(f"socket://127.0.0.1:{port}")
    try:
        with pytest.raises(DeviceError, match="sample rate"):
            probe.identify()
    finally:
        probe.close()
        server.close()
        thread.join(5)
