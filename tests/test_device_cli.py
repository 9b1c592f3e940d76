"""`rig stand` and `rig probe` against the simulator, by URL and by configured name."""

from __future__ import annotations

import json

import pytest
from tests.devices_fixtures import endpoint, sim, sim_line  # noqa: F401

from rig.cli.main import main

pytestmark = pytest.mark.timeout(30)


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_stand_move_wait_status_stop_by_url(sim, capsys):
    url = f"modbus-tcp://{endpoint(sim, 'modbus_tcp')}"
    code, out, _ = run(capsys, "stand", "move", url, "--inclination", "20", "--toolface", "40", "--wait",
                       "--dwell", "0", "--json")
    state = json.loads(out)
    assert code == 0 and state["in_position"] and state["inclination_deg"] == pytest.approx(20, abs=0.01)
    code, out, _ = run(capsys, "stand", "status", url)
    assert code == 0 and "in position" in out and "alarms: none" in out
    code, out, _ = run(capsys, "stand", "stop", url, "--json")
    assert code == 0 and json.loads(out)["moving"] is False


def test_stand_by_name_from_a_stations_file_over_ascii(sim, capsys, tmp_path):
    """One format (finding 6): the stations file names the stand, and the stand's name reaches its probe."""
    config = tmp_path / "stations.toml"
    config.write_text(f'[stands.bench]\nurl = "ascii://{endpoint(sim, "ascii", 1)}"\n'
                      f'probe = "serial://{endpoint(sim, "probe", 1)}"\n')
    code, out, _ = run(capsys, "stand", "home", "bench", "--stations", str(config), "--wait", "--dwell", "0")
    assert code == 0 and out.startswith("bench: inclination")
    code, out, _ = run(capsys, "probe", "read", "bench", "--config", str(config), "--count", "32", "--json")
    data = json.loads(out)
    assert code == 0 and data["serial"] == sim.stands[1].probe.serial and data["stats"]["az"]["count"] == 32


def test_an_old_devices_file_is_refused_with_how_to_convert_it(sim, capsys, tmp_path):
    config = tmp_path / "devices.toml"
    config.write_text(f'[stands.bench]\nurl = "ascii://{endpoint(sim, "ascii", 1)}"\n'
                      f'[probes.bench-probe]\nurl = "serial://{endpoint(sim, "probe", 1)}"\n')
    code, _, err = run(capsys, "stand", "status", "bench", "--config", str(config))
    assert code == 1 and "[probes] is the old devices-file format" in err and "probe = " in err
    config.write_text(f'[stands]\nbench = "ascii://{endpoint(sim, "ascii", 1)}"\n')
    code, _, err = run(capsys, "stand", "status", "bench", "--config", str(config))
    assert code == 1 and "bare URL" in err and "convert it to a stations file" in err


def test_a_stand_without_a_reset_command_says_so(sim, capsys, tmp_path):
    """Finding 3: a map may have no reset; `rig stand reset` then says the stand has none."""
    from rig.stand.registermap import MAPS_DIR

    text = (MAPS_DIR / "tx3s.toml").read_text().replace("reset = 4", "")
    (tmp_path / "no-reset.toml").write_text(text)
    config = tmp_path / "stations.toml"
    config.write_text(f'[stands.bench]\nurl = "modbus-tcp://{endpoint(sim, "modbus_tcp")}"\nmap = "no-reset.toml"\n')
    code, _, err = run(capsys, "stand", "reset", "bench", "--stations", str(config))
    assert code == 1 and "the stand has no reset command" in err and "clear the alarm on the stand itself" in err


def test_probe_read_prints_statistics(sim, capsys):
    code, out, _ = run(capsys, "probe", "read", f"socket://{endpoint(sim, 'probe_tcp')}", "--count", "16")
    assert code == 0 and "stationary" in out and "ax" in out


def test_device_errors_are_one_line_naming_the_device(sim, capsys):
    sim.stands[0].faults.set("estop", True)
    url = f"modbus-tcp://{endpoint(sim, 'modbus_tcp')}"
    code, _, err = run(capsys, "stand", "move", url, "--inclination", "5", "--toolface", "0", "--wait")
    assert code == 1 and err.strip() == f"rig stand: error: {url}: alarm estop: the E-stop is pressed"
    code, _, err = run(capsys, "stand", "status", "nosuch")
    assert code == 1 and "neither a URL nor a stand name" in err
    code, _, err = run(capsys, "stand", "status", "modbus-tcp://127.0.0.1:1", "--timeout", "0.1")
    assert code == 1 and "cannot connect" in err and "Traceback" not in err
