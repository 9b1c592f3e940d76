"""Soak: many consecutive runs on several simulated stands, in one process; memory, files and threads stay flat.

One in-process SimulatedLine (stands over Modbus TCP and the probe over its pty) and one RunEngine;
each stand runs its runs back to back (yan2017-sphere-12 + verify-smoke, 8 samples a pose, time
scale 200), all stands at once, in rounds until RUNS runs have ended. After every round (no run in
flight) the process's RSS, open file descriptors (/proc/self/fd) and threads are sampled. The report gives the least-squares slope of
RSS over the second half of the rounds (the first half includes warm-up: imports, caches, the
first certificate key), and the fd and thread counts at start and end.

    .venv/bin/python benchmarks/soak.py                 # 200 runs on 4 stands, writes docs/benchmarks-soak.md
    .venv/bin/python benchmarks/soak.py --runs 20 --no-write
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import tempfile
import threading
import time
from contextlib import closing
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks_index, also when loaded from a test

from rig import store  # noqa: E402
from rig.runner import RunEngine  # noqa: E402
from rig.sim import SimulatedLine  # noqa: E402
from rig.runner.stations import bindings, register_stations, simulated_stations  # noqa: E402
from benchmarks_index import rebuild  # noqa: E402

SEQUENCE = "yan2017-sphere-12"
OPTIONS = {"time_scale": 200.0, "verification": "verify-smoke", "samples_per_pose": 8}
DOC = Path(__file__).resolve().parents[1] / "docs" / "benchmarks-soak.md"


def rss_kib() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/self/status")


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def sample() -> dict:
    gc.collect()
    return {"rss_kib": rss_kib(), "fds": open_fds(), "threads": threading.active_count()}


def soak(runs: int = 200, stands: int = 4, time_scale: float = 200.0, timeout_s: float = 1800.0,
         db_dir: str | None = None) -> dict:
    """Run ``runs`` runs over ``stands`` stands; returns the samples and the summary."""
    options = {**OPTIONS, "time_scale": time_scale}
    with tempfile.TemporaryDirectory(dir=db_dir) as folder:
        os.environ.setdefault("RIG_KEY_DIR", str(Path(folder) / "keys"))
        db_path = Path(folder) / "soak.db"
        with SimulatedLine(stands=stands, time_scale=time_scale, seed=7) as line:
            stations = simulated_stations(line.endpoints())
            with closing(store.open_db(db_path)) as db:
                register_stations(db, stations)
            engine = RunEngine(db_path, bindings(stations))
            serials = {s.id: s.probe.serial for s in line.stands}
            baseline = sample()
            samples = []
            states: dict[str, int] = {}
            started = time.monotonic()
            deadline = started + timeout_s
            try:
                # rounds: one run on every stand at once, all waited for; sampled between rounds, when no run
                # is in flight, so the samples compare like with like
                while len(samples) * stands < runs and time.monotonic() < deadline:
                    ids = [engine.start_run(stand_id, serial, SEQUENCE, operator="soak", options=options)
                           for stand_id, serial in serials.items()]
                    for run_id in ids:
                        state = engine.wait(run_id, max(1.0, deadline - time.monotonic()))
                        states[state] = states.get(state, 0) + 1
                    samples.append({"run": (len(samples) + 1) * stands, "at_s": time.monotonic() - started,
                                    **sample()})
            finally:
                engine.shutdown(10)
            with closing(store.open_db(db_path)) as db:
                certificates = len(store.find_certificates(db))
                integrity = db.execute("PRAGMA integrity_check").fetchone()[0]
    elapsed = time.monotonic() - started
    return summarise(baseline, samples, states, certificates, integrity, elapsed, runs, stands, time_scale)


def summarise(baseline, samples, states, certificates, integrity, elapsed, runs, stands, time_scale) -> dict:
    half = samples[len(samples) // 2:] or samples
    x = np.array([s["run"] for s in half], dtype=float)
    y = np.array([s["rss_kib"] for s in half], dtype=float)
    slope = float(np.polyfit(x, y, 1)[0]) if len(half) >= 2 else 0.0
    return {
        "runs": sum(states.values()), "runs_asked": runs, "stands": stands, "time_scale": time_scale,
        "states": states, "certificates": certificates, "integrity": integrity, "elapsed_s": elapsed,
        "baseline": baseline, "first": samples[0] if samples else None, "last": samples[-1] if samples else None,
        "rss_slope_kib_per_run": slope,
        "rss_max_kib": max(s["rss_kib"] for s in samples) if samples else None,
        "fds": sorted({s["fds"] for s in samples}), "threads": sorted({s["threads"] for s in samples}),
        "samples": samples,
    }


def markdown(result: dict) -> str:
    rows = result["samples"]
    picks = sorted({0, len(rows) // 4, len(rows) // 2, 3 * len(rows) // 4, len(rows) - 1})
    table = ["| after run | wall s | RSS MiB | open fds | threads |", "|---:|---:|---:|---:|---:|"]
    base = result["baseline"]
    table.append(f"| 0 (before) | 0 | {base['rss_kib'] / 1024:.1f} | {base['fds']} | {base['threads']} |")
    for i in picks:
        s = rows[i]
        table.append(f"| {s['run']} | {s['at_s']:.0f} | {s['rss_kib'] / 1024:.1f} | {s['fds']} | {s['threads']} |")
    first, last = result["first"], result["last"]
    return f"""# Soak: {result['runs']} consecutive runs on {result['stands']} stands

