"""Stand time per certificate, and what it costs in accuracy: designed pose sets, travel order, adaptive sampling.

Side by side, in one run, for the default procedure (yan2017-36 + verify-production, 64 readings a
pose) and the alternatives (Table 1 and verify-production in travel order; 18 I-optimal poses, the 24
D-optimal poses of yan2017-fast (procedure yan2017-fast version 1), 30 D-optimal and the 30 I-optimal
poses of yan2017-fast-30, all in travel order with verify-fast, with and without adaptive sampling;
30 I-optimal + adaptive is the procedure yan2017-fast, version 2):

1. Stand time by the motion model at real speed (rig.runner.plan.pose_times: the one motion model,
   dwell, settle, sampling), and as measured wall time of `rig calibrate` on a simulated stand at time
   scale 10 (from the run's creation to its completed state in the journal, ×10 shown beside it).
2. Accuracy on simulated probes the designs never saw (the designs use no probe at all; seeds 2001..):
   readings in m/s² with a local g0 of 9.7949, an unmodelled cross-axis term (each axis reads
   c·(product of the other two normalised components), |c| ≤ 0.5 mg), stand pose error σ 0.02° on
   every pose of the calibration and of the sweeps; each probe calibrated DRAWS times, each time with
   its own draw of pose errors and noise; the mean over probes (and draws) of the largest inclination
   error over the Fig. 4a sweep and of the largest toolface error over the Fig. 4b sweep, the worst
   calibration's largest of both, and how many calibrations exceed 0.12°. Targets: within 5 % of
   yan2017-36's (or better), no probe above 0.12°. The tail once more on a second set of probes
   (seeds 1001..), and its rate on the larger set the design was chosen on (seeds 5001.., SELECTION
   probes), which the table does not use.
   A probe's error is its calibrated angle against the angle the stand really held (the simulation
   knows it): that is what the calibration made, and what the targets judge. Each sweep is also read
   against the commanded angles, as a stand that cannot see its own σ 0.02° would read it; that adds
   the sweep's pose error to every probe alike (the largest of 256 such errors is about 3σ), which no
   calibration can remove, and it is shown beside the targets, not judged (PROBE_ERROR, AS_COMMANDED).
3. The certificate's expanded uncertainty, U = 2·sqrt(rms² + (0.05°/√3)²) with rms the verification
   poses' error (rig.certificates.content.expanded_uncertainty_deg), mean over the same probes, for
   inclination and toolface: at most 10 % above the default's.
4. Time left at real speed: yan2017-fast run by `rig calibrate` at time scale 1, its remaining_s read
   every 0.5 s from the journal by the function GET /api/runs/{id} uses; the median error against the
   real remaining time from 30 % progress on (target 15 %).

    .venv/bin/python benchmarks/throughput.py [--probes 100] [--selection-probes 500] [--no-real-speed] [--no-write]

Writes docs/benchmarks-throughput.md and rebuilds docs/benchmarks.md. About 7 minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import closing
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks_index import rebuild  # noqa: E402
from rig.plans import sequences  # noqa: E402
from rig.calibration import frames  # noqa: E402
from rig.calibration.frames import gravity_vector  # noqa: E402
from rig.calibration.procedure import CalibrationOptions, calibrate  # noqa: E402
from rig.calibration.simprobe import SimulatedProbe, perturb_pose  # noqa: E402
from rig.calibration.verification import angle_errors  # noqa: E402
from rig.certificates.content import expanded_uncertainty_deg  # noqa: E402
from rig.runner.options import RunOptions  # noqa: E402
from rig.runner.plan import RunPlan, expected_samples, pose_times  # noqa: E402
from rig.runner.time_left import run_remaining_s  # noqa: E402
from rig.calibration.design import candidate_poses  # noqa: E402
from rig.plans.design import design_sequence, order_sequence, pose_tuple, sequence_toml  # noqa: E402
from rig.stand.motion import DEFAULT_PROFILE  # noqa: E402
from rig.store import get_run, open_db  # noqa: E402

DOCS = REPO / "docs"
RIG = [sys.executable, "-m", "rig.cli.main"]
G0_MS2 = 9.7949  # local gravity, m/s²
OPTIONS = CalibrationOptions(g0=G0_MS2)  # yan2017, readings in m/s²
STAND_SIGMA_DEG = 0.02
CROSS_AXIS_MAX_G = 5e-4
MEASURED_TIME_SCALE = 10.0
WORST_LIMIT_DEG = 0.12
#: Calibrations of each probe, each with its own draw of the stand's pose errors and the noise: the worst
#: case over the probes is the tail of that draw, so one draw a probe would make it a lottery.
DRAWS = 10
#: The simulated probes' seeds start here (rig sim's probes are seeds 1, 2, ...; the designs use no probe).
FIRST_PROBE_SEED = 2001
#: ... and a second set of probes, for the tail (the worst case and the count above 0.12°) once more.
SECOND_PROBE_SEED = 1001
#: ... and the probes the shipped design was chosen on (yan2017-fast-30 against 30 D-optimal poses and yan2017-fast).
SELECTION_PROBE_SEED = 5001
ADAPTIVE = {"adaptive_sampling": True, "sampling_target_g": 100e-6, "samples_min": 12, "samples_max": 64}


@dataclass
class Config:
    label: str
    calibration: str
    verification: str
    adaptive: bool

    @property
    def options(self) -> dict:
        return {"verification": self.verification, **(ADAPTIVE if self.adaptive else {})}


def make_sequences(folder: Path) -> None:
    """Table 1 and verify-production in travel order, and 18 I-optimal and 30 D-optimal poses in travel order."""
    def write(name: str, text: str) -> None:
        (folder / f"{name}.toml").write_text(text, encoding="utf-8")

    write("yan2017-36-travel", order_sequence(sequences.load("yan2017-36"), "yan2017-36-travel", DEFAULT_PROFILE))
    end = pose_tuple(sequences.load(folder / "yan2017-36-travel.toml").poses[-1])
    write("verify-production-travel", order_sequence(sequences.load("verify-production"), "verify-production-travel",
                                                     DEFAULT_PROFILE, end, "the last pose of yan2017-36-travel"))
    candidates = candidate_poses()  # every pose a design may choose: the ideal calibration's
    write("every-pose", sequence_toml("every-pose", "every candidate pose of rig sequences design", "calibration",
                                      "rig.calibration.design.candidate_poses", [(i, t, 0.0) for i, t in zip(*candidates)]))
    verify_first = pose_tuple(sequences.load("verify-fast").poses[0])  # designs are ordered --before verify-fast
    for name, poses, criterion in (("design-18", 18, "i"), ("design-30-d", 30, "d")):
        write(name, design_sequence(name, "yan2017", poses, seed=1, criterion=criterion))
        write(f"{name}-travel", order_sequence(sequences.load(folder / f"{name}.toml"), f"{name}-travel",
                                               DEFAULT_PROFILE, end=verify_first, end_label="the first pose of verify-fast"))


CONFIGS = [
    Config("default (yan2017-production)", "yan2017-36", "verify-production", False),
    Config("default + adaptive sampling", "yan2017-36", "verify-production", True),
    Config("Table 1 in travel order", "yan2017-36-travel", "verify-production-travel", False),
    Config("Table 1 in travel order + adaptive", "yan2017-36-travel", "verify-production-travel", True),
    Config("designed 18 (I-optimal), travel order", "design-18-travel", "verify-fast", False),
    Config("designed 18 (I-optimal), travel order + adaptive", "design-18-travel", "verify-fast", True),
    Config("designed 24 (D-optimal; yan2017-fast version 1)", "yan2017-fast", "verify-fast", False),
    Config("yan2017-fast version 1 (designed 24 D-optimal + adaptive)", "yan2017-fast", "verify-fast", True),
    Config("designed 30 (D-optimal), travel order + adaptive", "design-30-d-travel", "verify-fast", True),
    Config("designed 30 (I-optimal; yan2017-fast-30)", "yan2017-fast-30", "verify-fast", False),
    Config("**yan2017-fast procedure** (version 2: designed 30 I-optimal + adaptive)", "yan2017-fast-30",
           "verify-fast", True),
]
#: The procedure's version 1 (what it measured before yan2017-fast-30) and 30 D-optimal poses, for the tails.
FAST_V1, DESIGN_30_D = CONFIGS[7], CONFIGS[8]
#: What the evaluation itself reaches: every candidate pose, read without pose error or noise (the sweeps as always).
IDEAL = Config("ideal calibration", "every-pose", "verify-fast", False)


# ----- 1. stand time ----------------------------------------------------------------------------------------
def modelled(config: Config) -> dict:
    options = RunOptions.from_dict(config.options)
    plan = RunPlan.make(config.calibration, options)
    times = pose_times([p.pose for p in plan.poses], options)
    return {"poses": len(times), "motion_s": sum(t.motion_s for t in times), "dwell_s": sum(t.dwell_s for t in times),
            "settle_s": sum(t.settle_s for t in times), "sampling_s": sum(t.sampling_s for t in times),
            "total_s": sum(t.total_s for t in times), "samples": expected_samples(options)}


def _utc(text: str) -> float:
    return datetime.strptime(text, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=timezone.utc).timestamp()


def start_sim(time_scale: float, seed: int) -> tuple[subprocess.Popen, dict]:
    process = subprocess.Popen([*RIG, "sim", "--stands", "1", "--modbus-port", "0", "--time-scale",
                                format(time_scale, "g"), "--seed", str(seed)], stdout=subprocess.PIPE,
                               stderr=subprocess.DEVNULL, text=True, cwd=REPO)
    line = process.stdout.readline()
    if not line:
        raise RuntimeError("rig sim did not start")
    return process, json.loads(line)


def stop(process: subprocess.Popen) -> None:
    process.terminate()
    try:
        process.wait(10)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(5)


def start_calibration(endpoints: dict, db: Path, config: Config, time_scale: float, env: dict) -> subprocess.Popen:
    stand = endpoints["stands"][0]
    args = [*RIG, "calibrate", "--db", str(db), "--stand", f"modbus-tcp://{stand['modbus_tcp']}", "--probe",
            f"serial://{stand['probe']}", "--serial", stand["probe_serial"], "--operator", "bench", "--quiet",
            "--sequence", config.calibration, "--option", f"time_scale={time_scale:g}"]
    for key, value in config.options.items():
        args += ["--option", f"{key}={str(value).lower() if isinstance(value, bool) else value}"]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)


def run_record(db: Path) -> dict:
    """Wall seconds from the run's creation to its completion, its expanded uncertainties and reading counts."""
    with closing(sqlite3.connect(db)) as conn:
        created, ended, state = conn.execute(
            "SELECT r.created_at, s.state_at, s.state FROM runs r JOIN run_status s ON s.run_id = r.id "
            "ORDER BY r.id DESC LIMIT 1").fetchone()
        body = json.loads(conn.execute("SELECT body FROM certificates ORDER BY id DESC LIMIT 1").fetchone()[0])
    return {"state": state, "wall_s": _utc(ended) - _utc(created),
            "u_inclination": body["uncertainty"]["inclination"]["expanded_deg"],
            "u_toolface": body["uncertainty"]["toolface"]["expanded_deg"], "result": body.get("result")}


