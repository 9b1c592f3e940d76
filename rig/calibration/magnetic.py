"""Magnetometer calibration, azimuth (eq. 4) and the quality checks of a survey (docs/magnetic-temperature.md).

The magnetometer is calibrated on the same stand poses as the accelerometer, with the stand's azimuth
axis turning the probe in the local field: the true field of a pose is frames.field_vector(θ, φ, ψ,
F, δ) (eq. M4), in the frame the accelerometer calibration corrects into. The model mag12 (eq. M6)
is linear in its coefficients, so the accelerometer's solver fits it unchanged (solver.fit with
sensor "magnetometer", normalised by F), with the same standard errors, ranks and outlier flags.

A survey reading is then corrected sensor by sensor, and azimuth follows from eq. 4 on the corrected
G and B. A surveyor trusts it only when the corrected readings agree with the site: total gravity
with G0, total field and dip with the local reference (survey_quality).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from rig.calibration.frames import (
    AZIMUTH_MAX_INCLINATION_DEG,
    angle_difference_deg,
    azimuth_deg,
    dip_deg,
    field_vector,
    total_field,
    total_gravity,
)
from rig.calibration.models import MAG12, ErrorModel
from rig.calibration.solver import CalibrationError, Solution, check_unit, fit
from rig.calibration.verification import DecisionRule, _stats, angle_errors

#: A site's field for the simulator and examples: mid-latitude northern hemisphere (central China ≈ 52 000 nT, 55°).
DEFAULT_FIELD_NT = 52000.0
DEFAULT_DIP_DEG = 55.0


@dataclass(frozen=True)
class QualityTolerances:
    """ISCWSA-style acceptance of one survey reading against the site's reference.

    The field and dip bands are the issue's (±300 nT, ±0.25°, the customary MWD quality-control limits);
    gravity ±0.003 G0 (3 mg) is the customary total-gravity band for MWD tools.
    """

    gravity_g0: float = 0.003  # in units of G0
    field_nT: float = 300.0
    dip_deg: float = 0.25

    def to_dict(self) -> dict:
        return {**asdict(self),
                "text": f"|G| within ±{self.gravity_g0:g} G0, |B| within ±{self.field_nT:g} nT and dip within "
                        f"±{self.dip_deg:g}° of the local reference, at every pose"}


def fit_magnetometer_at_angles(
    inclination_deg,
    toolface_deg,
    azimuth_deg_stand,
    measured_field,
    *,
    field_nT: float,
    dip_deg_local: float,
    model: ErrorModel = MAG12,
    **options,
) -> Solution:
    """Fit the magnetometer model to readings (n, 3, nT) at stand angles in a known local field.

    ``options`` go to solver.fit (positions, outlier_threshold, temperature_c, temperature_degree …).
    The solution's diagnostics add the field reference and the alignment separated from M (`alignment`).
    """
    if not (np.isfinite(field_nT) and field_nT > 0):
        raise CalibrationError(f"the local total field must be a positive number of nT, not {field_nT!r}")
    if not (np.isfinite(dip_deg_local) and -90.0 < dip_deg_local < 90.0):
        raise CalibrationError(f"the local dip must lie between -90° and +90°, not {dip_deg_local!r}")
    check_unit(measured_field, field_nT, sensor="magnetometer")
    true_field = field_vector(inclination_deg, toolface_deg, azimuth_deg_stand, field_nT, dip_deg_local)
    solution = fit(model, true_field, measured_field, g0=field_nT, unit="nT", sensor="magnetometer", **options)
    solution.diagnostics["field_reference"] = {"field_nT": float(field_nT), "dip_deg": float(dip_deg_local)}
    solution.diagnostics["alignment"] = alignment(solution)
    return solution


def alignment(solution: Solution) -> dict:
    """Separate M (eq. M6) by its polar decomposition M = R·S (eq. M7) for the record.

    R is the rotation of the magnetometer triad against the accelerometer frame (given as a rotation
    vector, mrad); S is symmetric: its diagonal the scale factors, its off-diagonal soft iron and
    non-orthogonality. A symmetric S is the convention that makes the split unique; the correction
    itself uses M whole, so the split never changes a corrected reading.
    """
    matrix, _, _ = solution.model.split(solution.coefficients)
    u, singular, vt = np.linalg.svd(matrix)
    rotation = u @ vt
    if np.linalg.det(rotation) < 0:
        raise CalibrationError("the magnetometer matrix has a negative determinant: an axis is wired reversed")
    symmetric = vt.T @ np.diag(singular) @ vt
    angle = float(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)))
    axis = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0], rotation[1, 0] - rotation[0, 1]])
    norm = np.linalg.norm(axis)
    vector = axis / norm * angle if norm > 0 else np.zeros(3)
    return {
        "rotation_mrad": [float(v * 1e3) for v in vector],
        "rotation_angle_deg": float(np.degrees(angle)),
        "scale": [float(symmetric[i, i]) for i in range(3)],
        "soft_iron": {"xy": float(symmetric[0, 1]), "xz": float(symmetric[0, 2]), "yz": float(symmetric[1, 2])},
        "text": "M = R·S: R the magnetometer's alignment to the accelerometer frame (rotation vector), "
                "S symmetric scale and soft iron",
    }


def survey_quality(corrected_g, corrected_b, g0: float, field_nT: float, dip_deg_local: float,
                   tolerances: QualityTolerances = QualityTolerances(), positions=None) -> dict:
    """The surveyor's checks of corrected readings, per pose and as a summary for a certificate.

    Returns {"reference", "tolerances", "total_gravity", "total_field_nT", "dip_deg" (each: stats of the
    error against the reference: max_abs, rms, mean, count, and "failed": the count out of tolerance),
    "failed_positions", "points" (one per pose: the values, errors and ok flags), "result": pass|fail}.
    """
    g = np.atleast_2d(np.asarray(corrected_g, dtype=float))
    b = np.atleast_2d(np.asarray(corrected_b, dtype=float))
    if g.shape != b.shape or g.shape[-1] != 3:
        raise CalibrationError("corrected gravity and field must both be (poses, 3) arrays of the same size")
    positions = list(range(1, len(g) + 1)) if positions is None else [int(p) for p in positions]
    values = {"total_gravity": total_gravity(g), "total_field_nT": total_field(b), "dip_deg": dip_deg(g, b)}
    references = {"total_gravity": g0, "total_field_nT": field_nT, "dip_deg": dip_deg_local}
    limits = {"total_gravity": tolerances.gravity_g0 * g0, "total_field_nT": tolerances.field_nT,
              "dip_deg": tolerances.dip_deg}
    errors = {name: values[name] - references[name] for name in values}
    ok = {name: np.abs(errors[name]) <= limits[name] for name in values}
    every = ok["total_gravity"] & ok["total_field_nT"] & ok["dip_deg"]
    summary = {}
    for name in values:
        stats = _stats(errors[name])
        stats["mean"] = float(np.mean(errors[name]))
        stats["failed"] = int(np.sum(~ok[name]))
        stats["tolerance"] = float(limits[name])
        summary[name] = stats
    points = []
    for i, position in enumerate(positions):
        points.append({
            "position": position,
            **{name: float(values[name][i]) for name in values},
            **{f"{name}_error": float(errors[name][i]) for name in values},
            **{f"{name}_ok": bool(ok[name][i]) for name in values},
            "ok": bool(every[i]),
        })
    return {
        "reference": {"g0": float(g0), "field_nT": float(field_nT), "dip_deg": float(dip_deg_local)},
        "tolerances": tolerances.to_dict(),
        **summary,
        "failed_positions": [positions[i] for i in np.flatnonzero(~every)],
        "points": points,
        "result": "pass" if bool(np.all(every)) else "fail",
    }


@dataclass(frozen=True)
class SurveyDecisionRule(DecisionRule):
    """The accelerometer's rule plus azimuth (where |θ| ≤ AZIMUTH_MAX_INCLINATION_DEG) and the quality checks."""

    max_azimuth_error_deg: float = 0.3

    @property
    def text(self) -> str:
        return (super().text.replace("; simple acceptance, no guard band", "")
                + f", max |azimuth error| <= {self.max_azimuth_error_deg} deg (where |inclination| <= "
                  f"{AZIMUTH_MAX_INCLINATION_DEG:g} deg) and every pose within the quality tolerances; "
                  "simple acceptance, no guard band")


