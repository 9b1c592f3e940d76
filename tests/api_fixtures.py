"""A live `rig serve --simulate 2` on 127.0.0.1 for the API, UI and schema tests, shared by them all.

One server per test session (started on first use, stopped at exit): starting the simulator,
the engine and uvicorn costs about a second, and every test module needs the same thing. It runs
as a subprocess, exactly as a user starts it, with its own temp database and key folder, a free
port and a high time scale so a 54-pose run takes a few seconds.

    from tests.api_fixtures import server, client_for  # noqa: F401
    def test_x(server): server.get("/api/health", as_="operator")
"""

from __future__ import annotations

import atexit
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from tests.processes import stop_process

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
import line_load  # noqa: E402  - starting `rig serve` and reading its banner, shared with the benchmarks
RIG = [sys.executable, "-m", "rig.cli.main"]
TIME_SCALE = 50
START_TIMEOUT_S = 20
ROLES = ("operator", "qa", "admin")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@dataclass
class LiveServer:
    url: str
    db_path: Path
    env: dict
    process: subprocess.Popen
    admin_password: str
    tokens: dict = field(default_factory=dict)     # role -> bearer token
    passwords: dict = field(default_factory=dict)  # role -> password of the user named after the role
    probe_serials: dict = field(default_factory=dict)  # stand id -> simulated probe serial
    output: list = field(default_factory=list)

    def rig(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        """Run a `rig` command against this server's database."""
        result = subprocess.run([*RIG, *args, "--db", str(self.db_path)], env=self.env, capture_output=True,
                                text=True, timeout=30, cwd=REPO)
        if check and result.returncode != 0:
            raise AssertionError(f"rig {' '.join(args)} failed: {result.stderr}")
        return result

    def client(self, role: str | None = None, **kwargs) -> httpx.Client:
        headers = {"Authorization": f"Bearer {self.tokens[role]}"} if role else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=kwargs.pop("timeout", 20), **kwargs)

    def request(self, method: str, path: str, as_: str | None = None, **kwargs) -> httpx.Response:
        with self.client(as_) as client:
            return client.request(method, path, **kwargs)

    def get(self, path: str, as_: str | None = None, **kwargs) -> httpx.Response:
        return self.request("GET", path, as_, **kwargs)

    def post(self, path: str, as_: str | None = None, **kwargs) -> httpx.Response:
        return self.request("POST", path, as_, **kwargs)

    def wait_for_run(self, run_id: int, timeout_s: float = 30.0) -> dict:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            run = self.get(f"/api/runs/{run_id}", "operator").json()
            if run["state"] in ("completed", "failed", "aborted"):
                return run
            time.sleep(0.2)
        raise AssertionError(f"run {run_id} did not finish within {timeout_s} s")

    def stop(self) -> None:
        stop_process(self.process)


def start_server(tmp: Path, stands: int = 2) -> LiveServer:
    port = free_port()
    env = {**os.environ, "RIG_KEY_DIR": str(tmp / "keys"), "RIG_DB": str(tmp / "rig.db"), "PYTHONUNBUFFERED": "1"}
    command = [*RIG, "serve", "--host", "127.0.0.1", "--port", str(port), "--db", str(tmp / "rig.db"),
               "--simulate", str(stands), "--time-scale", str(TIME_SCALE)]
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO)
    lines = line_load.read_until_listening(process, START_TIMEOUT_S)
    match = re.search(r"first admin created .*user (\S+)\s+password (\S+)", "".join(lines))
    password = match.group(2) if match else None
    if not any("rig serve: open http://" in line for line in lines) and process.poll() is None:
        process.kill()
        raise RuntimeError("rig serve did not start:\n" + "".join(lines))
    if process.poll() is not None or password is None:
        raise RuntimeError("rig serve failed:\n" + "".join(lines))
    url = f"http://127.0.0.1:{port}"
    server = LiveServer(url, tmp / "rig.db", env, process, password, output=lines)
    line_load.drain(process, lines)
    line_load.wait_healthy(url, tries=50)
    server.passwords["admin"] = password
    for role in ("operator", "qa"):
        server.passwords[role] = f"{role}-password-1"
        server.rig("users", "add", role, "--role", role, "--password", server.passwords[role])
    for role in ROLES:
        name = "admin" if role == "admin" else role
        server.tokens[role] = server.rig("tokens", "create", "--user", name).stdout.split()[-1]
    for stand in server.get("/api/stands/status", "admin").json():
        server.probe_serials[stand["stand_id"]] = stand["probe_serial_hint"]
    return server


_shared: dict = {}


def shared_server() -> LiveServer:
    """The session's server (started on first call, stopped when Python exits)."""
    if "server" not in _shared:
        tmp = Path(tempfile.mkdtemp(prefix="rig-api-"))
        server = start_server(tmp)
        _shared["server"] = server

        def stop():
            server.stop()
            shutil.rmtree(tmp, ignore_errors=True)
        atexit.register(stop)
    return _shared["server"]


@pytest.fixture
def server() -> LiveServer:
    return shared_server()


@pytest.fixture
def finished_run(server) -> dict:
    """A completed run on sim-1 with its certificate (made once per session)."""
    if "finished_run" not in _shared:
        response = server.post("/api/runs", "operator", json={
            "stand_id": "sim-1", "probe_serial": server.probe_serials["sim-1"], "sequence": "yan2017-36"})
        assert response.status_code == 201, response.text
        _shared["finished_run"] = server.wait_for_run(response.json()["id"])
    return _shared["finished_run"]
