"""Stations files: the documented example loads, bad files are refused, the record reconnects alone."""

import re
from pathlib import Path

import pytest

from rig.stations import StationsError, load_stations, simulated_stations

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
