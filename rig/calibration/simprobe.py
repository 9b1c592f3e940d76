"""A simulated probe and stand pose error: the one model that the simulator and the tests share.

The probe's truth is a `Solution` of the yan2017 model with coefficients of realistic size (bias up
to tens of mg, scale error up to a few %, misalignment up to about 10 mrad, nonlinearity of
0.1-0.3 % of full scale); its readings are that forward map plus white MEMS noise. The stand puts
the probe a little off the commanded angles (TX-3S: ±0.05°), so the calibration sees the stand's
error as well as the probe's noise, as a real one does.

Beyond the paper (docs/magnetic-temperature.md): the probe also has a magnetometer (a mag12 truth:
hard iron of ±1500 nT, scale ±2 %, soft iron ±1 %, an alignment rotation of up to 0.5° against the
accelerometer) and both sensors drift with temperature (eq. T1, degree 2: accelerometer bias about
0.1 mg/°C and scale 50-100 ppm/°C; magnetometer bias 1-5 nT/°C and scale 30-80 ppm/°C). Those parts
are drawn from an RNG stream of their own, so the accelerometer truth of a seed is what it always was,
and the accelerometer truth (`truth`) holds at T0 = 25 °C, where the tempco is zero.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from rig.calibration.frames import field_vector, gravity_vector
from rig.calibration.models import MAG12, YAN2017, ErrorModel
from rig.calibration.solver import Solution
from rig.calibration.temperature import REFERENCE_TEMPERATURE_C, TemperatureTerms
from rig.errors import InvalidInput

#: One sigma of the stand's pose error per axis, degrees: ±0.05° (TX-3S) read as 2σ.
STAND_POSE_SIGMA_DEG = 0.025
#: Per-sample white noise of a MEMS accelerometer (SCA100T class), in g.
SAMPLE_NOISE_G = 300e-6
#: Per-sample white noise of a fluxgate-class survey magnetometer, nT.
FIELD_SAMPLE_NOISE_NT = 20.0
#: One sigma of the probe's temperature sensor, °C.
TEMPERATURE_NOISE_C = 0.05
#: The range over which the simulated probe's tempco is defined (beyond any chamber the tests use), °C.
SIMULATED_TEMPERATURE_RANGE_C = (-40.0, 150.0)
#: The seed stream of the magnetometer and tempco draws, apart from the accelerometer's [seed, 0x5EED].
MAGNETIC_STREAM = 0x3A6E7


def random_truth(rng: np.random.Generator, model: ErrorModel = YAN2017, g0: float = 1.0) -> Solution:
    """True coefficients of one probe, drawn within realistic bounds."""
    coefficients = {}
    for j in range(1, 4):
        for m in range(1, 4):
            if model.cross_axis or m == j:
                coefficients[f"k{j}{m}"] = 1.0 + rng.uniform(-0.03, 0.03) if m == j else rng.uniform(-0.01, 0.01)
        coefficients[f"b{j}"] = rng.uniform(-0.03, 0.03)
        power_bounds = {2: 0.002, 3: 0.0015, 4: 0.001, 5: 0.0005}
        for power in range(2, model.max_power + 1):
            coefficients[f"k{j}{power + 2}"] = rng.uniform(-power_bounds[power], power_bounds[power])
    return Solution(model, coefficients, reference=g0, unit="g" if g0 == 1.0 else "g0")


def _signed(rng: np.random.Generator, low: float, high: float) -> float:
    """A magnitude in [low, high] with a random sign: a tempco is never near zero in a real sensor."""
    return float(rng.uniform(low, high) * rng.choice([-1.0, 1.0]))


def random_magnetometer_truth(rng: np.random.Generator, field_nT: float) -> Solution:
    """True mag12 coefficients (eq. M6, normalised by ``field_nT``): M = R·S with R a small rotation."""
    angles = rng.uniform(-np.radians(0.5), np.radians(0.5), 3)
    skew = np.array([[0.0, -angles[2], angles[1]], [angles[2], 0.0, -angles[0]], [-angles[1], angles[0], 0.0]])
    rotation = np.eye(3) + np.sin(np.linalg.norm(angles)) / max(np.linalg.norm(angles), 1e-300) * skew + (
        (1 - np.cos(np.linalg.norm(angles))) / max(np.linalg.norm(angles), 1e-300) ** 2) * skew @ skew
    soft = rng.uniform(-0.01, 0.01, (3, 3))
    symmetric = np.diag(1.0 + rng.uniform(-0.02, 0.02, 3)) + np.triu(soft, 1) + np.triu(soft, 1).T
    matrix = rotation @ symmetric
    coefficients = {f"k{j + 1}{m + 1}": float(matrix[j, m]) for j in range(3) for m in range(3)}
    coefficients.update({f"b{j + 1}": float(rng.uniform(-1500.0, 1500.0) / field_nT) for j in range(3)})
    return Solution(MAG12, coefficients, reference=field_nT, unit="nT", sensor="magnetometer")


def random_tempco(rng: np.random.Generator, sensor: str, reference_magnitude: float) -> TemperatureTerms:
    """True eq. T1 terms (degree 2) of one sensor, in the model's normalised units."""
    if sensor == "accelerometer":  # g: bias 0.03-0.15 mg/°C, scale 50-100 ppm/°C
        bias_t1, bias_t2, scale_t1, scale_t2 = (3e-5, 1.5e-4), 5e-7, (50e-6, 100e-6), 2e-7
    else:  # nT: bias 1-5 nT/°C, scale 30-80 ppm/°C
        bias_t1, bias_t2, scale_t1, scale_t2 = (1.0, 5.0), 0.01, (30e-6, 80e-6), 1e-7
    coefficients = {}
    for j in range(1, 4):
        coefficients[f"k{j}{j}_t1"] = _signed(rng, *scale_t1)
        coefficients[f"k{j}{j}_t2"] = float(rng.uniform(-scale_t2, scale_t2))
        coefficients[f"b{j}_t1"] = _signed(rng, *bias_t1) / reference_magnitude
        coefficients[f"b{j}_t2"] = float(rng.uniform(-bias_t2, bias_t2)) / reference_magnitude
    return TemperatureTerms(2, coefficients, SIMULATED_TEMPERATURE_RANGE_C, REFERENCE_TEMPERATURE_C)


