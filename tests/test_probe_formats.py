"""Probe format files, streaming probes and driver plugins (issue 19): parsing, the driver on real wires
(the simulator's streaming probe on TCP and a pty; a scripted peer on loopback TCP for exact bytes), the
CLI, and calibrations through `rig calibrate --stations`, `rig serve` and a plugin package."""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rig.calibration.frames import gravity_vector
from rig.cli.main import main
from rig.probe import DeviceTimeout, LinkLost, ProbeFormatError, load_probe_format, open_probe
from rig.probe import frames
from rig.probe.probe_format import FORMATS_DIR, crc16_modbus, xor8
from rig.sim import SimulatedLine
from rig.stand import open_stand
from rig.runner.stations import StationsError, load_stations
from tests.runner_fixtures import TIME_SCALE, rig, rig_command, sim_process

pytestmark = pytest.mark.timeout(60)

REPO = Path(__file__).resolve().parents[1]
VENDOR_C = FORMATS_DIR / "vendor-c.toml"
COUNTS_PER_G = 16384
CHANNELS = ["ax", "ay", "az", "temperature_c"]


# ---- the format files ------------------------------------------------------------------------------------
def test_the_shipped_formats_load_and_rig_sentences_reads_what_the_frame_codec_writes():
    sentences = load_probe_format("rig-sentences")
    assert sentences.mode == "request" and sentences.command(sentences.identify_command) == frames.encode("ID")
    assert sentences.command(sentences.request_command, n=64) == frames.encode("S", 64)
    line = frames.encode_data(7, CHANNELS, [0.1, -0.2, 0.97, 24.5])
    parsed = sentences.parse(line, CHANNELS)
    assert parsed.kind == "frame" and parsed.values == pytest.approx((0.1, -0.2, 0.97, 24.5))
    assert sentences.parse(line.replace("0.1", "0.2", 1), CHANNELS).reason == "checksum"
    assert sentences.parse(line[:12], CHANNELS).reason == "malformed"
    assert sentences.parse(frames.encode("END", 64)).kind == "end"
    assert sentences.parse(frames.encode("ID", "S1", "2.1", "ax;ay;az", "100")).groups["serial"] == "S1"
    vendor = load_probe_format("vendor-c")
    assert vendor.mode == "stream" and vendor.channels == tuple(CHANNELS) and vendor.line_end == "\n"
    assert load_probe_format(VENDOR_C) is vendor  # by name or by path: one file


def test_a_reply_is_never_data_and_a_line_matching_nothing_is_rejected():
    vendor = load_probe_format("vendor-c")
    frame = vendor.parse("A,16384,-8192,0,251")
    assert frame.kind == "frame" and frame.values == pytest.approx((1.0, -0.5, 0.0, 25.1))
    assert vendor.parse("SN=VC-77").kind == "identify" and vendor.parse("SN=VC-77").groups == {"serial": "VC-77"}
    for garbage in ("A,16384,-8192", "A,1,2,3,4,5", "B,1,2,3,4", "A,1,2,x,4", "", "SN=", "A,16384,-8192,0,251 "):
        parsed = vendor.parse(garbage)
        assert parsed.kind == "rejected" and parsed.reason == "malformed", garbage


@given(st.text(max_size=80))
def test_any_line_is_read_as_something_and_never_raises(text):
    for fmt, channels in ((load_probe_format("rig-sentences"), CHANNELS), (load_probe_format("vendor-c"), None)):
        parsed = fmt.parse(text, channels)
        assert parsed.kind in ("frame", "identify", "end", "error", "rejected")
        if parsed.kind == "frame":
            assert len(parsed.values) == 4 and all(np.isfinite(parsed.values))


