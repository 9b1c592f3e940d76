"""Hostile input for every parser: garbage gets the parser's documented error class, never another exception.

Probe frames (rig.probe.frames), Modbus register decoding (rig.stand.registermap), ASCII reply
parsing (rig.stand.commandset), the simulator's Modbus request handling (rig.sim.modbus_slave),
the register-map and command-set loaders, stations files, sequence files and READINGS.csv. Inputs
are random bytes, random TOML values in a shipped file's place, and shipped files with bytes cut,
flipped or inserted. The examples that once broke a parser are pinned below as regression tests
(docs/robustness.md lists them).
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
import struct
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from rig.cli import readings_csv
from rig.plans import sequences
from rig.runner import stations
from rig.probe import frames
from rig.plans.sequences import SequenceError
from rig.sim import modbus_slave
from rig.sim.stand import SimClock, SimulatedStand
from rig.stand import commandset, registermap
from rig.stand.registermap import RegisterMapError
from rig.runner.stations import StationsError

pytestmark = pytest.mark.timeout(120)
#: RIG_FUZZ_EXAMPLES=5000 for a long hunt; the suite's default keeps the file at a few seconds.
EXAMPLES = int(os.environ.get("RIG_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                       HealthCheck.too_slow])
FEW = settings(FUZZ, max_examples=max(10, EXAMPLES // 3))

MAP_FILE = registermap.MAPS_DIR / "tx3s.toml"
COMMANDS_FILE = registermap.MAPS_DIR / "tx3s-ascii.toml"
SEQUENCE_FILE = sequences.SEQUENCES_DIR / "yan2017-sphere-12.toml"
STATIONS_TEXT = """\
[stands.line-1]
url = "modbus-tcp://192.0.2.10:502?unit=1"
map = "tx3s"
probe = "serial:///dev/ttyUSB1"
name = "Stand 1"
reference_certificate = "NIM-2026-0042"
reference_due_date = "2027-06-30"
reference_uncertainty_deg = 0.05
traceability = "NIM angle standard"
"""
READINGS_TEXT = "position,inclination_deg,toolface_deg,ax,ay,az\n1,0,0,0.001,-0.002,1.0001\n2,90,0,1.0,0.0,0.0\n"


# ---- strategies ------------------------------------------------------------------------------------
def toml_values(depth: int = 2):
    """Values TOML can hold, including the awkward ones: huge ints, NaN, inf, empty strings, nesting."""
    scalars = st.one_of(
        st.integers(min_value=-(2 ** 63), max_value=2 ** 63 - 1), st.sampled_from([0, -1, 2 ** 16, 2 ** 32, 2 ** 63 - 1]),
        st.floats(allow_nan=True, allow_infinity=True), st.booleans(), st.text(max_size=12),
        st.sampled_from(["", "{", "}", "{x", "{0}", "{a} {a}", "{a.b}", "{a!r}", "{:d}", "big", "little", "rw",
                         "uint16", "float32", "\r\n", "é", "{message}", "{code:d}", "OK"]),
    )
    if depth == 0:
        return scalars
    return st.one_of(scalars, st.lists(toml_values(depth - 1), max_size=3),
                     st.dictionaries(st.text(min_size=1, max_size=8), toml_values(depth - 1), max_size=3))


def _toml_scalar(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(_toml_scalar(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml_scalar(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def to_toml(document: dict) -> str:
    """A small TOML writer: top-level scalars, then one [table] per top-level dict (inline values below)."""
    lines = [f"{json.dumps(k)} = {_toml_scalar(v)}" for k, v in document.items() if not isinstance(v, dict)]
    for key, value in document.items():
        if isinstance(value, dict):
            lines.append(f"[{json.dumps(key)}]")
            lines += [f"{json.dumps(k)} = {_toml_scalar(v)}" for k, v in value.items()]
    return "\n".join(lines) + "\n"


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, (*prefix, index))


@st.composite
def mutated_documents(draw, document: dict):
    """The document with one to three nodes replaced by random TOML values (or deleted)."""
    document = copy.deepcopy(document)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(document) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = document
        for key in path[:-1]:
            parent = parent[key]
        if draw(st.booleans()) and isinstance(parent, dict):
            del parent[path[-1]]
        else:
            parent[path[-1]] = draw(toml_values())
    return document


@st.composite
def mutated_bytes(draw, original: bytes):
    """The bytes with a few spans deleted, overwritten with random bytes, or inserted."""
    data = bytearray(original)
    for _ in range(draw(st.integers(1, 4))):
        where = draw(st.integers(0, len(data)))
        action = draw(st.sampled_from(["delete", "overwrite", "insert"]))
        junk = draw(st.binary(min_size=1, max_size=8))
        if action == "delete":
            del data[where: where + len(junk)]
        elif action == "overwrite":
            data[where: where + len(junk)] = junk
        else:
            data[where:where] = junk
    return bytes(data)


def write(tmp_path: Path, name: str, content: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(content)
    return path


def clear_message(error: Exception, *must_contain: str) -> None:
    text = str(error)
    assert text and "Traceback" not in text and len(text) < 2000, text
    for part in must_contain:
        assert part in text, (part, text)


# ---- probe frames ----------------------------------------------------------------------------------
@FUZZ
@given(st.text(max_size=120) | st.binary(max_size=120).map(lambda b: b.decode("latin-1")))
@example("$*00")
@example("$D,1,nan,inf,1*" + frames.checksum("D,1,nan,inf,1"))
def test_frame_decode_answers_garbage_with_frame_error(line):
    try:
        frame = frames.decode(line)
    except frames.FrameError as error:
        assert error.kind in ("checksum", "malformed")
        clear_message(error)
        return
    assert frame.type and isinstance(frame.fields, tuple)
    try:
        sequence, values = frames.decode_data(frame, 3)
    except frames.FrameError as error:
        assert error.kind == "malformed"
        return
    assert isinstance(sequence, int) and len(values) == 3 and all(math.isfinite(v) for v in values)


@FUZZ
@given(st.lists(st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126, blacklist_characters="$*,"),
                        max_size=10), max_size=6), st.integers(0, 10 ** 6))
def test_frame_checksum_round_trip_and_any_one_flipped_byte_is_caught(fields, position):
    line = frames.encode("D", *fields)
    frame = frames.decode(line)
    assert frame.type == "D" and list(frame.fields) == [str(f) for f in fields]
    where = 1 + position % (len(line) - 1)  # any byte after '$'
    flipped = line[:where] + chr(ord(line[where]) ^ 0x01) + line[where + 1:]
    with pytest.raises(frames.FrameError):
        decoded = frames.decode(flipped)
        if decoded == frame:  # a flip inside the checksum's hex digits of the same value cannot happen
            raise AssertionError("flip not detected")


@FUZZ
@given(st.lists(st.sampled_from(["nan", "inf", "-inf", "NaN", "+inf", "1e999", "-1e400"]), min_size=1, max_size=3))
def test_data_frames_with_non_finite_values_are_malformed_never_averaged(bad):
    values = (bad + ["0.5"] * 3)[:3]
    frame = frames.decode(frames.encode("D", 7, *values))
    with pytest.raises(frames.FrameError) as raised:
        frames.decode_data(frame, 3)
    assert raised.value.kind == "malformed"


def test_regression_nan_data_frame_was_accepted():
    """Found by fuzzing: '$D,1,nan,inf,1*CS' decoded to [nan, inf, 1.0], which a mean would take in."""
    frame = frames.decode("$D,1,nan,inf,1*" + frames.checksum("D,1,nan,inf,1"))
    with pytest.raises(frames.FrameError, match="non-finite"):
        frames.decode_data(frame, 3)


# ---- register map: decoding and loading --------------------------------------------------------------
SHIPPED_MAP = registermap.load_register_map("tx3s")


@FUZZ
@given(st.sampled_from(sorted(SHIPPED_MAP.fields)), st.lists(st.integers(0, 0xFFFF), min_size=2, max_size=2),
       st.sampled_from(["big", "little"]), st.sampled_from(["big", "little"]))
def test_register_decode_takes_any_register_values(name, words, word_order, byte_order):
    register_map = copy.copy(SHIPPED_MAP)
    register_map.word_order, register_map.byte_order = word_order, byte_order
    value = register_map.decode(name, words)
    assert isinstance(value, float)
    if math.isfinite(value) or register_map.fields[name].type != "float32":
        again = register_map.encode(name, value)
        assert register_map.decode(name, again) == value or math.isnan(value)


@FUZZ
@given(st.sampled_from(sorted(SHIPPED_MAP.fields)), st.floats(allow_nan=True, allow_infinity=True) | st.integers())
def test_register_encode_refuses_what_does_not_fit_with_value_error(name, value):
    try:
        words = SHIPPED_MAP.encode(name, value)
    except ValueError as error:
        clear_message(error, name)
        return
    assert all(0 <= w <= 0xFFFF for w in words) and len(words) == SHIPPED_MAP.fields[name].count


def test_regression_encode_infinity_into_an_integer_register():
    """Found by fuzzing: encode('speed_deg_s', inf) raised OverflowError instead of the documented ValueError."""
    for value in (math.inf, -math.inf, math.nan):
        with pytest.raises(ValueError, match="does not fit"):
            SHIPPED_MAP.encode("speed_deg_s", value)


MAP_DOCUMENT = tomllib.loads(MAP_FILE.read_text())


@FUZZ
@given(mutated_documents(MAP_DOCUMENT))
def test_register_map_with_random_values_is_a_map_or_a_register_map_error(document):
    try:
        parsed = registermap.parse_register_map(document, "fuzz.toml")
    except RegisterMapError as error:
        clear_message(error, "fuzz.toml")
        return
    # whatever it accepted must be usable: every field encodes and decodes, read blocks plan
    for name, f in parsed.fields.items():
        assert 0 <= f.address <= 0xFFFF - f.count + 1 and f.scale != 0 and math.isfinite(f.scale)
        parsed.decode(name, [0] * f.count)
    parsed.read_blocks(list(parsed.fields))
    parsed.decode_bits(0xFFFF, parsed.status_bits)


@FEW
@given(mutated_documents(MAP_DOCUMENT))
def test_register_map_file_with_random_values(tmp_path, document):
    path = write(tmp_path, "map.toml", to_toml(document).encode())
    try:
        registermap.load_register_map(path)
    except RegisterMapError as error:
        clear_message(error, str(path))


@FUZZ
@given(st.binary(max_size=200) | mutated_bytes(MAP_FILE.read_bytes()))
def test_register_map_file_of_garbage_bytes(tmp_path, content):
    path = write(tmp_path, "map.toml", content)
    try:
        registermap.load_register_map(path)
    except RegisterMapError as error:
        clear_message(error, str(path))


@pytest.mark.parametrize("document, message", [
    ({"device": 5}, "device must be a table"),
    ({"registers": [1]}, "registers must be a table"),
    ({"registers": {"status": {"address": 0, "type": []}}}, "type [] is not one of"),
    ({"registers": {"status": {"address": "x", "type": "uint16"}}}, "address must be an integer"),
    ({"registers": {"status": {"address": -1, "type": "uint16"}}}, "address must be an integer"),
    ({"registers": {"status": {"address": 65535, "type": "float32"}}}, "address must be an integer 0..65534"),
])
def test_regression_register_map_shapes_that_raised_other_errors(document, message):
    """Found by fuzzing: AttributeError, TypeError (unhashable) and int() ValueError escaped the loader."""
    with pytest.raises(RegisterMapError) as raised:
        registermap.parse_register_map(document, "m.toml")
    assert message in str(raised.value)


def test_regression_zero_scale_and_bad_bits_are_refused_at_load():
    """Found by fuzzing: scale 0 loaded, then every decode divided by zero; bit -1 failed at the first status."""
    for path, value, message in ((("registers", "status", "scale"), 0, "scale must be a finite non-zero"),
                                 (("registers", "status", "scale"), math.nan, "scale must be a finite non-zero"),
                                 (("status_bits", "moving"), -1, "status_bits.moving must be an integer 0..31"),
                                 (("commands", "move"), "one", "commands.move must be an integer"),
                                 (("device", "unit"), 300, "device.unit must be an integer 0..255")):
        document = copy.deepcopy(MAP_DOCUMENT)
        document[path[0]][path[1]] if len(path) == 2 else None
        node = document
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
        with pytest.raises(RegisterMapError, match=re.escape(message)):
            registermap.parse_register_map(document, "m.toml")


def test_regression_binary_map_file_raised_unicode_error(tmp_path):
    """Found by fuzzing: a non-UTF-8 map file raised UnicodeDecodeError from read_text()."""
    path = write(tmp_path, "map.toml", b"\xff\xfe\x00garbage")
    with pytest.raises(RegisterMapError, match="not UTF-8"):
        registermap.load_register_map(path)
    with pytest.raises(RegisterMapError, match="not UTF-8"):
        commandset.load_command_set(path)


# ---- ASCII command set: replies and loading ------------------------------------------------------------
SHIPPED_COMMANDS = commandset.load_command_set()


@FUZZ
@given(st.sampled_from(sorted(SHIPPED_COMMANDS.replies)),
       st.text(max_size=80) | st.builds(lambda head, rest: head + rest,
                                        st.sampled_from(["ST ", "OK", "IDN ", "ERR ", "ERR 3 ", "ST nan inf -inf 1 0 "]),
                                        st.text(max_size=40)))
def test_reply_parsing_takes_any_line(command, line):
    for template in (SHIPPED_COMMANDS.replies[command], SHIPPED_COMMANDS.error):
        values = template.parse(line)
        assert values is None or isinstance(values, dict)
    SHIPPED_COMMANDS.match_request(line)


@FUZZ
@given(st.floats(-90, 90), st.floats(0, 359.9999), st.floats(0, 359.9999), st.booleans(), st.booleans(),
       st.lists(st.sampled_from(["estop", "limit:toolface", "stall:azimuth"]), max_size=3))
def test_state_reply_round_trips(inclination, toolface, azimuth, moving, in_position, alarms):
    reply = SHIPPED_COMMANDS.replies["state"].format(
        inclination_deg=inclination, toolface_deg=toolface, azimuth_deg=azimuth, moving=int(moving),
        in_position=int(in_position), alarms=",".join(alarms) or "-")
    values = SHIPPED_COMMANDS.replies["state"].parse(reply)
    assert values["moving"] == int(moving) and abs(values["inclination_deg"] - inclination) < 1e-4


def test_regression_percent_field_parsed_as_text():
    """Found by fuzzing: a `{x:%}` field matched '12.5%' as a word, then float('12.5%') raised ValueError."""
    template = commandset.Template("LOAD {load:%}")
    assert template.parse(template.format(load=0.125)) == {"load": pytest.approx(0.125)}
    assert template.parse("LOAD full") is None


COMMANDS_DOCUMENT = tomllib.loads(COMMANDS_FILE.read_text())


@FUZZ
@given(mutated_documents(COMMANDS_DOCUMENT))
def test_command_set_with_random_values_is_a_command_set_or_a_register_map_error(tmp_path, document):
    path = write(tmp_path, "commands.toml", to_toml(document).encode())
    try:
        loaded = commandset.load_command_set(path)
    except RegisterMapError as error:
        clear_message(error, str(path))
        return
    # whatever it accepted must work on both sides: format a request, parse a reply, without surprises
    loaded.requests["move"].format(inclination_deg=1.0, toolface_deg=2.0, azimuth_deg=3.0)
    for template in (*loaded.replies.values(), loaded.error):
        assert template.parse("ST 1 2 3 0 1 -") is None or True
    loaded.match_request("MOV 1 2 3")


@FUZZ
@given(st.binary(max_size=200) | mutated_bytes(COMMANDS_FILE.read_bytes()))
def test_command_set_file_of_garbage_bytes(tmp_path, content):
    path = write(tmp_path, "commands.toml", content)
    try:
        commandset.load_command_set(path)
    except RegisterMapError as error:
        clear_message(error, str(path))


@pytest.mark.parametrize("replace, message", [
    (('request = "ST?"', 'request = "ST{"'), "not a usable template"),
    (('request = "ST?"', 'request = "ST {a} {a}"'), "not a usable template"),
    (('request = "ST?"', 'request = "ST {0}"'), "must be a name"),
    (('request = "ST?"', 'request = 5'), "must be a non-empty string"),
    (('reply = "ST {inclination_deg:.4f}', 'reply = "ST {x:.4f}'), "needs the field(s) {inclination_deg}"),
    (('terminator = "\\r\\n"', 'terminator = "é"'), "device.terminator"),
    (('baud = 9600', 'baud = "fast"'), "device.baud must be an integer"),
    (('[error]', '[commands.other]\nrequest = "X"\nreply = "{"\n\n[error]'), "[commands]: unknown key 'other'"),
    (('codes = {', 'codes = { x = "no", '), "error.codes: key 'x'"),
])
def test_regression_command_sets_that_loaded_broken_or_raised_other_errors(tmp_path, replace, message):
    """Found by fuzzing: bad templates loaded and failed at first use (ValueError, re.error, KeyError)."""
    text = COMMANDS_FILE.read_text()
    assert replace[0] in text
    path = write(tmp_path, "c.toml", text.replace(replace[0], replace[1], 1).encode())
    with pytest.raises(RegisterMapError) as raised:
        commandset.load_command_set(path)
    assert message in str(raised.value)


# ---- the simulator's Modbus request parsing --------------------------------------------------------------
@pytest.fixture(scope="module")
def sim_stand():
    return SimulatedStand("fuzz", 1, SimClock(100.0))


@FUZZ
@given(pdu=st.binary(min_size=1, max_size=40) | st.builds(
    lambda fc, address, count, tail: bytes([fc]) + struct.pack(">HH", address, count) + tail,
    st.sampled_from([3, 4, 6, 16, 0, 0x7F, 0x83]), st.integers(0, 0xFFFF), st.integers(0, 0xFFFF),
    st.binary(max_size=12)))
def test_modbus_request_handling_answers_any_pdu(sim_stand, pdu):
    reply = modbus_slave.handle_pdu(sim_stand, pdu)
    assert isinstance(reply, bytes) and reply and (reply[0] & 0x7F) == pdu[0] & 0x7F
    if reply[0] & 0x80:
        assert len(reply) == 2 and reply[1] in (1, 2, 3)
    length = modbus_slave.rtu_request_length(bytes([1]) + pdu)
    assert length is None or 4 <= length <= 9 + 255


@FEW
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=3, max_size=3))
def test_modbus_targets_of_nan_or_infinity_are_refused_as_a_limit(sim_stand, targets):
    words = SHIPPED_MAP.to_words({f"target_{a}_deg": v for a, v in zip(registermap.AXES, targets)})
    words.update(SHIPPED_MAP.to_words({"command": SHIPPED_MAP.commands["move"]}))
    (start, values), = SHIPPED_MAP.write_runs(words)
    pdu = struct.pack(">BHHB", 16, start, len(values), 2 * len(values)) + struct.pack(f">{len(values)}H", *values)
    reply = modbus_slave.handle_pdu(sim_stand, pdu)
    assert reply == pdu[:5]
    if not all(math.isfinite(t) for t in targets):
        assert any(a.startswith("limit:") for a in sim_stand.alarms())
    sim_stand.reset()


# ---- sequences --------------------------------------------------------------------------------------------
SEQUENCE_DOCUMENT = tomllib.loads(SEQUENCE_FILE.read_text())


@FUZZ
@given(st.binary(max_size=200) | mutated_bytes(SEQUENCE_FILE.read_bytes())
       | mutated_documents(SEQUENCE_DOCUMENT).map(lambda d: to_toml(d).encode()))
@example(b'name = "x"\nposes = [[99999999999999999999, 0, 0]]\n')
@example(b'name = "x"\nposes = [[0, 0, 1e400]]\n')
@example(b'name = "x"\nposes = [[1' + b'0' * 400 + b', 0, 0]]\n')
def test_sequence_parse_answers_garbage_with_sequence_error(content):
    try:
        sequence = sequences.parse(content, "fuzz.toml")
    except SequenceError as error:
        clear_message(error, "fuzz.toml")
        return
    assert sequence.poses and all(-90 <= p.inclination_deg <= 90 and 0 <= p.toolface_deg < 360 for p in sequence.poses)
    assert len(sequence.sha256) == 64


# ---- stations ------------------------------------------------------------------------------------------------
STATIONS_DOCUMENT = tomllib.loads(STATIONS_TEXT)


@FUZZ
@given(st.binary(max_size=200) | mutated_bytes(STATIONS_TEXT.encode())
       | mutated_documents(STATIONS_DOCUMENT).map(lambda d: to_toml(d).encode()))
def test_stations_file_answers_garbage_with_stations_error(tmp_path, content):
    path = write(tmp_path, "stations.toml", content)
    try:
        loaded = stations.load_stations(path)
    except StationsError as error:
        clear_message(error, str(path))
        return
    for station in loaded:
        assert isinstance(station.stand_url, str) and isinstance(station.probe_url, str)


def test_regression_stations_file_binary_or_a_folder(tmp_path):
    """Found by fuzzing: UnicodeDecodeError for a non-UTF-8 file, IsADirectoryError for a folder."""
    with pytest.raises(StationsError, match="not UTF-8"):
        stations.load_stations(write(tmp_path, "s.toml", b"\xff\xfe[stands]"))
    with pytest.raises(StationsError, match="cannot read"):
        stations.load_stations(tmp_path)
    with pytest.raises(StationsError, match="url must be a string"):
        stations.load_stations(write(tmp_path, "n.toml", b'[stands.a]\nurl = 5\nprobe = "serial:///dev/x"\n'))


# ---- READINGS.csv ----------------------------------------------------------------------------------------------
@FUZZ
@given(st.binary(max_size=300) | mutated_bytes(READINGS_TEXT.encode())
       | st.lists(st.text(max_size=20), max_size=6).map(lambda cells: (READINGS_TEXT + ",".join(cells)).encode()))
@example(b"ax,ay,az\n1,2,3\x00\n")
@example(b'ax,ay,az\n"1,2,3\n')
def test_readings_csv_answers_garbage_with_readings_error(tmp_path, content):
    path = write(tmp_path, "READINGS.csv", content)
    for need_angles in (False, True):
        try:
            table = readings_csv.read(path, need_angles=need_angles)
        except readings_csv.ReadingsError as error:
            clear_message(error, str(path))
            continue
        assert table.rows and all(math.isfinite(v) for v in table.accel.ravel())
        table.positions


def test_regression_readings_csv_field_over_the_csv_limit_and_a_folder(tmp_path):
    """Found by fuzzing: csv.Error (field larger than field limit) and IsADirectoryError escaped read()."""
    path = write(tmp_path, "big.csv", ("ax,ay,az\n1,2," + "3" * 200_000 + "\n").encode())
    with pytest.raises(readings_csv.ReadingsError, match="not a readable CSV"):
        readings_csv.read(path, need_angles=False)
    with pytest.raises(readings_csv.ReadingsError, match="cannot read"):
        readings_csv.read(tmp_path, need_angles=False)


def test_regression_sequence_with_an_integer_too_big_for_a_float():
    """Found by fuzzing: a 400-digit TOML integer raised OverflowError from math.isfinite."""
    with pytest.raises(SequenceError, match="finite number"):
        sequences.parse(b'name = "x"\nposes = [[1' + b"0" * 400 + b", 0, 0]]\n", "big.toml")
