"""The ASCII stand driver against the simulator on a pty and over TCP, with faults."""

from __future__ import annotations

import pytest
from tests.devices_fixtures import endpoint, sim, sim_line  # noqa: F401

from rig.stand import DeviceTimeout, StandAlarm, open_stand
from rig.stand.commandset import Template, load_command_set

pytestmark = [pytest.mark.timeout(30), pytest.mark.serial]  # wall-clock asserts: run alone (tests/conftest.py)


def ascii_stand(line, **options):
    return open_stand(f"ascii://{endpoint(line, 'ascii')}", name="ascii-1", **options)


def test_templates_format_and_parse_each_other():
    commands = load_command_set()
    line = commands.replies["state"].format(inclination_deg=-12.5, toolface_deg=270, azimuth_deg=0, moving=1,
                                            in_position=0, alarms="limit:toolface")
    assert commands.replies["state"].parse(line) == {"inclination_deg": -12.5, "toolface_deg": 270.0,
                                                     "azimuth_deg": 0.0, "moving": 1, "in_position": 0,
                                                     "alarms": "limit:toolface"}
    assert commands.match_request("MOV 1.0000 2.0000 3.0000") == (
        "move", {"inclination_deg": 1.0, "toolface_deg": 2.0, "azimuth_deg": 3.0})
    assert Template("ERR {code:d} {message}").parse("ERR 4 E-stop active") == {"code": 4, "message": "E-stop active"}
    assert commands.replies["state"].parse("ST garbage") is None


def test_move_and_wait_on_a_pty(sim):
    with ascii_stand(sim) as stand:
        stand.move_to(45.0, 90.0, 10.0)
        state = stand.wait_in_position(timeout_s=5, dwell_s=0.02)
    assert state.inclination_deg == pytest.approx(45.0, abs=0.01)
    assert state.azimuth_deg == pytest.approx(10.0, abs=0.01)


def test_move_and_wait_over_tcp(sim):
    with open_stand(f"ascii+socket://{endpoint(sim, 'ascii_tcp', 1)}", name="ascii-tcp") as stand:
        stand.move_to(-45.0, 180.0)
        assert stand.wait_in_position(timeout_s=5, dwell_s=0).toolface_deg == pytest.approx(180.0, abs=0.01)


def test_a_dropped_and_a_garbled_reply_are_retried(sim):
    with ascii_stand(sim, timeout_s=0.1, retries=2) as stand:
        sim.stands[0].faults.set("drop", 1)
        assert stand.read_state().alarms == []
        sim.stands[0].faults.set("corrupt", 1)
        assert stand.read_state().alarms == []
        assert (sim.stands[0].faults.drop, sim.stands[0].faults.corrupt) == (0, 0)


def test_a_silent_stand_is_a_timeout_naming_it(sim):
    with ascii_stand(sim, timeout_s=0.05, retries=1) as stand:
        sim.stands[0].faults.set("drop_rate", 1.0)
        with pytest.raises(DeviceTimeout, match=r"ascii-1: 'ST\?': no reply after 2 tries"):
            stand.read_state()


def test_a_pulled_cable_is_a_timeout_and_plugging_it_back_recovers(sim):
    with ascii_stand(sim, timeout_s=0.05, retries=1) as stand:
        sim.stands[0].faults.set("stand_disconnect", True)
        with pytest.raises(DeviceTimeout, match=r"ascii-1: 'ST\?': no reply after 2 tries"):
            stand.read_state()
        sim.stands[0].faults.set("stand_disconnect", False)
        assert stand.read_state().alarms == []


def test_a_move_refused_by_estop_is_an_estop_alarm(sim):
    with ascii_stand(sim) as stand:
        sim.stands[0].faults.set("estop", True)
        with pytest.raises(StandAlarm, match="ascii-1: alarm estop") as caught:
            stand.move_to(10.0, 10.0)
        assert caught.value.alarm == "estop"


def test_a_move_outside_the_soft_limits_is_a_limit_alarm_naming_the_axis(sim):
    with ascii_stand(sim) as stand:
        with pytest.raises(StandAlarm) as caught:
            stand.move_to(0.0, 400.0)
        assert (caught.value.alarm, caught.value.axis) == ("limit", "toolface")
        stand.reset_alarms()
        assert stand.read_state().alarms == []