def test_checksums_xor8_and_crc16_modbus_at_either_end_of_the_line():
    assert f"{xor8(b'ID'):02X}" == frames.checksum("ID")
    assert crc16_modbus(b"123456789") == 0x4B37  # the CRC-16/MODBUS check value
    fmt = _format_from(
        '[device]\nmode = "stream"\n[identify]\ncommand = "ID?"\nreply = \'ID:(?P<serial>\\w+)\'\n'
        '[frame]\npattern = \'(?P<ax>\\S+) (?P<ay>\\S+) (?P<az>\\S+)\'\nrate_hz = 10\n'
        '[checksum]\nkind = "crc16-modbus"\nposition = "start"\nseparator = "|"\n')
    line = fmt.checksum.add("0.5 -0.5 1.0")
    assert line == f"{crc16_modbus(b'0.5 -0.5 1.0'):04X}|0.5 -0.5 1.0"
    assert fmt.parse(line).values == (0.5, -0.5, 1.0)
    assert fmt.parse(line.replace("0.5", "0.6", 1)).reason == "checksum"
    assert fmt.parse("0.5 -0.5 1.0").reason == "malformed"  # no checksum at all


_GOOD = {"device": 'mode = "stream"', "identify": 'command = "SN?"\nreply = \'SN=(?P<serial>\\w+)\'',
         "frame": 'pattern = \'A,(?P<ax>-?\\d+),(?P<ay>-?\\d+),(?P<az>-?\\d+)\'\nrate_hz = 100'}


def _format_text(**replace) -> str:
    tables = {**_GOOD, **replace}
    return "".join(f"[{name}]\n{body}\n" for name, body in tables.items() if body is not None)


def _format_from(text: str):
    from rig.probe.probe_format import parse_probe_format
    import tomllib

    return parse_probe_format(tomllib.loads(text), "test.toml")


@pytest.mark.parametrize("replace, key", [
    ({"device": 'mode = "stream"\nbaudrate = 9600'}, "device.baudrate"),
    ({"simulate": 'frame = "x"'}, "simulate"),
    ({"frame": 'pattern = \'A,(?P<ax>\\d+),(?P<ay>\\d+)\'\nrate_hz = 100'}, "az"),
    ({"frame": 'pattern = \'A,(?P<ax>\\d+),(?P<ay>\\d+),(?P<az>\\d+),(?P<bx>\\d+)\'\nrate_hz = 100'}, "by, bz"),
    ({"frame": 'pattern = \'A,(?P<ax>\\d+),(?P<ay>\\d+),(?P<az>\\d+\'\nrate_hz = 100'}, "frame.pattern"),
    ({"identify": 'command = "SN?"\nreply = \'SN=(?P<sn>\\w+)\''}, "identify.reply"),
    ({"identify": 'command = "SN?"\nreply = \'SN=(?P<serial>\\w+\''}, "identify.reply"),
    ({"frame": 'pattern = \'A,(?P<ax>\\d+),(?P<ay>\\d+),(?P<az>\\d+)\''}, "frame.rate_hz"),
    ({"frame": _GOOD["frame"] + "\n[frame.scale]\nax = 0.1\nqx = 2"}, "frame.scale.qx"),
    ({"checksum": 'kind = "crc32"'}, "checksum.kind"),
    ({"device": 'mode = "request"'}, "[request]"),
    ({"device": 'mode = "request"', "request": 'command = "GET"\nend = "END"'}, "request.command"),
    ({"device": 'mode = "polled"'}, "device.mode"),
    ({"identify": None}, "[identify]"),
])
def test_a_wrong_format_file_is_refused_naming_the_file_and_the_key(tmp_path, replace, key):
    path = tmp_path / "my-probe.toml"
    path.write_text(_format_text(**replace))
    with pytest.raises(ProbeFormatError) as caught:
        load_probe_format(path)
    assert str(path) in str(caught.value) and key in str(caught.value)


def test_the_key_listing_in_the_docs_is_a_valid_format():
    """docs/probe-formats.md lists every key: parsed strictly, so a key the parser does not know fails here."""
    text = (REPO / "docs" / "probe-formats.md").read_text().split("## The format file", 1)[1]
    listing = text.split("```toml\n", 1)[1].split("```", 1)[0]
    fmt = _format_from(listing.replace('mode = "stream"', 'mode = "request"', 1))
    assert fmt.channels == tuple(CHANNELS) and fmt.checksum.kind == "xor8-hex" and fmt.start_command == "GO"


