"""Least-squares fit of an error model, with the diagnostics a calibration engineer asks for.

Eq. 5 is linear in its coefficients, so each axis is an ordinary least-squares problem X·c = a_j
over the poses (the paper: at least 8 poses an axis; more make it overdetermined). Columns are
scaled to unit norm before the SVD, because t, t³ and t⁵ of values under 1 differ by orders of
magnitude and would otherwise spoil the condition number. A rank deficiency is an error that names
the coefficients the poses cannot determine: never a silent minimum-norm fit.

A fit that cannot be a calibration is refused too (check_plausible, ImplausibleFit): an axis whose
scale K_jj is below MIN_SCALE or a scale matrix with det K <= 0 (an axis reads reversed: a
gravity-down convention, a swapped wire), and an rms residual more than RMS_REFUSAL_FACTOR times
what the readings' own noise and the stand's accuracy explain (angles in radians, a wrong g0, poses
out of order). A least-squares fit finds coefficients for any data; these say when they are nonsense.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rig import __version__
from rig.calibration.frames import gravity_vector
from rig.calibration.models import AXES, SENSORS, ErrorModel, get_model
from rig.calibration.outliers import AxisResiduals, standardized_residuals
from rig.calibration.temperature import (
    DEGREES,
    REFERENCE_TEMPERATURE_C,
    TemperatureTerms,
    design_columns,
    temperature_levels,
    term_names,
)
from rig.errors import RigError

COEFFICIENT_FORMAT = "rig-coefficients"
COEFFICIENT_FORMAT_VERSION = 1

#: Relative singular value below which a scaled design matrix counts as rank deficient.
RANK_TOLERANCE = 1e-9
#: A pose is an outlier when its residual exceeds this many of its expected standard deviations on any axis
#: (rig.calibration.outliers: the probe's noise and the stand's pose error, both estimated from the fit).
DEFAULT_OUTLIER_THRESHOLD = 4.5
#: Residuals below this (units of G0) are never flagged: they are round-off, not a slip of the probe.
OUTLIER_ABSOLUTE_FLOOR = 1e-9
#: A diagonal scale K_jj below this (or det K <= 0) is an axis that reads reversed, not a probe's scale error.
MIN_SCALE = 0.5
#: The stand's attitude accuracy assumed when the caller gives none, ± degrees (TX-3S: ≤ ±0.05°).
DEFAULT_STAND_ACCURACY_DEG = 0.05
#: A fit is refused when an axis' rms residual exceeds this many times the residual the readings' own noise
#: and the stand's accuracy explain: sqrt(noise² + (G0·sin a)²), a the stand's accuracy (a pose off by a tilts a
#: reading by up to G0·sin a). 10× of ±0.05° is about 0.0087 g, half a degree of attitude at every pose: a good
#: fit of eq. 5 sits well under 1×, a slipped pose or two stay far under the limit (they are outliers), while
#: angles given in radians left 0.21 g.
RMS_REFUSAL_FACTOR = 10.0
#: ... and never below this, in units of G0 (a stand claimed perfect must not refuse round-off).
RMS_REFUSAL_FLOOR = 1e-3
#: |reading| / G0 must lie within this band, or the readings are in another unit than G0's.
UNIT_BAND = (0.75, 1.33)
#: Per sensor: the file key of the reference magnitude that normalises the readings, and the model's convention.
SENSOR_SCALE = {
    "accelerometer": ("g0", "a_measured/g0 = model(a_true/g0); k dimensionless, b in units of g0"),
    "magnetometer": ("field_nT", "b_measured/field_nT = M·b_true/field_nT + h; M (k) dimensionless: scale, soft "
                                 "iron, misalignment and alignment to the accelerometer frame; h (b), the hard "
                                 "iron, in units of field_nT; b_true in the accelerometer's corrected frame"),
}


class CalibrationError(RigError, ValueError):
    """Data that cannot give a calibration; the message says what is wrong and what to do."""


class ImplausibleFit(CalibrationError):
    """The fit ran but its coefficients cannot be a calibration; ``solution`` holds them (``rig solve --force``)."""

    def __init__(self, message: str, solution: "Solution | None" = None):
        super().__init__(message)
        self.solution = solution


class UnderdeterminedError(CalibrationError):
    """The poses cannot determine some coefficients of the model."""

    def __init__(self, message: str, axis: str, coefficients: list[str]):
        super().__init__(message)
        self.axis = axis
        self.coefficients = coefficients


@dataclass
class Solution:
    """A fitted (or known) set of coefficients that knows its model, reference magnitude, unit and format version.

    ``reference`` is the magnitude the model is normalised by, in ``unit``: local gravity G0 for the
    accelerometer, the site's total field (nT) for the magnetometer (``sensor``); the coefficient file
    names it after the sensor (SENSOR_SCALE: "g0" or "field_nT"). ``temperature``, when present, makes the
    scale factors and biases functions of temperature (temperature.py); forward and correct then need
    each reading's temperature_c, and correction refuses temperatures outside the calibrated range.
    """

    model: ErrorModel
    coefficients: dict[str, float]
    reference: float = 1.0
    unit: str = "g"
    standard_errors: dict[str, float | None] = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    sensor: str = "accelerometer"
    temperature: TemperatureTerms | None = None

    @property
    def g0(self) -> float:
        """The accelerometer's local gravity G0, in its readings' unit (``reference``). A magnetometer solution
        answers with its reference too (the field in nT), because older callers read g0 of either: code that
        handles both sensors reads ``reference``."""
        return self.reference

    def _offsets(self, readings: np.ndarray, temperature_c, operation: str):
        """(scale, bias) offsets normalised like the readings, or (None, None) without temperature terms."""
        if self.temperature is None:
            return None, None
        if temperature_c is None:
            raise CalibrationError(
                f"this {self.sensor} solution is temperature compensated: {operation} needs each reading's "
                "temperature_c"
            )
        shape = np.atleast_2d(readings).shape
        return self.temperature.offsets(temperature_c, shape)

    def forward(self, true_readings, temperature_c=None) -> np.ndarray:
        """Measured readings that this probe gives for true ones, in the readings' unit."""
        t = np.asarray(true_readings, dtype=float)
        scale, bias = self._offsets(t, temperature_c, "forward")
        if scale is not None:
            return (self.reference * self.model.forward(self.coefficients, np.atleast_2d(t) / self.reference, scale, bias)
                    ).reshape(t.shape)
        return self.reference * self.model.forward(self.coefficients, t / self.reference)

    def correct(self, measured_readings, temperature_c=None, outside_range: str = "refuse") -> np.ndarray:
        """True readings from measured ones (the inverse of eq. 5), in the readings' unit.

        With temperature terms, readings outside the calibrated temperature range raise
        TemperatureRangeError unless ``outside_range`` is "flag" (then `temperature.outside` tells which).
        """
        m = np.asarray(measured_readings, dtype=float)
        scale, bias = self._offsets(m, temperature_c, "correction")
        if scale is not None:
            self.temperature.check(temperature_c, outside_range)
            return (self.reference * self.model.correct(self.coefficients, np.atleast_2d(m) / self.reference, scale, bias)
                    ).reshape(m.shape)
        return self.reference * self.model.correct(self.coefficients, m / self.reference)

    def to_dict(self) -> dict:
        """The coefficient file (docs/formats.md): plain JSON, readable without this software.

        An accelerometer solution without temperature terms writes exactly the keys it always did;
        ``sensor`` and ``temperature`` are added only where they apply, so older readers still work.
        """
        scale_key, convention = SENSOR_SCALE[self.sensor]
        data = {
            "format": COEFFICIENT_FORMAT,
            "format_version": COEFFICIENT_FORMAT_VERSION,
            **({"sensor": self.sensor} if self.sensor != "accelerometer" else {}),
            "model": self.model.name,
            "model_version": self.model.version,
            "model_description": self.model.description,
            scale_key: self.reference,
            "unit": self.unit,
            "convention": convention,
            "coefficients": {
                name: {"value": self.coefficients[name], "standard_error": self.standard_errors.get(name)}
                for name in self.model.coefficient_names
            },
            "diagnostics": self.diagnostics,
            "software_version": __version__,
        }
        if self.temperature is not None:
            data["temperature"] = self.temperature.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict, sensor: str | None = None) -> "Solution":
        """Read a coefficient file (or one sensor's part of it); ``sensor`` None takes the file's own, default accelerometer."""
        if not isinstance(data, dict) or data.get("format") != COEFFICIENT_FORMAT:
            raise CalibrationError(f"not a coefficient file: its 'format' must be {COEFFICIENT_FORMAT!r}")
        version = data.get("format_version")
        if version != COEFFICIENT_FORMAT_VERSION:
            raise CalibrationError(
                f"coefficient file format_version {version!r} is not supported (this software reads "
                f"{COEFFICIENT_FORMAT_VERSION}); re-export it with a matching rig version"
            )
        own_sensor = data.get("sensor", "accelerometer")
        if own_sensor not in SENSORS or (sensor is not None and own_sensor != sensor):
            raise CalibrationError(f"coefficient file: sensor {own_sensor!r} where {sensor or 'one of ' + ', '.join(SENSORS)} "
                                   "was expected")
        try:
            model = get_model(data["model"], own_sensor)
        except (KeyError, ValueError) as error:
            raise CalibrationError(f"coefficient file: {error}") from None
        entries = data.get("coefficients") or {}
        missing = [name for name in model.coefficient_names if name not in entries]
        if missing:
            raise CalibrationError(f"coefficient file lacks {', '.join(missing)} of model {model.name}")
        scale_key = SENSOR_SCALE[own_sensor][0]
        try:
            values = {name: float(entries[name]["value"]) for name in model.coefficient_names}
            g0 = float(data.get(scale_key, 1.0))
        except (TypeError, ValueError, KeyError) as error:
            raise CalibrationError(f"coefficient file has a value that is not a number: {error}") from None
        if not all(np.isfinite(list(values.values()))) or not np.isfinite(g0) or g0 <= 0:
            raise CalibrationError(f"coefficient file has a non-finite coefficient or a {scale_key} that is not positive")
        errors = {name: entries[name].get("standard_error") for name in model.coefficient_names}
        temperature = None
        if data.get("temperature") is not None:
            try:
                temperature = TemperatureTerms.from_dict(data["temperature"])
            except ValueError as error:
                raise CalibrationError(f"coefficient file: {error}") from None
        return cls(model, values, g0, str(data.get("unit", "g" if own_sensor == "accelerometer" else "nT")), errors,
                   data.get("diagnostics", {}), own_sensor, temperature)