@dataclass
class ProbeCalibration:
    """A probe's whole calibration: the accelerometer's solution and, where fitted, the magnetometer's.

    Its file is the accelerometer's coefficient file with the magnetometer's under "magnetometer"
    (docs/formats.md), so a reader that knows only accelerometers still reads it.
    """

    accelerometer: Solution
    magnetometer: Solution | None = None

    def correct(self, measured_g, measured_b=None, temperature_c=None, outside_range: str = "refuse"):
        """(corrected G, corrected B or None); temperature_c is needed where a part is temperature compensated."""
        g = self.accelerometer.correct(measured_g, temperature_c, outside_range)
        if measured_b is None:
            return g, None
        if self.magnetometer is None:
            raise CalibrationError("this calibration has no magnetometer part: calibrate with field readings first")
        return g, self.magnetometer.correct(measured_b, temperature_c, outside_range)

    @property
    def temperature_range_c(self) -> tuple[float, float] | None:
        """The range both parts hold for (the intersection), or None when neither is temperature compensated."""
        ranges = [s.temperature.range_c for s in (self.accelerometer, self.magnetometer)
                  if s is not None and s.temperature is not None]
        if not ranges:
            return None
        return max(r[0] for r in ranges), min(r[1] for r in ranges)

    def to_dict(self) -> dict:
        data = self.accelerometer.to_dict()
        if self.magnetometer is not None:
            data["magnetometer"] = self.magnetometer.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "ProbeCalibration":
        accelerometer = Solution.from_dict(data, sensor="accelerometer")
        part = data.get("magnetometer")
        return cls(accelerometer, None if part is None else Solution.from_dict(part, sensor="magnetometer"))


