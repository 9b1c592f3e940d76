"""`rig serve --simulate N --probe-format FILE`: the in-process simulated probes speak a probe format file and
the stands' probe URLs carry ?format=, so a run (its identify and its readings) goes through the format driver;
--probe-format without --simulate, and a format file that is missing, invalid or not servable, are refused
before the port is bound."""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import time
from contextlib import closing
from urllib.parse import parse_qsl, urlsplit

import httpx
import pytest

from rig.probe.probe_format import FORMATS_DIR
from rig.runner.stations import checked_probe_format, simulated_stations
from tests.api_fixtures import REPO, RIG
from tests.own_server import bearer, own_server

pytestmark = pytest.mark.timeout(150)
RUN_TIMEOUT_S = 100
FINISHED = ("completed", "failed", "aborted", "rejected", "awaiting_release")


def test_a_run_through_rig_serve_simulate_probe_format_completes_with_a_certificate(tmp_path):
    folder = tmp_path / "my probes"  # a space, and a '+', in the path: the probe URL must quote them
    folder.mkdir()
    fmt = folder / "vendor c+1.toml"
    shutil.copy(FORMATS_DIR / "vendor-c.toml", fmt)
    with own_server(tmp_path, "--probe-format", str(fmt), stands=1) as server:
        assert f"probe format {fmt}" in "".join(server.output), "".join(server.output)
        server.rig("users", "add", "op", "--role", "operator", "--password", "operator-password-1")
        operator = bearer(server.token("op"))
        with closing(sqlite3.connect(server.db_path)) as db:
            (probe_url,) = db.execute("SELECT probe_url FROM stands WHERE id = 'sim-1'").fetchone()
        assert dict(parse_qsl(urlsplit(probe_url).query))["format"] == str(fmt), probe_url
        with httpx.Client(base_url=server.url, headers=operator, timeout=20) as client:
            status = client.get("/api/stands/sim-1/status")
            assert status.status_code == 200, status.text
            serial = status.json()["probe_serial_hint"]
            started = client.post("/api/runs", json={"stand_id": "sim-1", "probe_serial": serial,
                                                     "procedure": "yan2017-fast"})
            assert started.status_code == 201, started.text  # the probe's identify, through the format, said `serial`
            run_id = started.json()["id"]
            deadline = time.monotonic() + RUN_TIMEOUT_S
            while (run := client.get(f"/api/runs/{run_id}").json())["state"] not in FINISHED:
                assert time.monotonic() < deadline, f"run {run_id} did not finish within {RUN_TIMEOUT_S} s: {run}"
                time.sleep(0.25)
            assert run["state"] == "completed", run
            certificates = client.get("/api/certificates", params={"serial": serial}).json()
            assert [(c["probe_serial"], c["result"]) for c in certificates] == [(serial, "pass")]


def serve(tmp_path, *options: str, cwd=REPO) -> subprocess.CompletedProcess:
    env = {**os.environ, "RIG_KEY_DIR": str(tmp_path / "keys"), "PYTHONPATH": str(REPO)}
    return subprocess.run([*RIG, "serve", "--host", "127.0.0.1", "--port", "0", "--db", str(tmp_path / "rig.db"),
                           *options], env=env, capture_output=True, text=True, timeout=30, cwd=cwd,
                          stdin=subprocess.DEVNULL)


def test_probe_format_without_simulate_or_with_a_bad_file_is_refused_before_listening(tmp_path):
    alone = serve(tmp_path, "--probe-format", "vendor-c")
    assert alone.returncode == 1 and "--probe-format is for --simulate N" in alone.stderr, alone.stderr
    missing = tmp_path / "no such format.toml"
    refused = serve(tmp_path, "--simulate", "1", "--probe-format", str(missing))
    assert refused.returncode == 1 and str(missing) in refused.stderr and "not found" in refused.stderr, refused.stderr
    invalid = tmp_path / "broken.toml"
    invalid.write_text("[device\n")
    refused = serve(tmp_path, "--simulate", "1", "--probe-format", "broken.toml", cwd=tmp_path)
    assert refused.returncode == 1 and f"{invalid}: not valid TOML" in refused.stderr, refused.stderr
    unservable = tmp_path / "no-simulator.toml"  # a valid format the simulator has no lines for
    text = (FORMATS_DIR / "vendor-c.toml").read_text()
    unservable.write_text(text[:text.index("[simulator]")])
    not_served = serve(tmp_path, "--simulate", "1", "--probe-format", str(unservable))
    assert not_served.returncode == 1 and f"{unservable}: the simulator cannot serve" in not_served.stderr, \
        not_served.stderr
    for result in (alone, refused, not_served):
        assert "rig serve: open http://" not in result.stdout and "first admin" not in result.stdout  # nothing began


def test_the_simulated_stations_probe_urls_name_the_format_by_absolute_path_quoted(tmp_path, monkeypatch):
    (tmp_path / "a b").mkdir()
    shutil.copy(FORMATS_DIR / "vendor-c.toml", tmp_path / "a b" / "v&c #1.toml")
    monkeypatch.chdir(tmp_path)
    chosen = checked_probe_format("a b/v&c #1.toml")  # relative to the current directory
    assert chosen == str(tmp_path / "a b" / "v&c #1.toml")
    assert checked_probe_format("vendor-c") == "vendor-c"  # a shipped name stays a name
    endpoints = {"stands": [{"id": "sim-1", "modbus_tcp": "127.0.0.1:1", "probe": "/dev/pts/9",
                             "probe_tcp": "127.0.0.1:2"}]}
    (station,) = simulated_stations(endpoints, probe_format=chosen)
    parts = urlsplit(station.probe_url)
    assert parts.path == "/dev/pts/9" and dict(parse_qsl(parts.query)) == {"format": chosen}, station.probe_url
    (plain,) = simulated_stations(endpoints)
    assert plain.probe_url == "serial:///dev/pts/9"
