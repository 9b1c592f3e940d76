"""Error models as data: the paper's eq. 5, the two linear baselines it beats, and the magnetometer's.

Every model maps true (theoretical) readings to measured ones, axis by axis, as a linear combination
of terms of the true reading, so that one least-squares solver fits them all:

    yan2017  (eq. 5)  a_j = k_j1·a_xi + k_j2·a_yi + k_j3·a_zi + b_j + k_j4·a_ji² + … + k_j7·a_ji⁵
    linear12          a_j = k_j1·a_xi + k_j2·a_yi + k_j3·a_zi + b_j
    linear6           a_j = k_jj·a_ji + b_j
    mag12    (eq. M6) the magnetometer: linear12's shape, b = M·b_true + h (MAG12 below)

The models work on readings normalised by the sensor's reference magnitude (local gravity G0 for the
accelerometer, the site's total field F for the magnetometer), so a coefficient means the same whatever
unit the probe reports in: k are dimensionless, b is in units of the reference, and the nonlinear terms
are powers of the normalised true value. `Solution` (solver.py) does the scaling (Solution.reference).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rig.errors import InvalidInput, RigError

AXES = ("x", "y", "z")

#: Correction stops when the forward map reproduces the measurement to this, in units of G0.
CORRECTION_TOLERANCE = 1e-13
CORRECTION_MAX_ITERATIONS = 30


class CorrectionError(RigError, ValueError):
    """The correction could not invert the forward map for some readings."""


@dataclass(frozen=True)
class ErrorModel:
    """One error model: which terms each axis has. Its coefficients are named as in the paper."""

    name: str
    version: int
    description: str
    cross_axis: bool  # a full 3×3 matrix (scale and misalignment) or a scale per axis only
    max_power: int  # 1: linear; 5: eq. 5's 2nd- to 5th-order nonlinearity in the axis' own value

    def axis_coefficient_names(self, axis: int) -> list[str]:
        """Names of axis ``axis`` (0, 1, 2) in the order of its design-matrix columns."""
        j = axis + 1
        linear = [f"k{j}{m}" for m in (1, 2, 3)] if self.cross_axis else [f"k{j}{j}"]
        powers = [f"k{j}{power + 2}" for power in range(2, self.max_power + 1)]
        return linear + [f"b{j}"] + powers

    @cached_property
    def coefficient_names(self) -> list[str]:
        return [name for axis in range(3) for name in self.axis_coefficient_names(axis)]

    @property
    def parameters_per_axis(self) -> int:
        return len(self.axis_coefficient_names(0))

    def identity(self) -> dict[str, float]:
        """Coefficients of a perfect probe: unit scale, everything else zero."""
        return {name: (1.0 if name in ("k11", "k22", "k33") else 0.0) for name in self.coefficient_names}

    def design_matrix(self, true_normalised: np.ndarray, axis: int) -> np.ndarray:
        """Columns of axis ``axis`` evaluated at the true readings (n, 3): shape (n, parameters)."""
        t = np.asarray(true_normalised, dtype=float)
        own = t[:, axis]
        linear = [t[:, 0], t[:, 1], t[:, 2]] if self.cross_axis else [own]
        powers = [own**power for power in range(2, self.max_power + 1)]
        return np.column_stack(linear + [np.ones_like(own)] + powers)

    def split(self, coefficients: dict[str, float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Coefficients by name into the matrix K (3, 3), bias b (3,) and powers P (3, max_power − 1).

        P[j, n − 2] multiplies a_ji**n.
        """
        missing = [name for name in self.coefficient_names if name not in coefficients]
        if missing:
            raise InvalidInput(f"model {self.name} needs coefficients {', '.join(missing)}; they are missing")
        matrix = np.zeros((3, 3))
        bias = np.zeros(3)
        powers = np.zeros((3, self.max_power - 1))
        for j in range(3):
            for m in range(3):
                name = f"k{j + 1}{m + 1}"
                if self.cross_axis or m == j:
                    matrix[j, m] = coefficients[name]
            bias[j] = coefficients[f"b{j + 1}"]
            for power in range(2, self.max_power + 1):
                powers[j, power - 2] = coefficients[f"k{j + 1}{power + 2}"]
        return matrix, bias, powers

    def forward(self, coefficients: dict[str, float], true_normalised, scale_offset=None, bias_offset=None) -> np.ndarray:
        """Eq. 5 (or the linear baseline): measured readings from true ones, both normalised by G0.

        ``scale_offset`` and ``bias_offset`` (each broadcastable to the readings' shape) are added per
        reading to the diagonal k_jj and to b_j: that is how a temperature model (temperature.py)
        moves the scale factors and biases with each reading's temperature, without a second map.
        """
        matrix, bias, powers = self.split(coefficients)
        t = np.asarray(true_normalised, dtype=float)
        measured = t @ matrix.T + bias + _own_axis_polynomial(t, powers)
        if scale_offset is not None:
            measured = measured + np.asarray(scale_offset, dtype=float) * t
        if bias_offset is not None:
            measured = measured + np.asarray(bias_offset, dtype=float)
        return measured

    def correct(self, coefficients: dict[str, float], measured_normalised, scale_offset=None,
                bias_offset=None) -> np.ndarray:
        """Invert the forward map: true readings from measured ones, vectorised over (n, 3).

        Starts from the linear solution K⁻¹(a − b) and takes Newton steps with the exact Jacobian
        K + diag(d/dt of the own-axis polynomial) until the forward map reproduces every reading to
        CORRECTION_TOLERANCE of G0. Raises CorrectionError naming the readings it could not invert.
        With per-reading ``scale_offset``/``bias_offset`` (see `forward`) the diagonal of K differs
        from reading to reading; the linear start and every Newton step then solve the per-reading
        3×3 by `_newton_step`, which already takes a per-reading diagonal.
        """
        matrix, bias, powers = self.split(coefficients)
        m = np.atleast_2d(np.asarray(measured_normalised, dtype=float))
        if not np.all(np.isfinite(m)):
            bad = np.flatnonzero(~np.all(np.isfinite(m), axis=1))
            raise CorrectionError(f"readings at index {_first(bad)} are not finite numbers; remove or re-measure them")
        varying = scale_offset is not None or bias_offset is not None
        diagonal = np.broadcast_to(np.zeros(3) if scale_offset is None else np.asarray(scale_offset, dtype=float),
                                   m.shape)
        bias = bias + (0.0 if bias_offset is None else np.broadcast_to(np.asarray(bias_offset, dtype=float), m.shape))
        if varying:
            t = _newton_step(matrix, diagonal, m - bias)
        else:
            t = (m - bias) @ np.linalg.inv(matrix).T
        if self.max_power < 2:
            return t.reshape(np.shape(measured_normalised))
        for _ in range(CORRECTION_MAX_ITERATIONS):
            error = t @ matrix.T + diagonal * t + bias + _own_axis_polynomial(t, powers) - m
            if np.max(np.abs(error)) <= CORRECTION_TOLERANCE:
                return t.reshape(np.shape(measured_normalised))
            t = t - _newton_step(matrix, diagonal + _own_axis_polynomial_slope(t, powers), error)
        error = t @ matrix.T + diagonal * t + bias + _own_axis_polynomial(t, powers) - m
        bad = np.flatnonzero(~(np.max(np.abs(error), axis=1) <= CORRECTION_TOLERANCE))
        if bad.size:
            raise CorrectionError(
                f"the correction did not converge for {bad.size} reading(s) (index {_first(bad)}): they lie "
                "outside the range the coefficients describe; check the unit (g0) and the coefficient file"
            )
        return t.reshape(np.shape(measured_normalised))


