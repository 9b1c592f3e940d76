"""The simulator: physics, endpoints, `rig sim` as a process with its control socket, and mbpoll as an outside master."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from tests.devices_fixtures import endpoint, needs_mbpoll, sim, sim_line  # noqa: F401

from rig.sim import SimulatedLine, parse_fault_option, send
from rig.sim.physics import IN_POSITION_WINDOW_DEG, AxisLimits, AxisMotion
from rig.stand import StandAlarm, open_stand

pytestmark = pytest.mark.timeout(30)


def test_an_axis_accelerates_cruises_overshoots_and_settles():
    axis = AxisMotion("inclination", AxisLimits(-90, 90, speed_deg_s=20, accel_deg_s2=40))
    axis.command(90.0, now_s=0.0)
    assert axis.duration_s == pytest.approx(90 / 20 + 20 / 40)
    assert axis.position_deg(0.25) == pytest.approx(0.5 * 40 * 0.25**2)
    assert axis.moving(2.0) and not axis.settled(2.0)
    after = [axis.position_deg(axis.duration_s + dt) for dt in (0.02, 0.04, 0.06)]
    assert max(after) > 90.0 + IN_POSITION_WINDOW_DEG  # a little overshoot
    assert axis.settled(axis.duration_s + 1.0)
    assert abs(axis.position_deg(axis.duration_s + 1.0) - 90.0) < IN_POSITION_WINDOW_DEG


def test_fault_options_parse():
    assert parse_fault_option("sim-1:estop") == ("sim-1", "estop", "1")
    assert parse_fault_option("2:delay_s=0.3") == ("2", "delay_s", "0.3")
    assert parse_fault_option("drop_rate=0.1") == (None, "drop_rate", "0.1")
    with pytest.raises(ValueError, match="unknown fault 'explode'"):
        parse_fault_option("explode")


def test_endpoints_have_every_key(sim):
    endpoints = sim.endpoints()
    assert set(endpoints["stands"][0]) >= {"id", "modbus_tcp", "modbus_rtu", "ascii", "probe", "probe_tcp",
                                           "probe_serial"}
    assert [s["id"] for s in endpoints["stands"]] == ["sim-1", "sim-2"]
    assert endpoints["control"].startswith("127.0.0.1:")
    for path_key in ("modbus_rtu", "ascii", "probe"):
        assert os.path.exists(endpoint(sim, path_key))


def test_the_pose_error_is_fixed_per_move_and_of_tx3s_size(sim):
    stand = sim.stands[1]
    errors = []
    for k in range(20):
        stand.move(float(k), 0.0, 0.0)
        errors.append(stand.pose_error_deg)
        assert stand.pose_error_deg == errors[-1]
    assert all(abs(e) < 0.15 for pair in errors for e in pair)
    assert len({pair for pair in errors}) == 20


@pytest.mark.serial  # binds a range of fixed ports that another worker could take: runs alone (tests/conftest.py)
def test_consecutive_ports_and_a_clean_stop_that_frees_them():
    first = SimulatedLine(stands=3, time_scale=50.0).start()
    base = int(endpoint(first, "modbus_tcp").rsplit(":", 1)[1])
    first.stop()
    with SimulatedLine(stands=3, modbus_port=base, time_scale=50.0) as line:
        ports = [int(s["modbus_tcp"].rsplit(":", 1)[1]) for s in line.endpoints()["stands"]]
        probe_ports = [int(s["probe_tcp"].rsplit(":", 1)[1]) for s in line.endpoints()["stands"]]
    assert ports == [base, base + 1, base + 2]
    assert probe_ports == [base + 10, base + 11, base + 12]
    with SimulatedLine(stands=1, modbus_port=base, time_scale=50.0):  # the port is free again
        pass


def test_a_busy_port_fails_start_with_the_reason():
    with SimulatedLine(stands=1, time_scale=50.0) as line:
        port = int(endpoint(line, "modbus_tcp").rsplit(":", 1)[1])
        with pytest.raises(OSError):
            SimulatedLine(stands=1, modbus_port=port).start()


def test_the_control_socket_switches_faults_in_process(sim):
    address = sim.endpoints()["control"]
    assert send(address, {"cmd": "ping"})["ok"]
    send(address, {"cmd": "fault", "stand": "sim-2", "fault": "estop", "value": True})
    assert sim.stands[1].faults.estop and not sim.stands[0].faults.estop
    assert send(address, {"cmd": "state", "stand": 2})["state"]["alarms"] == ["estop"]
    send(address, {"cmd": "clear", "stand": "sim-2"})
    assert send(address, {"cmd": "state", "stand": "sim-2"})["state"]["alarms"] == []
    truth = send(address, {"cmd": "truth", "stand": "sim-1"})
    assert truth["serial"] == sim.stands[0].probe.serial and "coefficients" in json.dumps(truth["truth"])
    with pytest.raises(RuntimeError, match="unknown fault"):
        send(address, {"cmd": "fault", "stand": "sim-1", "fault": "explode"})
    with pytest.raises(RuntimeError, match="no stand 'sim-9'"):
        send(address, {"cmd": "state", "stand": "sim-9"})


@pytest.mark.timeout(40)
def test_rig_sim_process_prints_endpoints_takes_faults_and_ends_cleanly_on_sigterm():
    process = subprocess.Popen([sys.executable, "-m", "rig.cli.main", "sim", "--stands", "2", "--modbus-port", "0",
                                "--time-scale", "50", "--fault", "sim-2:estop"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = process.stdout.readline()
        endpoints = json.loads(line)
        assert [s["id"] for s in endpoints["stands"]] == ["sim-1", "sim-2"]
        second = open_stand(f"modbus-tcp://{endpoints['stands'][1]['modbus_tcp']}", name="p2")
        assert second.read_state().alarms == ["estop"]  # the start-up fault
        first = open_stand(f"modbus-tcp://{endpoints['stands'][0]['modbus_tcp']}", name="p1")
        send(endpoints["control"], {"cmd": "fault", "stand": "sim-1", "fault": "stall", "value": "inclination"})
        first.move_to(45.0, 0.0)
        with pytest.raises(StandAlarm, match="stall on axis inclination"):
            first.wait_in_position(timeout_s=5)
        first.close()
        second.close()
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 0
        assert "rig sim: stopped" in process.stderr.read()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(5)


@pytest.mark.timeout(20)
def test_rig_sim_ends_cleanly_on_sigint():
    process = subprocess.Popen([sys.executable, "-m", "rig.cli.main", "sim", "--modbus-port", "0"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        json.loads(process.stdout.readline())
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=10) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(5)


# ---- mbpoll: an independent Modbus master reads and writes what docs/protocols.md says ----------------

def mbpoll(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["mbpoll", *args], capture_output=True, text=True, timeout=10)


def mbpoll_values(output: str) -> dict[int, str]:
    values = {}
    for text in output.splitlines():
        if text.startswith("[") and "]:" in text:
            reference, value = text.split("]:", 1)
            values[int(reference[1:])] = value.strip()
    return values


@needs_mbpoll
def test_mbpoll_writes_targets_and_a_move_command_and_reads_the_pose_over_tcp(sim):
    port = endpoint(sim, "modbus_tcp").rsplit(":", 1)[1]
    tcp = ["-m", "tcp", "-a", "1", "-1", "-p", port]
    assert mbpoll(*tcp, "-t", "4:float", "-B", "-r", "11", "127.0.0.1", "12.5", "33.25", "7").returncode == 0
    assert mbpoll(*tcp, "-t", "4", "-r", "17", "127.0.0.1", "1").returncode == 0  # command 1 = move
    stand = sim.stands[0]
    assert stand.targets == {"inclination": 12.5, "toolface": 33.25, "azimuth": 7.0}
    deadline = time.monotonic() + 5
    while not stand.status()["in_position"] and time.monotonic() < deadline:
        time.sleep(0.02)
    floats = mbpoll(*tcp, "-t", "4:float", "-B", "-r", "3", "-c", "3", "127.0.0.1")
    assert floats.returncode == 0, floats.stderr
    values = {k: float(v) for k, v in mbpoll_values(floats.stdout).items()}
    assert values[3] == pytest.approx(12.5, abs=0.01) and values[5] == pytest.approx(33.25, abs=0.01)
    status = mbpoll_values(mbpoll(*tcp, "-t", "4", "-r", "1", "-c", "2", "127.0.0.1").stdout)
    assert int(status[1]) & 0b10 and int(status[2]) == 0  # in_position, no alarm
    model = mbpoll_values(mbpoll(*tcp, "-t", "4:hex", "-r", "31", "127.0.0.1").stdout)
    assert model[31].lower() == "0x3353"


@needs_mbpoll
def test_mbpoll_reads_alarm_bits_and_gets_an_exception_off_the_map(sim):
    port = endpoint(sim, "modbus_tcp").rsplit(":", 1)[1]
    sim.stands[0].faults.set("estop", True)
    alarms = mbpoll_values(mbpoll("-m", "tcp", "-a", "1", "-1", "-p", port, "-t", "4", "-r", "2", "127.0.0.1").stdout)
    assert int(alarms[2]) == 1  # bit 0: estop
    off_map = mbpoll("-m", "tcp", "-a", "1", "-1", "-p", port, "-t", "4", "-r", "200", "127.0.0.1")
    assert off_map.returncode != 0 and "Illegal data address" in off_map.stdout + off_map.stderr


@needs_mbpoll
def test_mbpoll_over_rtu_on_the_pty_and_silence_for_another_unit(sim):
    path = endpoint(sim, "modbus_rtu")
    sim.stands[0].move(-20.0, 0.0, 0.0)
    time.sleep(0.2)
    rtu = ["-m", "rtu", "-b", "19200", "-P", "none", "-1"]
    reply = mbpoll(*rtu, "-a", "1", "-t", "4:float", "-B", "-r", "11", "-c", "1", path)
    assert reply.returncode == 0, reply.stdout + reply.stderr
    assert float(mbpoll_values(reply.stdout)[11]) == pytest.approx(-20.0)
    silent = mbpoll(*rtu, "-a", "9", "-o", "0.2", "-t", "4", "-r", "1", path)
    assert silent.returncode != 0 and "timed out" in (silent.stdout + silent.stderr).lower()
