"""Stations files: the documented example loads, bad files are refused, the record reconnects alone."""

import re
from pathlib import Path

import pytest

from rig.runner.stations import StationsError, load_stations, simulated_stations

DOC = Path(__file__).resolve().parents[1] / "docs" / "stations.md"


def test_the_documented_example_loads(tmp_path):
    example = re.search(r"```toml\n(.*?)```", DOC.read_text(), re.S).group(1)
    (tmp_path / "stations.toml").write_text(example)
    stations = {s.id: s for s in load_stations(tmp_path / "stations.toml")}
    assert set(stations) == {"line-1", "line-2"}
    one = stations["line-1"]
    assert one.record["reference_due_date"] == "2027-06-30" and one.record["reference_uncertainty_deg"] == 0.05
    assert one.options == {"map": "tx3s"}
    assert one.url_with_options() == "modbus-tcp://192.0.2.10:502?unit=1&map=tx3s"
    assert stations["line-2"].url_with_options() == "ascii:///dev/ttyS1?commands=tx3s-ascii"


@pytest.mark.parametrize("text, message", [
    ("", "has no [stands.NAME]"),
    ("[stands.a]\nurl = 'modbus-tcp://h:1'\n", "needs both 'url'"),
    ("[stands.a]\nurl = 'x://'\nprobe = 'serial:///dev/x'\nreference_due_date = 'soon'\n", "YYYY-MM-DD"),
    ("[stands.a\n", "not valid TOML"),
])
def test_bad_stations_files(tmp_path, text, message):
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(StationsError, match=re.escape(message)):
        load_stations(tmp_path / "s.toml")


def test_missing_file():
    with pytest.raises(StationsError, match="no such stations file"):
        load_stations("/nonexistent/stations.toml")


def test_simulated_stations_cycle_protocols():
    endpoints = {"stands": [
        {"id": f"sim-{k}", "modbus_tcp": f"127.0.0.1:{5020 + k}", "modbus_rtu": "/dev/pts/1", "ascii": f"/dev/pts/{k}",
         "probe": f"/dev/pts/{10 + k}", "probe_tcp": f"127.0.0.1:{5030 + k}", "unit": 1} for k in (1, 2, 3)]}
    stations = simulated_stations(endpoints, protocols=("modbus_tcp", "ascii"))
    assert [s.stand_url.split(":")[0] for s in stations] == ["modbus-tcp", "ascii", "modbus-tcp"]
    assert stations[1].probe_url == "serial:///dev/pts/12"
    assert simulated_stations(endpoints, probe_link="probe_tcp")[0].probe_url == "socket://127.0.0.1:5031"
    with pytest.raises(ValueError, match="unknown simulated protocol"):
        simulated_stations(endpoints, protocols=("can",))


def test_a_stations_file_names_stands_and_their_probes_for_the_device_commands(tmp_path):
    from tests.runner_fixtures import rig, sim_process

    with sim_process(seed=2) as endpoints:
        stand = endpoints["stands"][0]
        (tmp_path / "stations.toml").write_text(
            f'[stands.line-1]\nurl = "modbus-tcp://{stand["modbus_tcp"]}"\nprobe = "serial://{stand["probe"]}"\n')
        status = rig("stand", "status", "line-1", "--stations", str(tmp_path / "stations.toml"), "--json")
        assert status.returncode == 0, status.stderr
        read = rig("probe", "read", "line-1", "--stations", str(tmp_path / "stations.toml"), "--count", "8")
        assert read.returncode == 0 and "ax" in read.stdout, read.stderr


def test_relative_paths_are_taken_from_the_stations_files_folder(tmp_path, monkeypatch):
    """Finding 5: a relative `map` resolved against the current directory, not the file's folder."""
    folder = tmp_path / "line"
    (folder / "maps").mkdir(parents=True)
    shipped = Path(__file__).resolve().parents[1] / "rig" / "stand" / "maps" / "vendor-int32.toml"
    (folder / "maps" / "vendor.toml").write_text(shipped.read_text())
    (folder / "stations.toml").write_text(
        '[stands.a]\nurl = "modbus-tcp://192.0.2.1:502"\nmap = "maps/vendor.toml"\nprobe = "serial:///dev/x"\n'
        '[stands.b]\nurl = "modbus-tcp://192.0.2.2:502?unit=7&map=maps/vendor.toml"\nprobe = "serial:///dev/y"\n'
        '[stands.c]\nurl = "ascii:///dev/ttyS0"\ncommands = "tx3s-ascii"\nprobe = "serial:///dev/z"\n')
    monkeypatch.chdir(tmp_path)  # elsewhere: the paths must not depend on it
    stations = {s.id: s for s in load_stations("line/stations.toml")}
    assert stations["a"].options["map"] == str(folder.resolve() / "maps" / "vendor.toml")
    assert "map=" + str(folder.resolve() / "maps" / "vendor.toml").replace("/", "%2F") in stations["b"].stand_url
    assert stations["c"].options["commands"] == "tx3s-ascii"  # a shipped name stays a name
    from rig.stand import open_stand

    for stand_id in ("a", "b"):
        stand = open_stand(stations[stand_id].url_with_options())
        assert stand.map.name == "vendor-int32" and stand.unit_id == 7
        stand.close()


@pytest.mark.parametrize("text, message", [
    ("[stands.a]\nurl = 'modbus-tcp://h:1'\nprobe = 'serial:///dev/x'\nofset = 3\n",
     "[stands.a]: unknown key 'ofset'"),
    ("[stands.a]\nurl = 'modbus-tcp://h:1'\nprobe = 'serial:///dev/x'\n[line]\nname = 'x'\n",
     "unknown top-level key 'line'"),
    ("[stands.a]\nurl = 'modbus-tcp://h:1'\nprobe = 'serial:///dev/x'\nunit = 'seven'\n", "unit must be a number"),
])
def test_unknown_keys_and_bad_driver_options_are_refused(tmp_path, text, message):
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(StationsError, match=re.escape(message)) as caught:
        load_stations(tmp_path / "s.toml")
    assert str(tmp_path / "s.toml") in str(caught.value)


def test_has_reference_record():
    from rig.runner.stations import has_reference_record

    assert has_reference_record({"reference_certificate": "NIM-2026-0042", "reference_uncertainty_deg": 0.05})
    assert not has_reference_record({"id": "modbus-tcp://h:1", "reference_uncertainty_deg": 0.05})
    assert not has_reference_record({"reference_certificate": "  "}) and not has_reference_record(None)
