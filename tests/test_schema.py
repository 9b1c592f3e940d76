"""schemathesis against the live server's /openapi.json: no generated request makes a server error.

Its own server (not the shared one): schemathesis revokes tokens, disables users and aborts runs
with the ids it makes up, which would pull the rug from under the other tests. Bounded: a few
examples per operation, a fixed seed, a per-request timeout, no coverage phase (it takes half a
minute here and trips over a hypothesis-internal error on one operation), and an admin token so the requests
reach the handlers rather than stopping at 401.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from tests.api_fixtures import REPO, start_server

SCHEMATHESIS = Path(sys.executable).parent / "schemathesis"


def test_schemathesis_finds_no_server_error(tmp_path):
    server = start_server(tmp_path, stands=1)
    try:
        # one finished run and certificate, so run and certificate ids 1 exist for the generator
        run = server.post("/api/runs", "operator", json={"stand_id": "sim-1",
                                                         "probe_serial": server.probe_serials["sim-1"]}).json()
        server.wait_for_run(run["id"])
        result = subprocess.run(
            [str(SCHEMATHESIS), "run", f"{server.url}/openapi.json", "--checks", "not_a_server_error",
             "--max-examples", "10", "--seed", "1", "--phases", "examples,fuzzing,stateful", "--request-timeout", "10", "--workers", "4",
             "--header", f"Authorization: Bearer {server.tokens['admin']}",
             # the admin must not revoke its own token or disable itself half-way
             "--exclude-path", "/api/tokens/{token_id}", "--exclude-method", "PATCH"],
            capture_output=True, text=True, timeout=80, cwd=REPO, env={**os.environ, "NO_COLOR": "1"})
        report = result.stdout[-4000:] + result.stderr[-2000:]
        assert result.returncode == 0, report
        passed = re.search(r"(\d+) passed", result.stdout)  # the summary's wording varies with the phases run
        assert passed and int(passed.group(1)) > 0 and "Server error" not in result.stdout, report
        # A client that hangs up mid-stream makes FastAPI's SSE keep-alive task log BrokenResourceError
        # (not an answer to anyone); any other traceback is a server error the checks missed.
        server_log = "".join(server.output)
        failures = [block for block in server_log.split("ERROR:")[1:]
                    if "Traceback" in block and "anyio.BrokenResourceError" not in block]
        assert not failures, failures[0][-4000:]
    finally:
        server.stop()
