"""The simulated worn-stand case for docs/stand-health.md: docs/stand-health.png and the numbers behind it.

Starts `rig serve --simulate 1` (time scale 50) on a temp database, runs BASELINE runs at the stand's own
pose error, then lets the stand wear: the simulator's pose_error_deg fault (through the control socket) grows
run by run from 0.03° to 0.10°, then one run at 0.15°. Each run is a real run over Modbus TCP; the chart is
GET /api/stands/sim-1/trend, plotted with matplotlib. About two minutes.

    .venv/bin/python scripts/stand_health_plot.py [--out docs/stand-health.png]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO))
import line_load  # noqa: E402

from rig.sim.control import send  # noqa: E402

STAND = "sim-1"
BASELINE = 5
WEAR_DEG = [0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.10, 0.15]


def run_once(client: httpx.Client, serial: str) -> dict:
    run_id = client.post("/api/runs", json={"stand_id": STAND, "probe_serial": serial}).json()["id"]
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        run = client.get(f"/api/runs/{run_id}").json()
        if run["state"] in ("completed", "failed", "aborted"):
            return run
        time.sleep(0.3)
    raise SystemExit(f"run {run_id} did not finish in 120 s")


def plot(trend: dict, wear: list[float | None], out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    points = trend["points"]
    panels = [("pose_error_deg", "stand pose error (deg, 1 sigma), estimated by each run's fit"),
              ("verification_rms_inclination_deg", "verification RMS error, inclination (deg)")]
    figure, axes = plt.subplots(len(panels), 1, figsize=(8, 6.2), sharex=True)
    xs = list(range(1, len(points) + 1))
    for ax, (key, title) in zip(axes, panels):
        ys = [p[key] for p in points]
        limits = trend["limits"]["metrics"][key]
        ax.plot(xs, ys, "-o", color="#1f5fa8", markersize=4, zorder=2)
        flagged = [(x, y) for x, y, p in zip(xs, ys, points) if any(r.startswith(key + ":") for r in p["rules"])]
        if flagged:
            ax.scatter(*zip(*flagged), s=60, color="#c0161b", zorder=3, label="out of control")
        ax.axhline(limits["center"], color="0.5", linestyle=":", linewidth=1, label="centre (baseline mean)")
        ax.axhline(limits["ucl"], color="#c0161b", linestyle="--", linewidth=1, label="UCL = centre + 3 sigma")
        ax.axvspan(0.5, BASELINE + 0.5, color="0.92", zorder=0, label=f"baseline ({BASELINE} runs)")
        if key == "pose_error_deg":
            ax.plot(xs, [w if w is not None else 0.025 for w in wear], color="#b54708", linewidth=1,
                    drawstyle="steps-mid", label="simulated stand's true pose error")
        ax.set_title(title, fontsize=9)
        ax.tick_params(labelsize=8)
        ax.legend(fontsize=7, loc="upper left")
    axes[-1].set_xlabel("completed run on the stand", fontsize=9)
    figure.suptitle("A wearing stand on its control chart (simulated: rig serve --simulate 1, fault pose_error_deg)",
                    fontsize=10)
    figure.tight_layout()
    figure.savefig(out, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "stand-health.png")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rig-health-") as tmp:
        server = line_load.start_server(Path(tmp), 1, 50, seed=7)
        try:
            tokens = line_load.make_tokens(server)
            client = httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {tokens['operator']}"},
                                  timeout=20)
            serial = [s for s in client.get("/api/stands/status").json() if s["stand_id"] == STAND][0][
                "probe_serial_hint"]
            wear: list[float | None] = []
            for value in [None] * BASELINE + WEAR_DEG:
                if value is None:
                    send(server.control, {"cmd": "clear", "stand": STAND})
                else:
                    send(server.control, {"cmd": "fault", "stand": STAND, "fault": "pose_error_deg", "value": value})
                run = run_once(client, serial)
                wear.append(value)
                print(f"run {run['id']}: pose_error_deg fault {value if value is not None else 'off'}: {run['state']}",
                      flush=True)
            trend = client.get(f"/api/stands/{STAND}/trend").json()
        finally:
            server.stop()
    print("\n| run | true pose error (°) | estimated (°) | verification RMS incl. (°) | rules |")
    print("|---|---|---|---|---|")
    for point, value in zip(trend["points"], wear):
        print(f"| {point['run_id']} | {value if value is not None else 0.025} | {point['pose_error_deg']:.4f} | "
              f"{point['verification_rms_inclination_deg']:.4f} | {', '.join(point['rules']) or '-'} |")
    limits = trend["limits"]["metrics"]["pose_error_deg"]
    print(f"\npose_error_deg: centre {limits['center']:.4f}°, sigma {limits['sigma']:.4f}°, UCL {limits['ucl']:.4f}°")
    plot(trend, wear, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
