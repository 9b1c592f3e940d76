"""Soak through `rig serve`: many consecutive runs started over the API; both of its processes stay flat.

benchmarks/soak.py soaks the run engine in one process. This soaks the service as a line runs it:
`rig serve --simulate N` (a subprocess on 127.0.0.1, its own database and key folder), runs started
with POST /api/runs on every stand at once, in rounds, each round waited for over the API and
followed by a GET /api/stands/status. After every round (no run in flight) the API process and its
engine process are sampled apart from /proc: RSS, open file descriptors, threads. The requests are
made one at a time, so neither process's worker pool has a reason to grow after the first round.

    .venv/bin/python benchmarks/soak_server.py           # 200 runs on 4 stands; docs/benchmarks-soak-server.md
    .venv/bin/python benchmarks/soak_server.py --runs 20 --no-write
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import sys
import tempfile
import time
from contextlib import closing
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import line_load  # noqa: E402
from soak import run_cli  # noqa: E402

SEQUENCE = "yan2017-sphere-12"
SAMPLES_PER_POSE = 8
#: A short procedure QA records for the soak: 12 calibration poses, the 9 of verify-fast, 8 samples a pose.
PROCEDURE = "soak-short"
PROCEDURE_TOML = f"""
name = "{PROCEDURE}"
version = 1
description = "soak benchmark: a short calibration"
calibration = "{SEQUENCE}"
verification = ["verify-fast"]
samples_per_pose = {SAMPLES_PER_POSE}

[decision]
max_inclination_error_deg = 0.2
max_toolface_error_deg = 0.2
"""
DOC = Path(__file__).resolve().parents[1] / "docs" / "benchmarks-soak-server.md"
ENDED = ("completed", "failed", "aborted")
PROCESSES = ("api", "engine")


def settled_sample(pids: dict[str, int], tries: int = 20, period_s: float = 0.05) -> dict:
    """sample() once two reads in a row agree on fds and threads (at most tries reads): `--simulate`'s stands
    live in the API process and close their side of a connection a moment after the run closed its own."""
    previous = sample(pids)
    for _ in range(tries):
        time.sleep(period_s)
        current = sample(pids)
        if all(current[r]["fds"] == previous[r]["fds"] and current[r]["threads"] == previous[r]["threads"]
               for r in pids):
            return current
        previous = current
    return previous


def sample(pids: dict[str, int]) -> dict:
    """RSS (KiB), fds and threads of each process, from /proc."""
    result = {}
    for role, pid in pids.items():
        one = line_load.process_stats(pid)
        if one is None:
            raise RuntimeError(f"the {role} process {pid} is gone")
        result[role] = {"rss_kib": round(one["rss_mib"] * 1024), "fds": one["fds"], "threads": one["threads"]}
    return result


def wait_ended(client: httpx.Client, run_ids: list[int], deadline: float) -> dict[int, str]:
    states: dict[int, str] = {}
    while time.monotonic() < deadline:
        states = {run_id: client.get(f"/api/runs/{run_id}").json()["state"] for run_id in run_ids}
        if all(state in ENDED for state in states.values()):
            return states
        time.sleep(0.1)
    raise RuntimeError(f"runs not ended by the deadline: {states}")


def soak(runs: int = 200, stands: int = 4, time_scale: float = 200.0, timeout_s: float = 1800.0,
         tmp: Path | None = None) -> dict:
    own_tmp = tmp is None
    tmp = tmp or Path(tempfile.mkdtemp(prefix="rig-soak-"))
    server = line_load.start_server(tmp, stands, time_scale, "modbus_tcp,modbus_rtu,ascii", seed=7)
    try:
        tokens = line_load.make_tokens(server)
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {tokens['operator']}"},
                          timeout=20) as client:
            health = client.get("/api/health").json()
            pids = {"api": server.process.pid, "engine": health["engine_pid"]}
            serials = {s["stand_id"]: s["probe_serial_hint"] for s in client.get("/api/stands/status").json()}
            line_load.add_procedure(server, tokens["qa"], PROCEDURE_TOML)
            baseline = settled_sample(pids)
            samples, states = [], {}
            started = time.monotonic()
            deadline = started + timeout_s
            while len(samples) * stands < runs:
                ids = []
                for stand_id, serial in sorted(serials.items()):
                    response = client.post("/api/runs", json={"stand_id": stand_id, "probe_serial": serial,
                                                              "procedure": PROCEDURE})
                    if response.status_code != 201:
                        raise RuntimeError(f"start on {stand_id}: {response.status_code} {response.text}")
                    ids.append(response.json()["id"])
                for state in wait_ended(client, ids, deadline).values():
                    states[state] = states.get(state, 0) + 1
                client.get("/api/stands/status").raise_for_status()
                samples.append({"run": (len(samples) + 1) * stands, "at_s": time.monotonic() - started,
                                **settled_sample(pids)})
            elapsed = time.monotonic() - started
            restarts = client.get("/api/health").json()["engine_restarts"]
    finally:
        server.stop()
    with closing(sqlite3.connect(f"file:{server.db}?mode=ro", uri=True)) as db:
        certificates = db.execute("SELECT count(*) FROM certificates").fetchone()[0]
        integrity = db.execute("PRAGMA integrity_check").fetchone()[0]
    if own_tmp:
        shutil.rmtree(tmp, ignore_errors=True)
    return summarise(baseline, samples, states, certificates, integrity, elapsed, stands, time_scale, restarts)


def summarise(baseline, samples, states, certificates, integrity, elapsed, stands, time_scale, restarts) -> dict:
    half = samples[len(samples) // 2:] or samples
    slopes = {}
    for role in PROCESSES:
        x = np.array([s["run"] for s in half], dtype=float)
        y = np.array([s[role]["rss_kib"] for s in half], dtype=float)
        slopes[role] = float(np.polyfit(x, y, 1)[0]) if len(half) >= 2 else 0.0
    return {"runs": sum(states.values()), "stands": stands, "time_scale": time_scale, "states": states,
            "certificates": certificates, "integrity": integrity, "elapsed_s": elapsed, "engine_restarts": restarts,
            "baseline": baseline, "samples": samples, "rss_slope_kib_per_run": slopes,
            "fds": {role: sorted({s[role]["fds"] for s in samples}) for role in PROCESSES},
            "threads": {role: sorted({s[role]["threads"] for s in samples}) for role in PROCESSES}}


def markdown(result: dict) -> str:
    rows = result["samples"]
    picks = sorted({0, len(rows) // 4, len(rows) // 2, 3 * len(rows) // 4, len(rows) - 1})
    table = ["| after run | wall s | API RSS MiB | API fds | API threads | engine RSS MiB | engine fds "
             "| engine threads |", "|---:|---:|---:|---:|---:|---:|---:|---:|"]

    def cells(s: dict) -> str:
        return " | ".join(f"{s[r]['rss_kib'] / 1024:.1f} | {s[r]['fds']} | {s[r]['threads']}" for r in PROCESSES)
    table.append(f"| 0 (before) | 0 | {cells(result['baseline'])} |")
    for i in picks:
        table.append(f"| {rows[i]['run']} | {rows[i]['at_s']:.0f} | {cells(rows[i])} |")
    slope = result["rss_slope_kib_per_run"]
    return f"""# Soak through `rig serve`: {result['runs']} consecutive runs on {result['stands']} stands