@dataclass
class SimulatedProbe:
    """A probe with known true coefficients and white noise; it knows nothing of wires or stands.

    ``truth`` is the accelerometer at T0 (no temperature terms: its readings are what they always were
    at T0); ``accel_tempco`` makes it drift with temperature; ``magnetometer`` is the magnetometer's
    truth with its own tempco attached. `accelerometer_truth` is the accelerometer at any temperature.
    """

    serial: str
    truth: Solution
    noise_g: float = SAMPLE_NOISE_G
    firmware: str = "sim-1.0"
    magnetometer: Solution | None = None
    accel_tempco: TemperatureTerms | None = None
    field_noise_nT: float = FIELD_SAMPLE_NOISE_NT

    @classmethod
    def random(cls, seed: int, serial: str | None = None, noise_g: float = SAMPLE_NOISE_G,
               field_nT: float = 52000.0) -> "SimulatedProbe":
        rng = np.random.default_rng([seed, 0x5EED])
        truth = random_truth(rng)
        magnetic_rng = np.random.default_rng([seed, MAGNETIC_STREAM])
        magnetometer = random_magnetometer_truth(magnetic_rng, field_nT)
        magnetometer.temperature = random_tempco(magnetic_rng, "magnetometer", field_nT)
        accel_tempco = random_tempco(magnetic_rng, "accelerometer", truth.g0)
        return cls(serial or f"SIM{seed:05d}", truth, noise_g, magnetometer=magnetometer, accel_tempco=accel_tempco)

    @property
    def accelerometer_truth(self) -> Solution:
        """The accelerometer truth with its tempco: forward(..., temperature_c) at any temperature."""
        return self.truth if self.accel_tempco is None else replace(self.truth, temperature=self.accel_tempco)

    def _accel_clean(self, gravity_true, temperature_c) -> np.ndarray:
        g = np.atleast_2d(gravity_true)
        if temperature_c is None or self.accel_tempco is None:
            return self.truth.forward(g)
        return self.accelerometer_truth.forward(g, temperature_c)

    def samples(self, gravity_true, count: int, rng: np.random.Generator, temperature_c: float | None = None) -> np.ndarray:
        """``count`` raw readings (count, 3) of the accelerometer in gravity ``gravity_true`` (3,)."""
        clean = self._accel_clean(gravity_true, temperature_c)[0]
        return clean + rng.normal(0.0, self.noise_g * self.truth.g0, size=(count, 3))

    def samples_at(self, gravity_true, rng: np.random.Generator, temperature_c=None) -> np.ndarray:
        """One raw reading (n, 3) in each of n gravity vectors (n, 3), at each one's temperature (n,)."""
        clean = self._accel_clean(gravity_true, temperature_c)
        return clean + rng.normal(0.0, self.noise_g * self.truth.g0, size=clean.shape)

    def field_samples_at(self, field_true, rng: np.random.Generator, temperature_c=REFERENCE_TEMPERATURE_C) -> np.ndarray:
        """One raw magnetometer reading (n, 3), nT, in each of n true fields (n, 3)."""
        if self.magnetometer is None:
            raise InvalidInput(f"simulated probe {self.serial} has no magnetometer")
        clean = self.magnetometer.forward(np.atleast_2d(field_true), temperature_c)
        return clean + rng.normal(0.0, self.field_noise_nT, size=clean.shape)

    def field_samples(self, field_true, count: int, rng: np.random.Generator,
                      temperature_c: float = REFERENCE_TEMPERATURE_C) -> np.ndarray:
        """``count`` raw magnetometer readings (count, 3), nT, in the true field ``field_true`` (3,)."""
        if self.magnetometer is None:
            raise InvalidInput(f"simulated probe {self.serial} has no magnetometer")
        clean = self.magnetometer.forward(np.atleast_2d(field_true), temperature_c)[0]
        return clean + rng.normal(0.0, self.field_noise_nT, size=(count, 3))


