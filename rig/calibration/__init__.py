"""Pure calibration math: no I/O, no store, no devices; the runner, the CLI, the simulator and the benchmarks call it.

- frames.py        the probe frame and its angles: inclination, toolface (eq. 2, 3), azimuth (eq. 4)
- models.py        error models as data: yan2017 (eq. 5), the linear12 and linear6 baselines, mag12 (eq. M6)
- solver.py        scaled least squares with diagnostics, the plausibility checks, Solution (the coefficient file)
- outliers.py      which poses a fit flags; temperature.py: temperature terms (eq. T1-T3)
- magnetic.py      the magnetometer's fit, azimuth, the survey quality checks, ProbeCalibration
- verification.py  corrected angles against the stand's, and the decision rule
- procedure.py     the calibration procedure every caller uses: CalibrationOptions, calibrate, verify, decide
- design.py        D-optimal pose sets for a model; simprobe.py: the simulated probe's error model
- control_chart.py, fleet.py   a stand's control charts, a probe model's fleet statistics

Sequences and procedures (the poses, the files QA owns) are rig.plans; this package knows only arrays.
"""
