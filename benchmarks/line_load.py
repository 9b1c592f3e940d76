"""Load and scale of one `rig serve`: N simulated stands run whole calibrations at once while a client
loop queries runs and certificates at a fixed rate. Results: docs/benchmarks-load.md and .png.

    .venv/bin/python benchmarks/line_load.py                      # 1, 4, 16 and 32 stands (about 6 min)
    .venv/bin/python benchmarks/line_load.py --stands 4 --no-write  # one scenario, print only

What is measured (docs/benchmarks-load.md defines each):
- software overhead per pose: the wall time between two committed poses of a run, minus what the
  simulated stand and probe need by physics: the pure motion time of the move (rig.sim.physics,
  command to settled in the 0.002° window, at the time scale), the runner's dwell in position and
  the sampling time (samples / (100 Hz × time scale)), times the settle attempts; plus its split by
  the reading's timing_s (move and wait / settle and sample / the rest: commit, events, checkpoint);
- API latency of the client loop (each request's wall time on a keep-alive loopback connection);
- the server's CPU (utime + stime from /proc/PID/stat) and memory (VmRSS, VmHWM), threads, open fds;
- that every run completed with its certificate committed (checked in the database after the server stopped).

The server is a subprocess on 127.0.0.1 with its own temp database and key folder, exactly as a
user starts it; every wait here is bounded.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rig.stand.motion import DEFAULT_PROFILE  # noqa: E402
from benchmarks_index import rebuild  # noqa: E402

RIG = [sys.executable, "-m", "rig.cli.main"]
PROBE_RATE_HZ = 100.0  # the simulated probe's nominal rate, × time scale
TICKS = (1, 4, 16, 32)
DEFAULT_TIME_SCALE = 2.0  # twice a real line's device traffic (docs/benchmarks-load.md)
DEFAULT_RATE = 50.0
DEFAULT_PROTOCOLS = "modbus_tcp,modbus_rtu,ascii"
TARGET_OVERHEAD_P99_MS = 50.0
TARGET_LATENCY_P99_MS = 100.0


# ----- the server --------------------------------------------------------------------------------------
@dataclass
class Server:
    process: subprocess.Popen
    url: str
    db: Path
    env: dict
    control: str | None
    output: list = field(default_factory=list)
    sim_process: subprocess.Popen | None = None  # `rig sim` in its own process, when not in the server's
    serials: dict = field(default_factory=dict)  # stand id -> the serial of the simulated probe on it

    def rig(self, *args: str) -> str:
        result = subprocess.run([*RIG, *args, "--db", str(self.db)], env=self.env, capture_output=True, text=True,
                                timeout=30, cwd=REPO)
        if result.returncode != 0:
            raise RuntimeError(f"rig {' '.join(args)}: {result.stderr}")
        return result.stdout

    def stop(self, timeout_s: float = 20.0) -> int:
        for process in (self.process, self.sim_process):
            if process is not None and process.poll() is None:
                process.send_signal(signal.SIGINT)
                try:
                    process.wait(timeout_s)
                except subprocess.TimeoutExpired:
                    process.kill()
                    process.wait(5)
        return self.process.returncode


def start_sim(stands: int, time_scale: float, protocols: str, seed: int, tmp: Path, nice: int = 0) -> tuple:
    """`rig sim` in a process of its own and a stations file for its stands: (process, endpoints, path).
    ``nice``: its scheduling priority (negative needs root): real stands have CPUs of their own."""
    from rig.runner.stations import simulated_stations

    niced = ["nice", "-n", str(nice)] if nice else []
    process = subprocess.Popen([*niced, *RIG, "sim", "--stands", str(stands), "--modbus-port", "0", "--time-scale",
                                format(time_scale, "g"), "--seed", str(seed)],
                               stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=REPO)
    line = process.stdout.readline()
    if not line:
        process.kill()
        raise RuntimeError("rig sim did not start")
    endpoints = json.loads(line)
    stations = simulated_stations(endpoints, protocols=tuple(protocols.split(",")))
    lines = []
    for station in stations:
        lines.append(f'[stands."{station.id}"]')
        lines.append(f"url = {json.dumps(station.stand_url)}")
        lines.append(f"probe = {json.dumps(station.probe_url)}")
        lines += [f"{key} = {json.dumps(value)}" for key, value in station.record.items()]
    path = tmp / "stations.toml"
    path.write_text("\n".join(lines) + "\n")
    return process, endpoints, path


def start_server(tmp: Path, stands: int, time_scale: float, protocols: str = DEFAULT_PROTOCOLS, seed: int = 1,
                 db: Path | None = None, extra: tuple[str, ...] = (), timeout_s: float = 30.0,
                 separate_sim: bool = False, new_session: bool = False, sim_nice: int = 0) -> Server:
    """`rig serve` on a free 127.0.0.1 port, with N simulated stands in its own process (`--simulate N`) or,
    with ``separate_sim``, in a `rig sim` process reached through a stations file as real stands are.
    ``new_session``: in a process group of its own, as a terminal or a service manager starts it."""
    db = db or tmp / "rig.db"
    env = {**os.environ, "RIG_KEY_DIR": str(tmp / "keys"), "RIG_DB": str(db), "PYTHONUNBUFFERED": "1"}
    sim_process = endpoints = None
    if separate_sim:
        sim_process, endpoints, stations_path = start_sim(stands, time_scale, protocols, seed, tmp, sim_nice)
        command = [*RIG, "serve", "--host", "127.0.0.1", "--port", "0", "--db", str(db), "--stations",
                   str(stations_path), "--time-scale", format(time_scale, "g"), *extra]
    else:
        command = [*RIG, "serve", "--host", "127.0.0.1", "--port", "0", "--db", str(db), "--simulate", str(stands),
                   "--time-scale", format(time_scale, "g"), "--sim-protocols", protocols, "--seed", str(seed),
                   *extra]
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               cwd=REPO, start_new_session=new_session)
    lines = read_until_listening(process, timeout_s)
    found = "".join(lines)
    url = m.group(1) if (m := re.search(r"open (http://\S+?)/ ", found)) else None
    control = m.group(1) if (m := re.search(r"simulator control (\S+)", found)) else None
    if url is None:
        for started in (process, sim_process):
            if started is not None and started.poll() is None:
                started.kill()
                started.wait(5)
        raise RuntimeError("rig serve did not start:\n" + "".join(lines))

    drain(process, lines)
    serials = {stand["id"]: stand["probe_serial"] for stand in endpoints["stands"]} if endpoints else {}
    server = Server(process, url, db, env, endpoints["control"] if endpoints else control, lines, sim_process,
                    serials)
    wait_healthy(url)
    return server


def read_until_listening(process: subprocess.Popen, timeout_s: float) -> list[str]:
    """`rig serve`'s output up to and including its "open http://..." line (or its exit, or the deadline)."""
    lines: list[str] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if not line:
            if process.poll() is not None:
                break
            continue
        lines.append(line)
        if "rig serve: open http://" in line:
            break
    return lines