def perturb_pose(inclination_deg, toolface_deg, rng: np.random.Generator, sigma_deg: float = STAND_POSE_SIGMA_DEG):
    """Where the stand really puts the probe when commanded to these angles."""
    inclination = np.asarray(inclination_deg, dtype=float)
    toolface = np.asarray(toolface_deg, dtype=float)
    return (inclination + rng.normal(0.0, sigma_deg, inclination.shape),
            toolface + rng.normal(0.0, sigma_deg, toolface.shape))


def simulate_mean_readings(
    probe: SimulatedProbe,
    inclination_deg,
    toolface_deg,
    rng: np.random.Generator,
    *,
    samples_per_pose: int = 64,
    stand_sigma_deg: float = STAND_POSE_SIGMA_DEG,
) -> np.ndarray:
    """Averaged readings (n, 3) at commanded stand angles, with stand error and averaged noise.

    The mean of ``samples_per_pose`` white samples has noise σ/√N, drawn here in one step.
    """
    actual_inclination, actual_toolface = perturb_pose(inclination_deg, toolface_deg, rng, stand_sigma_deg)
    clean = probe.truth.forward(gravity_vector(actual_inclination, actual_toolface, probe.truth.g0))
    averaged_sigma = probe.noise_g * probe.truth.g0 / np.sqrt(samples_per_pose)
    return clean + rng.normal(0.0, averaged_sigma, clean.shape)


def simulate_survey_readings(
    probe: SimulatedProbe,
    inclination_deg,
    toolface_deg,
    azimuth_deg,
    rng: np.random.Generator,
    *,
    field_nT: float,
    dip_deg: float,
    temperature_c: float = REFERENCE_TEMPERATURE_C,
    samples_per_pose: int = 64,
    stand_sigma_deg: float = STAND_POSE_SIGMA_DEG,
) -> dict[str, np.ndarray]:
    """Averaged accelerometer and magnetometer readings at commanded stand angles, at one probe temperature.

    The stand errs on all three axes (σ ``stand_sigma_deg``); both sensors drift with ``temperature_c``
    (the probe's true temperature); the temperature sensor reads it with TEMPERATURE_NOISE_C.
    Returns {"accel" (n, 3), "field_nT" (n, 3), "temperature_c" (n,)}.
    """
    inclination = np.asarray(inclination_deg, dtype=float)
    actual_inclination, actual_toolface = perturb_pose(inclination, toolface_deg, rng, stand_sigma_deg)
    actual_azimuth = np.asarray(azimuth_deg, dtype=float) + rng.normal(0.0, stand_sigma_deg, inclination.shape)
    accel = probe._accel_clean(gravity_vector(actual_inclination, actual_toolface, probe.truth.g0), temperature_c)
    accel = accel + rng.normal(0.0, probe.noise_g * probe.truth.g0 / np.sqrt(samples_per_pose), accel.shape)
    field_true = field_vector(actual_inclination, actual_toolface, actual_azimuth, field_nT, dip_deg)
    field = probe.magnetometer.forward(field_true, np.full(inclination.shape, float(temperature_c)))
    field = field + rng.normal(0.0, probe.field_noise_nT / np.sqrt(samples_per_pose), field.shape)
    reading_c = temperature_c + rng.normal(0.0, TEMPERATURE_NOISE_C, inclination.shape)
    return {"accel": accel, "field_nT": field, "temperature_c": reading_c}
