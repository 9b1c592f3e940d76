"""The calibration procedure: calibrate, verify, decide. The runner's finish, `rig solve`, `rig demo` and
the benchmarks all call these, so a run and an offline calibration of the same readings agree.

What the procedure needs is CalibrationOptions: the error model, G0, the outlier rule, the site's field
reference and the decision rule's limits. Its field names are those of a run's stored options and of a
procedure file, which is why they stay as they are (g0, field_nT, max_*_error_deg). Where the readings
come from (the journal, a CSV file, the simulator) is the caller's business: they arrive as
Measurements, arrays per pose.

    calibration = calibrate(measurements, options)                        # eq. 5 (and eq. M6) by least squares
    record = verify(calibration, [("verify-production", checks)], options)  # Fig. 4's errors and the rule
    result = decide(calibration, record)                                  # "pass" or "fail"
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np

from rig.calibration import verification
from rig.calibration.magnetic import ProbeCalibration, SurveyDecisionRule, fit_magnetometer_at_angles, verify_survey
from rig.calibration.models import DEFAULT_MAGNETIC_MODEL, DEFAULT_MODEL, get_model
from rig.calibration.solver import (
    DEFAULT_OUTLIER_THRESHOLD,
    DEFAULT_STAND_ACCURACY_DEG,
    Solution,
    fit_at_angles,
)
from rig.calibration.temperature import REFERENCE_TEMPERATURE_C
from rig.errors import InvalidInput


def check_option_types(options, *, checked_elsewhere: tuple[str, ...] = ()) -> None:
    """Each field of an options dataclass holds a value of its default's type (a None default: a number or
    None), refused with the option's name. Every kind of option calls it first in __post_init__, so a run's
    options, a procedure file and a stored run are checked alike, and "abc" never reaches a comparison
    (a TypeError that says nothing to a person)."""
    for option in fields(options):
        if option.name in checked_elsewhere:
            continue
        value, default = getattr(options, option.name), option.default
        if isinstance(default, bool):
            wanted, ok = "true or false", isinstance(value, bool)
        elif isinstance(default, int):
            wanted, ok = "a whole number", isinstance(value, int) and not isinstance(value, bool)
        elif isinstance(default, float) or default is None:
            wanted = "a number"
            ok = (isinstance(value, (int, float)) and not isinstance(value, bool)) or (default is None and value is None)
        elif isinstance(default, str):
            wanted, ok = "text", isinstance(value, str)
        else:
            continue
        if not ok:
            raise InvalidInput(f"option {option.name} must be {wanted}, not {value!r}")


@dataclass(frozen=True)
class CalibrationOptions:
    """What the fit, the verification and the decision are told; a run stores them among its options."""

    model: str = DEFAULT_MODEL
    g0: float = 1.0  # local gravity in the accelerometer readings' unit
    max_inclination_error_deg: float = 0.2  # the decision rule, per product
    max_toolface_error_deg: float = 0.2
    outlier_threshold: float = DEFAULT_OUTLIER_THRESHOLD
    field_nT: float | None = None  # the site's total field: with dip_deg, the magnetometer is calibrated too
    dip_deg: float | None = None
    max_azimuth_error_deg: float = 0.3  # the decision rule's azimuth limit, with a magnetometer

    def __post_init__(self):
        check_option_types(self)
        get_model(self.model)
        for name in ("g0", "max_inclination_error_deg", "max_toolface_error_deg"):
            if not getattr(self, name) > 0:
                raise InvalidInput(f"option {name} must be positive, not {getattr(self, name)!r}")
        if (self.field_nT is None) != (self.dip_deg is None):
            raise InvalidInput("give both field_nT and dip_deg (the site's field reference), or neither")

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def calibrates_magnetometer(self) -> bool:
        return self.field_nT is not None

    def decision_rule(self, with_magnetometer: bool) -> verification.DecisionRule:
        if with_magnetometer:
            return SurveyDecisionRule(self.max_inclination_error_deg, self.max_toolface_error_deg,
                                      self.max_azimuth_error_deg)
        return verification.DecisionRule(self.max_inclination_error_deg, self.max_toolface_error_deg)


@dataclass(frozen=True)
class Measurements:
    """Mean readings at some poses with the stand's angles, as the math wants them.

    gravity_noise is each mean reading's standard error (spread / sqrt(samples)), for the fit's
    plausibility check; field_nT and azimuth_deg are needed only where the magnetometer is calibrated
    or verified; temperature_c only for a temperature model (and then recorded in the diagnostics).
    """

    positions: list[int]
    inclination_deg: np.ndarray
    toolface_deg: np.ndarray
    gravity: np.ndarray  # (n, 3), in G0's unit
    azimuth_deg: np.ndarray | None = None
    field_nT: np.ndarray | None = None  # (n, 3)
    gravity_noise: np.ndarray | None = None  # (n, 3)
    temperature_c: np.ndarray | None = None

    @classmethod
    def joined(cls, parts: list["Measurements"]) -> "Measurements":
        """One set of several, in order (a column missing from any part is missing from the whole)."""
        def stacked(name):
            columns = [getattr(part, name) for part in parts]
            return None if any(c is None for c in columns) else np.concatenate([np.asarray(c) for c in columns])
        return cls([p for part in parts for p in part.positions],
                   *(stacked(f.name) for f in fields(cls) if f.name != "positions"))


# ----- calibrate ---------------------------------------------------------------------------------------------
def fit_accelerometer(measurements: Measurements, options: CalibrationOptions, *,
                      stand_accuracy_deg: float = DEFAULT_STAND_ACCURACY_DEG, check: bool = True, unit: str = "g",
                      temperature_degree: int = 0, reference_temperature_c: float = REFERENCE_TEMPERATURE_C
                      ) -> Solution:
    """The accelerometer's model fitted at the stand's angles (eq. 5); check=False skips the plausibility
    check (`rig solve --force` makes it itself, to write an implausible fit with a warning)."""
    m = measurements
    return fit_at_angles(get_model(options.model), m.inclination_deg, m.toolface_deg, m.gravity, g0=options.g0,
                         unit=unit, positions=m.positions, outlier_threshold=options.outlier_threshold,
                         reading_noise=m.gravity_noise, stand_accuracy_deg=stand_accuracy_deg, check=check,
                         temperature_c=m.temperature_c, temperature_degree=temperature_degree,
                         reference_temperature_c=reference_temperature_c)


def fit_magnetometer(measurements: Measurements, options: CalibrationOptions, *,
                     model: str = DEFAULT_MAGNETIC_MODEL, temperature_degree: int = 0,
                     reference_temperature_c: float = REFERENCE_TEMPERATURE_C) -> Solution:
    """The magnetometer's model (eq. M6) fitted in the options' field reference, from the same poses."""
    m = measurements
    return fit_magnetometer_at_angles(
        m.inclination_deg, m.toolface_deg, m.azimuth_deg, m.field_nT, field_nT=options.field_nT,
        dip_deg_local=options.dip_deg, model=get_model(model, "magnetometer"), positions=m.positions,
        outlier_threshold=options.outlier_threshold, temperature_c=m.temperature_c,
        temperature_degree=temperature_degree, reference_temperature_c=reference_temperature_c)


def calibrate(measurements: Measurements, options: CalibrationOptions, *,
              stand_accuracy_deg: float = DEFAULT_STAND_ACCURACY_DEG) -> ProbeCalibration:
    """The probe's calibration: the accelerometer's fit and, where the options give a field reference,
    the magnetometer's. Raises CalibrationError (ImplausibleFit, UnderdeterminedError) for a fit that
    cannot be a calibration."""
    accelerometer = fit_accelerometer(measurements, options, stand_accuracy_deg=stand_accuracy_deg)
    magnetometer = fit_magnetometer(measurements, options) if options.calibrates_magnetometer else None
    return ProbeCalibration(accelerometer, magnetometer)


def outliers(calibration: ProbeCalibration) -> list[dict]:
    """Poses either sensor's fit flags (a run measures them once more)."""
    parts = [calibration.accelerometer, calibration.magnetometer]
    return [o for part in parts if part is not None for o in part.diagnostics["outliers"]]