def test_a_missing_format_names_the_shipped_ones():
    with pytest.raises(ProbeFormatError, match="rig-sentences, vendor-c"):
        load_probe_format("no-such-format")


# ---- a scripted peer on loopback TCP: exact bytes ---------------------------------------------------------
def _counts(values) -> str:
    return ",".join(str(v) for v in values)


def test_cut_lines_interleaved_replies_and_the_backlog_never_reach_a_sample():
    """The peer streams 'old' frames (the stand still moving), then, after the client has discarded them,
    the new pose's frames in chunks cut in the middle of lines, with replies and broken lines between them."""
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    good = [[16384, k, -k, 250] for k in range(10)]
    errors = []

    def peer():
        try:
            connection, _ = server.accept()
            with connection:
                connection.sendall(b"A,9000,9000,9000,250\n" * 20)  # before the identify: old frames
                request = b""
                while b"\n" not in request:
                    request += connection.recv(100)
                assert request == b"SN?\n", request
                connection.sendall(b"A,9000,9000,9000,250\nSN=VC-77\n" + b"A,9000,9000,9000,250\n" * 50)
                time.sleep(1.5)  # the client sleeps 0.1 s, then sample() discards the 50 old frames
                stream = (b"384,0,250\n"  # the tail of a cut line: the first line after the discard, dropped
                          + b"".join(f"A,{_counts(good[k])}\n".encode() for k in range(3))
                          + b"SN=VC-77\n" + b"A,16384,3\n"  # a reply, and a line the UART cut short
                          + b"A,16384,3,-3,250A,16384,3,-3,250\n"  # two lines run together: one broken line
                          + b"".join(f"A,{_counts(good[k])}\n".encode() for k in range(3, 10)))
                for start in range(0, len(stream), 7):  # 7-byte chunks: nearly every line is cut somewhere
                    connection.sendall(stream[start:start + 7])
                    time.sleep(0.002)
                time.sleep(0.5)
        except Exception as error:  # noqa: BLE001 - reported by the test
            errors.append(error)

    thread = threading.Thread(target=peer, daemon=True)
    thread.start()
    probe = open_probe(f"socket://127.0.0.1:{port}?format=vendor-c", name="vendor-probe", timeout_s=6.0)
    try:
        identity = probe.identify()
        time.sleep(0.1)
        sample = probe.sample(10)
    finally:
        probe.close()
        server.close()
        thread.join(5)
    assert not errors
    assert identity.serial == "VC-77" and identity.channels == CHANNELS
    expected = np.array(good, dtype=float) * [1 / COUNTS_PER_G, 1 / COUNTS_PER_G, 1 / COUNTS_PER_G, 0.1]
    assert np.allclose(sample.raw, expected)  # exactly the new pose's frames, in order, nothing else
    assert sample.rejected == {"checksum": 0, "malformed": 2, "timeout": 0}


# ---- the simulator's streaming probe on TCP and a pty ------------------------------------------------------
@pytest.fixture(scope="module")
def vendor_line():
    line = SimulatedLine(stands=1, time_scale=TIME_SCALE, seed=11, probe_format="vendor-c")
    line.start()
    yield line
    line.stop()


@pytest.fixture
def vendor_sim(vendor_line):
    for stand in vendor_line.stands:
        stand.faults.clear()
        stand.reset()
    yield vendor_line
    for stand in vendor_line.stands:
        stand.faults.clear()
        stand.reset()


def _probe_url(line, link: str) -> str:
    stand = line.endpoints()["stands"][0]
    base = f"socket://{stand['probe_tcp']}" if link == "tcp" else f"serial://{stand['probe']}"
    return f"{base}?format=vendor-c"


