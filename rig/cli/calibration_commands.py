"""Offline calibration commands: solve, correct, sequences, simulate-readings, demo.

Readings with bx, by, bz (nT) calibrate the magnetometer too when the local field is given
(--field-nt, --dip-deg); readings with temperature_c from runs at several temperatures give a
temperature-compensated solution (--temperature-model t1|t2). docs/magnetic-temperature.md has the math.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from rig.cli import readings_csv
from rig.plans import sequences
from rig.calibration.frames import azimuth_deg, dip_deg, inclination_deg, toolface_deg, total_field, total_gravity
from rig.calibration.magnetic import (
    DEFAULT_DIP_DEG,
    DEFAULT_FIELD_NT,
    ProbeCalibration,
    QualityTolerances,
    survey_quality,
)
from rig.calibration.models import DEFAULT_MAGNETIC_MODEL, DEFAULT_MODEL, MAGNETIC_MODELS, MODELS, get_model
from rig.calibration.readings import ACCELEROMETER_STD, MAGNETOMETER
from rig.calibration.simprobe import (
    FIELD_SAMPLE_NOISE_NT,
    SAMPLE_NOISE_G,
    STAND_POSE_SIGMA_DEG,
    SimulatedProbe,
    simulate_mean_readings,
    simulate_survey_readings,
)
from rig.calibration.procedure import (
    CalibrationOptions,
    Measurements,
    calibrate,
    decide,
    fit_accelerometer,
    fit_magnetometer,
    verify,
)
from rig.calibration.solver import (
    DEFAULT_OUTLIER_THRESHOLD,
    DEFAULT_STAND_ACCURACY_DEG,
    ImplausibleFit,
    Solution,
    check_plausible,
    check_unit,
)
from rig.calibration.temperature import OUTSIDE_RANGE_POLICIES, REFERENCE_TEMPERATURE_C
from rig.cli import sequence_commands
from rig.cli.errors import CommandError


def register(subparsers) -> None:
    solve = subparsers.add_parser("solve", help="fit an error model to READINGS.csv and write the coefficient file")
    solve.add_argument("readings", metavar="READINGS.csv")
    solve.add_argument("--model", default=DEFAULT_MODEL, choices=sorted(MODELS))
    solve.add_argument("--g0", type=float, default=1.0, help="local gravity in the readings' unit (default 1: g)")
    solve.add_argument("--unit", default=None, help="name of the readings' unit (default: g when g0 is 1)")
    solve.add_argument("--outlier-threshold", type=float, default=DEFAULT_OUTLIER_THRESHOLD,
                       help="flag poses whose residual exceeds this many of its expected standard deviations "
                            "(default %(default)s)")
    solve.add_argument("--field-nt", type=float, default=None,
                       help="local total magnetic field at the stand, nT: with --dip-deg, calibrates the magnetometer "
                            "from columns bx, by, bz (nT) and azimuth_deg")
    solve.add_argument("--dip-deg", type=float, default=None, help="local magnetic dip at the stand, degrees (down +)")
    solve.add_argument("--mag-model", default=DEFAULT_MAGNETIC_MODEL, choices=sorted(MAGNETIC_MODELS))
    solve.add_argument("--temperature-model", default="none", choices=["none", "t1", "t2"],
                       help="scale factors and biases linear (t1) or quadratic (t2) in temperature, from column "
                            "temperature_c of readings pooled from runs at several temperatures (default none)")
    solve.add_argument("--reference-temperature-c", type=float, default=REFERENCE_TEMPERATURE_C,
                       help="T0 of the temperature model (default %(default)s)")
    solve.add_argument("--stand-accuracy-deg", type=float, default=DEFAULT_STAND_ACCURACY_DEG,
                       help="the stand's attitude accuracy, ± degrees: with the readings' own spread (columns "
                            "ax_std.. and samples, if present) it bounds the rms residual a fit may have "
                            "(default %(default)s)")
    solve.add_argument("--force", action="store_true",
                       help="write a fit that fails the plausibility checks (a reversed axis, an rms residual "
                            "far too large) anyway, with a warning")
    solve.add_argument("-o", "--output", required=True, metavar="COEFFS.json")
    solve.set_defaults(handler=run_solve)

    correct = subparsers.add_parser("correct", help="correct READINGS.csv with a coefficient file")
    correct.add_argument("coefficients", metavar="COEFFS.json")
    correct.add_argument("readings", metavar="READINGS.csv")
    correct.add_argument("-o", "--output", required=True, metavar="OUT.csv")
    correct.add_argument("--field-nt", type=float, default=None,
                         help="local total field for the quality checks, nT (default: the calibration site's)")
    correct.add_argument("--dip-deg", type=float, default=None,
                         help="local dip for the quality checks, degrees (default: the calibration site's)")
    correct.add_argument("--outside-temperature", default="refuse", choices=OUTSIDE_RANGE_POLICIES,
                         help="readings outside the calibrated temperature range: refuse them (default) or flag them "
                              "in column temperature_in_range")
    correct.set_defaults(handler=run_correct)

    seqs = subparsers.add_parser("sequences", help="list the sequences, show one; design, order and time them")
    seqs.add_argument("action", nargs="?", choices=["list", "show", "design", "order", "time"], default="list")
    seqs.add_argument("name", nargs="*", metavar="NAME|FILE")
    seqs.add_argument("--json", action="store_true", help="machine-readable output")
    sequence_commands.add_arguments(seqs)
    seqs.set_defaults(handler=run_sequences)

    simulate = subparsers.add_parser("simulate-readings",
                                     help="write READINGS.csv of a simulated probe on a sequence (for trying solve)")
    simulate.add_argument("sequence", nargs="?", default="yan2017-36")
    simulate.add_argument("--seed", type=int, default=1)
    simulate.add_argument("--noise-ug", type=float, default=SAMPLE_NOISE_G * 1e6, help="per-sample noise, µg")
    simulate.add_argument("--samples", type=int, default=64, help="samples averaged per pose")
    simulate.add_argument("--stand-sigma-deg", type=float, default=STAND_POSE_SIGMA_DEG)
    simulate.add_argument("--magnetometer", action="store_true",
                          help="write the magnetometer too (bx, by, bz in nT), in the field of --field-nt/--dip-deg")
    simulate.add_argument("--temperature", type=_temperatures, default=None, metavar="C[,C...]",
                          help="probe temperature(s), °C: the sequence is run once at each and the readings pooled, "
                               "with column temperature_c (e.g. -10,25,60,85)")
    simulate.add_argument("--field-nt", type=float, default=DEFAULT_FIELD_NT, help="local total field, nT")
    simulate.add_argument("--dip-deg", type=float, default=DEFAULT_DIP_DEG, help="local dip, degrees")
    simulate.add_argument("--field-noise-nt", type=float, default=FIELD_SAMPLE_NOISE_NT,
                          help="per-sample magnetometer noise, nT")
    simulate.add_argument("-o", "--output", required=True, metavar="READINGS.csv")
    simulate.set_defaults(handler=run_simulate_readings)

    demo = subparsers.add_parser("demo", help="calibrate and verify a simulated probe offline, and print the result")
    demo.add_argument("--seed", type=int, default=1)
    demo.add_argument("--model", default=DEFAULT_MODEL, choices=sorted(MODELS))
    demo.add_argument("--sequence", default="yan2017-36")
    demo.add_argument("--verify", default="verify-production", help="verification sequence")
    demo.set_defaults(handler=run_demo)


def _temperatures(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of temperatures in °C") from None
    if not values or not all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of temperatures in °C")
    return values


FIELD_COLUMNS = MAGNETOMETER


def _has_field(table) -> bool:
    return all(table.has(name) for name in FIELD_COLUMNS)


def _field(table) -> np.ndarray:
    return np.column_stack([table.column(name) for name in FIELD_COLUMNS])


def run_solve(args) -> int:
    table = readings_csv.read(args.readings, need_angles=True)
    check_unit(table.accel, args.g0)
    unit = args.unit or ("g" if args.g0 == 1.0 else "readings' unit")
    if (args.field_nt is None) != (args.dip_deg is None):
        raise CommandError("give both --field-nt and --dip-deg (the local field at the stand), or neither")
    calibrate_field = args.field_nt is not None
    if calibrate_field and not _has_field(table):
        raise CommandError(f"{args.readings}: --field-nt given but the readings lack column(s) "
                           f"{', '.join(n for n in FIELD_COLUMNS if not table.has(n))} (the magnetometer, nT)")
    if calibrate_field and not table.has("azimuth_deg"):
        raise CommandError(f"{args.readings}: calibrating the magnetometer needs the stand's azimuth_deg column")
    degree = {"none": 0, "t1": 1, "t2": 2}[args.temperature_model]
    if degree and not table.has("temperature_c"):
        raise CommandError(f"{args.readings}: --temperature-model {args.temperature_model} needs column temperature_c")
    temperature = dict(temperature_degree=degree, reference_temperature_c=args.reference_temperature_c)
    if not args.stand_accuracy_deg > 0:
        raise CommandError("--stand-accuracy-deg must be a positive number of degrees")
    options = CalibrationOptions(model=args.model, g0=args.g0, outlier_threshold=args.outlier_threshold,
                                 field_nT=args.field_nt, dip_deg=args.dip_deg)
    measurements = _measurements(table, calibrate_field)
    solution = fit_accelerometer(measurements, options, check=False, unit=unit, **temperature)
    try:
        check_plausible(solution, measurements.gravity_noise, args.stand_accuracy_deg)
    except ImplausibleFit as error:
        if not args.force:
            raise CommandError(f"{args.readings}: {error}; nothing written (--force writes it anyway)") from None
        print(f"warning: {args.readings}: {error}; written anyway (--force): do not use it as a calibration",
              file=sys.stderr)
    magnetometer = None
    if calibrate_field:
        magnetometer = fit_magnetometer(measurements, options, model=args.mag_model, **temperature)
    calibration = ProbeCalibration(solution, magnetometer)
    Path(args.output).write_text(json.dumps(calibration.to_dict(), indent=2) + "\n", encoding="utf-8")
    print(format_solution_summary(solution))
    if magnetometer is not None:
        print(format_solution_summary(magnetometer))
    elif _has_field(table):
        print("magnetometer columns bx, by, bz not calibrated: give --field-nt and --dip-deg (the local field) to "
              "calibrate them")
    print(f"wrote {args.output}")
    return 0


def _measurements(table, with_field: bool) -> Measurements:
    """READINGS.csv's columns as the calibration procedure takes them (the field only where it is calibrated)."""
    return Measurements(table.positions, table.column("inclination_deg"), table.column("toolface_deg"), table.accel,
                        azimuth_deg=table.column("azimuth_deg") if with_field else None,
                        field_nT=_field(table) if with_field else None, gravity_noise=_reading_noise(table),
                        temperature_c=table.column("temperature_c") if table.has("temperature_c") else None)