def verify_survey(
    calibration: ProbeCalibration,
    sequence_name: str,
    positions,
    inclination_deg_true,
    toolface_deg_true,
    azimuth_deg_true,
    measured_g,
    measured_b,
    *,
    field_nT: float,
    dip_deg_local: float,
    temperature_c=None,
    rule: SurveyDecisionRule = SurveyDecisionRule(),
    tolerances: QualityTolerances = QualityTolerances(),
) -> dict:
    """Verification of a survey probe: the accelerometer's record (verification.verify's shape) plus
    azimuth errors per pose and in summary, and the quality checks ("quality", survey_quality's dict)."""
    corrected_g, corrected_b = calibration.correct(measured_g, measured_b, temperature_c)
    errors = angle_errors(None, inclination_deg_true, toolface_deg_true, corrected_g)
    calc_azimuth = azimuth_deg(corrected_g, corrected_b)
    inclination_true = np.asarray(inclination_deg_true, dtype=float)
    azimuth_error = np.where(np.abs(inclination_true) <= AZIMUTH_MAX_INCLINATION_DEG,
                             angle_difference_deg(calc_azimuth, azimuth_deg_true), np.nan)
    quality = survey_quality(corrected_g, corrected_b, calibration.accelerometer.g0, field_nT, dip_deg_local,
                             tolerances, positions)
    stats = {name: _stats(values) for name, values in (("inclination_error_deg", errors["inclination_error_deg"]),
                                                       ("toolface_error_deg", errors["toolface_error_deg"]),
                                                       ("azimuth_error_deg", azimuth_error))}
    passed = (
        stats["inclination_error_deg"]["max_abs"] is not None
        and stats["inclination_error_deg"]["max_abs"] <= rule.max_inclination_error_deg
        and (stats["toolface_error_deg"]["max_abs"] is None
             or stats["toolface_error_deg"]["max_abs"] <= rule.max_toolface_error_deg)
        and (stats["azimuth_error_deg"]["max_abs"] is None
             or stats["azimuth_error_deg"]["max_abs"] <= rule.max_azimuth_error_deg)
        and quality["result"] == "pass"
    )
    points = []
    for i, position in enumerate(positions):
        point = {
            "position": int(position),
            "inclination_deg": float(inclination_true[i]),
            "toolface_deg": float(np.asarray(toolface_deg_true)[i]),
            "azimuth_deg": float(np.asarray(azimuth_deg_true)[i]),
            "calc_inclination_deg": float(errors["calc_inclination_deg"][i]),
            "calc_toolface_deg": float(errors["calc_toolface_deg"][i]),
            "calc_azimuth_deg": float(calc_azimuth[i]),
        }
        for name in ("inclination_error_deg", "toolface_error_deg"):
            value = errors[name][i]
            point[name] = None if np.isnan(value) else float(value)
        point["azimuth_error_deg"] = None if np.isnan(azimuth_error[i]) else float(azimuth_error[i])
        check = quality["points"][i]
        point.update(total_gravity_error=check["total_gravity_error"], total_field_error_nT=check["total_field_nT_error"],
                     dip_error_deg=check["dip_deg_error"], quality_ok=check["ok"])
        points.append(point)
    return {
        "sequence": sequence_name,
        "poses": len(points),
        **stats,
        "quality": {k: v for k, v in quality.items() if k != "points"},
        "points": points,
        "temperature_c": None if temperature_c is None else {
            "min": float(np.min(temperature_c)), "max": float(np.max(temperature_c))},
        "decision_rule": rule.to_dict(),
        "result": "pass" if passed else "fail",
    }