@pytest.mark.parametrize("link", ["tcp", "pty"])
def test_a_streaming_probe_is_identified_and_its_sample_is_the_pose_reached(vendor_sim, link):
    simulated = vendor_sim.stands[0]
    stand_url = f"modbus-tcp://{vendor_sim.endpoints()['stands'][0]['modbus_tcp']}"
    with open_stand(stand_url) as stand, open_probe(_probe_url(vendor_sim, link), name=f"probe-{link}") as probe:
        identity = probe.identify()
        stand.move_to(-80.0, 0.0)
        stand.wait_in_position(timeout_s=10, dwell_s=0)
        stand.move_to(80.0, 120.0)  # the frames of this move pile up unread (on the pty they overflow its buffer)
        stand.wait_in_position(timeout_s=10, dwell_s=0.02)
        time.sleep(0.3)
        sample = probe.sample(256)
    assert identity.serial == simulated.probe.serial and identity.channels == CHANNELS
    summary = f"spread {sample.spread_g:.6f} drift {sample.drift_g:.6f} rejected {sample.rejected}"
    assert sample.stationary and sample.channels["ax"].count == 256 and len(sample.raw) == 256, summary
    # a loaded machine may stall the stream for a frame timeout (counted, the frames taken again), and a stalled
    # reader of the pty loses bytes mid-line (counted as malformed); over TCP no line is ever cut
    assert sample.rejected["checksum"] == 0 and (link == "pty" or sample.rejected["malformed"] == 0), summary
    inclination, toolface = simulated.true_attitude_deg()
    expected = simulated.probe.truth.forward(np.atleast_2d(gravity_vector(inclination, toolface)))[0]
    tolerance = 6 * simulated.probe.noise_g / np.sqrt(256) + 1.0 / COUNTS_PER_G
    assert np.allclose(sample.accel_mean(), expected, atol=tolerance), (sample.accel_mean(), expected, summary)
    assert sample.channels["temperature_c"].mean == pytest.approx(25.0, abs=0.5)


@pytest.mark.parametrize("link", ["tcp", "pty"])
def test_cut_lines_in_a_stream_are_rejected_and_replaced(vendor_sim, link):
    vendor_sim.stands[0].faults.set("probe_corrupt_rate", 0.2)
    with open_probe(_probe_url(vendor_sim, link), name="probe") as probe:
        sample = probe.sample(128)
    assert sample.rejected["malformed"] > 5 and sample.rejected["checksum"] == 0
    assert sample.channels["ax"].count == 128 and sample.stationary  # nothing cut was averaged in


def test_garbage_sent_to_a_streaming_probe_leaves_it_streaming_and_answering(vendor_sim):
    stand = vendor_sim.endpoints()["stands"][0]
    host, port = stand["probe_tcp"].split(":")
    with socket.create_connection((host, int(port)), timeout=2) as connection:
        connection.sendall(b"\x00\xff garbage\nSN\nSN?SN?\n" + b"x" * 5000 + b"\n\r\n$ID*0D\r\n")
    with open_probe(_probe_url(vendor_sim, "tcp"), name="after-garbage") as probe:
        assert probe.identify().serial == vendor_sim.stands[0].probe.serial
        assert probe.sample(32).channels["ax"].count == 32


def test_a_vibrating_stand_never_gives_a_stationary_stream_sample(vendor_sim):
    vendor_sim.stands[0].faults.set("vibration_g", 0.01)
    with open_probe(_probe_url(vendor_sim, "tcp"), name="shaken") as probe:
        sample = probe.sample(400)  # 0.2 s of a 7 Hz swing (in sim time, 50 times faster)
    assert not sample.stationary and sample.spread_g > 0.002