def _own_axis_polynomial(t: np.ndarray, powers: np.ndarray) -> np.ndarray:
    """Σ_n P[j, n−2]·t_j**n for n = 2..max_power, by Horner's rule: shape of t."""
    if powers.shape[1] == 0:
        return np.zeros_like(t)
    result = np.zeros_like(t)
    for column in range(powers.shape[1] - 1, -1, -1):
        result = (result + powers[:, column]) * t
    return result * t


def _own_axis_polynomial_slope(t: np.ndarray, powers: np.ndarray) -> np.ndarray:
    """d/dt_j of _own_axis_polynomial: Σ_n n·P[j, n−2]·t_j**(n−1)."""
    result = np.zeros_like(t)
    for column in range(powers.shape[1] - 1, -1, -1):
        result = result * t + (column + 2) * powers[:, column]
    return result * t


def _newton_step(matrix: np.ndarray, slope: np.ndarray, error: np.ndarray) -> np.ndarray:
    """Solve (K + diag(slope)) · step = error for every reading, by the adjugate of the 3×3.

    Only the diagonal varies from reading to reading, so the off-diagonal entries stay scalars and
    the whole batch is a few dozen elementwise operations: a million readings in milliseconds.
    """
    (_, k01, k02), (k10, _, k12), (k20, k21, _) = matrix
    j00 = matrix[0, 0] + slope[:, 0]
    j11 = matrix[1, 1] + slope[:, 1]
    j22 = matrix[2, 2] + slope[:, 2]
    a00 = j11 * j22 - k12 * k21
    a01 = k02 * k21 - k01 * j22
    a02 = k01 * k12 - k02 * j11
    a10 = k12 * k20 - k10 * j22
    a11 = j00 * j22 - k02 * k20
    a12 = k02 * k10 - j00 * k12
    a20 = k10 * k21 - j11 * k20
    a21 = k01 * k20 - j00 * k21
    a22 = j00 * j11 - k01 * k10
    determinant = j00 * a00 + k01 * a10 + k02 * a20
    e0, e1, e2 = error[:, 0], error[:, 1], error[:, 2]
    return np.column_stack([a00 * e0 + a01 * e1 + a02 * e2,
                            a10 * e0 + a11 * e1 + a12 * e2,
                            a20 * e0 + a21 * e1 + a22 * e2]) / determinant[:, None]