def _reading_noise(table) -> np.ndarray | None:
    """The standard error of each mean reading, from columns ax_std, ay_std, az_std (the samples' spread) and
    samples or count (how many were averaged; without, the spread is taken as the mean's); None without them."""
    names = ACCELEROMETER_STD
    if not all(table.has(name) for name in names):
        return None
    try:
        spread = np.column_stack([table.column(name) for name in names])
        counts = next((table.column(n) for n in ("samples", "count") if table.has(n)), np.ones(len(spread)))
    except ValueError:
        return None  # not numbers: the check counts the stand's accuracy alone
    return spread / np.sqrt(np.maximum(counts, 1.0))[:, None]


def format_solution_summary(solution: Solution) -> str:
    d = solution.diagnostics
    reference = (f"g0 {solution.g0:g} {solution.unit}" if solution.sensor == "accelerometer" else
                 f"field {solution.reference:g} nT, dip {d.get('field_reference', {}).get('dip_deg', float('nan')):g}°")
    lines = [f"{solution.sensor}: " if solution.sensor != "accelerometer" else ""]
    lines = [f"{lines[0]}model {solution.model.name} v{solution.model.version} "
             f"({len(solution.model.coefficient_names)} coefficients), {d['poses']} poses, {reference}"]
    if solution.temperature is not None:
        t = solution.temperature
        lines.append(f"temperature model poly{t.degree} about T0 {t.reference_c:g} °C, holds for "
                     f"{t.range_c[0]:.1f}..{t.range_c[1]:.1f} °C ({len(d['temperature_c']['levels'])} levels)")
    lines.append(f"{'axis':<5} {'rank':>6} {'condition':>10} {'rms residual':>14}")
    for axis, info in d["axes"].items():
        lines.append(f"{axis:<5} {info['rank']:>3}/{info['parameters']:<2} {info['condition_number']:>10.1f} "
                     f"{info['rms_residual']:>14.3e}")
    flagged = ", ".join(f"position {o['position']} ({o['axis']}, {o['studentized_residual']:+.1f})" for o in d["outliers"])
    lines.append(f"outliers (|residual| > {d['outlier_threshold']:g} x its expected spread): {flagged or 'none'}")
    if "residual_spread" in d:
        spread = d["residual_spread"]
        lines.append(f"spread estimated from the residuals: probe noise {spread['probe_noise']:.3g} {d['residual_unit']}, "
                     f"stand pose error {spread['pose_error_deg']:.4f}° (1 sigma)")
    if "alignment" in d:
        a = d["alignment"]
        lines.append(f"alignment to the accelerometer {a['rotation_angle_deg']:.3f}° (rotation vector mrad "
                     + ", ".join(f"{v:+.2f}" for v in a["rotation_mrad"]) + ")")
    return "\n".join(lines)