MAGNETIC = """
[device]
mode = "stream"
[identify]
command = "SN?"
reply = 'SN=(?P<serial>\\w+)'
[frame]
pattern = 'M (?P<ax>\\S+) (?P<ay>\\S+) (?P<az>\\S+) (?P<bx>\\S+) (?P<by>\\S+) (?P<bz>\\S+) (?P<temperature_c>\\S+)'
rate_hz = 1000
[checksum]
kind = "xor8-hex"
separator = "*"
[simulator]
frame = "M {ax:.6f} {ay:.6f} {az:.6f} {bx:.1f} {by:.1f} {bz:.1f} {temperature_c:.2f}"
identify = "SN={serial}"
"""


def test_a_streaming_probe_with_a_magnetometer_and_a_checksum(tmp_path):
    path = tmp_path / "magnetic.toml"
    path.write_text(MAGNETIC)
    with SimulatedLine(stands=1, time_scale=TIME_SCALE, seed=8, probe_format=str(path), magnetometer=True,
                       field_nT=50_000.0, dip_deg=60.0) as line:
        stand = line.endpoints()["stands"][0]
        with open_probe(f"socket://{stand['probe_tcp']}?format={path}", name="mag") as probe:
            identity = probe.identify()
            line.stands[0].faults.set("probe_corrupt_rate", 0.3)  # alternately a changed digit and a cut line
            sample = probe.sample(128)
    assert identity.channels == ["ax", "ay", "az", "bx", "by", "bz", "temperature_c"]
    assert sample.rejected["checksum"] > 0 and sample.rejected["malformed"] > 0 and sample.stationary
    field = np.linalg.norm([sample.channels[c].mean for c in ("bx", "by", "bz")])
    assert field == pytest.approx(50_000.0, rel=0.05)


def test_raw_shows_a_request_mode_exchange(sim_line_default, capsys):
    url = f"serial://{sim_line_default.endpoints()['stands'][0]['probe']}"
    code, out, _ = _run(capsys, "probe", "read", url, "--count", "3", "--raw")
    assert code == 0 and "> '$ID*0D'" in out and f"> '{frames.encode('S', 3)}'" in out
    assert len(re.findall(r"< '\$D,\d+,[^']*' +frame +ax=", out)) == 3 and re.search(r"< '\$END,3\*..' +end", out)


def test_a_silent_streaming_probe_is_a_timeout_and_recovers(vendor_sim):
    vendor_sim.stands[0].faults.set("probe_disconnect", True)
    with open_probe(_probe_url(vendor_sim, "pty"), name="quiet", timeout_s=0.2) as probe:
        with pytest.raises(DeviceTimeout, match="quiet: SN request"):
            probe.identify()
        vendor_sim.stands[0].faults.set("probe_disconnect", False)
        assert probe.identify().serial == vendor_sim.stands[0].probe.serial
        vendor_sim.stands[0].faults.set("probe_disconnect", True)
        time.sleep(0.1)  # lines already on their way when the probe fell silent: the sample's discard drops them
        with pytest.raises(DeviceTimeout, match=r"got 0 of 16 good readings .*timeout 48"):
            probe.sample(16)
        vendor_sim.stands[0].faults.set("probe_disconnect", False)
        assert probe.sample(16).channels["az"].count == 16


def test_a_dropped_streaming_connection_is_link_lost_and_recovers(vendor_sim):
    probe = open_probe(_probe_url(vendor_sim, "tcp"), name="vendor-tcp", timeout_s=0.2)
    try:
        probe.identify()
        vendor_sim.stands[0].faults.set("probe_disconnect", True)
        with pytest.raises((LinkLost, DeviceTimeout), match="vendor-tcp"):
            probe.sample(16)
        vendor_sim.stands[0].faults.set("probe_disconnect", False)
        assert probe.sample(16).channels["ax"].count == 16
    finally:
        probe.close()