def check_unit(readings, g0: float, sensor: str = "accelerometer") -> None:
    """Refuse readings whose size says they are in another unit than G0's (g against m/s², nT against µT, say)."""
    magnitude = float(np.median(np.linalg.norm(np.asarray(readings, dtype=float), axis=-1)))
    ratio = magnitude / g0
    if not UNIT_BAND[0] <= ratio <= UNIT_BAND[1]:
        if sensor == "magnetometer":
            hint = (" (they look like µT: give bx, by, bz in nT)" if 5e-4 < ratio < 2e-3 else
                    " (they look like gauss: give bx, by, bz in nT)" if 5e-6 < ratio < 2e-5 else
                    " (the field reference looks like µT: give it in nT, e.g. 52000)" if 500 < ratio < 2000 else "")
            raise CalibrationError(
                f"the field readings' magnitude is about {magnitude:.4g} but the local total field is {g0:g} nT: "
                f"the readings are in another unit than nT{hint}, or the field reference (--field-nt) is wrong"
            )
        hint = " (they look like m/s²: pass --g0 9.80665, or the local gravity)" if 8 < ratio < 11 else ""
        raise CalibrationError(
            f"the readings' magnitude is about {magnitude:.4g} but g0 is {g0:g}: the readings are in another "
            f"unit than g0{hint}; give g0 as local gravity in the readings' unit"
        )