def _load_json(path: str) -> dict:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CommandError(f"{path}: no such file") from None
    except json.JSONDecodeError as error:
        raise CommandError(f"{path}: not a JSON coefficient file ({error})") from None


def load_calibration(path: str) -> ProbeCalibration:
    """The accelerometer's solution and, where the file has one, the magnetometer's."""
    return ProbeCalibration.from_dict(_load_json(path))


def run_correct(args) -> int:
    calibration = load_calibration(args.coefficients)
    solution, magnetometer = calibration.accelerometer, calibration.magnetometer
    table = readings_csv.read(args.readings, need_angles=False)
    measured = table.accel
    check_unit(measured, solution.g0)
    compensated = any(s is not None and s.temperature is not None for s in (solution, magnetometer))
    temperature = table.column("temperature_c") if table.has("temperature_c") else None
    if compensated and temperature is None:
        raise CommandError(f"{args.readings}: the coefficient file is temperature compensated; the readings need "
                           "column temperature_c")
    with_field = magnetometer is not None and _has_field(table)
    if with_field:
        check_unit(_field(table), magnetometer.reference, sensor="magnetometer")
    corrected, corrected_field = calibration.correct(measured, _field(table) if with_field else None, temperature,
                                                     args.outside_temperature)
    calc_inclination = inclination_deg(corrected)
    calc_toolface = toolface_deg(corrected)
    added = ["gx", "gy", "gz", "calc_inclination_deg", "calc_toolface_deg"]
    columns = [*corrected.T, calc_inclination, calc_toolface]
    if with_field:
        reference = magnetometer.diagnostics.get("field_reference", {})
        field_nt = args.field_nt if args.field_nt is not None else reference.get("field_nT", magnetometer.reference)
        dip = args.dip_deg if args.dip_deg is not None else reference.get("dip_deg")
        if dip is None:
            raise CommandError("the coefficient file does not name the calibration site's dip: give --dip-deg")
        quality = survey_quality(corrected, corrected_field, solution.g0, field_nt, dip, QualityTolerances())
        added += ["bx_corrected", "by_corrected", "bz_corrected", "calc_azimuth_deg", "calc_total_gravity",
                  "calc_total_field_nT", "calc_dip_deg", "quality"]
        columns += [*corrected_field.T, azimuth_deg(corrected, corrected_field), total_gravity(corrected),
                    total_field(corrected_field), dip_deg(corrected, corrected_field),
                    ["ok" if p["ok"] else "fail:" + "+".join(n for n in ("total_gravity", "total_field_nT", "dip_deg")
                                                          if not p[f"{n}_ok"]) for p in quality["points"]]]
    if compensated:
        outside = np.zeros(len(table.rows), dtype=bool)
        for part in (solution, magnetometer if with_field else None):
            if part is not None and part.temperature is not None:
                outside |= part.temperature.outside(temperature)
        added.append("temperature_in_range")
        columns.append(["0" if o else "1" for o in outside])
    header = table.header + [name for name in added if name not in table.header]
    rows = []
    for i, row in enumerate(table.rows):
        values = {name: column[i] for name, column in zip(added, columns)}
        rows.append({**row, **{name: (value if isinstance(value, str) else float(value))
                               for name, value in values.items()}})
    readings_csv.write(args.output, header, rows)
    parts = solution.model.name + (f" and {magnetometer.model.name}" if with_field else "")
    print(f"corrected {len(rows)} readings with {parts}; wrote {args.output}")
    if with_field:
        print(f"quality ({quality['tolerances']['text']}): {quality['result'].upper()}"
              + (f", failed at position(s) {', '.join(map(str, quality['failed_positions']))}"
                 if quality["failed_positions"] else ""))
    elif _has_field(table):
        print("magnetometer columns bx, by, bz not corrected: the coefficient file has no magnetometer part")
    return 0