# ---- request mode through a format file -------------------------------------------------------------------
VENDOR_R = """
[device]
name = "Vendor R"
mode = "request"
line_end = "\\r\\n"

[identify]
command = "WHO"
reply = 'ID:(?P<serial>[A-Z0-9]+);FW:(?P<firmware>[a-z0-9.-]+)'

[frame]
pattern = '(?P<sequence>\\d+);(?P<ax>[-0-9.]+);(?P<ay>[-0-9.]+);(?P<az>[-0-9.]+);(?P<temperature_c>[-0-9.]+)'
rate_hz = 500

[frame.scale]
ax = 0.001
ay = 0.001
az = 0.001

[frame.offset]
temperature_c = -273.15

[request]
command = "GET {n}"
end = 'DONE'

[checksum]
kind = "crc16-modbus"
position = "end"
separator = "#"
commands = true

[simulator]
frame = "{sequence};{ax:.3f};{ay:.3f};{az:.3f};{temperature_c:.2f}"
identify = "ID:{serial};FW:{firmware}"
end = "DONE"
"""


def test_a_request_mode_probe_with_a_crc_is_simulated_and_read_over_a_pty_and_tcp(tmp_path):
    path = tmp_path / "vendor-r.toml"
    path.write_text(VENDOR_R)
    with SimulatedLine(stands=1, time_scale=TIME_SCALE, seed=3, probe_format=str(path)) as line:
        stand = line.endpoints()["stands"][0]
        for url in (f"serial://{stand['probe']}?format={path}", f"socket://{stand['probe_tcp']}?format={path}"):
            with open_probe(url, name="vendor-r") as probe:
                identity = probe.identify()
                sample = probe.sample(64)
            assert identity.serial == line.stands[0].probe.serial and identity.firmware
            assert sample.channels["az"].count == 64 and sample.stationary
            assert sample.channels["az"].mean == pytest.approx(1.0, abs=0.05)  # level: gravity along z
            assert sample.channels["temperature_c"].mean == pytest.approx(25.0, abs=0.1)  # kelvin on the wire


def test_the_projects_own_protocol_runs_through_its_format_file_given_by_path(sim_line_default, tmp_path):
    copy = tmp_path / "sentences.toml"
    shutil.copy(FORMATS_DIR / "rig-sentences.toml", copy)
    stand = sim_line_default.endpoints()["stands"][0]
    for url in (f"serial://{stand['probe']}?format={copy}", f"socket://{stand['probe_tcp']}?format={copy}"):
        with open_probe(url) as probe:
            assert probe.format.source == str(copy)
            assert probe.identify().serial == stand["probe_serial"]
            assert probe.sample(32).channels["ax"].count == 32


@pytest.fixture(scope="module")
def sim_line_default():
    with SimulatedLine(stands=1, time_scale=TIME_SCALE, seed=5) as line:
        yield line


def test_the_simulator_refuses_a_format_it_cannot_serve(tmp_path):
    path = tmp_path / "bare.toml"
    path.write_text(_format_text())
    with pytest.raises(ValueError, match=r"simulator\.frame, simulator\.identify"):
        SimulatedLine(stands=1, probe_format=str(path))


# ---- the CLI ----------------------------------------------------------------------------------------------
def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_probe_identify_read_and_raw_with_a_format(vendor_sim, capsys):
    url = f"socket://{vendor_sim.endpoints()['stands'][0]['probe_tcp']}"
    serial = vendor_sim.stands[0].probe.serial
    code, out, _ = _run(capsys, "probe", "identify", url, "--format", "vendor-c", "--json")
    assert code == 0 and json.loads(out)["serial"] == serial
    code, out, _ = _run(capsys, "probe", "read", url + "?format=vendor-c", "--count", "32", "--json")
    assert code == 0 and json.loads(out)["stats"]["ax"]["count"] == 32
    code, out, _ = _run(capsys, "probe", "read", url, "--format", "vendor-c", "--count", "8", "--raw")
    assert code == 0 and "> 'SN?'" in out and f"identify serial={serial}" in out
    assert len(re.findall(r"< 'A,-?\d+,-?\d+,-?\d+,-?\d+' +frame +ax=", out)) >= 8
    # the wrong format (the default, CR LF sentences): the raw view shows what did arrive
    code, out, err = _run(capsys, "probe", "read", url, "--count", "8", "--raw", "--timeout", "0.2")
    assert code == 1 and "> '$ID*0D'" in out and "partial: b'A," in out and "ID request" in err


