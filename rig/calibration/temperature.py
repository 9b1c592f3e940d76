"""Temperature terms: scale factors and biases that drift with temperature (docs/magnetic-temperature.md, eq. T1-T3).

The paper's conclusion names a temperature sensor and a temperature correction as the way to high-
temperature tools. Here every axis j of a sensor's model (eq. 5, linear12, mag12 …) gets

    k_jj(T) = k_jj + Σ_n k_jj_tn · (T − T0)ⁿ        b_j(T) = b_j + Σ_n b_j_tn · (T − T0)ⁿ      (T1)

for n = 1 … degree (1 or 2): the model stays linear in its coefficients, so one least-squares fit
over readings pooled from runs at several temperatures finds them all (solver.fit with
``temperature_c``). The cross-axis terms and the nonlinearity do not drift here: their tempco is
beyond what a few calibration temperatures can resolve. A result holds only over the temperatures
it was calibrated at, so it carries that range and correction outside it is refused (or flagged).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rig.errors import InvalidInput, RigError

#: T0: the temperature the base coefficients hold at, °C. Fixed (not the mean of a run) so that the
#: coefficients of two probes, or of two calibrations of one probe, mean the same.
REFERENCE_TEMPERATURE_C = 25.0
DEGREES = (1, 2)
#: Temperatures closer than this count as one level (a chamber holds ±0.5 °C); a degree-n fit needs n + 1 levels.
LEVEL_GAP_C = 2.0
#: Correction this far outside the calibrated range is still accepted (the probe's sensor reads ±0.5 °C).
RANGE_MARGIN_C = 1.0
OUTSIDE_RANGE_POLICIES = ("refuse", "flag")


class TemperatureRangeError(RigError, ValueError):
    """A reading's temperature lies outside the range the calibration holds for."""


def term_names(axis: int, degree: int) -> list[str]:
    """Temperature coefficients of axis ``axis`` (0, 1, 2), in design-matrix order: scale terms, then bias terms."""
    j = axis + 1
    return [f"k{j}{j}_t{n}" for n in range(1, degree + 1)] + [f"b{j}_t{n}" for n in range(1, degree + 1)]


def design_columns(true_normalised: np.ndarray, axis: int, delta_c: np.ndarray, degree: int) -> np.ndarray:
    """Columns of `term_names` at the readings: t_j·ΔTⁿ (scale) then ΔTⁿ (bias); shape (n, 2·degree)."""
    own = np.asarray(true_normalised, dtype=float)[:, axis]
    powers = [delta_c**n for n in range(1, degree + 1)]
    return np.column_stack([own * p for p in powers] + powers)


def temperature_levels(temperature_c, gap_c: float = LEVEL_GAP_C) -> list[tuple[float, float]]:
    """Groups of temperatures (min, max) separated by more than ``gap_c``: the chamber set-points of the runs."""
    values = np.sort(np.asarray(temperature_c, dtype=float))
    if values.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(values) > gap_c)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [values.size - 1]])
    return [(float(values[s]), float(values[e])) for s, e in zip(starts, ends)]