def run_sequences(args) -> int:
    if args.action == "design":
        return sequence_commands.run_design(args)
    if args.action == "order":
        return sequence_commands.run_order(args)
    if args.action == "time":
        from rig.cli.run_commands import _parse_options

        return sequence_commands.run_time(args, _parse_options(args.option))
    if args.action == "show":
        if len(args.name) != 1:
            raise CommandError("say which: rig sequences show NAME (rig sequences lists the names)")
        sequence = sequences.load(args.name[0])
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
    header = ["position", "inclination_deg", "toolface_deg", "azimuth_deg", "ax", "ay", "az", "samples"]
    if not args.magnetometer and args.temperature is None:  # the paper's accelerometer-only readings, as always
        measured = simulate_mean_readings(probe, sequence.inclinations_deg, sequence.toolfaces_deg, rng,
                                          samples_per_pose=args.samples, stand_sigma_deg=args.stand_sigma_deg)
        rows = [{"position": p.position, "inclination_deg": p.inclination_deg, "toolface_deg": p.toolface_deg,
                 "azimuth_deg": p.azimuth_deg, "ax": float(m[0]), "ay": float(m[1]), "az": float(m[2]),
                 "samples": args.samples} for p, m in zip(sequence.poses, measured)]
        readings_csv.write(args.output, header, rows)
        print(f"simulated probe {probe.serial} on {sequence.name}: wrote {len(rows)} readings to {args.output}")
        return 0
    if not (np.isfinite(args.field_nt) and args.field_nt > 0 and -90 < args.dip_deg < 90):
        raise CommandError("--field-nt must be a positive number of nT and --dip-deg lie between -90 and 90")
    probe.field_noise_nT = args.field_noise_nt
    temperatures = args.temperature or [REFERENCE_TEMPERATURE_C]
    header = header[:-1] + (["bx", "by", "bz"] if args.magnetometer else []) + ["temperature_c", "samples"]
    rows = []
    for celsius in temperatures:
        readings = simulate_survey_readings(probe, sequence.inclinations_deg, sequence.toolfaces_deg,
                                            sequence.azimuths_deg, rng, field_nT=args.field_nt, dip_deg=args.dip_deg,
                                            temperature_c=celsius, samples_per_pose=args.samples,
                                            stand_sigma_deg=args.stand_sigma_deg)
        for i, p in enumerate(sequence.poses):
            a, b = readings["accel"][i], readings["field_nT"][i]
            row = {"position": p.position, "inclination_deg": p.inclination_deg, "toolface_deg": p.toolface_deg,
                   "azimuth_deg": p.azimuth_deg, "ax": float(a[0]), "ay": float(a[1]), "az": float(a[2]),
                   "temperature_c": round(float(readings["temperature_c"][i]), 2), "samples": args.samples}
            if args.magnetometer:
                row.update(bx=float(b[0]), by=float(b[1]), bz=float(b[2]))
            rows.append(row)
    readings_csv.write(args.output, header, rows)
    site = f", field {args.field_nt:g} nT dip {args.dip_deg:g}°" if args.magnetometer else ""
    print(f"simulated probe {probe.serial} on {sequence.name} at {', '.join(f'{t:g}' for t in temperatures)} °C"
          f"{site}: wrote {len(rows)} readings to {args.output}")
    return 0


