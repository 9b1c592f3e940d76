"""Findings 5 and 6 end to end: one stations file, with a relative map path, serves `rig stand`, `rig probe`,
`rig calibrate` and `rig serve`, run from another directory. The stand is the shipped example of another
vendor (vendor-int32: unit 7, int32 low word first, E-stop status bit, alarm codes), served by `rig sim --map`."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from rig.stand.registermap import MAPS_DIR
from tests.runner_fixtures import rig_command, sim_process

pytestmark = pytest.mark.timeout(150)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import line_load  # noqa: E402


def rig_in(folder: Path, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(rig_command(*args), capture_output=True, text=True, timeout=120, cwd=folder,
                          env={**os.environ, "PYTHONPATH": str(line_load.REPO), **(env or {})})


def test_one_stations_file_serves_every_command(tmp_path):
    line = tmp_path / "line"
    (line / "maps").mkdir(parents=True)
    shutil.copy(MAPS_DIR / "vendor-int32.toml", line / "maps" / "vendor.toml")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    with sim_process(seed=12, extra=("--map", "vendor-int32")) as endpoints:
        stand = endpoints["stands"][0]
        stations = line / "stations.toml"
        stations.write_text(
            f'[stands.vendor-1]\nurl = "modbus-tcp://{stand["modbus_tcp"]}"\nmap = "maps/vendor.toml"\n'
            f'probe = "socket://{stand["probe_tcp"]}"\nname = "Vendor stand 1"\nreference_certificate = "CAL-1"\n'
            'reference_due_date = "2099-12-31"\nreference_uncertainty_deg = 0.05\n')
        relative = os.path.relpath(stations, elsewhere)  # the file given relative to the current directory
        status = rig_in(elsewhere, "stand", "status", "vendor-1", "--stations", relative, "--json")
        assert status.returncode == 0, status.stderr
        assert json.loads(status.stdout)["alarms"] == []
        probe = rig_in(elsewhere, "probe", "identify", "vendor-1", "--stations", relative)
        assert probe.returncode == 0 and stand["probe_serial"] in probe.stdout, probe.stderr
        db = tmp_path / "runs.db"
        keys = {"RIG_KEY_DIR": str(tmp_path / "keys")}
        calibrate = rig_in(elsewhere, "calibrate", "--stations", relative, "--stand", "vendor-1", "--serial",
                           stand["probe_serial"], "--sequence", "yan2017-sphere-12", "--operator", "tester",
                           "--db", str(db), "--option", "time_scale=50", "--option", "verification=verify-smoke",
                           "--option", "samples_per_pose=16", "--quiet", env=keys)
        assert calibrate.returncode == 0, calibrate.stdout + calibrate.stderr
        listed = rig_in(elsewhere, "certificates", "list", "--db", str(db), "--json", env=keys)
        certificate_id = json.loads(listed.stdout)[0]["id"]
        exported = tmp_path / "cert.json"
        assert rig_in(elsewhere, "certificates", "export", str(certificate_id), "--format", "json", "-o",
                      str(exported), "--db", str(db), env=keys).returncode == 0
        verified = rig_in(elsewhere, "certificates", "verify", str(exported), env=keys)
        assert verified.returncode == 0, verified.stdout + verified.stderr
        serve = subprocess.Popen(rig_command("serve", "--host", "127.0.0.1", "--port", "0", "--db",
                                             str(tmp_path / "serve.db"), "--stations", relative),
                                 cwd=elsewhere, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                 env={**os.environ, **keys, "PYTHONPATH": str(line_load.REPO)})
        try:
            output = "".join(line_load.read_until_listening(serve, 60))
            assert "rig serve: 1 stand(s)" in output and "open http://" in output, output
        finally:
            serve.send_signal(signal.SIGINT)
            serve.wait(20)