# ----- verify --------------------------------------------------------------------------------------------------
def verify_sweep(calibration: ProbeCalibration, name: str, measurements: Measurements,
                 options: CalibrationOptions) -> dict:
    """One sweep's verification record (docs/certificate-schema.md): azimuth and the survey's quality too
    where the calibration has a magnetometer part."""
    m = measurements
    rule = options.decision_rule(calibration.magnetometer is not None)
    if calibration.magnetometer is None:
        return verification.verify(calibration.accelerometer, name, m.positions, m.inclination_deg, m.toolface_deg,
                                   m.gravity, rule)
    return verify_survey(calibration, name, m.positions, m.inclination_deg, m.toolface_deg, m.azimuth_deg,
                         m.gravity, m.field_nT, field_nT=options.field_nT, dip_deg_local=options.dip_deg,
                         temperature_c=m.temperature_c, rule=rule)


def verify(calibration: ProbeCalibration, sweeps: list[tuple[str, Measurements]],
           options: CalibrationOptions) -> dict | None:
    """The verification over every sweep together (None without any), named "a + b"; with more than
    one sweep, each sweep's summary under "sweeps" (the Fig. 4a and 4b qualification)."""
    if not sweeps:
        return None
    name = " + ".join(sweep_name for sweep_name, _ in sweeps)
    record = verify_sweep(calibration, name, Measurements.joined([m for _, m in sweeps]), options)
    if len(sweeps) > 1:
        record["sweeps"] = [{k: v for k, v in verify_sweep(calibration, sweep_name, m, options).items()
                             if k not in ("points", "decision_rule")} for sweep_name, m in sweeps]
    return record


# ----- decide --------------------------------------------------------------------------------------------------
def decide(calibration: ProbeCalibration, record: dict | None) -> str:
    """"pass" or "fail": the verification's result; without a verification, pass unless the fit flagged
    outliers."""
    if record:
        return record["result"]
    return "pass" if not outliers(calibration) else "fail"
