"""Reproduce the paper's Fig. 3 and Fig. 4 in simulation, and time the solver and the correction.

For many seeded simulated probes (rig.calibration.simprobe): calibrate on each position set with
each model, verify over the Fig. 4 sweeps, and report the mean over probes of the maximum absolute
error. The floor is the same sweeps corrected with the probe's TRUE coefficients: what the stand's
pose error and the averaged noise alone allow. Writes docs/benchmarks-paper.md (rebuilding
docs/benchmarks.md) and PNG figures beside it.

    .venv/bin/python benchmarks/paper_fig3_fig4.py [--probes 40] [--no-write]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from benchmarks_index import rebuild
from rig.plans import sequences
from rig.calibration.procedure import CalibrationOptions, calibrate
from rig.calibration.simprobe import SAMPLE_NOISE_G, STAND_POSE_SIGMA_DEG, SimulatedProbe, simulate_mean_readings
from rig.calibration.verification import angle_errors

DOCS = Path(__file__).resolve().parents[1] / "docs"
CALIBRATION_SETS = ["yan2017-sphere-12", "yan2017-sphere-24", "yan2017-36", "yan2017-sphere-48"]
SAMPLES_PER_POSE = 64  # 300 µg per sample → 37.5 µg averaged: inside the 30-50 µg
MODEL_ORDER = ["yan2017", "linear12", "linear6"]


def max_abs(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(np.max(np.abs(finite)))


def run_probe(seed: int, fig4a, fig4b, calibration_sets) -> dict:
    probe = SimulatedProbe.random(seed)
    rng = np.random.default_rng([seed, 1])
    sweep_a = simulate_mean_readings(probe, fig4a.inclinations_deg, fig4a.toolfaces_deg, rng, samples_per_pose=SAMPLES_PER_POSE)
    sweep_b = simulate_mean_readings(probe, fig4b.inclinations_deg, fig4b.toolfaces_deg, rng, samples_per_pose=SAMPLES_PER_POSE)
    small = np.abs(fig4a.inclinations_deg) <= 30
    large = np.abs(fig4a.inclinations_deg) >= 60
    result = {"fig3": {}, "fig4": {}, "floor": {}}
    floor_a = angle_errors(probe.truth, fig4a.inclinations_deg, fig4a.toolfaces_deg, sweep_a)
    floor_b = angle_errors(probe.truth, fig4b.inclinations_deg, fig4b.toolfaces_deg, sweep_b)
    result["floor"] = {"inclination": max_abs(floor_a["inclination_error_deg"]),
                       "toolface": max_abs(floor_b["toolface_error_deg"]),
                       "small": max_abs(floor_a["inclination_error_deg"][small]),
                       "large": max_abs(floor_a["inclination_error_deg"][large])}
    for set_name, calibration in calibration_sets.items():
        measured = simulate_mean_readings(probe, calibration.inclinations_deg, calibration.toolfaces_deg, rng,
                                          samples_per_pose=SAMPLES_PER_POSE)
        for model_name in MODEL_ORDER:
            solution = calibrate(calibration.measurements(measured), CalibrationOptions(model=model_name)).accelerometer
            errors_a = angle_errors(solution, fig4a.inclinations_deg, fig4a.toolfaces_deg, sweep_a)
            result["fig3"][(set_name, model_name)] = (max_abs(errors_a["inclination_error_deg"][small]),
                                                     max_abs(errors_a["inclination_error_deg"][large]))
            if set_name == "yan2017-36":
                errors_b = angle_errors(solution, fig4b.inclinations_deg, fig4b.toolfaces_deg, sweep_b)
                result["fig4"][model_name] = (max_abs(errors_a["inclination_error_deg"]),
                                              max_abs(errors_b["toolface_error_deg"]), errors_a, errors_b)
    return result


def time_solver() -> tuple[float, float]:
    table1 = sequences.load("yan2017-36")
    probe = SimulatedProbe.random(1)
    measured = simulate_mean_readings(probe, table1.inclinations_deg, table1.toolfaces_deg, np.random.default_rng(1))
    solve_ms = []
    for _ in range(300):
        start = time.perf_counter()
        calibrate(table1.measurements(measured), CalibrationOptions())
        solve_ms.append((time.perf_counter() - start) * 1e3)
    rng = np.random.default_rng(2)
    directions = rng.normal(size=(1_000_000, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    readings = probe.truth.forward(directions)
    correct_s = []
    for _ in range(5):
        start = time.perf_counter()
        probe.truth.correct(readings)
        correct_s.append(time.perf_counter() - start)
    return statistics.median(solve_ms), statistics.median(correct_s)


def plot(results: list[dict], fig4a, fig4b, calibration_sets) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    counts = [len(calibration_sets[s].poses) for s in CALIBRATION_SETS]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=False)
    for axis, (index, title) in zip(axes, ((0, "|θ| ≤ 30°"), (1, "|θ| ≥ 60°"))):
        for model_name in MODEL_ORDER:
            means = [np.mean([r["fig3"][(s, model_name)][index] for r in results]) for s in CALIBRATION_SETS]
            axis.plot(counts, means, marker="o", label=model_name)
        axis.set_title(f"Fig. 3 (simulated): max inclination error, {title}")
        axis.set_xlabel("positions in the calibration set")
        axis.set_ylabel("mean over probes of max |error|, °")
        axis.set_yscale("log")
        axis.grid(True, alpha=0.3)
        axis.legend()
    fig.tight_layout()
    fig.savefig(DOCS / "benchmark-fig3.png", dpi=90)
    names.append("benchmark-fig3.png")

    example = results[0]["fig4"]["yan2017"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for toolface in (0, 90, 180, 270):
        mask = fig4a.toolfaces_deg == toolface
        axes[0].plot(fig4a.inclinations_deg[mask], example[2]["inclination_error_deg"][mask], marker=".", label=f"φ = {toolface}°")
    axes[0].set_title("Fig. 4a (simulated, yan2017, probe 1)")
    axes[0].set_xlabel("inclination, °")
    axes[0].set_ylabel("inclination error, °")
    for inclination in (-60, -30, 0, 30, 60):
        mask = fig4b.inclinations_deg == inclination
        axes[1].plot(fig4b.toolfaces_deg[mask], example[3]["toolface_error_deg"][mask], marker=".", label=f"θ = {inclination}°")
    axes[1].set_title("Fig. 4b (simulated, yan2017, probe 1)")
    axes[1].set_xlabel("toolface, °")
    axes[1].set_ylabel("toolface error, °")
    for axis in axes:
        axis.axhline(0.2, color="red", lw=0.8, ls="--")
        axis.axhline(-0.2, color="red", lw=0.8, ls="--")
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(DOCS / "benchmark-fig4.png", dpi=90)
    names.append("benchmark-fig4.png")
    return names


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--probes", type=int, default=40, help="number of seeded simulated probes")
    parser.add_argument("--no-write", action="store_true", help="print only; leave docs/ as it is")
    args = parser.parse_args()

    fig4a, fig4b = sequences.load("verify-fig4a"), sequences.load("verify-fig4b")
    calibration_sets = {name: sequences.load(name) for name in CALIBRATION_SETS}
    started = time.perf_counter()
    results = [run_probe(seed, fig4a, fig4b, calibration_sets) for seed in range(1, args.probes + 1)]
    elapsed = time.perf_counter() - started
    solve_ms, correct_s = time_solver()

    lines = [
        "# Benchmarks: the paper's experiments in simulation",
        "",
        f"Made by `benchmarks/paper_fig3_fig4.py --probes {args.probes}` on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, "
        f"{platform.machine()}, Python {platform.python_version()}, {args.probes} seeded probes ({elapsed:.1f} s).",
        "",
        f"Simulation: stand pose error σ = {STAND_POSE_SIGMA_DEG}° per axis (TX-3S ±0.05° as 2σ), per-sample noise "
        f"{SAMPLE_NOISE_G * 1e6:.0f} µg averaged over {SAMPLES_PER_POSE} samples "
        f"(= {SAMPLE_NOISE_G * 1e6 / np.sqrt(SAMPLES_PER_POSE):.1f} µg a pose); probes with bias up to 30 mg, scale error "
        "up to 3 %, misalignment up to 10 mrad, nonlinearity terms of 2nd to 5th order up to 0.2, 0.15, 0.1 and 0.05 % of full scale. Every number is the mean over probes "
        "of the maximum absolute error, in degrees. The floor corrects the same sweeps with the true coefficients.",
        "",
        "## Fig. 3: position sets (max |inclination error| over verify-fig4a)",
        "",
        "| set | positions | model | small, \\|θ\\| ≤ 30° | large, \\|θ\\| ≥ 60° |",
        "|---|---:|---|---:|---:|",
    ]
    for set_name in CALIBRATION_SETS:
        for model_name in MODEL_ORDER:
            small = np.mean([r["fig3"][(set_name, model_name)][0] for r in results])
            large = np.mean([r["fig3"][(set_name, model_name)][1] for r in results])
            lines.append(f"| {set_name} | {len(calibration_sets[set_name].poses)} | {model_name} | {small:.4f} | {large:.4f} |")
    floor_small = np.mean([r["floor"]["small"] for r in results])
    floor_large = np.mean([r["floor"]["large"] for r in results])
    lines.append(f"| floor (true coefficients) | | | {floor_small:.4f} | {floor_large:.4f} |")
    floor_incl = np.mean([r["floor"]["inclination"] for r in results])
    floor_tf = np.mean([r["floor"]["toolface"] for r in results])
    lines += [
        "",
        "## Fig. 4: after a 36-position (Table 1) calibration",
        "",
        "Inclination over verify-fig4a (76 poses), toolface over verify-fig4b (180 poses). Target for yan2017: ≤ 0.1° "
        "(the paper: 0.2°).",
        "",
        "| model | max \\|inclination error\\| | ratio to floor | max \\|toolface error\\| | ratio to floor | worst probe (incl / tf) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for model_name in MODEL_ORDER:
        incl = [r["fig4"][model_name][0] for r in results]
        tf = [r["fig4"][model_name][1] for r in results]
        lines.append(f"| {model_name} | {np.mean(incl):.4f} | {np.mean(incl) / floor_incl:.2f} | {np.mean(tf):.4f} | "
                     f"{np.mean(tf) / floor_tf:.2f} | {max(incl):.3f} / {max(tf):.3f} |")
    lines.append(f"| floor (true coefficients) | {floor_incl:.4f} | 1.00 | {floor_tf:.4f} | 1.00 | |")
    verdict = "met" if np.mean([r["fig4"]["yan2017"][0] for r in results]) <= 0.1 and \
        np.mean([r["fig4"]["yan2017"][1] for r in results]) <= 0.1 else "NOT met"
    lines += [
        "",
        f"yan2017 target (mean max error ≤ 0.1° on both sweeps): **{verdict}**.",
        "",
        "## Speed (this machine)",
        "",
        "| what | median | target |",
        "|---|---:|---:|",
        f"| one 36-pose yan2017 solve (with diagnostics) | {solve_ms:.3f} ms | < 2 ms |",
        f"| correct 1,000,000 readings (yan2017, to 1e-13 of G0) | {correct_s:.3f} s | < 1 s |",
        "",
    ]
    if not args.no_write:
        figures = plot(results, fig4a, fig4b, calibration_sets)
        lines += ["## Figures", ""] + [f"![{name}]({name})" for name in figures] + [""]
        (DOCS / "benchmarks-paper.md").write_text("\n".join(lines), encoding="utf-8")
        rebuild()
    print("\n".join(lines))


if __name__ == "__main__":
    main()