def measure(config: Config, tmp: Path, env: dict, endpoints: dict, k: int) -> dict:
    db = tmp / f"run-{k}.db"
    process = start_calibration(endpoints, db, config, MEASURED_TIME_SCALE, env)
    out, err = process.communicate(timeout=600)
    if process.returncode not in (0, 3):
        raise RuntimeError(f"{config.label}: rig calibrate failed: {out}{err}")
    return run_record(db)


# ----- 2, 3. accuracy and uncertainty -----------------------------------------------------------------------
def readings(probe: SimulatedProbe, inclination, toolface, rng, cross: np.ndarray, samples: int,
             stand_sigma_deg: float = STAND_SIGMA_DEG) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Averaged readings in m/s² at commanded angles (stand error, the unmodelled cross-axis term, noise),
    and the inclination and toolface the stand really held, in degrees (from the true gravity direction,
    so a pose pushed past ±90° is read as the same direction the other side of the vertical)."""
    actual_inclination, actual_toolface = perturb_pose(inclination, toolface, rng, stand_sigma_deg)
    g = gravity_vector(actual_inclination, actual_toolface, 1.0)
    clean = probe.truth.forward(g) + cross * np.column_stack([g[:, 1] * g[:, 2], g[:, 0] * g[:, 2], g[:, 0] * g[:, 1]])
    noisy = (clean + rng.normal(0.0, probe.noise_g / np.sqrt(samples), clean.shape)) * G0_MS2
    return noisy, frames.inclination_deg(g), frames.toolface_deg(g)


def _max(values) -> float:
    values = np.asarray(values)
    return float(np.max(np.abs(values[np.isfinite(values)])))


def _rms(values) -> float:
    values = np.asarray(values)
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values**2)))


#: The two readings of a sweep (module docstring, point 2): the probe's own error, which the targets judge,
#: and the same sweep against the commanded angles, which adds the sweep stand's pose error.
PROBE_ERROR, AS_COMMANDED = "probe_error", "as_commanded"


def _fig4_summary(inclination: list[float], toolface: list[float]) -> dict:
    worst = np.maximum(inclination, toolface)
    return {"inclination_deg": float(np.mean(inclination)), "toolface_deg": float(np.mean(toolface)),
            "worst_deg": float(np.max(worst)), "above": int(np.sum(worst > WORST_LIMIT_DEG))}


def accuracy(config: Config, probes: int, folder: Path, first_seed: int = FIRST_PROBE_SEED, ideal: bool = False) -> dict:
    """The Fig. 4 errors and U over the probes; ``ideal``: the calibration's readings without pose error or noise.

    The Fig. 4 figures at the top level are the probe's error (PROBE_ERROR); under AS_COMMANDED the same
    sweeps read against the commanded angles.
    """
    calibration = sequences.load(_path(config.calibration, folder))
    verification = sequences.load(_path(config.verification, folder))
    fig4a, fig4b = sequences.load("verify-fig4a"), sequences.load("verify-fig4b")
    samples = expected_samples(RunOptions.from_dict(config.options))
    calibration_sigma_deg, calibration_samples = (0.0, 10**12) if ideal else (STAND_SIGMA_DEG, samples)
    largest = {PROBE_ERROR: ([], []), AS_COMMANDED: ([], [])}  # per reading: Fig. 4a inclination, Fig. 4b toolface
    u_inclination, u_toolface = [], []
    for seed, draw in [(seed, draw) for seed in range(first_seed, first_seed + probes)
                       for draw in range(DRAWS)]:
        probe = SimulatedProbe.random(seed)
        rng = np.random.default_rng([seed, 0x7417, draw])
        cross = rng.uniform(-CROSS_AXIS_MAX_G, CROSS_AXIS_MAX_G, 3)
        sweep_a, held_inclination_a, held_toolface_a = readings(probe, fig4a.inclinations_deg, fig4a.toolfaces_deg,
                                                                rng, cross, 64)
        sweep_b, held_inclination_b, held_toolface_b = readings(probe, fig4b.inclinations_deg, fig4b.toolfaces_deg,
                                                                rng, cross, 64)
        checks, _, _ = readings(probe, verification.inclinations_deg, verification.toolfaces_deg, rng, cross, samples)
        measured, _, _ = readings(probe, calibration.inclinations_deg, calibration.toolfaces_deg, rng, cross,
                                  calibration_samples, calibration_sigma_deg)
        solution = calibrate(calibration.measurements(measured), OPTIONS).accelerometer
        references = {PROBE_ERROR: ((held_inclination_a, held_toolface_a), (held_inclination_b, held_toolface_b)),
                      AS_COMMANDED: ((fig4a.inclinations_deg, fig4a.toolfaces_deg),
                                     (fig4b.inclinations_deg, fig4b.toolfaces_deg))}
        for reading, (reference_a, reference_b) in references.items():
            errors_a = angle_errors(solution, *reference_a, sweep_a)
            errors_b = angle_errors(solution, *reference_b, sweep_b)
            largest[reading][0].append(_max(errors_a["inclination_error_deg"]))
            largest[reading][1].append(_max(errors_b["toolface_error_deg"]))
        errors_v = angle_errors(solution, verification.inclinations_deg, verification.toolfaces_deg, checks)
        u_inclination.append(expanded_uncertainty_deg(_rms(errors_v["inclination_error_deg"]))["expanded_deg"])
        u_toolface.append(expanded_uncertainty_deg(_rms(errors_v["toolface_error_deg"]))["expanded_deg"])
    return {**_fig4_summary(*largest[PROBE_ERROR]), AS_COMMANDED: _fig4_summary(*largest[AS_COMMANDED]),
            "u_inclination_deg": float(np.mean(u_inclination)), "u_toolface_deg": float(np.mean(u_toolface))}


def tail(result: dict, calibrations: int | None = None) -> str:
    """How many calibrations are above 0.12° and the worst, in both readings; with ``calibrations``, the rate too."""
    commanded = result[AS_COMMANDED]
    rate = f", {100 * commanded['above'] / calibrations:.2f} %" if calibrations else ""
    return (f"{result['above']} (worst {result['worst_deg']:.3f}°; against the commanded angles "
            f"{commanded['above']}{rate}, worst {commanded['worst_deg']:.3f}°)")


def _path(name: str, folder: Path) -> str | Path:
    candidate = folder / f"{name}.toml"
    return candidate if candidate.exists() else name


# ----- 4. time left at real speed ---------------------------------------------------------------------------
def time_left_at_real_speed(tmp: Path, env: dict) -> dict:
    sim, endpoints = start_sim(1.0, seed=7)
    db = tmp / "real-speed.db"
    samples = []
    try:
        config = CONFIGS[-1]
        process = start_calibration(endpoints, db, config, 1.0, env)
        deadline = time.monotonic() + 600
        while process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.5)
            if not db.exists() or time.monotonic() < deadline - 598:  # let rig calibrate make the database first
                continue
            try:
                with closing(open_db(db)) as conn:
                    run = get_run(conn, 1)
                    if run["state"] == "running":
                        left = run_remaining_s(conn, run)
                        samples.append((time.time(), left, run["poses_done"] / run["poses_total"]))
            except Exception:  # noqa: BLE001 - the database may not exist yet in the first half second
                continue
        process.communicate(timeout=30)
    finally:
        stop(sim)
    record = run_record(db)
    with closing(sqlite3.connect(db)) as conn:
        (ended,) = conn.execute("SELECT state_at FROM run_status ORDER BY run_id DESC LIMIT 1").fetchone()
    end = _utc(ended)
    errors = [abs(left - (end - at)) / (end - at) for at, left, progress in samples
              if progress >= 0.3 and left is not None and end - at > 1.0]
    at_start = [left for at, left, progress in samples if progress < 0.05 and left is not None]
    return {"wall_s": record["wall_s"], "median_error": statistics.median(errors) if errors else None,
            "p90_error": float(np.percentile(errors, 90)) if errors else None, "samples": len(errors),
            "first_estimate_s": at_start[0] if at_start else None}


# ----- the page ---------------------------------------------------------------------------------------------
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--probes", type=int, default=100)
    parser.add_argument("--selection-probes", type=int, default=500,
                        help="probes of the set the design was chosen on, for the tail's rate (0: skip)")
    parser.add_argument("--no-real-speed", action="store_true", help="skip the time-left run at real speed (~95 s)")
    parser.add_argument("--no-write", action="store_true")
    args = parser.parse_args(argv)
    started = time.monotonic()
    tmp = Path(tempfile.mkdtemp(prefix="rig-throughput-"))
    folder = tmp / "sequences"
    folder.mkdir()
    make_sequences(folder)
    os.environ["RIG_SEQUENCES_PATH"] = str(folder)  # the plans here and in rig calibrate find the made files
    env = {**os.environ, "RIG_KEY_DIR": str(tmp / "keys"), "PYTHONUNBUFFERED": "1"}

    rows = []
    for k, config in enumerate(CONFIGS):
        sim, endpoints = start_sim(MEASURED_TIME_SCALE, seed=3)  # a fresh stand for each run: it starts at home
        try:
            row = {"config": config, "model": modelled(config), "accuracy": accuracy(config, args.probes, folder),
                   "measured": measure(config, tmp, env, endpoints, k)}
        finally:
            stop(sim)
        rows.append(row)
        print(f"{config.label}: model {row['model']['total_s']:.1f} s, measured {row['measured']['wall_s']:.2f} s "
              f"at x{MEASURED_TIME_SCALE:g}, accuracy {row['accuracy']}", flush=True)
    tails = {"default": CONFIGS[0], "fast": CONFIGS[-1], "v1": FAST_V1}
    second = {key: accuracy(config, args.probes, folder, SECOND_PROBE_SEED) for key, config in tails.items()}
    floor = accuracy(IDEAL, args.probes, folder, ideal=True)
    selection = {key: accuracy(config, args.selection_probes, folder, SELECTION_PROBE_SEED)
                 for key, config in {**tails, "d30": DESIGN_30_D}.items()} if args.selection_probes else None
    selection_floor = accuracy(IDEAL, args.selection_probes, folder, SELECTION_PROBE_SEED, ideal=True) \
        if args.selection_probes else None
    real = None if args.no_real_speed else time_left_at_real_speed(tmp, env)
    if real:
        print(f"time left at real speed: {real}", flush=True)

    default, fast = rows[0], rows[-1]
    base_acc = default["accuracy"]
    calibrations = args.probes * DRAWS
    lines = ["# Benchmark: stand time per certificate (designed poses, travel order, adaptive sampling)", "",
             f"Made by `benchmarks/throughput.py --probes {args.probes}` on "
             f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, {platform.machine()}, Python {platform.python_version()}; "
             "the set-up is in the script's docstring. Stand time: the TX-3S class motion model (inclination 20 °/s, "
             "40 °/s²; toolface 30 °/s, 60 °/s², on cables), dwell 0.2 s, the probe at 100 Hz; measured: `rig calibrate` "
             f"on `rig sim` at time scale {MEASURED_TIME_SCALE:g} over Modbus TCP, creation to completion. Accuracy: "
             f"{args.probes} simulated probes the designs never saw, each calibrated {DRAWS} times (its own draw of "
             f"pose errors and noise each time; means over all of them), readings in m/s² (g0 {G0_MS2}), an unmodelled "
             f"cross-axis term up to {CROSS_AXIS_MAX_G * 1e3:g} mg, stand pose error σ {STAND_SIGMA_DEG}° at every "
             "pose of the calibration, the verification and the sweeps.", "",
             "The Fig. 4 columns are the probe's error: its calibrated angle against the angle the stand really "
             "held at that sweep pose, which the simulation knows. That is what the calibration made, and what the "
             "targets judge. The second table reads the same sweeps against the commanded angles, as a stand "
             f"that cannot see its own σ {STAND_SIGMA_DEG}° would: that adds the sweep's pose error to every "
             "procedure alike, and no calibration can take it out.", "",
             "| calibration + verification | poses | readings a pose | motion s | dwell s | settle s | sampling s | "
             "model total s (real speed) | × default | measured s at ×10 (×10) | × default | Fig. 4a max incl. err ° "
             "(mean) | Fig. 4b max toolface err ° (mean) | worst probe ° | probes above 0.12° | U incl. ° | U toolface ° |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for row in rows:
        m, a, w = row["model"], row["accuracy"], row["measured"]
        c = row["config"]
        lines.append(
            f"| {c.label}: {c.calibration} + {c.verification} | {m['poses']} | {m['samples']}"
            f"{' (adaptive)' if c.adaptive else ''} | {m['motion_s']:.1f} | {m['dwell_s']:.1f} | {m['settle_s']:.1f} | "
            f"{m['sampling_s']:.1f} | {m['total_s']:.1f} | {m['total_s'] / default['model']['total_s']:.2f} | "
            f"{w['wall_s']:.2f} ({w['wall_s'] * MEASURED_TIME_SCALE:.0f}) | "
            f"{w['wall_s'] / default['measured']['wall_s']:.2f} | {a['inclination_deg']:.4f} | {a['toolface_deg']:.4f} | "
            f"{a['worst_deg']:.3f} | {a['above']} of {calibrations} | {a['u_inclination_deg']:.4f} | "
            f"{a['u_toolface_deg']:.4f} |")
    lines += ["", f"The same sweeps read against the commanded angles (the sweep stand's σ {STAND_SIGMA_DEG}° "
                  "counted as the probe's error):", "",
              "| calibration + verification | Fig. 4a max incl. err ° (mean) | Fig. 4b max toolface err ° (mean) | "
              "worst calibration ° | above 0.12° |", "|---|---:|---:|---:|---:|"]
    lines += [f"| {row['config'].label} | {c['inclination_deg']:.4f} | {c['toolface_deg']:.4f} | {c['worst_deg']:.3f} | "
              f"{c['above']} of {calibrations} |" for row in rows for c in [row["accuracy"][AS_COMMANDED]]]
    floor_c = floor[AS_COMMANDED]
    lines.append(f"| ideal calibration (all {len(candidate_poses()[0])} candidate poses, read without pose error or "
                 f"noise) | {floor_c['inclination_deg']:.4f} | {floor_c['toolface_deg']:.4f} | {floor_c['worst_deg']:.3f} "
                 f"| {floor_c['above']} of {calibrations} |")
    fa, fm, fw = fast["accuracy"], fast["model"], fast["measured"]
    fc, dc = fa[AS_COMMANDED], base_acc[AS_COMMANDED]
    checks = [
        ("stand time by the model ≤ 0.5 × default", fm["total_s"] / default["model"]["total_s"], 0.5),
        ("measured stand time at ×10 ≤ 0.5 × default", fw["wall_s"] / default["measured"]["wall_s"], 0.5),
        ("Fig. 4a max inclination error ≤ 1.05 × yan2017-36's", fa["inclination_deg"] / base_acc["inclination_deg"], 1.05),
        ("Fig. 4b max toolface error ≤ 1.05 × yan2017-36's", fa["toolface_deg"] / base_acc["toolface_deg"], 1.05),
        (f"no probe above 0.12°: the worst of {calibrations} calibrations ({fa['above']} above; the default's worst "
         f"{base_acc['worst_deg']:.3f}°, {base_acc['above']} above)", fa["worst_deg"], WORST_LIMIT_DEG),
        ("expanded uncertainty, inclination ≤ 1.10 × default", fa["u_inclination_deg"] / base_acc["u_inclination_deg"], 1.10),
        ("expanded uncertainty, toolface ≤ 1.10 × default", fa["u_toolface_deg"] / base_acc["u_toolface_deg"], 1.10),
    ]
    lines += ["", "Targets, for the yan2017-fast procedure (version 2) against the default:", "",
              "| target | value | limit | met |", "|---|---:|---:|---|"]
    lines += [f"| {name} | {value:.3f} | {limit:g} | {'yes' if value <= limit else '**no**'} |"
              for name, value, limit in checks]
    lines += ["", f"Read against the commanded angles instead (not judged): Fig. 4a {fc['inclination_deg'] / dc['inclination_deg']:.3f} "
                  f"and Fig. 4b {fc['toolface_deg'] / dc['toolface_deg']:.3f} × the default's; worst "
                  f"{fc['worst_deg']:.3f}° with {fc['above']} of {calibrations} above 0.12°, where the default has "
                  f"{dc['worst_deg']:.3f}° and {dc['above']} above and the ideal calibration reaches "
                  f"{floor_c['worst_deg']:.3f}°: read so, the sweeps' own pose errors take most of the 0.12° before "
                  "any calibration error is added, and the count above it is mostly their draw."]

    lines += ["", f"The tail once more, on {args.probes} other probes (seeds from {SECOND_PROBE_SEED}), {DRAWS} "
                  f"calibrations each, probes' errors above 0.12°: the default {tail(second['default'])}, "
                  f"yan2017-fast version 1 {tail(second['v1'])}, yan2017-fast version 2 {tail(second['fast'])}; "
                  f"means (Fig. 4a / 4b) {second['default']['inclination_deg']:.4f}° / "
                  f"{second['default']['toolface_deg']:.4f}°, {second['v1']['inclination_deg']:.4f}° / "
                  f"{second['v1']['toolface_deg']:.4f}° and {second['fast']['inclination_deg']:.4f}° / "
                  f"{second['fast']['toolface_deg']:.4f}°."]
    if selection:
        chosen = args.selection_probes * DRAWS
        lines += ["", f"The rate of that tail, on the {args.selection_probes} probes yan2017-fast-30 was chosen on "
                      f"(seeds from {SELECTION_PROBE_SEED}; neither the table nor the line above uses them), {DRAWS} "
                      f"calibrations each ({chosen} in all), probes' errors above 0.12°: the default "
                      f"{tail(selection['default'], chosen)}, yan2017-fast version 1 {tail(selection['v1'], chosen)}, "
                      f"30 D-optimal poses {tail(selection['d30'], chosen)}, yan2017-fast version 2 "
                      f"{tail(selection['fast'], chosen)}; the ideal calibration {tail(selection_floor, chosen)}. "
                      "(The design was chosen on this set's count against the commanded angles.)"]
    lines += ["", f"What the evaluation itself reaches: an ideal calibration (all {len(candidate_poses()[0])} "
                  f"candidate poses, read without pose error or noise; the same probes, cross-axis terms and "
                  f"sweeps) has probes' errors of {floor['inclination_deg']:.4f}° / {floor['toolface_deg']:.4f}° "
                  f"(means) and {floor['worst_deg']:.3f}° at worst of {calibrations} calibrations: the unmodelled "
                  "cross-axis term and the sweep readings' noise, which no pose set removes."]
    lines += ["", f"The measured runs' own certificates (one simulated probe each, verification at the sequence's "
                  f"poses): default U inclination {default['measured']['u_inclination']:.4f}°, toolface "
                  f"{default['measured']['u_toolface']:.4f}°; yan2017-fast {fw['u_inclination']:.4f}°, "
                  f"{fw['u_toolface']:.4f}°."]
    if real:
        lines += ["", f"Time left at real speed (yan2017-fast, time scale 1, {real['wall_s']:.1f} s of stand time; "
                      f"the model said {fm['total_s']:.1f} s): remaining_s from 30 % progress on has a median error "
                      f"of {100 * real['median_error']:.1f} % of the real remaining time (90th percentile "
                      f"{100 * real['p90_error']:.1f} %, {real['samples']} readings every 0.5 s; target 15 %); "
                      f"its first estimate was {real['first_estimate_s']:.1f} s."]
    lines += ["", f"({time.monotonic() - started:.0f} s.) Reading it: motion dominates a TX-3S class stand's time, "
              "and the toolface table's long turns (120° hops in verify-production) most of it, so the order alone "
              "saves much; fewer well-chosen poses and adaptive sampling (at the 100 µg target this probe's "
              "300 µg noise needs 9 readings, so a pose takes the floor's 12 instead of 64) save the rest. Designed "
              "poses spread over the whole sphere where Table 1 keeps them on two great circles. The I-optimal "
              "design (rig.calibration.design) spends its poses where the fit's errors move inclination and "
              "toolface, averaged over the sphere; D-optimal weighs every coefficient alike. The expanded "
              "uncertainty is dominated by the stand's own accuracy (0.05°/√3) and the verification poses' pose "
              "error, which no design changes. A probe's error at a sweep pose is the fit's error (the "
              "calibration poses' pose error and noise, which the design and the number of poses set; toolface "
              "at ±60° doubles it) plus the unmodelled cross-axis term. Read against the commanded angles, each of "
              f"the 76 + 180 sweep poses adds its own pose error (σ {STAND_SIGMA_DEG}°, the largest of them about "
              "3σ), the same for every procedure: it narrows the differences between them, and it brings even the "
              "ideal calibration within 0.01 to 0.02° of 0.12°, so that the count above 0.12° is mostly a draw "
              "of the sweeps' pose errors."]
    if not args.no_write:
        (DOCS / "benchmarks-throughput.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
        rebuild()
        print(f"wrote {DOCS / 'benchmarks-throughput.md'}")
    else:
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
