"""Issue 11, findings 1-3 and the fail-safe rules: E-stop and alarm codes from the map, no reset, no cycling.

A simulated stand serves the shipped example map rig/stand/maps/vendor-int32.toml (unit 7, int32
milli-degrees low word first, targets at 1000+, E-stop as status bit 3, one alarm code register, no reset)
over Modbus TCP; faults are switched through the simulator's control socket, as a test in another process
would, and the runs go through the run engine.
"""

from __future__ import annotations

from contextlib import closing
from datetime import date, timedelta

import pytest

from rig import store
from rig.runner import RunEngine
from rig.runner.engine import MAX_SAME_SUSPENSIONS
from rig.sim import SimulatedLine
from rig.sim.control import send
from rig.stand import StandAlarm, open_stand
from rig.stand.base import NoResetCommand, StandFault
from rig.stand.registermap import MAPS_DIR, load_register_map
from rig.runner.stations import Station, bindings, register_stations
from tests.runner_fixtures import wait_for

pytestmark = pytest.mark.timeout(120)
MAP = "vendor-int32"
OPTIONS = {"time_scale": 50.0, "verification": "verify-smoke", "samples_per_pose": 16, "retry_interval_s": 1.0,
           "retry_interval_max_s": 2.0}


@pytest.fixture(scope="module")
def line():
    with SimulatedLine(stands=1, time_scale=50.0, seed=71, register_map=MAP) as simulated:
        yield simulated


@pytest.fixture(autouse=True)
def clean(line):
    yield
    for stand in line.stands:
        stand.faults.clear()
        stand.reset()


def fault(line, name, value):
    """Switch a fault through the control socket (JSON lines over TCP), as another process would."""
    send(line.endpoints()["control"], {"cmd": "fault", "stand": "sim-1", "fault": name, "value": value})


def url(line) -> str:
    return f"modbus-tcp://{line.endpoints()['stands'][0]['modbus_tcp']}"


def station(line, register_map=MAP, **options) -> Station:
    stand = line.endpoints()["stands"][0]
    record = {"name": "vendor stand", "reference_certificate": "REF-1", "reference_uncertainty_deg": 0.05,
              "reference_due_date": (date.today() + timedelta(days=30)).isoformat()}
    return Station("vendor-1", url(line), f"socket://{stand['probe_tcp']}", record, {"map": register_map, **options})


def engine_for(tmp_path, monkeypatch, chosen: Station) -> RunEngine:
    monkeypatch.setenv("RIG_KEY_DIR", str(tmp_path / "keys"))
    db_path = tmp_path / "alarms.db"
    with closing(store.open_db(db_path)) as db:
        register_stations(db, [chosen])
    return RunEngine(db_path, bindings([chosen]))


def run_state(engine, run_id):
    with closing(store.open_db(engine.db_path)) as db:
        return store.get_run(db, run_id)


def states_of(engine, run_id) -> list[str]:
    with closing(store.open_db(engine.db_path)) as db:
        return [row[0] for row in db.execute("SELECT state FROM run_events WHERE run_id = ? AND kind = 'state' "
                                             "ORDER BY id", [run_id])]


def test_the_example_map_reads_int32_low_word_first_over_modbus_tcp(line):
    register_map = load_register_map(MAP)
    assert register_map.unit_id == 7 and register_map.encode("inclination_deg", 1.5) == [1500, 0]
    assert register_map.encode("inclination_deg", -70.0) == [0xEE90, 0xFFFE]  # -70000: low word, then high word
    with open_stand(url(line), map=MAP) as stand:
        stand.move_to(-70.0, 120.0, 0.0)
        state = stand.wait_in_position(30, 0.01, 0.0)
    assert state.inclination_deg == pytest.approx(-70.0, abs=0.002) and state.alarms == []


def test_an_estop_status_bit_is_an_alarm(line):
    """Finding 1: `estop = 3` under [status_bits] was ignored; with bit 3 alone the run cycled forever."""
    fault(line, "estop", True)
    with open_stand(url(line), map=MAP) as stand:
        state = stand.read_state()
        assert state.alarms == ["estop"]
        stand.move_to(10.0, 0.0)
        with pytest.raises(StandAlarm, match="alarm estop: the E-stop is pressed") as caught:
            stand.wait_in_position(5, 0.01, 0.0)
    assert caught.value.alarm == "estop"