@dataclass
class TemperatureTerms:
    """The tempco of one sensor: eq. T1's coefficients, T0 and the range the calibration holds for."""

    degree: int
    coefficients: dict[str, float]
    range_c: tuple[float, float]
    reference_c: float = REFERENCE_TEMPERATURE_C
    standard_errors: dict[str, float | None] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return [name for axis in range(3) for name in term_names(axis, self.degree)]

    @classmethod
    def zero(cls, degree: int, range_c=(-np.inf, np.inf), reference_c: float = REFERENCE_TEMPERATURE_C):
        return cls(degree, {name: 0.0 for axis in range(3) for name in term_names(axis, degree)},
                   tuple(range_c), reference_c)

    def offsets(self, temperature_c, readings_shape) -> tuple[np.ndarray, np.ndarray]:
        """(scale offset, bias offset), each of ``readings_shape`` (n, 3): eq. T1 at each reading's temperature."""
        delta = np.asarray(temperature_c, dtype=float) - self.reference_c
        delta = np.broadcast_to(delta, readings_shape[:-1])[..., None]
        scale = np.zeros(readings_shape)
        bias = np.zeros(readings_shape)
        for axis in range(3):
            j = axis + 1
            for n in range(1, self.degree + 1):
                scale[..., axis] += self.coefficients[f"k{j}{j}_t{n}"] * delta[..., 0] ** n
                bias[..., axis] += self.coefficients[f"b{j}_t{n}"] * delta[..., 0] ** n
        return scale, bias

    def outside(self, temperature_c, margin_c: float = RANGE_MARGIN_C) -> np.ndarray:
        """True where a temperature is outside the calibrated range (beyond ``margin_c``)."""
        t = np.asarray(temperature_c, dtype=float)
        return ~((t >= self.range_c[0] - margin_c) & (t <= self.range_c[1] + margin_c))

    def check(self, temperature_c, policy: str = "refuse") -> np.ndarray:
        """Refuse (TemperatureRangeError) or just report readings outside the range; returns the outside mask."""
        if policy not in OUTSIDE_RANGE_POLICIES:
            raise InvalidInput(f"outside-range policy must be one of {', '.join(OUTSIDE_RANGE_POLICIES)}, not {policy!r}")
        t = np.atleast_1d(np.asarray(temperature_c, dtype=float))
        if not np.all(np.isfinite(t)):
            raise TemperatureRangeError("a reading's temperature is not a finite number; the temperature model needs it")
        mask = self.outside(t)
        if policy == "refuse" and mask.any():
            index = np.flatnonzero(mask)
            raise TemperatureRangeError(
                f"{index.size} reading(s) (first at index {int(index[0])}, {float(t[index[0]]):.1f} °C) lie outside "
                f"the calibrated range {self.range_c[0]:.1f}..{self.range_c[1]:.1f} °C; calibrate at that temperature "
                "too, or correct with the outside-range policy 'flag' and treat those results as unverified"
            )
        return mask

    def to_dict(self) -> dict:
        return {
            "model": f"poly{self.degree}",
            "degree": self.degree,
            "reference_temperature_c": self.reference_c,
            "valid_range_c": [self.range_c[0], self.range_c[1]],
            "convention": "k_jj(T) = k_jj + sum_n k_jj_tn (T - T0)^n; b_j(T) = b_j + sum_n b_j_tn (T - T0)^n; "
                          "k_jj_tn per degC^n, b_j_tn in units of the sensor's reference magnitude per degC^n",
            "coefficients": {name: {"value": self.coefficients[name], "standard_error": self.standard_errors.get(name)}
                             for name in self.names},
        }

    @classmethod
    def from_dict(cls, data: dict) -> "TemperatureTerms":
        """Raises ValueError with what is wrong; solver.Solution.from_dict turns it into a CalibrationError."""
        if not isinstance(data, dict):
            raise InvalidInput("'temperature' must be an object")
        degree = data.get("degree")
        if degree not in DEGREES:
            raise InvalidInput(f"temperature degree must be one of {DEGREES}, not {degree!r}")
        names = [name for axis in range(3) for name in term_names(axis, degree)]
        entries = data.get("coefficients") or {}
        missing = [name for name in names if name not in entries]
        if missing:
            raise InvalidInput(f"temperature terms lack {', '.join(missing)}")
        try:
            values = {name: float(entries[name]["value"]) for name in names}
            low, high = (float(v) for v in data["valid_range_c"])
            reference = float(data.get("reference_temperature_c", REFERENCE_TEMPERATURE_C))
        except (TypeError, ValueError, KeyError) as error:
            raise InvalidInput(f"temperature terms have a value that is not a number: {error}") from None
        if not all(np.isfinite(list(values.values()))) or not (low <= high):
            raise InvalidInput("temperature terms have a non-finite coefficient or an empty valid_range_c")
        errors = {name: entries[name].get("standard_error") for name in names}
        return cls(degree, values, (low, high), reference, errors)