def drain(process: subprocess.Popen, lines: list[str]) -> None:
    """Keep reading the server's output in the background, so its pipe never fills and blocks it."""
    def read():
        for line in process.stdout:
            lines.append(line)
    threading.Thread(target=read, daemon=True).start()


def wait_healthy(url: str, tries: int = 100) -> None:
    """Until GET /api/health answers 200, at most ``tries`` times 0.1 s."""
    for _ in range(tries):
        try:
            if httpx.get(url + "/api/health", timeout=1).status_code == 200:
                return
        except httpx.HTTPError:
            time.sleep(0.1)


def make_tokens(server: Server) -> dict[str, str]:
    """A user and a bearer token per role (the first admin exists already if the database was new)."""
    tokens = {}
    for role in ("operator", "qa", "admin"):
        name = "admin" if role == "admin" else f"load-{role}"
        if role != "admin":
            try:
                server.rig("users", "add", name, "--role", role, "--password", f"{role}-password-1")
            except RuntimeError as error:
                if "exists" not in str(error):
                    raise
        tokens[role] = server.rig("tokens", "create", "--user", name).split()[-1]
    return tokens


def add_procedure(server: Server, qa_token: str, toml: str) -> None:
    """Record a procedure over the API as QA (201), or accept that this server has it already (409)."""
    answer = httpx.post(f"{server.url}/api/procedures", json={"toml": toml}, timeout=20,
                        headers={"Authorization": f"Bearer {qa_token}"})
    if answer.status_code not in (201, 409):
        raise RuntimeError(f"adding a procedure: {answer.status_code} {answer.text}")