def fit(
    model: ErrorModel,
    true_readings,
    measured_readings,
    *,
    g0: float = 1.0,
    unit: str = "g",
    positions: list[int] | None = None,
    outlier_threshold: float = DEFAULT_OUTLIER_THRESHOLD,
    sensor: str = "accelerometer",
    temperature_c=None,
    temperature_degree: int = 0,
    reference_temperature_c: float = REFERENCE_TEMPERATURE_C,
    check: bool = True,
    reading_noise=None,
    stand_accuracy_deg: float = DEFAULT_STAND_ACCURACY_DEG,
) -> Solution:
    """Fit ``model`` to measured readings at poses whose true readings are known (both (n, 3)).

    ``g0`` normalises both (local gravity, or the total field in nT for ``sensor`` "magnetometer").
    With ``temperature_degree`` 1 or 2 and each reading's ``temperature_c`` (readings pooled from runs
    at several temperatures), eq. T1's terms are fitted together with the model's in one least-squares
    problem per axis, and the solution holds for the range of the calibration temperatures.

    ``check`` (an accelerometer fit): refuse a fit that cannot be a calibration with ImplausibleFit
    (check_plausible, given ``reading_noise``, the standard error of each mean reading in the readings'
    unit, and ``stand_accuracy_deg``); False returns it unchecked (``rig solve --force`` checks it itself).
    """
    true_normalised = np.asarray(true_readings, dtype=float) / g0
    measured_normalised = np.asarray(measured_readings, dtype=float) / g0
    if true_normalised.ndim != 2 or true_normalised.shape[1] != 3 or true_normalised.shape != measured_normalised.shape:
        raise CalibrationError("true and measured readings must both be (poses, 3) arrays of the same size")
    if not (np.all(np.isfinite(true_normalised)) and np.all(np.isfinite(measured_normalised))):
        raise CalibrationError("a reading is NaN or infinite; re-measure that pose before fitting")
    poses = len(true_normalised)
    positions = list(range(1, poses + 1)) if positions is None else list(positions)
    temperatures = None
    if temperature_c is not None:
        temperatures = np.broadcast_to(np.asarray(temperature_c, dtype=float), (poses,))
        if not np.all(np.isfinite(temperatures)):
            raise CalibrationError("a reading's temperature_c is NaN or infinite; re-measure that pose before fitting")
    if temperature_degree:
        _check_temperature_levels(temperatures, temperature_degree)
        delta_c = temperatures - reference_temperature_c

    coefficients: dict[str, float] = {}
    standard_errors: dict[str, float | None] = {}
    axes: dict[str, dict] = {}
    outliers: list[dict] = []
    fitted_axes: list[AxisResiduals] = []
    for axis, axis_name in enumerate(AXES):
        names = model.axis_coefficient_names(axis)
        design = model.design_matrix(true_normalised, axis)
        if temperature_degree:
            names = names + term_names(axis, temperature_degree)
            design = np.column_stack([design, design_columns(true_normalised, axis, delta_c, temperature_degree)])
        result = _fit_axis(design, measured_normalised[:, axis], names, axis_name)
        coefficients.update(zip(names, result["values"]))
        standard_errors.update(zip(names, result["standard_errors"]))
        fitted_axes.append(AxisResiduals(result["residuals"], result["column_basis"], result["dof"]))
        axes[axis_name] = {
            "rank": result["rank"],
            "parameters": len(names),
            "condition_number": result["condition_number"],
            "rms_residual": g0 * result["rms"],
            "residuals": (g0 * result["residuals"]).tolist(),
        }
    standardized, spread = standardized_residuals(fitted_axes, true_normalised, outlier_threshold)
    for axis, axis_name in enumerate(AXES):
        residuals = fitted_axes[axis].residuals
        flagged = np.flatnonzero(
            (np.abs(standardized[:, axis]) > outlier_threshold) & (np.abs(residuals) > OUTLIER_ABSOLUTE_FLOOR)
        )
        outliers += [
            {"pose_index": int(i), "position": positions[i], "axis": axis_name,
             "studentized_residual": float(standardized[i, axis])}
            for i in flagged
        ]
        axes[axis_name]["studentized_residuals"] = standardized[:, axis].tolist()
    diagnostics = {
        "poses": poses,
        "positions": positions,
        "residual_unit": unit,
        "outlier_threshold": outlier_threshold,
        "axes": axes,
        "outliers": sorted(outliers, key=lambda o: (o["pose_index"], o["axis"])),
    }
    if spread is not None:
        diagnostics["residual_spread"] = {
            "probe_noise": g0 * spread.probe_noise,
            "pose_error_deg": float(np.degrees(spread.pose_error_rad)),
        }
    if temperatures is not None:
        diagnostics["temperature_c"] = {
            "min": float(temperatures.min()), "max": float(temperatures.max()),
            "levels": [list(level) for level in temperature_levels(temperatures)],
        }
    terms = None
    if temperature_degree:
        names = [name for axis in range(3) for name in term_names(axis, temperature_degree)]
        terms = TemperatureTerms(temperature_degree, {name: coefficients.pop(name) for name in names},
                                 (float(temperatures.min()), float(temperatures.max())), reference_temperature_c,
                                 {name: standard_errors.pop(name) for name in names})
    solution = Solution(model, coefficients, g0, unit, standard_errors, diagnostics, sensor, terms)
    if check and sensor == "accelerometer":
        check_plausible(solution, reading_noise, stand_accuracy_deg)
    return solution


