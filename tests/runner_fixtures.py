"""Shared helpers of the sequencer tests: `rig sim` as a process, `rig` commands, database peeks."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from tests.processes import stop_process

TIME_SCALE = 50.0


def rig_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "rig.cli.main", *args]


def rig(*args: str, timeout_s: float = 120, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(rig_command(*args), capture_output=True, text=True, timeout=timeout_s,
                          env={**os.environ, **(env or {})})


@contextlib.contextmanager
def sim_process(stands: int = 1, seed: int = 1, time_scale: float = TIME_SCALE, extra: tuple[str, ...] = ()):
    """`rig sim` in its own process; yields its endpoints (the JSON line it prints)."""
    process = subprocess.Popen(
        rig_command("sim", "--stands", str(stands), "--modbus-port", "0", "--time-scale", str(time_scale),
                    "--seed", str(seed), *extra),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 20
        line = ""
        while time.monotonic() < deadline and not line:
            line = process.stdout.readline()
            if process.poll() is not None and not line:
                raise RuntimeError(f"rig sim exited: {process.stderr.read()}")
        endpoints = json.loads(line)
        yield endpoints
    finally:
        stop_process(process, signal.SIGTERM)


def stand_url(endpoints: dict, protocol: str = "modbus_tcp", k: int = 0) -> str:
    stand = endpoints["stands"][k]
    return {"modbus_tcp": f"modbus-tcp://{stand['modbus_tcp']}", "ascii": f"ascii://{stand['ascii']}",
            "modbus_rtu": f"modbus-rtu://{stand['modbus_rtu']}"}[protocol]


def probe_url(endpoints: dict, k: int = 0, link: str = "probe") -> str:
    stand = endpoints["stands"][k]
    return f"socket://{stand['probe_tcp']}" if link == "probe_tcp" else f"serial://{stand['probe']}"


def calibrate_args(endpoints: dict, db: Path, protocol: str = "modbus_tcp", k: int = 0, *extra: str) -> list[str]:
    serial = endpoints["stands"][k]["probe_serial"]
    return ["calibrate", "--db", str(db), "--stand", stand_url(endpoints, protocol, k), "--probe",
            probe_url(endpoints, k), "--serial", serial, "--operator", "tester",
            "--option", f"time_scale={TIME_SCALE}", *extra]


@contextlib.contextmanager
def calibrating(endpoints: dict, db: Path, protocol: str = "modbus_tcp", k: int = 0):
    """`rig calibrate` running in its own process (signing key beside the database); killed if left running."""
    env = {**os.environ, "RIG_KEY_DIR": str(db.parent / "keys")}
    process = subprocess.Popen(rig_command(*calibrate_args(endpoints, db, protocol, k)), env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield process
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(10)


def engine_on(line, db_path: Path, **station_options):
    """A RunEngine over the stands of an in-process SimulatedLine, their records kept in the database at
    ``db_path``; ``station_options`` go to rig.runner.stations.simulated_stations (protocols, probe_link)."""
    from rig import store
    from rig.runner import RunEngine
    from rig.runner.stations import bindings, register_stations, simulated_stations

    stations = simulated_stations(line.endpoints(), **station_options)
    with contextlib.closing(store.open_db(db_path)) as db:
        register_stations(db, stations)
    return RunEngine(db_path, bindings(stations))


def wait_for(predicate, timeout_s: float, what: str):
    """Poll ``predicate`` until it is true (returned), or fail after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def committed_poses(db: Path) -> int:
    """How many readings are committed, read as another process would (read-only, WAL)."""
    if not db.exists():
        return 0
    with contextlib.closing(sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)) as conn:
        try:
            return conn.execute("SELECT count(*) FROM pose_readings").fetchone()[0]
        except sqlite3.OperationalError:
            return 0


def integrity(db: Path) -> str:
    with contextlib.closing(sqlite3.connect(db)) as conn:
        return conn.execute("PRAGMA integrity_check").fetchone()[0]