@pytest.mark.parametrize("code, alarm, words", [(2, "overtemperature", "overtemperature"),
                                                (1, "limit", "a soft limit was reached"),
                                                (9, "code 9", "alarm code 9 (a code the register map")])
def test_an_alarm_code_register_names_its_alarm(line, code, alarm, words):
    """Finding 2: the alarms register read as bits made code 2 "alarm unknown"; an unlisted code is "code N"."""
    fault(line, "alarm_code", code)
    with open_stand(url(line), map=MAP) as stand:
        assert stand.read_state().alarms == [alarm]
        stand.move_to(5.0, 0.0)
        with pytest.raises(StandAlarm, match=words.replace("(", r"\(")):
            stand.wait_in_position(5, 0.01, 0.0)


def test_a_stand_without_reset_says_so(line):
    """Finding 3: `reset` was required; `reset = 0` made a reset write 0 to the command register."""
    assert "reset" not in load_register_map(MAP).commands
    with open_stand(url(line), map=MAP) as stand:
        with pytest.raises(NoResetCommand, match="has no reset command"):
            stand.reset_alarms()


def test_the_command_register_is_written_after_the_targets(line, tmp_path):
    """The write order: a command register below the targets (not adjacent) still goes last, so the move
    goes to the new targets, not the old ones."""
    text = (MAPS_DIR / f"{MAP}.toml").read_text().replace('command = { address = 1006', 'command = { address = 900')
    low_command = tmp_path / "command-first.toml"
    low_command.write_text(text)
    line.stands[0].map = load_register_map(low_command)
    try:
        with open_stand(url(line), map=str(low_command)) as stand:
            stand.move_to(12.5, 45.0, 0.0)
            state = stand.wait_in_position(30, 0.01, 0.0)
        assert state.inclination_deg == pytest.approx(12.5, abs=0.002)
    finally:
        line.stands[0].map = load_register_map(MAP)


def test_a_run_fails_at_once_on_an_estop_bit_and_stops_the_stand(line, tmp_path, monkeypatch):
    engine = engine_for(tmp_path, monkeypatch, station(line))
    sim = line.stands[0]
    run_id = engine.start_run("vendor-1", sim.probe.serial, "yan2017-sphere-12", operator="op", options=OPTIONS)
    wait_for(lambda: run_state(engine, run_id)["poses_done"] >= 2, 60, "2 poses")
    stops = sim.stops
    fault(line, "estop", True)
    assert engine.wait(run_id, 30) == "failed"
    run = run_state(engine, run_id)
    assert "the E-stop is pressed" in run["reason"], run["reason"]
    assert "suspended" not in states_of(engine, run_id)  # ended at once: no suspend/resume cycle
    assert sim.stops > stops  # the stand was commanded to stop


def test_a_run_fails_at_once_on_an_alarm_code(line, tmp_path, monkeypatch):
    engine = engine_for(tmp_path, monkeypatch, station(line))
    sim = line.stands[0]
    run_id = engine.start_run("vendor-1", sim.probe.serial, "yan2017-sphere-12", operator="op", options=OPTIONS)
    wait_for(lambda: run_state(engine, run_id)["poses_done"] >= 1, 60, "1 pose")
    fault(line, "alarm_code", 2)
    assert engine.wait(run_id, 30) == "failed"
    assert "overtemperature" in run_state(engine, run_id)["reason"]
    assert "suspended" not in states_of(engine, run_id)


def test_idle_short_of_the_target_is_a_stand_fault_not_a_transient(line, tmp_path, monkeypatch):
    """Finding 1's cycle: an E-stop the map does not name leaves the stand idle, not in position; that used to
    suspend and resume every move_timeout_s forever. Now it fails the run with a stand fault."""
    text = (MAPS_DIR / f"{MAP}.toml").read_text().replace("estop = 3 ", "# estop = 3 ")
    unnamed = tmp_path / "no-estop.toml"
    unnamed.write_text(text)
    assert "estop" not in load_register_map(unnamed).status_bits
    with open_stand(url(line), map=str(unnamed)) as stand:
        fault(line, "estop", True)
        stand.move_to(30.0, 0.0)
        with pytest.raises(StandFault, match="idle, not in position"):
            stand.wait_in_position(0.5, 0.01, 0.0)
        fault(line, "estop", False)
        line.stands[0].reset()
    engine = engine_for(tmp_path, monkeypatch, station(line, str(unnamed)))
    sim = line.stands[0]
    fault(line, "estop", True)
    run_id = engine.start_run("vendor-1", sim.probe.serial, "yan2017-sphere-12", operator="op",
                              options={**OPTIONS, "move_timeout_s": 1.0})
    assert engine.wait(run_id, 30) == "failed"
    assert "idle, not in position" in run_state(engine, run_id)["reason"]
    assert "suspended" not in states_of(engine, run_id)


