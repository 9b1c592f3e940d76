"""Benchmark: azimuth, field and dip of calibrated simulated probes, and their angles across −10..+85 °C.

    .venv/bin/python benchmarks/magnetic_temperature.py [--probes 10]

writes docs/benchmarks-magnetic.md and docs/benchmark-magnetic.png. Every probe is a SimulatedProbe
(rig/calibration/simprobe.py: accelerometer, magnetometer and their tempco) on a simulated stand with
±0.05° pose error on all three axes, 64 samples averaged a pose. Two calibrations of each probe:

- room: yan2017 + mag12 on yan2017-36-mag at 25 °C only (no temperature model);
- compensated: the same sequence run at −10, 25, 60 and 85 °C, readings pooled, yan2017 + mag12 with
  eq. T1 of degree 2 (docs/magnetic-temperature.md).

Both are verified on verify-azimuth (inclination −60..+60°, 8 azimuths) at 25 °C, then at chamber
temperatures from −10 to +85 °C, among them some that no calibration saw.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rig.plans import sequences
from rig.calibration.magnetic import DEFAULT_DIP_DEG, DEFAULT_FIELD_NT, ProbeCalibration
from rig.calibration.procedure import (
    CalibrationOptions,
    Measurements,
    fit_accelerometer,
    fit_magnetometer,
    verify_sweep,
)
from rig.calibration.simprobe import SimulatedProbe, simulate_survey_readings
from benchmarks_index import rebuild  # noqa: E402

DOCS = Path(__file__).resolve().parents[1] / "docs"
CALIBRATION_TEMPERATURES_C = (-10.0, 25.0, 60.0, 85.0)
VERIFY_TEMPERATURES_C = (-10.0, 0.0, 10.0, 25.0, 40.0, 55.0, 70.0, 85.0)
FIELD_NT, DIP_DEG = DEFAULT_FIELD_NT, DEFAULT_DIP_DEG
OPTIONS = CalibrationOptions(field_nT=FIELD_NT, dip_deg=DIP_DEG)  # yan2017 and mag12, the default outlier rule


def calibrate(probe, rng, sequence, temperatures, degree):
    readings = [simulate_survey_readings(probe, sequence.inclinations_deg, sequence.toolfaces_deg,
                                         sequence.azimuths_deg, rng, field_nT=FIELD_NT, dip_deg=DIP_DEG,
                                         temperature_c=t) for t in temperatures]
    pooled = Measurements.joined([sequence.measurements(r["accel"], r["field_nT"], r["temperature_c"])
                                  for r in readings])
    return ProbeCalibration(fit_accelerometer(pooled, OPTIONS, temperature_degree=degree),
                            fit_magnetometer(pooled, OPTIONS, temperature_degree=degree))


def check(calibration, probe, rng, sequence, temperature_c):
    readings = simulate_survey_readings(probe, sequence.inclinations_deg, sequence.toolfaces_deg,
                                        sequence.azimuths_deg, rng, field_nT=FIELD_NT, dip_deg=DIP_DEG,
                                        temperature_c=temperature_c)
    compensated = calibration.temperature_range_c is not None
    measurements = sequence.measurements(readings["accel"], readings["field_nT"],
                                         readings["temperature_c"] if compensated else None)
    return verify_sweep(calibration, sequence.name, measurements, OPTIONS)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--probes", type=int, default=10)
    args = parser.parse_args()
    cal_seq, ver_seq = sequences.load("yan2017-36-mag"), sequences.load("verify-azimuth")
    room_records, by_temperature = [], {t: {"room": [], "compensated": []} for t in VERIFY_TEMPERATURES_C}
    for seed in range(1, args.probes + 1):
        probe = SimulatedProbe.random(seed)
        rng = np.random.default_rng([seed, 2024])
        room = calibrate(probe, rng, cal_seq, (25.0,), 0)
        compensated = calibrate(probe, rng, cal_seq, CALIBRATION_TEMPERATURES_C, 2)
        room_records.append(check(room, probe, rng, ver_seq, 25.0))
        for t in VERIFY_TEMPERATURES_C:
            by_temperature[t]["room"].append(check(room, probe, rng, ver_seq, t))
            by_temperature[t]["compensated"].append(check(compensated, probe, rng, ver_seq, t))

    lines = ["# Benchmark: magnetometer, azimuth and temperature compensation (simulated probes)", "",
             f"`benchmarks/magnetic_temperature.py --probes {args.probes}`; the set-up is in the script's docstring. "
             f"Site field {FIELD_NT:g} nT, dip {DIP_DEG:g}°. Quality tolerances (magnetic.QualityTolerances): "
             "|G| ±0.003 G0, |B| ±300 nT, dip ±0.25°. Errors are corrected minus stand angle, over all probes; "
             "azimuth is verified on all 40 poses (|inclination| ≤ 60°).", "",
             "## Azimuth, field and dip at 25 °C (room calibration, verify-azimuth)", "",
             "| inclination | max \\|azimuth error\\| ° | rms azimuth error ° | max \\|field error\\| nT "
             "| max \\|dip error\\| ° |", "|---|---|---|---|---|"]
    by_inclination: dict[float, dict[str, list]] = {}
    for record in room_records:
        for point in record["points"]:
            entry = by_inclination.setdefault(point["inclination_deg"], {"az": [], "field": [], "dip": []})
            entry["az"].append(point["azimuth_error_deg"])
            entry["field"].append(point["total_field_error_nT"])
            entry["dip"].append(point["dip_error_deg"])
    for inclination in sorted(by_inclination):
        errors = {key: np.array(values) for key, values in by_inclination[inclination].items()}
        lines.append(f"| {inclination:+.0f}° | {np.max(np.abs(errors['az'])):.3f} | "
                     f"{np.sqrt(np.mean(errors['az']**2)):.3f} | {np.max(np.abs(errors['field'])):.1f} | "
                     f"{np.max(np.abs(errors['dip'])):.3f} |")
    az_all = np.array([p["azimuth_error_deg"] for r in room_records for p in r["points"]])
    passed = sum(r["result"] == "pass" for r in room_records)
    lines += ["", f"All poses: max |azimuth error| {np.max(np.abs(az_all)):.3f}°, rms {np.sqrt(np.mean(az_all**2)):.3f}° "
              f"(target ≤ 0.3°; commercial tools state ±0.35°); {passed} of {len(room_records)} probes pass the survey "
              "decision rule (magnetic.SurveyDecisionRule).", "",
              "## Angles across −10..+85 °C, without and with temperature compensation", "",
              "Max |error| over all probes and all 40 poses of verify-azimuth at each chamber temperature; "
              f"the compensated calibration saw {', '.join(f'{t:g}' for t in CALIBRATION_TEMPERATURES_C)} °C only.", "",
              "| temperature °C | inclination: room | compensated | toolface: room | compensated "
              "| azimuth: room | compensated | quality pass: room | compensated |",
              "|---|---|---|---|---|---|---|---|---|"]
    series = {name: {"room": [], "compensated": []} for name in ("inclination", "toolface", "azimuth")}
    for t in VERIFY_TEMPERATURES_C:
        cells = []
        for name in ("inclination", "toolface", "azimuth"):
            for kind in ("room", "compensated"):
                value = max(r[f"{name}_error_deg"]["max_abs"] for r in by_temperature[t][kind])
                series[name][kind].append(value)
                cells.append(f"{value:.3f}")
        quality = [sum(r["quality"]["result"] == "pass" for r in by_temperature[t][kind]) for kind in ("room",
                                                                                                      "compensated")]
        lines.append(f"| {t:+.0f} | " + " | ".join(cells) + f" | {quality[0]}/{args.probes} | {quality[1]}/{args.probes} |")
    lines += ["", "![errors against temperature](benchmark-magnetic.png)", "",
              "Reading it: at 25 °C both calibrations agree; away from it the room calibration's biases and scale "
              "factors are those of 25 °C, and the drift (accelerometer about 0.1 mg/°C and 50-100 ppm/°C, "
              "magnetometer 1-5 nT/°C and 30-80 ppm/°C) shows in every angle, most in azimuth; the compensated "
              "calibration holds its 25 °C accuracy over the whole range, also at the temperatures between its "
              "calibration points."]
    (DOCS / "benchmarks-magnetic.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    rebuild()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharex=True)
    for axis, name in zip(axes, ("inclination", "toolface", "azimuth")):
        axis.plot(VERIFY_TEMPERATURES_C, series[name]["room"], "o-", label="room calibration (25 °C)")
        axis.plot(VERIFY_TEMPERATURES_C, series[name]["compensated"], "s-", label="temperature compensated")
        axis.set_title(f"{name}: max |error|")
        axis.set_xlabel("temperature, °C")
        axis.set_ylabel("degrees")
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(DOCS / "benchmark-magnetic.png", dpi=110)
    print((DOCS / "benchmarks-magnetic.md").read_text(encoding="utf-8"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