def check_plausible(solution: Solution, reading_noise=None,
                    stand_accuracy_deg: float = DEFAULT_STAND_ACCURACY_DEG) -> None:
    """ImplausibleFit if an accelerometer fit cannot be a calibration (see MIN_SCALE, RMS_REFUSAL_FACTOR).

    ``reading_noise``: the standard error of each mean reading (scalar, (3,) or (poses, 3)), in the
    readings' unit; None counts the stand's accuracy alone.
    """
    # the residual first: a fit that explains nothing has meaningless coefficients, K included
    g0 = solution.reference
    noise = np.zeros(3) if reading_noise is None else np.asarray(reading_noise, dtype=float) / g0
    noise_rms = np.sqrt(np.mean(np.broadcast_to(noise, noise.shape[:-1] + (3,) if noise.ndim else (3,))
                                .reshape(-1, 3) ** 2, axis=0))
    pose_term = np.sin(np.radians(stand_accuracy_deg))
    for index, axis in enumerate(AXES):
        rms = solution.diagnostics["axes"][axis]["rms_residual"] / g0
        explained = float(np.hypot(noise_rms[index], pose_term))
        limit = max(RMS_REFUSAL_FACTOR * explained, RMS_REFUSAL_FLOOR)
        if rms > limit:
            raise ImplausibleFit(
                f"the fit's rms residual on axis {axis} is {rms * g0:.3g} {solution.unit}, {rms / explained:.0f} times "
                f"what the readings' own spread and the stand's accuracy (±{stand_accuracy_deg:g}°) explain "
                f"(refused above {RMS_REFUSAL_FACTOR:g} times, {limit * g0:.3g} {solution.unit}): this is not a "
                "calibration. Likely causes: angles in radians instead of degrees, a wrong g0 (local gravity in the "
                "readings' unit), or poses out of order (readings on rows that are not their angles')", solution)
    matrix = solution.model.split(solution.coefficients)[0]
    diagonal = np.diag(matrix)
    determinant = float(np.linalg.det(matrix))
    reversed_axes = [axis for axis, scale in zip(AXES, diagonal) if scale < MIN_SCALE]
    if reversed_axes or determinant <= 0:
        names = reversed_axes or [AXES[int(np.argmin(diagonal))]]
        scales = ", ".join(f"k{AXES.index(a) + 1}{AXES.index(a) + 1} = {diagonal[AXES.index(a)]:+.3f}" for a in names)
        raise ImplausibleFit(
            f"axis {', '.join(names)} reads reversed ({scales}, det K = {determinant:+.3f}; a probe's scale is near "
            f"+1 and det K near +1) (gravity-down convention? wiring?): each axis must read +1 g when it points up; "
            "fix the readings' sign convention or the probe's wiring, and measure again", solution)


