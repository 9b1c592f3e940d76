"""Offline calibration commands: solve, correct, sequences, simulate-readings, demo."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rig import readings_csv, sequences
from rig.calibration.frames import inclination_deg, toolface_deg
from rig.calibration.models import DEFAULT_MODEL, MODELS, get_model
from rig.calibration.simprobe import SAMPLE_NOISE_G, STAND_POSE_SIGMA_DEG, SimulatedProbe, simulate_mean_readings
from rig.calibration.solver import DEFAULT_OUTLIER_THRESHOLD, Solution, check_unit, fit_at_angles
from rig.calibration.verification import verify
from rig.cli.main import CommandError


def register(subparsers) -> None:
    solve = subparsers.add_parser("solve", help="fit an error model to READINGS.csv and write the coefficient file")
    solve.add_argument("readings", metavar="READINGS.csv")
    solve.add_argument("--model", default=DEFAULT_MODEL, choices=sorted(MODELS))
    solve.add_argument("--g0", type=float, default=1.0, help="local gravity in the readings' unit (default 1: g)")
    solve.add_argument("--unit", default=None, help="name of the readings' unit (default: g when g0 is 1)")
    solve.add_argument("--outlier-threshold", type=float, default=DEFAULT_OUTLIER_THRESHOLD,
                       help="flag poses whose studentized residual exceeds this (default %(default)s)")
    solve.add_argument("-o", "--output", required=True, metavar="COEFFS.json")
    solve.set_defaults(handler=run_solve)

    correct = subparsers.add_parser("correct", help="correct READINGS.csv with a coefficient file")
    correct.add_argument("coefficients", metavar="COEFFS.json")
    correct.add_argument("readings", metavar="READINGS.csv")
    correct.add_argument("-o", "--output", required=True, metavar="OUT.csv")
    correct.set_defaults(handler=run_correct)

    seqs = subparsers.add_parser("sequences", help="list the sequences, or show one")
    seqs.add_argument("action", nargs="?", choices=["list", "show"], default="list")
    seqs.add_argument("name", nargs="?")
    seqs.add_argument("--json", action="store_true", help="machine-readable output")
    seqs.set_defaults(handler=run_sequences)

    simulate = subparsers.add_parser("simulate-readings",
                                     help="write READINGS.csv of a simulated probe on a sequence (for trying solve)")
    simulate.add_argument("sequence", nargs="?", default="yan2017-36")
    simulate.add_argument("--seed", type=int, default=1)
    simulate.add_argument("--noise-ug", type=float, default=SAMPLE_NOISE_G * 1e6, help="per-sample noise, µg")
    simulate.add_argument("--samples", type=int, default=64, help="samples averaged per pose")
    simulate.add_argument("--stand-sigma-deg", type=float, default=STAND_POSE_SIGMA_DEG)
    simulate.add_argument("-o", "--output", required=True, metavar="READINGS.csv")
    simulate.set_defaults(handler=run_simulate_readings)

    demo = subparsers.add_parser("demo", help="calibrate and verify a simulated probe offline, and print the result")
    demo.add_argument("--seed", type=int, default=1)
    demo.add_argument("--model", default=DEFAULT_MODEL, choices=sorted(MODELS))
    demo.add_argument("--sequence", default="yan2017-36")
    demo.add_argument("--verify", default="verify-production", help="verification sequence")
    demo.set_defaults(handler=run_demo)


def run_solve(args) -> int:
    table = readings_csv.read(args.readings, need_angles=True)
    model = get_model(args.model)
    measured = table.accel
    check_unit(measured, args.g0)
    unit = args.unit or ("g" if args.g0 == 1.0 else "readings' unit")
    solution = fit_at_angles(model, table.column("inclination_deg"), table.column("toolface_deg"), measured,
                             g0=args.g0, unit=unit, positions=table.positions,
                             outlier_threshold=args.outlier_threshold)
    Path(args.output).write_text(json.dumps(solution.to_dict(), indent=2) + "\n", encoding="utf-8")
    print(format_solution_summary(solution))
    print(f"wrote {args.output}")
    return 0


def format_solution_summary(solution: Solution) -> str:
    d = solution.diagnostics
    lines = [f"model {solution.model.name} v{solution.model.version} ({len(solution.model.coefficient_names)} "
             f"coefficients), {d['poses']} poses, g0 {solution.g0:g} {solution.unit}",
             f"{'axis':<5} {'rank':>6} {'condition':>10} {'rms residual':>14}"]
    for axis, info in d["axes"].items():
        lines.append(f"{axis:<5} {info['rank']:>3}/{info['parameters']:<2} {info['condition_number']:>10.1f} "
                     f"{info['rms_residual']:>14.3e}")
    flagged = ", ".join(f"position {o['position']} ({o['axis']}, {o['studentized_residual']:+.1f})" for o in d["outliers"])
    lines.append(f"outliers (|studentized residual| > {d['outlier_threshold']:g}): {flagged or 'none'}")
    return "\n".join(lines)


def load_solution(path: str) -> Solution:
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CommandError(f"{path}: no such file") from None
    except json.JSONDecodeError as error:
        raise CommandError(f"{path}: not a JSON coefficient file ({error})") from None
    return Solution.from_dict(data)


def run_correct(args) -> int:
    solution = load_solution(args.coefficients)
    table = readings_csv.read(args.readings, need_angles=False)
    measured = table.accel
    check_unit(measured, solution.g0)
    corrected = solution.correct(measured)
    calc_inclination = inclination_deg(corrected)
    calc_toolface = toolface_deg(corrected)
    added = ["gx", "gy", "gz", "calc_inclination_deg", "calc_toolface_deg"]
    header = table.header + [name for name in added if name not in table.header]
    rows = []
    for i, row in enumerate(table.rows):
        values = dict(zip(added, (*corrected[i], calc_inclination[i], calc_toolface[i])))
        rows.append({**row, **{name: float(value) for name, value in values.items()}})
    readings_csv.write(args.output, header, rows)
    print(f"corrected {len(rows)} readings with {solution.model.name}; wrote {args.output}")
    return 0


def run_sequences(args) -> int:
    if args.action == "show":
        if not args.name:
            raise CommandError("say which: rig sequences show NAME (rig sequences lists the names)")
        sequence = sequences.load(args.name)
        if args.json:
            print(json.dumps(sequence.to_dict(), indent=2))
            return 0
        print(f"{sequence.name}: {sequence.description}")
        print(f"purpose {sequence.purpose}; {len(sequence.poses)} poses; sha256 {sequence.sha256}")
        print(f"{'position':>8} {'inclination_deg':>16} {'toolface_deg':>13} {'azimuth_deg':>12}")
        for pose in sequence.poses:
            print(f"{pose.position:>8} {pose.inclination_deg:>16g} {pose.toolface_deg:>13g} {pose.azimuth_deg:>12g}")
        return 0
    loaded = [sequences.load(name) for name in sequences.available()]
    if args.json:
        print(json.dumps([s.summary() for s in loaded], indent=2))
        return 0
    print(f"{'name':<20} {'purpose':<13} {'poses':>5}  description")
    for s in loaded:
        print(f"{s.name:<20} {s.purpose:<13} {len(s.poses):>5}  {s.description}")
    return 0


def run_simulate_readings(args) -> int:
    sequence = sequences.load(args.sequence)
    probe = SimulatedProbe.random(args.seed, noise_g=args.noise_ug * 1e-6)
    rng = np.random.default_rng(args.seed)
    measured = simulate_mean_readings(probe, sequence.inclinations_deg, sequence.toolfaces_deg, rng,
                                      samples_per_pose=args.samples, stand_sigma_deg=args.stand_sigma_deg)
    header = ["position", "inclination_deg", "toolface_deg", "azimuth_deg", "ax", "ay", "az", "samples"]
    rows = [{"position": p.position, "inclination_deg": p.inclination_deg, "toolface_deg": p.toolface_deg,
             "azimuth_deg": p.azimuth_deg, "ax": float(m[0]), "ay": float(m[1]), "az": float(m[2]),
             "samples": args.samples} for p, m in zip(sequence.poses, measured)]
    readings_csv.write(args.output, header, rows)
    print(f"simulated probe {probe.serial} on {sequence.name}: wrote {len(rows)} readings to {args.output}")
    return 0


def run_demo(args) -> int:
    """A whole calibration of a simulated probe, offline: what the stand will do, without a stand."""
    model = get_model(args.model)
    calibration = sequences.load(args.sequence)
    verification = sequences.load(args.verify)
    probe = SimulatedProbe.random(args.seed)
    rng = np.random.default_rng(args.seed)
    measured = simulate_mean_readings(probe, calibration.inclinations_deg, calibration.toolfaces_deg, rng)
    solution = fit_at_angles(model, calibration.inclinations_deg, calibration.toolfaces_deg, measured,
                             positions=[p.position for p in calibration.poses])
    print(f"simulated probe {probe.serial}, calibrated on {calibration.name} ({len(calibration.poses)} poses)")
    print(format_solution_summary(solution))
    check = simulate_mean_readings(probe, verification.inclinations_deg, verification.toolfaces_deg, rng)
    record = verify(solution, verification.name, [p.position for p in verification.poses],
                    verification.inclinations_deg, verification.toolfaces_deg, check)
    raw = verify(Solution(model, model.identity()), verification.name, [p.position for p in verification.poses],
                 verification.inclinations_deg, verification.toolfaces_deg, check)
    print(f"verification on {verification.name} ({record['poses']} poses), max |error| / rms, degrees:")
    for label, result in (("uncorrected", raw), ("corrected", record)):
        inc, tf = result["inclination_error_deg"], result["toolface_error_deg"]
        print(f"  {label:<12} inclination {inc['max_abs']:.4f} / {inc['rms']:.4f}   "
              f"toolface {tf['max_abs']:.4f} / {tf['rms']:.4f}")
    print(f"decision rule: {record['decision_rule']['text']}")
    print(f"RESULT: {record['result'].upper()}")
    return 0