# ----- measuring the server process ---------------------------------------------------------------------
def process_stats(pid: int) -> dict | None:
    """CPU seconds (utime + stime), RSS and its high-water mark (MiB), threads and open fds of one process."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        status = Path(f"/proc/{pid}/status").read_text()
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    fields = stat.rsplit(")", 1)[1].split()
    cpu_s = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # fields 14, 15 of stat
    values = dict(re.findall(r"^(VmRSS|VmHWM|Threads):\s+(\d+)", status, re.M))
    return {"cpu_s": cpu_s, "rss_mib": int(values.get("VmRSS", 0)) / 1024,
            "hwm_mib": int(values.get("VmHWM", 0)) / 1024, "threads": int(values.get("Threads", 0)), "fds": fds}


class ProcSampler:
    """Samples /proc once a period for a process and its children (`rig serve` and its run-engine process):
    CPU seconds, RSS, threads, open file descriptors, summed; and the CPU of the process itself apart."""

    def __init__(self, pid: int, period_s: float = 1.0):
        self.pid = pid
        self.period_s = period_s
        self.samples: list[dict] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _tree(self) -> list[int]:
        pids, k = [self.pid], 0
        while k < len(pids) and k < 100:
            try:
                for task in os.listdir(f"/proc/{pids[k]}/task"):
                    pids += [int(c) for c in Path(f"/proc/{pids[k]}/task/{task}/children").read_text().split()]
            except (FileNotFoundError, ProcessLookupError, PermissionError):
                pass
            k += 1
        return pids

    def read(self) -> dict | None:
        own = process_stats(self.pid)
        if own is None:
            return None
        parts = [own] + [part for part in map(process_stats, self._tree()[1:]) if part]
        total = {key: sum(part[key] for part in parts) for key in own}
        return {"t": time.monotonic(), **total, "cpu_s_own": own["cpu_s"], "processes": len(parts)}

    def _loop(self) -> None:
        while not self._stop.wait(self.period_s):
            sample = self.read()
            if sample is None:
                return
            self.samples.append(sample)

    def start(self) -> "ProcSampler":
        first = self.read()
        if first:
            self.samples.append(first)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)
        last = self.read()
        if last:
            self.samples.append(last)


# ----- the client loop ------------------------------------------------------------------------------------
class ClientLoop:
    """GETs runs and certificates at ``rate`` requests a second (open loop: a fixed schedule, spread over a few
    threads so that one slow answer does not hold up the next), until stopped, at most max_requests."""

    def __init__(self, url: str, token: str, run_ids: list[int], rate: float = DEFAULT_RATE, threads: int = 4,
                 max_requests: int = 100_000):
        self.url = url
        self.token = token
        self.run_ids = run_ids
        self.rate = rate
        self.threads = threads
        self.max_requests = max_requests
        self.results: list[tuple[str, int, float]] = []  # (what, status, seconds)
        self.errors: list[str] = []
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._workers: list[threading.Thread] = []
        self._certificate_ids: list[int] = []

    def _paths(self, k: int) -> str:
        run_id = self.run_ids[k % len(self.run_ids)]
        kinds = ["/api/runs?limit=50", f"/api/runs/{run_id}", "/api/certificates?limit=50",
                 "/api/certificates/{cert}", f"/api/runs?stand_id=sim-{k % len(self.run_ids) + 1}",
                 "/api/certificates/{cert}/verify"]
        path = kinds[k % len(kinds)]
        if "{cert}" in path:
            with self._lock:
                ids = list(self._certificate_ids)
            path = path.replace("{cert}", str(ids[k % len(ids)])) if ids else "/api/certificates?limit=10"
        return path

    def _worker(self, offset: int) -> None:
        period = self.threads / self.rate
        start = time.monotonic() + offset / self.rate
        k = offset
        with httpx.Client(base_url=self.url, headers={"Authorization": f"Bearer {self.token}"}, timeout=10) as client:
            while not self._stop.is_set() and k < self.max_requests:
                due = start + (k - offset) // self.threads * period
                delay = due - time.monotonic()
                if delay > 0 and self._stop.wait(delay):
                    break
                path = self._paths(k)
                what = re.sub(r"/\d+", "/{id}", path.split("?")[0])
                t0 = time.perf_counter()
                try:
                    response = client.get(path)
                    status = response.status_code
                    if path.startswith("/api/certificates?") and status == 200:
                        ids = [c["id"] for c in response.json()]
                        with self._lock:
                            self._certificate_ids = ids or self._certificate_ids
                except httpx.HTTPError as error:
                    status = 0
                    self.errors.append(f"{path}: {error!r}")
                elapsed = time.perf_counter() - t0
                with self._lock:
                    self.results.append((what, status, elapsed))
                k += self.threads

    def start(self) -> "ClientLoop":
        self.t0 = time.monotonic()
        for offset in range(self.threads):
            worker = threading.Thread(target=self._worker, args=(offset,), daemon=True)
            worker.start()
            self._workers.append(worker)
        return self

    def stop(self) -> None:
        self._stop.set()
        for worker in self._workers:
            worker.join(15)
        self.t1 = time.monotonic()


# ----- overhead from the journal ---------------------------------------------------------------------------
def _ts(text: str) -> float:
    return datetime.strptime(text, "%Y-%m-%dT%H:%M:%S.%fZ").timestamp()


def motion_time_s(start: tuple[float, float, float], target: tuple[float, float, float]) -> float:
    """Sim seconds from the move command until every axis has settled (the one motion model the simulator uses)."""
    return DEFAULT_PROFILE.move_s(start, target)


def pose_overheads(db_path: Path) -> dict[int, list[dict]]:
    """Per run, per committed pose after the first: wall, physics and overhead, seconds (see the module doc)."""
    conn = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)
    conn.row_factory = sqlite3.Row
    try:
        runs = {row["id"]: json.loads(row["options"]) for row in conn.execute("SELECT id, options FROM runs")}
        out: dict[int, list[dict]] = {}
        for run_id, options in runs.items():
            scale = float(options.get("time_scale", 1.0))
            dwell = float(options.get("dwell_s", 0.2)) / scale
            settle_wait = float(options.get("settle_wait_s", 0.5)) / scale
            samples = int(options.get("samples_per_pose", 64))
            sample_s = samples / (PROBE_RATE_HZ * scale)
            rows = conn.execute("SELECT pose_index, attempt, inclination_deg, toolface_deg, azimuth_deg, extra, at "
                                "FROM pose_readings WHERE run_id = ? ORDER BY id", (run_id,)).fetchall()
            # intervals that hold a suspension or pause are not the pipeline's overhead: leave them out
            breaks = [_ts(r["at"]) for r in conn.execute(
                "SELECT at FROM run_events WHERE run_id = ? AND kind = 'state' AND state IN "
                "('suspended', 'paused')", (run_id,))]
            poses = []
            for previous, row in zip(rows, rows[1:]):
                t_prev, t_now = _ts(previous["at"]), _ts(row["at"])
                if any(t_prev <= b <= t_now for b in breaks):
                    continue
                extra = json.loads(row["extra"])
                timing = extra.get("timing_s", {})
                attempts = int(extra.get("settle_attempts", 1))
                motion = motion_time_s((previous["inclination_deg"], previous["toolface_deg"],
                                        previous["azimuth_deg"] or 0.0),
                                       (row["inclination_deg"], row["toolface_deg"], row["azimuth_deg"] or 0.0)) / scale
                wall = t_now - t_prev
                physics = motion + dwell + attempts * sample_s + (attempts - 1) * settle_wait
                move_wait = timing.get("move_and_wait", float("nan"))
                settle_sample = timing.get("settle_and_sample", float("nan"))
                poses.append({"pose_index": row["pose_index"], "wall": wall, "motion": motion, "physics": physics,
                              "overhead": wall - physics, "wait_overhead": move_wait - motion - dwell,
                              "sample_overhead": settle_sample - attempts * sample_s - (attempts - 1) * settle_wait,
                              "rest_overhead": wall - move_wait - settle_sample})
            out[run_id] = poses
        return out
    finally:
        conn.close()


def committed_outcome(db_path: Path) -> dict:
    conn = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)
    try:
        states = dict(conn.execute(
            "SELECT run_id, state FROM run_events WHERE id IN (SELECT max(id) FROM run_events WHERE kind = 'state' "
            "GROUP BY run_id)").fetchall())
        certificates = dict(conn.execute("SELECT run_id, count(*) FROM certificates GROUP BY run_id").fetchall())
        duplicates = conn.execute("SELECT count(*) FROM (SELECT run_id, pose_index FROM pose_readings "
                                  "WHERE attempt = 1 GROUP BY run_id, pose_index HAVING count(*) > 1)").fetchone()[0]
        integrity = conn.execute("PRAGMA integrity_check").fetchone()[0]
        results = dict(conn.execute("SELECT result, count(*) FROM certificates GROUP BY result").fetchall())
    finally:
        conn.close()
    return {"states": states, "certificates": certificates, "duplicate_poses": duplicates, "integrity": integrity,
            "results": results}


# ----- one scenario ------------------------------------------------------------------------------------------
def percentile(values, q) -> float:
    return float(np.percentile(values, q)) if len(values) else float("nan")


def run_scenario(stands: int, time_scale: float = DEFAULT_TIME_SCALE, rate: float = DEFAULT_RATE,
                 protocols: str = DEFAULT_PROTOCOLS, sequence: str = "yan2017-36", options: dict | None = None,
                 timeout_s: float = 300.0, tmp: Path | None = None, log=print, separate_sim: bool = False,
                 sim_nice: int = 0) -> dict:
    """Start a server with ``stands`` simulated stands, one run on each at once, the client loop meanwhile.
    sim_nice: the separate simulator's priority (start_sim)."""
    own_tmp = tmp is None
    tmp = tmp or Path(tempfile.mkdtemp(prefix="rig-load-"))
    load_before = Path("/proc/loadavg").read_text().split()[0]
    server = start_server(tmp, stands, time_scale, protocols, separate_sim=separate_sim, sim_nice=sim_nice)
    try:
        tokens = make_tokens(server)
        headers = {"Authorization": f"Bearer {tokens['operator']}"}
        with httpx.Client(base_url=server.url, headers=headers, timeout=20) as client:
            hints = server.serials or {s["stand_id"]: s["probe_serial_hint"]
                                       for s in client.get("/api/stands/status").json()}
            sampler = ProcSampler(server.process.pid).start()
            sim_sampler = ProcSampler(server.sim_process.pid).start() if server.sim_process else None
            started = time.monotonic()
            run_ids = []
            for stand_id, serial in sorted(hints.items(), key=lambda kv: int(kv[0].split("-")[1])):
                body = {"stand_id": stand_id, "probe_serial": serial, "sequence": sequence}
                if options:
                    body["options"] = options  # only the operator's own (probe_model): a procedure sets the rest
                response = client.post("/api/runs", json=body)
                if response.status_code != 201:
                    raise RuntimeError(f"start on {stand_id}: {response.status_code} {response.text}")
                run_ids.append(response.json()["id"])
            loop = ClientLoop(server.url, tokens["qa"], run_ids, rate=rate).start()
            deadline = started + timeout_s
            finished: dict[int, str] = {}
            while time.monotonic() < deadline and len(finished) < len(run_ids):
                time.sleep(1.0)
                for run in client.get("/api/runs", params={"limit": 1000}).json():
                    if run["id"] in run_ids and run["state"] in ("completed", "failed", "aborted"):
                        finished[run["id"]] = run["state"]
            elapsed = time.monotonic() - started
            loop.stop()
            sampler.stop()
            if sim_sampler:
                sim_sampler.stop()
        exit_code = server.stop()
    except BaseException:
        server.stop(5)
        raise
    outcome = committed_outcome(server.db)
    overheads = pose_overheads(server.db)
    all_poses = [p for run_id in run_ids for p in overheads.get(run_id, [])]
    ms = lambda key: np.array([p[key] for p in all_poses]) * 1000  # noqa: E731
    per_run_p99 = {run_id: percentile([p["overhead"] * 1000 for p in overheads.get(run_id, [])], 99)
                   for run_id in run_ids}
    latencies = np.array([s for _, status, s in loop.results if status]) * 1000
    statuses: dict[int, int] = {}
    for _, status, _ in loop.results:
        statuses[status] = statuses.get(status, 0) + 1
    by_kind: dict[str, list[float]] = {}
    for what, status, seconds in loop.results:
        by_kind.setdefault(what, []).append(seconds * 1000)
    samples = sampler.samples
    cpu_window = samples[-1]["t"] - samples[0]["t"] if len(samples) > 1 else float("nan")
    cpu_percent = 100 * (samples[-1]["cpu_s"] - samples[0]["cpu_s"]) / cpu_window if len(samples) > 1 else float("nan")
    api_cpu_percent = (100 * (samples[-1]["cpu_s_own"] - samples[0]["cpu_s_own"]) / cpu_window
                       if len(samples) > 1 else float("nan"))
    sim_samples = sim_sampler.samples if server.sim_process else []
    sim_cpu_percent = (100 * (sim_samples[-1]["cpu_s"] - sim_samples[0]["cpu_s"])
                       / (sim_samples[-1]["t"] - sim_samples[0]["t"])) if len(sim_samples) > 1 else None
    result = {
        "stands": stands, "time_scale": time_scale, "protocols": protocols, "rate": rate,
        "measured_on": datetime.now().strftime("%Y-%m-%d"),
        "elapsed_s": elapsed, "runs": len(run_ids),
        "completed": sum(1 for r in run_ids if outcome["states"].get(r) == "completed"),
        "certificates": sum(outcome["certificates"].get(r, 0) for r in run_ids),
        "pass": outcome["results"].get("pass", 0), "duplicate_poses": outcome["duplicate_poses"],
        "integrity": outcome["integrity"], "final_states": {r: outcome["states"].get(r) for r in run_ids},
        "poses": len(all_poses),
        "overhead_ms": {q: percentile(ms("overhead"), q) for q in (50, 90, 99)},
        "overhead_max_ms": float(ms("overhead").max()) if all_poses else float("nan"),
        "worst_run_p99_ms": max(per_run_p99.values()) if per_run_p99 else float("nan"),
        "wait_overhead_ms": {q: percentile(ms("wait_overhead"), q) for q in (50, 99)},
        "sample_overhead_ms": {q: percentile(ms("sample_overhead"), q) for q in (50, 99)},
        "rest_overhead_ms": {q: percentile(ms("rest_overhead"), q) for q in (50, 99)},
        "physics_ms_mean": float(ms("physics").mean()) if all_poses else float("nan"),
        "wall_ms_mean": float(ms("wall").mean()) if all_poses else float("nan"),
        "requests": len(loop.results), "request_errors": len(loop.errors), "statuses": statuses,
        "achieved_rate": len(loop.results) / (loop.t1 - loop.t0),
        "latency_ms": {q: percentile(latencies, q) for q in (50, 90, 99)},
        "latency_max_ms": float(latencies.max()) if len(latencies) else float("nan"),
        "latency_by_kind": {k: {"n": len(v), "p50": percentile(v, 50), "p99": percentile(v, 99)}
                            for k, v in sorted(by_kind.items())},
        "overhead_p99_ms_by_protocol": {
            protocol: percentile([p["overhead"] * 1000 for k, run_id in enumerate(run_ids)
                                  if protocols.split(",")[k % len(protocols.split(","))] == protocol
                                  for p in overheads.get(run_id, [])], 99)
            for protocol in protocols.split(",")},
        "cpu_percent": cpu_percent, "api_cpu_percent": api_cpu_percent,
        "processes": max(s["processes"] for s in samples) if samples else 0,
        "simulator": "own process" if separate_sim else "in the server",
        "sim_cpu_percent": sim_cpu_percent,
        "rss_mib_max": max(s["rss_mib"] for s in samples) if samples else float("nan"),
        "rss_mib_start": samples[0]["rss_mib"] if samples else float("nan"),
        "threads_max": max(s["threads"] for s in samples) if samples else 0,
        "fds_max": max(s["fds"] for s in samples) if samples else 0,
        "sim_nice": sim_nice, "server_exit": exit_code, "loadavg_1min": f"{load_before} → {Path('/proc/loadavg').read_text().split()[0]}",
        "server_errors": [line for line in server.output if "Traceback" in line or "ERROR" in line][:5],
    }
    log(f"  {stands:>2} stands: {result['completed']}/{result['runs']} completed, {result['certificates']} "
        f"certificates, {elapsed:.0f} s; overhead p50 {result['overhead_ms'][50]:.1f} p99 "
        f"{result['overhead_ms'][99]:.1f} ms; API p50 {result['latency_ms'][50]:.1f} p99 "
        f"{result['latency_ms'][99]:.1f} ms at {result['achieved_rate']:.1f}/s; CPU {cpu_percent:.0f} %, "
        f"RSS {result['rss_mib_max']:.0f} MiB; overhead p99 by protocol "
        + ", ".join(f"{k} {v:.0f} ms" for k, v in result["overhead_p99_ms_by_protocol"].items()))
    if own_tmp:
        shutil.rmtree(tmp, ignore_errors=True)
    return result