def test_a_suspension_that_repeats_unchanged_fails_the_run(tmp_path, monkeypatch):
    """A cause that comes back unchanged MAX_SAME_SUSPENSIONS times with no pose measured fails the run: here a
    move timeout much shorter than the first move on a slow stand (it is moving at every timeout)."""
    with SimulatedLine(stands=1, time_scale=0.2, seed=72, register_map=MAP) as slow:  # the first move takes 16 s
        engine = engine_for(tmp_path, monkeypatch, station(slow))
        sim = slow.stands[0]
        run_id = engine.start_run("vendor-1", sim.probe.serial, "yan2017-sphere-12", operator="op",
                                  options={**OPTIONS, "time_scale": 20.0, "move_timeout_s": 0.05})
        assert engine.wait(run_id, 60) == "failed"
        run = run_state(engine, run_id)
        assert f"the same fault stopped the run {MAX_SAME_SUSPENSIONS} times in a row" in run["reason"], run["reason"]
        # the 5th suspension fails the run instead (on a loaded machine another fault may come in between)
        assert states_of(engine, run_id).count("suspended") >= MAX_SAME_SUSPENSIONS - 1
        assert run["poses_done"] == 0


def test_the_documented_example_map_is_the_shipped_one():
    """docs/protocols.md shows the int32 low-word-first, alarm-code example: it must load and say what the file says."""
    import re
    import tomllib
    from pathlib import Path

    from rig.stand.registermap import parse_register_map

    text = (Path(__file__).resolve().parents[1] / "docs" / "protocols.md").read_text()
    block = re.search(r"### Writing another map.*?```toml\n(.*?)```", text, re.S).group(1)
    documented, shipped = parse_register_map(tomllib.loads(block), "docs"), load_register_map(MAP)
    assert documented.word_order == "little" and documented.unit_id == 7
    assert {n: (f.address, f.type, f.scale) for n, f in documented.fields.items()} == \
        {n: (f.address, f.type, f.scale) for n, f in shipped.fields.items()}
    assert (documented.status_bits, documented.alarm_codes, documented.commands) == \
        (shipped.status_bits, shipped.alarm_codes, shipped.commands)


def test_an_unlisted_alarm_code_reaches_an_ascii_driver_too(line):
    """The simulator's ASCII side sends an alarm name without spaces (`code_9`): the line stays parseable."""
    from rig.stand import open_stand as open_any

    fault(line, "alarm_code", 9)
    with open_any(f"ascii://{line.endpoints()['stands'][0]['ascii']}") as stand:
        assert stand.read_state().alarms == ["code_9"]
        with pytest.raises(StandAlarm, match=r"alarm code 9 \(a code the register map"):
            stand.move_to(5.0, 0.0)
            stand.wait_in_position(5, 0.01, 0.0)


def test_an_estop_while_suspended_ends_the_run_at_once(line, tmp_path, monkeypatch):
    """Suspended because the probe is away: an E-stop meanwhile fails the run at the next try, naming it."""
    engine = engine_for(tmp_path, monkeypatch, station(line))
    sim = line.stands[0]
    run_id = engine.start_run("vendor-1", sim.probe.serial, "yan2017-sphere-12", operator="op", options=OPTIONS)
    wait_for(lambda: run_state(engine, run_id)["poses_done"] >= 1, 60, "1 pose")
    fault(line, "probe_disconnect", True)
    wait_for(lambda: run_state(engine, run_id)["state"] == "suspended", 30, "the run to suspend")
    fault(line, "estop", True)
    assert engine.wait(run_id, 30) == "failed"
    assert "the E-stop is pressed" in run_state(engine, run_id)["reason"]