def test_probe_format_in_a_stations_file_is_relative_to_it(vendor_sim, tmp_path, capsys):
    folder = tmp_path / "line"
    folder.mkdir()
    shutil.copy(VENDOR_C, folder / "our-probe.toml")
    stand = vendor_sim.endpoints()["stands"][0]
    stations = folder / "stations.toml"
    stations.write_text(f'[stands.bench]\nurl = "modbus-tcp://{stand["modbus_tcp"]}"\n'
                        f'probe = "serial://{stand["probe"]}"\nprobe_format = "our-probe.toml"\n')
    (station,) = load_stations(stations)
    assert station.probe_url == f"serial://{stand['probe']}?format={folder / 'our-probe.toml'}"
    assert "probe_format" not in station.options
    code, out, _ = _run(capsys, "probe", "identify", "bench", "--stations", str(stations))
    assert code == 0 and stand["probe_serial"] in out
    stations.write_text(stations.read_text().replace("our-probe.toml", "missing.toml"))
    with pytest.raises(StationsError, match=r"stations\.toml: stand bench: probe_format: .*missing\.toml not found"):
        load_stations(stations)


def test_probe_drivers_lists_the_built_in_schemes_and_the_shipped_formats(capsys):
    code, out, _ = _run(capsys, "probe", "drivers", "--json")
    data = json.loads(out)
    assert code == 0 and data["probes"]["built_in"] == ["serial://", "socket://"]
    assert {f["name"] for f in data["probes"]["formats"]} >= {"rig-sentences", "vendor-c"}
    assert "modbus-tcp://" in data["stands"]["built_in"]


# ---- calibrations: rig calibrate --stations, rig serve, a plugin --------------------------------------------
@pytest.fixture(scope="module")
def vendor_process():
    with sim_process(stands=1, seed=21, extra=("--probe-format", "vendor-c")) as endpoints:
        yield endpoints


def _stations_file(folder: Path, endpoints: dict, probe_link: str) -> Path:
    shutil.copy(VENDOR_C, folder / "vendor-c-probe.toml")
    stand = endpoints["stands"][0]
    probe = f"socket://{stand['probe_tcp']}" if probe_link == "tcp" else f"serial://{stand['probe']}"
    stations = folder / "stations.toml"
    stations.write_text(f'[stands.bench-1]\nurl = "modbus-tcp://{stand["modbus_tcp"]}"\n'
                        f'probe = "{probe}"\nprobe_format = "vendor-c-probe.toml"\n'
                        f'name = "Bench 1"\nreference_certificate = "REF-1"\nreference_due_date = "2099-01-01"\n'
                        f'reference_uncertainty_deg = 0.05\n')
    return stations


@pytest.mark.timeout(180)
def test_a_probe_described_only_by_a_format_file_is_calibrated_through_rig_calibrate_stations(vendor_process, tmp_path):
    stations = _stations_file(tmp_path, vendor_process, "pty")
    db = tmp_path / "cal.db"
    serial = vendor_process["stands"][0]["probe_serial"]
    result = rig("calibrate", "--db", str(db), "--stations", str(stations), "--stand", "bench-1", "--serial", serial,
                 "--operator", "tester", "--option", f"time_scale={TIME_SCALE}",
                 env={"RIG_KEY_DIR": str(tmp_path / "keys")}, timeout_s=150)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "completed: PASS" in result.stdout
    listed = rig("certificates", "list", "--db", str(db), "--serial", serial,
                 env={"RIG_KEY_DIR": str(tmp_path / "keys")})
    assert re.search(rf"{serial}\s+bench-1\s+pass\s+valid", listed.stdout), listed.stdout