# ----- the report --------------------------------------------------------------------------------------------
def plot(results: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [r["stands"] for r in results]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4))
    for q, style in ((50, "o-"), (99, "s-")):
        left.plot(n, [r["overhead_ms"][q] for r in results], style, label=f"p{q}")
        right.plot(n, [r["latency_ms"][q] for r in results], style, label=f"p{q}")
    left.axhline(TARGET_OVERHEAD_P99_MS, color="red", ls="--", lw=1, label="p99 target")
    right.axhline(TARGET_LATENCY_P99_MS, color="red", ls="--", lw=1, label="p99 target")
    left.set_yscale("log")
    left.set(title="software overhead per pose", xlabel="simulated stands running at once", ylabel="ms")
    right.set(title=f"API latency at {results[0]['rate']:g} requests/s", xlabel="simulated stands running at once",
              ylabel="ms")
    for ax in (left, right):
        ax.set_xscale("log", base=2)
        ax.set_xticks(n, [str(x) for x in n])
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.suptitle(f"rig serve, time scale {results[0]['time_scale']:g}, protocols {results[0]['protocols']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _cpu(r: dict) -> str:
    """Total, and its split when the result has one (results before the engine had its own process do not)."""
    api = r.get("api_cpu_percent")
    if api is None or r.get("processes", 1) < 2:
        return f"{r['cpu_percent']:.0f}"
    return f"{r['cpu_percent']:.0f} ({api:.0f} + {r['cpu_percent'] - api:.0f})"


def table(results: list[dict]) -> str:
    head = ("| stands | runs completed | certificates | wall s | overhead p50 / p99 / max ms | worst run p99 ms | "
            "API p50 / p99 / max ms | requests (rate/s) | server CPU % (API + engine) | RSS MiB (start → max) | threads | fds |")
    rows = [head, "|" + "---|" * 12]
    for r in results:
        o, l = r["overhead_ms"], r["latency_ms"]
        rows.append(f"| {r['stands']} | {r['completed']}/{r['runs']} | {r['certificates']} | {r['elapsed_s']:.0f} | "
                    f"{o[50]:.1f} / {o[99]:.1f} / {r['overhead_max_ms']:.0f} | {r['worst_run_p99_ms']:.1f} | "
                    f"{l[50]:.1f} / {l[99]:.1f} / {r['latency_max_ms']:.0f} | {r['requests']} "
                    f"({r['achieved_rate']:.1f}) | {_cpu(r)} | {r['rss_mib_start']:.0f} → "
                    f"{r['rss_mib_max']:.0f} | {r['threads_max']} | {r['fds_max']} |")
    return "\n".join(rows)


def split_table(results: list[dict]) -> str:
    rows = ["| stands | mean physics ms/pose | mean wall ms/pose | wait overhead p50 / p99 | sampling overhead p50 / p99 "
            "| commit + events p50 / p99 |", "|---|---|---|---|---|---|"]
    for r in results:
        w, s, c = r["wait_overhead_ms"], r["sample_overhead_ms"], r["rest_overhead_ms"]
        rows.append(f"| {r['stands']} | {r['physics_ms_mean']:.0f} | {r['wall_ms_mean']:.0f} | {w[50]:.1f} / "
                    f"{w[99]:.1f} | {s[50]:.1f} / {s[99]:.1f} | {c[50]:.1f} / {c[99]:.1f} |")
    return "\n".join(rows)


RESULTS_BEGIN, RESULTS_END = "<!-- line_load.py results: begin -->", "<!-- line_load.py results: end -->"


def results_block(results: list[dict]) -> str:
    """The page's measured part: the two tables and the p99 by protocol, as the script last measured them."""
    first = results[0]
    lines = [RESULTS_BEGIN, "",
             f"`.venv/bin/python benchmarks/line_load.py --time-scale {first['time_scale']:g}`, "
             f"{first.get('measured_on') or datetime.now().strftime('%Y-%m-%d')}, simulator {first['simulator']}, {first['rate']:g} requests/s, "
             f"protocols {first['protocols']} cycled.", "", table(results), "", split_table(results), "",
             "Overhead p99 by the stand's protocol: " + "; ".join(
                 f"{r['stands']} stands " + " / ".join("–" if v != v else f"{v:.0f}"  # NaN: no stand of it
                                                        for v in r["overhead_p99_ms_by_protocol"].values())
                 for r in results) + f" ms ({' / '.join(first['overhead_p99_ms_by_protocol'])}). "
             "Simulator CPU %: " + ", ".join(f"{r['stands']} stands {r['sim_cpu_percent']:.0f}"
                                              for r in results if r.get("sim_cpu_percent") is not None) + ".",
             "", RESULTS_END]
    return "\n".join(lines)


def write_results(results: list[dict], page: Path) -> None:
    """Replace the page's results block (between the markers) with these results; the prose stays."""
    text = page.read_text(encoding="utf-8")
    begin, end = text.find(RESULTS_BEGIN), text.find(RESULTS_END)
    if begin < 0 or end < begin:
        raise SystemExit(f"{page} has no results markers ({RESULTS_BEGIN} ... {RESULTS_END}); add them where "
                         "the tables belong")
    page.write_text(text[:begin] + results_block(results) + text[end + len(RESULTS_END):], encoding="utf-8")


@contextmanager
def busy_loops(count: int, limit_s: float = 3600.0):
    """``count`` processes spinning at normal priority meanwhile: a machine busy with something else."""
    code = f"import time\nend = time.monotonic() + {limit_s}\nwhile time.monotonic() < end: pass"
    loops = [subprocess.Popen([sys.executable, "-c", code]) for _ in range(count)]
    try:
        yield
    finally:
        for loop in loops:
            loop.kill()
            loop.wait(5)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stands", type=int, nargs="*", default=list(TICKS))
    parser.add_argument("--time-scale", type=float, default=DEFAULT_TIME_SCALE)
    parser.add_argument("--rate", type=float, default=DEFAULT_RATE)
    parser.add_argument("--protocols", default=DEFAULT_PROTOCOLS)
    parser.add_argument("--in-process-sim", action="store_true",
                        help="run the simulator inside rig serve (--simulate) instead of in its own process")
    parser.add_argument("--busy-cores", type=int, default=0, metavar="N",
                        help="N busy loops at normal priority throughout: a machine busy with something else "
                             "(prints only: the page's table is of an otherwise idle machine)")
    parser.add_argument("--sim-nice", type=int, default=0, metavar="N",
                        help="run rig sim at nice N (negative needs root): with --busy-cores, the simulated "
                             "stands keep their CPU, as real ones have their own (prints only)")
    parser.add_argument("--json", default=str(REPO / "benchmarks" / "line_load_results.json"))
    parser.add_argument("--no-write", action="store_true", help="print only; leave docs/ alone")
    parser.add_argument("--replot", action="store_true", help="only redraw the PNG and tables from --json")
    args = parser.parse_args(argv)
    if args.replot:
        results = json.loads(Path(args.json).read_text())
        for r in results:  # JSON turned the percentile keys into strings
            for key in ("overhead_ms", "latency_ms", "wait_overhead_ms", "sample_overhead_ms", "rest_overhead_ms"):
                r[key] = {int(q): v for q, v in r[key].items()}
        plot(results, REPO / "docs" / "benchmarks-load.png")
        write_results(results, REPO / "docs" / "benchmarks-load.md")
        rebuild()
        print(results_block(results))
        return 0
    results = []
    with busy_loops(args.busy_cores):
        for n in args.stands:
            results.append(run_scenario(n, args.time_scale, args.rate, args.protocols,
                                        separate_sim=not args.in_process_sim, sim_nice=args.sim_nice))
    print(table(results))
    print(split_table(results))
    if not (args.no_write or args.busy_cores or args.sim_nice):
        Path(args.json).write_text(json.dumps(results, indent=1, default=str))
        plot(results, REPO / "docs" / "benchmarks-load.png")
        write_results(results, REPO / "docs" / "benchmarks-load.md")
        rebuild()
    return 0


if __name__ == "__main__":
    sys.exit(main())
