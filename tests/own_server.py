"""A `rig serve` of a test's own, with the options it tests (--forwarded-allow-ips, --request-timeout-s...).

Why not the shared server (tests/api_fixtures.py): these tests exhaust the per-address sign-in limit,
or need options the shared one does not have. Started as a user starts it, on 127.0.0.1 and a free
port, with no simulated stands unless asked; stopped by the context manager.
"""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from tests.api_fixtures import REPO, RIG, free_port
from tests.processes import stop_process

sys.path.insert(0, str(REPO / "benchmarks"))
import line_load  # noqa: E402

START_TIMEOUT_S = 20


@dataclass
class OwnServer:
    url: str
    port: int
    db_path: Path
    env: dict
    process: subprocess.Popen
    admin_password: str
    output: list = field(default_factory=list)

    def rig(self, *args: str, check: bool = True, **kwargs) -> subprocess.CompletedProcess:
        result = subprocess.run([*RIG, *args, "--db", str(self.db_path)], env=self.env, capture_output=True,
                                text=True, timeout=30, cwd=REPO, stdin=subprocess.DEVNULL, **kwargs)
        if check and result.returncode != 0:
            raise AssertionError(f"rig {' '.join(args)} failed: {result.stderr}")
        return result

    def token(self, user: str = "admin", *extra: str) -> str:
        return self.rig("tokens", "create", "--user", user, *extra).stdout.split()[-1]


@contextlib.contextmanager
def own_server(tmp: Path, *options: str, stands: int = 0):
    port = free_port()
    db = tmp / "rig.db"
    env = {**os.environ, "RIG_KEY_DIR": str(tmp / "keys"), "RIG_DB": str(db), "PYTHONUNBUFFERED": "1"}
    command = [*RIG, "serve", "--host", "127.0.0.1", "--port", str(port), "--db", str(db), "--time-scale", "50",
               *(["--simulate", str(stands)] if stands else []), *options]
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               cwd=REPO)
    try:
        lines = line_load.read_until_listening(process, START_TIMEOUT_S)
        match = re.search(r"first admin created .*user (\S+)\s+password (\S+)", "".join(lines))
        if process.poll() is not None or match is None:
            raise RuntimeError("rig serve did not start:\n" + "".join(lines))
        line_load.drain(process, lines)
        url = f"http://127.0.0.1:{port}"
        line_load.wait_healthy(url, tries=50)
        yield OwnServer(url, port, db, env, process, match.group(2), output=lines)
    finally:
        stop_process(process)


def bearer(token: str) -> dict:
    return {"Authorization": f"Bearer {token}"}


def audit(server: OwnServer, token: str, **query) -> list[dict]:
    response = httpx.get(server.url + "/api/audit", params=query, headers=bearer(token), timeout=10)
    assert response.status_code == 200, response.text
    return response.json()