@pytest.mark.timeout(180)
def test_a_probe_described_only_by_a_format_file_is_calibrated_through_rig_serve(vendor_process, tmp_path):
    from tests.api_fixtures import LiveServer, free_port, line_load

    stations = _stations_file(tmp_path, vendor_process, "tcp")
    port = free_port()
    env = {**os.environ, "RIG_KEY_DIR": str(tmp_path / "keys"), "PYTHONUNBUFFERED": "1"}
    db = tmp_path / "serve.db"
    process = subprocess.Popen(rig_command("serve", "--host", "127.0.0.1", "--port", str(port), "--db", str(db),
                                           "--stations", str(stations), "--time-scale", str(TIME_SCALE)),
                               env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO)
    lines = line_load.read_until_listening(process, 30)
    server = LiveServer(f"http://127.0.0.1:{port}", db, env, process, "", output=lines)
    try:
        assert any("rig serve: open http://" in line for line in lines), "".join(lines)
        line_load.drain(process, lines)
        line_load.wait_healthy(server.url, tries=50)
        server.rig("users", "add", "op", "--role", "operator", "--password", "operator-password-1")
        server.tokens["operator"] = server.rig("tokens", "create", "--user", "op").stdout.split()[-1]
        serial = vendor_process["stands"][0]["probe_serial"]
        response = server.post("/api/runs", "operator", json={"stand_id": "bench-1", "probe_serial": serial,
                                                               "sequence": "yan2017-36"})
        assert response.status_code == 201, response.text
        run = server.wait_for_run(response.json()["id"], timeout_s=120)
        assert run["state"] == "completed", run
        certificates = server.get(f"/api/certificates?serial={serial}", "operator").json()
        assert [(c["probe_serial"], c["result"]) for c in certificates] == [(serial, "pass")]
    finally:
        server.stop()


PLUGIN_SOURCE = REPO / "tests" / "plugins" / "rig-demo-drivers"


@pytest.fixture(scope="module")
def plugin_path():
    """The plugin package installed with pip into a folder of its own (put on PYTHONPATH), built from a copy of
    tests/plugins/rig-demo-drivers: the project's .venv and the source folder stay as they were, and with its
    own build backend pip needs no package index (--no-index)."""
    folder = Path(tempfile.mkdtemp(prefix="rig-plugin-"))
    try:
        source = folder / "source"
        shutil.copytree(PLUGIN_SOURCE, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
        result = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-index",
                                 "--disable-pip-version-check", "--target", str(folder / "site"), str(source)],
                                capture_output=True, text=True, timeout=170)
        assert result.returncode == 0, result.stdout + result.stderr
        yield folder / "site"
    finally:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.timeout(240)
def test_a_plugin_package_adds_url_schemes_and_a_calibration_runs_through_them(plugin_path, tmp_path):
    env = {"PYTHONPATH": os.pathsep.join([str(plugin_path), str(REPO)]), "RIG_KEY_DIR": str(tmp_path / "keys")}
    listed = rig("probe", "drivers", "--json", env=env)
    assert listed.returncode == 0, listed.stderr
    data = json.loads(listed.stdout)
    assert [p["scheme"] for p in data["probes"]["plugins"]] == ["demo-probe"]
    assert data["probes"]["plugins"][0]["package"] == "rig-demo-drivers"
    assert [p["scheme"] for p in data["stands"]["plugins"]] == ["demo-stand"]
    with sim_process(stands=1, seed=4) as endpoints:
        stand = endpoints["stands"][0]
        result = rig("calibrate", "--db", str(tmp_path / "plugin.db"), "--stand", f"demo-stand://{stand['modbus_tcp']}",
                     "--probe", f"demo-probe://{stand['probe_tcp']}", "--serial", stand["probe_serial"],
                     "--operator", "tester", "--option", f"time_scale={TIME_SCALE}", env=env, timeout_s=150)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "completed: PASS" in result.stdout
    unknown = rig("probe", "identify", "nope://127.0.0.1:1", env=env)
    assert unknown.returncode == 1 and "demo-probe://" in unknown.stderr
