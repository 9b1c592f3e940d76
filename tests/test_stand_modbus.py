"""The Modbus stand driver against the simulator over real TCP loopback and RTU on ptys, with faults."""

from __future__ import annotations

import threading
import time

import pytest
from tests.devices_fixtures import TIME_SCALE, endpoint, sim, sim_line  # noqa: F401

from rig.sim import SimulatedLine
from rig.stand import DeviceTimeout, LinkLost, StandAlarm, open_stand

pytestmark = [pytest.mark.timeout(30), pytest.mark.serial]  # wall-clock asserts: run alone (tests/conftest.py)


def tcp_stand(line, stand=0, **options):
    return open_stand(f"modbus-tcp://{endpoint(line, 'modbus_tcp', stand)}", name=f"stand-{stand + 1}", **options)


def test_move_and_wait_in_position_over_tcp(sim):
    with tcp_stand(sim) as stand:
        stand.move_to(-30.0, 120.0, 45.0)
        state = stand.wait_in_position(timeout_s=5, tolerance_deg=0.01, dwell_s=0.02)
    assert state.in_position and not state.moving and state.alarms == []
    assert state.inclination_deg == pytest.approx(-30.0, abs=0.01)
    assert state.toolface_deg == pytest.approx(120.0, abs=0.01)
    assert state.azimuth_deg == pytest.approx(45.0, abs=0.01)


def test_readings_while_moving_say_moving(sim):
    with tcp_stand(sim) as stand:
        stand.move_to(80.0, 0.0)
        state = stand.read_state()
        assert state.moving and not state.in_position
        stand.wait_in_position(timeout_s=5, dwell_s=0)


def test_move_and_wait_over_rtu_pty(sim):
    with open_stand(f"modbus-rtu://{endpoint(sim, 'modbus_rtu', 1)}?baud=19200&unit=1", name="rtu") as stand:
        stand.move_to(10.0, 200.0)
        state = stand.wait_in_position(timeout_s=5, dwell_s=0.02)
    assert state.toolface_deg == pytest.approx(200.0, abs=0.01)


def test_two_stands_on_one_rtu_bus_in_parallel_and_a_silent_one_costs_the_other_nothing(sim):
    bus = sim.endpoints()["modbus_rtu_bus"]
    first = open_stand(f"modbus-rtu://{bus}?unit=1", name="bus-1", timeout_s=0.1, retries=1)
    second = open_stand(f"modbus-rtu://{bus}?unit=2", name="bus-2", timeout_s=0.1, retries=1)
    assert first.link is second.link  # one owner per port
    sim.stands[0].faults.set("drop_rate", 1.0)
    errors: list[Exception] = []
    results = []

    def run_second():
        try:
            second.move_to(-20.0, 40.0)
            results.append(second.wait_in_position(timeout_s=8, dwell_s=0))
        except Exception as error:  # pragma: no cover - reported below
            errors.append(error)

    thread = threading.Thread(target=run_second)
    thread.start()
    for _ in range(3):
        with pytest.raises(DeviceTimeout, match="bus-1"):
            first.read_state()
    thread.join(10)
    assert not errors and results and results[0].inclination_deg == pytest.approx(-20.0, abs=0.01)
    sim.stands[0].faults.clear()
    assert first.read_state().alarms == []  # the link recovered for unit 1 as well
    first.close()