`benchmarks/soak.py` (in-process `SimulatedLine` over Modbus TCP and probe ptys, one `RunEngine`): each
stand runs `{SEQUENCE}` + `verify-smoke` (17 poses, {OPTIONS['samples_per_pose']} samples a pose) back to back at
time scale {result['time_scale']:g}, all stands at once, in rounds until {result['runs']} runs have ended.
After each round (no run in flight): RSS
(`/proc/self/status`), open file descriptors (`/proc/self/fd`) and threads, after a `gc.collect()`.

Measured on this machine ({os.cpu_count()} CPUs), {time.strftime('%Y-%m-%d')}:

- runs ended: {result['runs']} ({', '.join(f'{v} {k}' for k, v in sorted(result['states'].items()))}),
  certificates committed: {result['certificates']}, `PRAGMA integrity_check`: {result['integrity']};
  wall time {result['elapsed_s']:.0f} s ({result['elapsed_s'] / max(1, result['runs']):.2f} s a run, 4 at a time).
- RSS: {first['rss_kib'] / 1024:.1f} MiB after the first run, {last['rss_kib'] / 1024:.1f} MiB after the last,
  at most {result['rss_max_kib'] / 1024:.1f} MiB; least-squares slope over the second half of the rounds
  **{result['rss_slope_kib_per_run']:.1f} KiB per run** ({result['rss_slope_kib_per_run'] * 1000 / 1024:.0f} MiB per
  thousand runs).
- open file descriptors after each round: {', '.join(map(str, result['fds']))} (before the first run:
  {base['fds']}); threads after each round: {', '.join(map(str, result['threads']))} (before: {base['threads']}).

{chr(10).join(table)}

The test `tests/test_soak.py` runs a short version (20 runs on 4 stands) in the suite and asserts that the
open descriptors and threads after the last round are those after the first.
"""


def run_cli(argv, description: str, soak_runs, render, doc: Path) -> int:
    """The command line of a soak script (this one and soak_server.py): run, print, write its docs page."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--stands", type=int, default=4)
    parser.add_argument("--time-scale", type=float, default=200.0)
    parser.add_argument("--no-write", action="store_true", help=f"print, do not write {doc.name}")
    args = parser.parse_args(argv)
    text = render(soak_runs(args.runs, args.stands, args.time_scale))
    print(text)
    if not args.no_write:
        doc.write_text(text)
        rebuild()
        print(f"wrote {doc}")
    return 0


def main(argv=None) -> int:
    return run_cli(argv, __doc__.splitlines()[0], soak, markdown, DOC)


if __name__ == "__main__":
    sys.exit(main())