def run_demo(args) -> int:
    """A whole calibration of a simulated probe, offline: what the stand will do, without a stand."""
    options = CalibrationOptions(model=args.model)
    calibration = sequences.load(args.sequence)
    verification = sequences.load(args.verify)
    probe = SimulatedProbe.random(args.seed)
    rng = np.random.default_rng(args.seed)
    measured = simulate_mean_readings(probe, calibration.inclinations_deg, calibration.toolfaces_deg, rng)
    fitted = calibrate(calibration.measurements(measured), options)
    print(f"simulated probe {probe.serial}, calibrated on {calibration.name} ({len(calibration.poses)} poses)")
    print(format_solution_summary(fitted.accelerometer))
    check = [(verification.name, verification.measurements(simulate_mean_readings(
        probe, verification.inclinations_deg, verification.toolfaces_deg, rng)))]
    model = get_model(args.model)
    record = verify(fitted, check, options)
    raw = verify(ProbeCalibration(Solution(model, model.identity())), check, options)
    print(f"verification on {verification.name} ({record['poses']} poses), max |error| / rms, degrees:")
    for label, result in (("uncorrected", raw), ("corrected", record)):
        inc, tf = result["inclination_error_deg"], result["toolface_error_deg"]
        print(f"  {label:<12} inclination {inc['max_abs']:.4f} / {inc['rms']:.4f}   "
              f"toolface {tf['max_abs']:.4f} / {tf['rms']:.4f}")
    print(f"decision rule: {record['decision_rule']['text']}")
    print(f"RESULT: {decide(fitted, record).upper()}")
    return 0
