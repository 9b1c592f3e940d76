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
