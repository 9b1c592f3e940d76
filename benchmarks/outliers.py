"""Benchmark: how often the fit flags a pose of a clean run, and how surely it finds a slipped probe.

    .venv/bin/python benchmarks/outliers.py [--runs 1000]

writes docs/benchmarks-outliers.md. Each run is one SimulatedProbe (rig/calibration/simprobe.py) on a
simulated stand whose pose error has σ per axis as in the table's rows (TX-3S: ±0.05° read as 2σ is
σ = 0.025°), 64 samples averaged a pose: the accelerometer (yan2017) on yan2017-36, the magnetometer
(mag12) on yan2017-36-mag. A "slip" puts one random pose that far off in toolface, as the simulator's
`slip` fault does. Two ways of judging the residuals, at the same threshold (4.5):

- pooled: the externally studentized residual, one spread for every pose (what the fit used before);
- pose-aware: rig.calibration.outliers, each residual over its own expected spread (the probe's noise
  and the stand's pose error, both estimated from the run).

"clean runs flagged" is the share of runs without a slip in which any pose is flagged (each one a pose
the runner measures again for nothing); "slip found" the share in which the slipped pose is flagged;
"others flagged" the share of slip runs in which some other pose is flagged as well.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np

from rig.plans import sequences
from rig.calibration.frames import field_vector, gravity_vector
from rig.calibration.magnetic import DEFAULT_DIP_DEG, DEFAULT_FIELD_NT
from rig.calibration.models import MAG12, YAN2017
from rig.calibration.simprobe import SimulatedProbe, simulate_mean_readings, simulate_survey_readings
from rig.calibration.procedure import CalibrationOptions, fit_accelerometer, fit_magnetometer
from rig.calibration.solver import DEFAULT_OUTLIER_THRESHOLD
from benchmarks_index import rebuild  # noqa: E402

DOCS = Path(__file__).resolve().parents[1] / "docs"
POSE_ERRORS_DEG = (0.0, 0.01, 0.025, 0.05)
SLIPS_DEG = (0.0, 0.2, 0.5)
#: Each sensor's calibration sequence, loaded once.
OPTIONS = CalibrationOptions(field_nT=DEFAULT_FIELD_NT, dip_deg=DEFAULT_DIP_DEG)  # yan2017 and mag12
SEQUENCES = {"accelerometer": sequences.load("yan2017-36"), "magnetometer": sequences.load("yan2017-36-mag")}


def pooled_flags(model, true_normalised, solution, threshold: float) -> set[int]:
    """Poses whose externally studentized residual (one pooled spread an axis) exceeds the threshold."""
    flagged = set()
    for axis, name in enumerate(("x", "y", "z")):
        design = model.design_matrix(true_normalised, axis)
        residuals = np.asarray(solution.diagnostics["axes"][name]["residuals"]) / solution.reference
        u, _, _ = np.linalg.svd(design / np.linalg.norm(design, axis=0), full_matrices=False)
        free = 1.0 - np.sum(u**2, axis=1)
        dof = len(residuals) - design.shape[1]
        rss = residuals @ residuals
        without = (rss - residuals**2 / free) / (dof - 1)
        studentized = residuals / np.sqrt(without * free)
        flagged |= set(np.flatnonzero(np.abs(studentized) > threshold).tolist())
    return flagged


def one_run(sensor: str, seed: int, pose_error_deg: float, slip_deg: float) -> tuple[set, set, int, float]:
    """(pooled flags, pose-aware flags, the slipped pose, how far a slip of 1° moves its reading) of one run.

    A toolface slip turns the probe about its own y axis, so it moves a unit reading v by the slip times
    sqrt(1 − v_y²): cos θ for gravity.
    """
    rng = np.random.default_rng([seed, 0x0071])
    probe = SimulatedProbe.random(seed)
    sequence = SEQUENCES[sensor]
    slipped = int(rng.integers(len(sequence.poses)))
    toolface_actual = np.array(sequence.toolfaces_deg, dtype=float)
    toolface_actual[slipped] += slip_deg
    inclination, toolface = sequence.inclinations_deg, sequence.toolfaces_deg
    if sensor == "accelerometer":
        measured = simulate_mean_readings(probe, inclination, toolface_actual, rng, stand_sigma_deg=pose_error_deg)
        solution = fit_accelerometer(sequence.measurements(measured), OPTIONS)
        model, true_normalised = YAN2017, gravity_vector(inclination, toolface)
    else:
        readings = simulate_survey_readings(probe, inclination, toolface_actual, sequence.azimuths_deg, rng,
                                            field_nT=DEFAULT_FIELD_NT, dip_deg=DEFAULT_DIP_DEG,
                                            stand_sigma_deg=pose_error_deg)
        solution = fit_magnetometer(sequence.measurements(readings["accel"], readings["field_nT"]), OPTIONS)
        model = MAG12
        true_normalised = field_vector(inclination, toolface, sequence.azimuths_deg, DEFAULT_FIELD_NT,
                                       DEFAULT_DIP_DEG) / DEFAULT_FIELD_NT
    aware = {o["pose_index"] for o in solution.diagnostics["outliers"]}
    return (pooled_flags(model, true_normalised, solution, DEFAULT_OUTLIER_THRESHOLD), aware, slipped,
            float(np.sqrt(max(0.0, 1.0 - true_normalised[slipped, 1] ** 2))))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000, help="simulated runs per row and slip")
    args = parser.parse_args()
    started = time.monotonic()
    lines = ["# Benchmark: outlier flags on clean runs and on a slipped probe", "",
             f"Made by `benchmarks/outliers.py --runs {args.runs}` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
             f"{platform.machine()}, Python {platform.python_version()}; the set-up is in the script's docstring. "
             f"Threshold {DEFAULT_OUTLIER_THRESHOLD:g}; {args.runs} runs a cell; pose error σ per stand axis.", "",
             "| sensor | stand pose error σ ° | clean runs flagged: pooled | pose-aware "
             "| 0.2° slip found: pooled | pose-aware | 0.5° slip found: pooled | pose-aware "
             "| 0.5° slip, others flagged: pooled | pose-aware | largest missed 0.5° slip, as it moves the reading (pose-aware) ° |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for sensor in ("accelerometer", "magnetometer"):
        for pose_error_deg in POSE_ERRORS_DEG:
            cells = []
            others = None
            for slip_deg in SLIPS_DEG:
                counts = np.zeros(2)
                extra = np.zeros(2)
                missed = [0.0]
                for run in range(args.runs):
                    pooled, aware, slipped, sensitivity = one_run(sensor, run, pose_error_deg, slip_deg)
                    for k, flags in enumerate((pooled, aware)):
                        counts[k] += bool(flags) if slip_deg == 0 else (slipped in flags)
                        extra[k] += bool(flags - {slipped})
                    if slip_deg and slipped not in aware:
                        missed.append(slip_deg * sensitivity)
                cells += [f"{100 * c / args.runs:.1f} %" for c in counts]
                if slip_deg == SLIPS_DEG[-1]:
                    others = [f"{100 * c / args.runs:.1f} %" for c in extra] + [f"{max(missed):.3f}"]
            lines.append(f"| {sensor} | {pose_error_deg:g} | " + " | ".join(cells + others) + " |")
            print(lines[-1], flush=True)
    lines += ["", f"({time.monotonic() - started:.0f} s.) Reading it: with one pooled spread, the poses whose axes lie "
              "across gravity (or the field) carry most of the stand's pose error and look like outliers, so clean "
              "runs were flagged, more often the larger the stand's error; the pose-aware spread "
              "(rig.calibration.outliers, what the fit uses now) judges each residual against its own expected "
              "spread and against a refit without the poses already flagged, so neither a clean run nor a slip's "
              "neighbours are flagged. A slip of the toolface turns the probe about its own axis, which moves "
              "gravity by the slip times cos θ (the field by the slip times the field's share across the probe's "
              "axis): near θ = ±90° a slip barely moves gravity and shows to neither method; the last column is "
              "the largest slip the pose-aware test missed, as far as it moved the reading. "
              "The runner measures a flagged pose once more (docs/runner.md)."]
    (DOCS / "benchmarks-outliers.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    rebuild()
    print(f"wrote {DOCS / 'benchmarks-outliers.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