def _check_temperature_levels(temperatures, degree: int) -> None:
    """A degree-n tempco needs n + 1 distinct chamber temperatures; say so before the SVD finds it ill-posed."""
    if degree not in DEGREES:
        raise CalibrationError(f"the temperature model's degree must be one of {DEGREES} (or 0: none), not {degree!r}")
    if temperatures is None:
        raise CalibrationError("a temperature model needs each reading's temperature_c; the readings have none")
    levels = temperature_levels(temperatures)
    if len(levels) < degree + 1:
        found = ", ".join(f"{low:.1f}..{high:.1f} °C" for low, high in levels)
        raise CalibrationError(
            f"a temperature model of degree {degree} needs readings at {degree + 1} or more temperatures; these are "
            f"at {len(levels)} ({found}): run the sequence at more chamber temperatures and pool the readings, or "
            "use a lower degree"
        )


def fit_at_angles(model: ErrorModel, inclination_deg, toolface_deg, measured_readings, *, g0: float = 1.0, **options):
    """Fit with the true readings taken from the stand's angles (the theoretical G of PAPER.md)."""
    return fit(model, gravity_vector(inclination_deg, toolface_deg, g0), measured_readings, g0=g0, **options)


def _fit_axis(design: np.ndarray, measured: np.ndarray, names: list[str], axis_name: str) -> dict:
    poses, parameters = design.shape
    column_norms = np.linalg.norm(design, axis=0)
    scale = np.where(column_norms > 0, column_norms, 1.0)
    scaled = design / scale
    u, singular, vt = np.linalg.svd(scaled, full_matrices=False)
    rank = int(np.sum(singular > RANK_TOLERANCE * singular[0])) if singular.size and singular[0] > 0 else 0
    if rank < parameters:
        null_space = _null_space(scaled)
        undetermined = [names[c] for c in range(parameters) if np.max(np.abs(null_space[:, c])) > 1e-8]
        raise UnderdeterminedError(
            f"axis {axis_name}: the {poses} poses cannot determine {', '.join(undetermined)} "
            f"(rank {rank} of {parameters}: on these poses those terms are combinations of the others). "
            "Use a richer sequence, such as yan2017-36, or a smaller model (linear12 or linear6).",
            axis_name,
            undetermined,
        )
    values_scaled = vt.T @ ((u.T @ measured) / singular)
    values = values_scaled / scale
    residuals = measured - design @ values
    dof = poses - parameters
    rss = float(residuals @ residuals)
    if dof > 0:
        sigma2 = rss / dof
        covariance_scaled = (vt.T / singular**2) @ vt * sigma2
        standard_errors = (np.sqrt(np.diag(covariance_scaled)) / scale).tolist()
    else:
        standard_errors = [None] * parameters
    return {
        "values": values.tolist(),
        "standard_errors": standard_errors,
        "residuals": residuals,
        "rms": float(np.sqrt(rss / poses)),
        "rank": rank,
        "condition_number": float(singular[0] / singular[-1]),
        "column_basis": u,
        "dof": dof,
    }


def _null_space(matrix: np.ndarray) -> np.ndarray:
    _, singular, vt = np.linalg.svd(matrix, full_matrices=True)
    rank = int(np.sum(singular > RANK_TOLERANCE * singular[0])) if singular.size and singular[0] > 0 else 0
    return vt[rank:]