`benchmarks/soak_server.py`: `rig serve --simulate {result['stands']} --time-scale {result['time_scale']:g}` (stands
Modbus TCP, Modbus RTU, ASCII, TCP), each stand running procedure `{PROCEDURE}` (`{SEQUENCE}` + `verify-fast`, 21 poses,
{SAMPLES_PER_POSE} samples a pose) started with POST /api/runs, all stands at once, in rounds waited for
over the API. After each round: RSS, open file descriptors and threads of the API process and of its engine
process, from /proc. (benchmarks/soak.py soaks the engine alone: docs/benchmarks-soak.md.)

Measured on this machine ({os.cpu_count()} CPUs), {time.strftime('%Y-%m-%d')}:

- runs ended: {result['runs']} ({', '.join(f'{v} {k}' for k, v in sorted(result['states'].items()))}),
  certificates committed: {result['certificates']}, `PRAGMA integrity_check`: {result['integrity']}, engine
  restarts: {result['engine_restarts']}; wall time {result['elapsed_s']:.0f} s.
- RSS slope over the second half of the rounds: API process **{slope['api']:.1f} KiB per run**, engine process
  **{slope['engine']:.1f} KiB per run**.
- open file descriptors after each round: API {', '.join(map(str, result['fds']['api']))}, engine
  {', '.join(map(str, result['fds']['engine']))}; threads: API {', '.join(map(str, result['threads']['api']))},
  engine {', '.join(map(str, result['threads']['engine']))}.

{chr(10).join(table)}

`tests/test_soak.py` runs 20 of these runs in the suite and asserts that both processes have, after the last
round, the descriptors and threads they had after the first.
"""


def main(argv=None) -> int:
    return run_cli(argv, __doc__.splitlines()[0], soak, markdown, DOC)


if __name__ == "__main__":
    sys.exit(main())
