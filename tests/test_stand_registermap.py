"""Register maps as data: encoding, validation, and the driver against a second map given only by a file."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig.sim import SimulatedLine
from rig.stand import open_stand
from rig.stand.registermap import RegisterMapError, load_register_map, parse_register_map

pytestmark = pytest.mark.timeout(30)

#: Another vendor's layout: inputs at 100+, commands at 200+, positions as int32 millidegrees,
#: targets as float32, both with the low word first; the command register before the targets.
SECOND_MAP = """
[device]
name = "other-vendor"
unit = 7
word_order = "little"
byte_order = "big"

[registers]
command = { address = 200, type = "uint16", access = "rw" }
target_inclination_deg = { address = 201, type = "float32", access = "rw" }
target_toolface_deg = { address = 203, type = "float32", access = "rw" }
target_azimuth_deg = { address = 205, type = "float32", access = "rw" }
inclination_deg = { address = 100, type = "int32", scale = 1000.0 }
toolface_deg = { address = 102, type = "int32", scale = 1000.0 }
azimuth_deg = { address = 104, type = "int32", scale = 1000.0 }
alarms = { address = 110, type = "uint16" }
status = { address = 111, type = "uint16" }

[status_bits]
in_position = 0
moving = 5
alarm = 7

[alarm_bits]
estop = 15
"limit:inclination" = 0
"limit:toolface" = 1
"limit:azimuth" = 2
"stall:toolface" = 9

