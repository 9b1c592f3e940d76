"""A simulated probe and stand pose error: the one model that the simulator and the tests share.

The probe's truth is a `Solution` of the yan2017 model with coefficients of realistic size (bias up
to tens of mg, scale error up to a few %, misalignment up to about 10 mrad, nonlinearity of
0.1-0.3 % of full scale); its readings are that forward map plus white MEMS noise. The stand puts
the probe a little off the commanded angles (TX-3S: ±0.05°), so the calibration sees the stand's
error as well as the probe's noise, as a real one does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.calibration.frames import gravity_vector
from rig.calibration.models import YAN2017, ErrorModel
from rig.calibration.solver import Solution

#: One sigma of the stand's pose error per axis, degrees: ±0.05° (TX-3S) read as 2σ.
STAND_POSE_SIGMA_DEG = 0.025
#: Per-sample white noise of a MEMS accelerometer (SCA100T class), in g.
SAMPLE_NOISE_G = 300e-6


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
    return Solution(model, coefficients, g0=g0, unit="g" if g0 == 1.0 else "g0")


@dataclass
class SimulatedProbe:
    """A probe with known true coefficients and white noise; it knows nothing of wires or stands."""

    serial: str
    truth: Solution
    noise_g: float = SAMPLE_NOISE_G
    firmware: str = "sim-1.0"

    @classmethod
    def random(cls, seed: int, serial: str | None = None, noise_g: float = SAMPLE_NOISE_G) -> "SimulatedProbe":
        rng = np.random.default_rng([seed, 0x5EED])
        return cls(serial or f"SIM{seed:05d}", random_truth(rng), noise_g)

    def samples(self, gravity_true, count: int, rng: np.random.Generator) -> np.ndarray:
        """``count`` raw readings (count, 3) of the accelerometer in gravity ``gravity_true`` (3,)."""
        clean = self.truth.forward(np.atleast_2d(gravity_true))[0]
        return clean + rng.normal(0.0, self.noise_g * self.truth.g0, size=(count, 3))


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
