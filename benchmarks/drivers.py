"""Driver latency against the simulator over the real wires; writes docs/benchmarks-drivers.md.

    .venv/bin/python benchmarks/drivers.py [--requests N] [--poses N] [--time-scale X]

Per-request latency: one read_state (a Modbus read of 8 registers, or one ASCII ST? exchange) on
Modbus TCP, Modbus RTU on a pty, ASCII on a pty; one probe identify exchange and one 16-frame
sample on the probe pty. Move overhead: wall time of move_to + wait_in_position(dwell_s=0) minus
the simulated motion time (to settled, divided by the time scale), per pose; the target is < 20 ms.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from rig.probe import open_probe
from rig.sim import SimulatedLine
from rig.stand import open_stand
from benchmarks_index import rebuild  # noqa: E402

OUTPUT = Path(__file__).resolve().parent.parent / "docs" / "benchmarks-drivers.md"


def percentiles_ms(samples_s: list[float]) -> tuple[float, float, float]:
    ordered = sorted(samples_s)
    p95 = ordered[min(len(ordered) - 1, int(0.95 * len(ordered)))]
    return statistics.median(ordered) * 1e3, p95 * 1e3, max(ordered) * 1e3


def time_calls(call, count: int) -> list[float]:
    call()  # connect and warm up
    samples = []
    for _ in range(count):
        started = time.perf_counter()
        call()
        samples.append(time.perf_counter() - started)
    return samples


def move_overheads(line: SimulatedLine, url: str, poses: int) -> list[tuple[float, float]]:
    """(motion_s, overhead_s) for a sweep of poses like Table 1's."""
    simulated = line.stands[0]
    results = []
    with open_stand(url, name="bench") as stand:
        for k in range(poses):
            inclination = -90.0 + (180.0 / max(1, poses - 1)) * k
            toolface = (20.0 * k) % 360.0
            started = time.perf_counter()
            stand.move_to(inclination, toolface)
            motion_s = max(axis.motion_time_s() for axis in simulated.axes.values()) / line.time_scale
            stand.wait_in_position(timeout_s=30, tolerance_deg=0.01, dwell_s=0.0)
            results.append((motion_s, time.perf_counter() - started - motion_s))
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=200)
    parser.add_argument("--poses", type=int, default=18)
    parser.add_argument("--time-scale", type=float, default=10.0)
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    rows = []
    with SimulatedLine(stands=1, time_scale=args.time_scale, seed=1) as line:
        ep = line.endpoints()["stands"][0]
        paths = [("Modbus TCP read_state (FC3, 8 regs)", f"modbus-tcp://{ep['modbus_tcp']}"),
                 ("Modbus RTU read_state on pty (FC3, 8 regs)", f"modbus-rtu://{ep['modbus_rtu']}"),
                 ("ASCII read_state on pty (ST?)", f"ascii://{ep['ascii']}")]
        for label, url in paths:
            with open_stand(url) as stand:
                rows.append((label, *percentiles_ms(time_calls(stand.read_state, args.requests))))
        with open_probe(f"serial://{ep['probe']}") as probe:
            rows.append(("Probe identify on pty ($ID)", *percentiles_ms(time_calls(probe.identify, args.requests))))
            rate = probe.identify().sample_rate_hz
            sample_s = time_calls(lambda: probe.sample(16), max(10, args.requests // 10))
            rows.append((f"Probe sample(16) on pty at {rate:g} Hz (stream time {16 / rate * 1e3:.1f} ms)",
                         *percentiles_ms(sample_s)))
        overheads = {}
        for label, url in (("Modbus TCP", f"modbus-tcp://{ep['modbus_tcp']}"),
                           ("Modbus RTU", f"modbus-rtu://{ep['modbus_rtu']}"), ("ASCII", f"ascii://{ep['ascii']}")):
            overheads[label] = move_overheads(line, url, args.poses)
    lines = ["# Driver benchmarks", "",
             "Written by `benchmarks/drivers.py` (the simulator on 127.0.0.1 and ptys, this machine; "
             f"{args.requests} requests a path, time scale {args.time_scale:g}).", "",
             "## Per-request latency", "", "| path | median ms | p95 ms | max ms |", "|---|---:|---:|---:|"]
    lines += [f"| {label} | {median:.2f} | {p95:.2f} | {worst:.2f} |" for label, median, p95, worst in rows]
    lines += ["", "## Move and wait in position: overhead beyond the simulated motion time", "",
              f"{args.poses} poses from -90° to +90° inclination with toolface steps of 20°, "
              "`wait_in_position(tolerance_deg=0.01, dwell_s=0)`, poll interval 5 ms. "
              "A dwell, when the runner asks for one, adds exactly its length. Target: < 20 ms a pose.", "",
              "| path | mean motion s | overhead median ms | overhead max ms |", "|---|---:|---:|---:|"]
    for label, results in overheads.items():
        motion = statistics.mean(m for m, _ in results)
        over = [o for _, o in results]
        lines.append(f"| {label} | {motion:.3f} | {statistics.median(over) * 1e3:.1f} | {max(over) * 1e3:.1f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if not args.no_write:
        OUTPUT.write_text(text)
        rebuild()
        print(f"written to {OUTPUT}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