[commands]
move = 10
stop = 20
home = 30
reset = 99
"""


@given(st.sampled_from(["big", "little"]), st.sampled_from(["big", "little"]),
       st.sampled_from(["float32", "int32", "int16", "uint32", "uint16"]), st.floats(-300, 300))
def test_every_type_and_order_round_trips(word_order, byte_order, kind, value):
    scale = 1.0 if kind == "float32" else 100.0
    if kind.startswith("uint"):
        value = abs(value)
    data = {"device": {"word_order": word_order, "byte_order": byte_order},
            "registers": {name: {"address": 10 * i, "type": kind, "scale": scale}
                          for i, name in enumerate(["status", "alarms", "inclination_deg", "toolface_deg",
                                                    "azimuth_deg", "target_inclination_deg",
                                                    "target_toolface_deg", "target_azimuth_deg", "command"])},
            "status_bits": {"moving": 0, "in_position": 1},
            "commands": {"move": 1, "stop": 2, "home": 3, "reset": 4}}
    register_map = parse_register_map(data)
    decoded = register_map.decode("inclination_deg", register_map.encode("inclination_deg", value))
    assert decoded == pytest.approx(value, abs=0.006 if kind != "float32" else max(abs(value) * 1e-6, 1e-30))


def test_the_default_map_puts_big_word_order_floats_where_the_docs_say():
    register_map = load_register_map("tx3s")
    assert register_map.fields["inclination_deg"].address == 2
    assert register_map.encode("inclination_deg", 1.0) == [0x3F80, 0x0000]
    assert register_map.read_blocks(["status", "alarms", "inclination_deg", "toolface_deg", "azimuth_deg"]) == [(0, 8)]


def test_swapped_word_order_swaps_the_registers(tmp_path):
    path = tmp_path / "other.toml"
    path.write_text(SECOND_MAP)
    register_map = load_register_map(path)
    assert register_map.encode("target_inclination_deg", 1.0) == [0x0000, 0x3F80]


@pytest.mark.parametrize("change, message", [
    (lambda d: d["registers"].pop("command"), "registers command are missing"),
    (lambda d: d["registers"]["status"].update(type="int64"), "type 'int64' is not one of"),
    (lambda d: d["registers"]["alarms"].update(address=1), "overlap at 1"),
    (lambda d: d["device"].update(word_order="middle"), "word_order must be"),
    (lambda d: d["commands"].pop("stop"), "commands stop are missing"),
])
def test_a_wrong_map_says_what_is_wrong(change, message):
    import tomllib
    data = tomllib.loads(SECOND_MAP)
    data["registers"]["status"]["address"] = 0
    data["registers"]["alarms"]["address"] = 110
    if "overlap" in message:
        data["registers"]["status"]["address"] = 1
    change(data)
    with pytest.raises(RegisterMapError, match=message):
        parse_register_map(data, "other.toml")


def test_an_unknown_map_name_lists_the_shipped_ones():
    with pytest.raises(RegisterMapError, match="shipped maps: tx3s"):
        load_register_map("nonesuch")


def test_the_driver_runs_a_stand_with_a_second_map_given_only_by_a_file(tmp_path):
    path = tmp_path / "other.toml"
    path.write_text(SECOND_MAP)
    with SimulatedLine(stands=1, time_scale=50.0, register_map=str(path)) as line:
        address = line.endpoints()["stands"][0]["modbus_tcp"]
        with open_stand(f"modbus-tcp://{address}?map={path}", name="other") as stand:
            assert stand.unit_id == 7
            stand.move_to(-33.5, 250.25, 12.0)
            state = stand.wait_in_position(timeout_s=5, dwell_s=0.02)
            assert state.inclination_deg == pytest.approx(-33.5, abs=0.01)
            assert state.toolface_deg == pytest.approx(250.25, abs=0.01)
            assert line.stands[0].targets["toolface"] == pytest.approx(250.25)
            line.stands[0].faults.set("stall", "toolface")
            stand.move_to(0.0, 10.0)
            with pytest.raises(Exception, match="stall on axis toolface"):
                stand.wait_in_position(timeout_s=5)


# ---- finding 4: strict parsing (unknown keys anywhere, duplicate codes, overlaps) -----------------------------
@pytest.mark.parametrize("replace, message", [
    (('address = 2, type = "float32"', 'address = 2, offset = 1, type = "float32"'),
     "[registers] inclination_deg: unknown key 'offset'"),
    (('byte_order = "big"', 'byte_order = "big"\nbyteorder = "big"'), "[device]: unknown key 'byteorder'"),
    (('\n[commands]\n', '\n[command]\nmove = 1\n\n[commands]\n'), "top level: unknown key 'command'"),
    (('reset = 4', 'reset = 3'), "[commands]: home and reset have the same code 3"),
    (('reset = 4', 'reset = 4\njog = 5'), "[commands]: unknown key 'jog'"),
    (('reset = 4', 'reset = 0'), "commands.reset = 0: 0 is no command"),
    (('reset = 4', 'reset = 70000'), "commands.reset must be an integer 1..65535"),
    (('homed = 2', 'homed = 1'), "[status_bits]: in_position and homed have the same bit 1"),
    (('estop = 0', 'estop = 1'), "[alarm_bits]: estop and limit:inclination have the same bit 1"),
    (('"stall:azimuth" = 9', '"stall:azimuth" = 9\n"stall:tilt" = 10'), "'stall:tilt' is not an alarm name"),
    (('\n[commands]\n', '\n[alarm_codes]\nlimit = { code = 1 }\n\n[commands]\n'), "[alarm_codes] limit = {'code': 1}: write code"),
    (('\n[commands]\n', '\n[alarm_codes]\n1 = "limit"\n\n[commands]\n'), "[alarm_bits] and [alarm_codes] both describe"),
    (('address = 4, type = "float32"', 'address = 3, type = "float32"'), "inclination_deg and toolface_deg overlap at 3"),
])
def test_a_map_with_an_unknown_key_or_a_clash_is_refused_naming_file_table_and_key(tmp_path, replace, message):
    from rig.stand.registermap import MAPS_DIR

    text = (MAPS_DIR / "tx3s.toml").read_text()
    assert replace[0] in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(replace[0], replace[1], 1))
    with pytest.raises(RegisterMapError) as raised:
        load_register_map(path)
    assert str(path) in str(raised.value) and message in str(raised.value), str(raised.value)


def test_any_alarm_name_is_a_status_bit_and_reset_is_optional():
    register_map = load_register_map("vendor-int32")
    assert register_map.status_alarm_bits == {"estop": 3} and "reset" not in register_map.commands
    assert register_map.decode_alarms(0b1000, 0) == ["estop"]
    assert register_map.decode_alarms(0b1000, 2) == ["estop", "overtemperature"]
    assert register_map.decode_alarms(0, 9) == ["code 9"]
    assert register_map.alarm_code_for(["limit:inclination"]) == 1 and register_map.alarm_code_for(["estop"]) == 0
    tx3s = load_register_map("tx3s")
    assert tx3s.decode_alarms(0b1000, 0) == ["unnamed"]  # the status alarm bit, and no alarm bit says which


@pytest.mark.parametrize("replace, message", [
    (('request = "STOP"', 'request = "STOP"\ntimeout = 2'), "[commands.stop]: unknown key 'timeout'"),
    (('baud = 9600', 'baud = 9600\nparity = "N"'), "[device]: unknown key 'parity'"),
    (('request = "HOME"', 'request = "STOP"'), "commands stop and home have the same request 'STOP'"),
    (('codes = {', 'codes = { 01 = "x", '), "error number 1 is listed twice"),
    (('[error]', '[commands.jog]\nrequest = "JOG"\nreply = "OK"\n\n[error]'), "[commands]: unknown key 'jog'"),
    (('[error]', '[errors]\n\n[error]'), "top level: unknown key 'errors'"),
])
def test_a_command_set_is_parsed_as_strictly(tmp_path, replace, message):
    from rig.stand.commandset import load_command_set
    from rig.stand.registermap import MAPS_DIR

    text = (MAPS_DIR / "tx3s-ascii.toml").read_text()
    assert replace[0] in text
    path = tmp_path / "bad-ascii.toml"
    path.write_text(text.replace(replace[0], replace[1], 1))
    with pytest.raises(RegisterMapError) as raised:
        load_command_set(path)
    assert str(path) in str(raised.value) and message in str(raised.value), str(raised.value)


def test_a_command_set_without_reset_loads():
    from rig.stand.commandset import load_command_set
    from rig.stand.registermap import MAPS_DIR

    text = (MAPS_DIR / "tx3s-ascii.toml").read_text()
    start = text.index("[commands.reset]")
    end = text.index("[commands.identify]")
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "no-reset.toml"
        path.write_text(text[:start] + text[end:])
        assert "reset" not in load_command_set(path).requests