def test_sixteen_stands_in_parallel_threads():
    with SimulatedLine(stands=16, time_scale=TIME_SCALE, seed=3) as line:
        stands = [tcp_stand(line, k) for k in range(16)]
        done = []

        def run(stand, k):
            stand.move_to(-80.0 + 10 * k, 20.0 * k)
            done.append(stand.wait_in_position(timeout_s=10, dwell_s=0.02))

        threads = [threading.Thread(target=run, args=(s, k)) for k, s in enumerate(stands)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(15)
        assert len(done) == 16
        for stand in stands:
            stand.close()


# ---- faults: each one ends in a retry that succeeds or a clear error, never a hang ----------------------

def test_one_dropped_reply_is_retried(sim):
    with tcp_stand(sim, timeout_s=0.1, retries=2) as stand:
        sim.stands[0].faults.set("drop", 1)
        assert stand.read_state().alarms == []
        assert sim.stands[0].faults.drop == 0


def test_one_corrupt_tcp_reply_is_retried(sim):
    with tcp_stand(sim, timeout_s=0.1, retries=2) as stand:
        sim.stands[0].faults.set("corrupt", 1)
        assert stand.read_state().alarms == []
        assert sim.stands[0].faults.corrupt == 0


def test_one_corrupt_rtu_reply_is_retried(sim):
    with open_stand(f"modbus-rtu://{endpoint(sim, 'modbus_rtu')}", name="rtu", timeout_s=0.1, retries=2) as stand:
        sim.stands[0].faults.set("corrupt", 1)
        assert stand.read_state().alarms == []
        assert sim.stands[0].faults.corrupt == 0


def test_a_silent_stand_is_a_timeout_naming_it_within_the_bound(sim):
    with tcp_stand(sim, timeout_s=0.1, retries=2) as stand:
        sim.stands[0].faults.set("drop_rate", 1.0)
        started = time.monotonic()
        with pytest.raises(DeviceTimeout, match=r"stand-1: read .* 3 tries"):
            stand.read_state()
        assert time.monotonic() - started < 1.0


def test_replies_later_than_the_timeout_are_a_timeout(sim):
    with tcp_stand(sim, timeout_s=0.05, retries=1) as stand:
        sim.stands[0].faults.set("delay_s", 0.2)
        with pytest.raises(DeviceTimeout, match="stand-1"):
            stand.read_state()
        sim.stands[0].faults.set("delay_s", 0.0)
        time.sleep(0.25)  # let the late replies arrive and be discarded
        assert stand.read_state().alarms == []


def test_estop_is_an_alarm_naming_the_stand(sim):
    with tcp_stand(sim) as stand:
        stand.move_to(60.0, 0.0)
        sim.stands[0].faults.set("estop", True)
        with pytest.raises(StandAlarm, match="stand-1: alarm estop") as caught:
            stand.wait_in_position(timeout_s=5)
        assert caught.value.alarm == "estop" and caught.value.axis is None
        assert not stand.read_state().moving  # the axes halted
        sim.stands[0].faults.set("estop", False)
        stand.reset_alarms()
        assert stand.read_state().alarms == []


def test_a_target_outside_the_soft_limits_is_a_limit_alarm_on_that_axis(sim):
    with tcp_stand(sim) as stand:
        stand.move_to(95.0, 10.0)
        with pytest.raises(StandAlarm, match="limit on axis inclination") as caught:
            stand.wait_in_position(timeout_s=5)
        assert (caught.value.alarm, caught.value.axis) == ("limit", "inclination")


def test_a_stalled_axis_ends_in_a_stall_alarm_naming_it(sim):
    with tcp_stand(sim) as stand:
        sim.stands[0].faults.set("stall", "toolface")
        stand.move_to(0.0, 300.0)
        with pytest.raises(StandAlarm) as caught:
            stand.wait_in_position(timeout_s=5)
        assert (caught.value.alarm, caught.value.axis) == ("stall", "toolface")


def test_a_stalled_axis_with_a_short_wait_is_a_timeout_naming_the_axis():
    # At real speed (time scale 1) the stall alarm comes 0.5 s after the move: the 5 ms wait ends well before it.
    # (At the module's time scale 50 it came after 10 ms, and a busy CI machine's first poll was sometimes later.)
    with SimulatedLine(stands=1, time_scale=1.0) as line, tcp_stand(line) as stand:
        line.stands[0].faults.set("stall", "azimuth")
        stand.move_to(0.0, 0.0, 90.0)
        with pytest.raises(DeviceTimeout, match=r"not in position after 0.005 s: azimuth at"):
            stand.wait_in_position(timeout_s=0.005)


def test_following_error_alarm(sim):
    with tcp_stand(sim) as stand:
        stand.move_to(5.0, 5.0)
        sim.stands[0].faults.set("following_error", "inclination")
        with pytest.raises(StandAlarm, match="following_error on axis inclination"):
            stand.wait_in_position(timeout_s=5)


def test_stop_halts_short_of_the_target(sim):
    with tcp_stand(sim) as stand:
        stand.move_to(-90.0, 0.0)
        stand.wait_in_position(timeout_s=5, dwell_s=0)
        stand.move_to(90.0, 0.0)
        time.sleep(0.02)
        stand.stop()
        state = stand.read_state()
        assert not state.moving and -90.0 < state.inclination_deg < 90.0


def test_home_returns_to_zero(sim):
    with tcp_stand(sim) as stand:
        stand.move_to(30.0, 30.0, 30.0)
        stand.wait_in_position(timeout_s=5, dwell_s=0)
        stand.home()
        state = stand.wait_in_position(timeout_s=5, dwell_s=0)
        assert state.inclination_deg == pytest.approx(0.0, abs=0.01)


def test_a_closed_port_is_link_lost_at_once():
    line = SimulatedLine(stands=1, time_scale=TIME_SCALE).start()
    address = endpoint(line, "modbus_tcp")
    line.stop()
    stand = open_stand(f"modbus-tcp://{address}", name="gone", timeout_s=0.1, retries=1)
    started = time.monotonic()
    with pytest.raises(LinkLost, match="gone: .*cannot connect"):
        stand.read_state()
    assert time.monotonic() - started < 1.0


def test_the_driver_reconnects_after_the_server_restarts_on_the_same_port():
    line = SimulatedLine(stands=1, time_scale=TIME_SCALE).start()
    port = int(endpoint(line, "modbus_tcp").rsplit(":", 1)[1])
    stand = open_stand(f"modbus-tcp://127.0.0.1:{port}", name="restart", timeout_s=0.1, retries=1)
    assert stand.read_state().alarms == []
    line.stop()
    with pytest.raises((LinkLost, DeviceTimeout)):
        stand.read_state()
    with SimulatedLine(stands=1, modbus_port=port, time_scale=TIME_SCALE):
        assert stand.read_state().alarms == []
    stand.close()


@pytest.mark.parametrize("protocol", ["modbus_tcp", "modbus_rtu"])
def test_a_pulled_cable_is_a_bounded_error_naming_the_stand_and_plugging_it_back_recovers(sim, protocol):
    url = (f"modbus-tcp://{endpoint(sim, 'modbus_tcp')}" if protocol == "modbus_tcp"
           else f"modbus-rtu://{endpoint(sim, 'modbus_rtu', 0)}?baud=19200&unit=1")
    stand = open_stand(url, name="pulled", timeout_s=0.1, retries=1)
    try:
        assert stand.read_state().alarms == []
        sim.stands[0].faults.set("stand_disconnect", True)
        started = time.monotonic()
        with pytest.raises((LinkLost, DeviceTimeout), match="pulled"):
            stand.read_state()
        assert time.monotonic() - started < 2.0  # 2 tries of 0.1 s, reconnects included
        with pytest.raises((LinkLost, DeviceTimeout)):  # and it stays out while unplugged
            stand.read_state()
        sim.stands[0].faults.set("stand_disconnect", False)
        assert stand.read_state().alarms == []
    finally:
        stand.close()