def _first(indices: np.ndarray, limit: int = 5) -> str:
    shown = ", ".join(str(int(i)) for i in indices[:limit])
    return shown + (" …" if indices.size > limit else "")


YAN2017 = ErrorModel(
    name="yan2017",
    version=1,
    description="eq. 5 of YAN 2017: 3×3 scale/misalignment, bias, 2nd-5th order own-axis nonlinearity (24)",
    cross_axis=True,
    max_power=5,
)
LINEAR12 = ErrorModel(
    name="linear12",
    version=1,
    description="full 3×3 scale and misalignment matrix and bias (12)",
    cross_axis=True,
    max_power=1,
)
LINEAR6 = ErrorModel(
    name="linear6",
    version=1,
    description="scale and bias per axis (6)",
    cross_axis=False,
    max_power=1,
)

#: The magnetometer's model (docs/magnetic-temperature.md, eq. M6): b_measured = M·b_true + h, normalised by
#: the local total field F. k (= M) holds scale, soft iron, non-orthogonality and the alignment of the
#: magnetometer triad to the accelerometer frame (the true field of a pose is expressed in the frame the
#: accelerometer calibration corrects into, so the fit absorbs the alignment into M; magnetic.alignment
#: separates it again for the record by the polar decomposition M = R·S). b (= h) is the hard-iron bias.
MAG12 = ErrorModel(
    name="mag12",
    version=1,
    description="magnetometer: 3×3 scale, soft iron, misalignment and alignment to the accelerometer, hard iron (12)",
    cross_axis=True,
    max_power=1,
)

MODELS: dict[str, ErrorModel] = {model.name: model for model in (YAN2017, LINEAR12, LINEAR6)}
DEFAULT_MODEL = YAN2017.name
#: Models of the magnetometer, by name; kept apart from MODELS so that no accelerometer is fitted with one.
MAGNETIC_MODELS: dict[str, ErrorModel] = {MAG12.name: MAG12}
DEFAULT_MAGNETIC_MODEL = MAG12.name
SENSORS = ("accelerometer", "magnetometer")


def get_model(name: str, sensor: str = "accelerometer") -> ErrorModel:
    registry = MAGNETIC_MODELS if sensor == "magnetometer" else MODELS
    try:
        return registry[name]
    except KeyError:
        raise InvalidInput(f"unknown {sensor} error model {name!r}; choose one of {', '.join(registry)}") from None
