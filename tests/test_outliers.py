"""The fit's outlier test (rig/calibration/outliers.py): clean runs are not flagged whatever the stand's pose
error, a slipped pose is flagged and its neighbours are not, the spreads it estimates are the simulated
ones, and it says nothing where it cannot judge. The rates over 1000 runs are docs/benchmarks-outliers.md."""

from __future__ import annotations

import numpy as np
import pytest

from rig.plans import sequences
from rig.calibration.frames import gravity_vector
from rig.calibration.models import LINEAR6, YAN2017
from rig.calibration.outliers import AxisResiduals, standardized_residuals
from rig.calibration.simprobe import SAMPLE_NOISE_G, SimulatedProbe, simulate_mean_readings
from rig.calibration.solver import fit, fit_at_angles

TABLE_1 = sequences.load("yan2017-36")
SAMPLES = 64


def calibrate(seed: int, pose_error_deg: float, slip_at: int | None = None, slip_deg: float = 0.5):
    rng = np.random.default_rng([seed, 7])
    toolface = np.array(TABLE_1.toolfaces_deg, dtype=float)
    if slip_at is not None:
        toolface[slip_at] += slip_deg
    measured = simulate_mean_readings(SimulatedProbe.random(seed), TABLE_1.inclinations_deg, toolface, rng,
                                      samples_per_pose=SAMPLES, stand_sigma_deg=pose_error_deg)
    return fit_at_angles(YAN2017, TABLE_1.inclinations_deg, TABLE_1.toolfaces_deg, measured)


@pytest.mark.parametrize("pose_error_deg", [0.0, 0.025, 0.05])
def test_clean_runs_are_not_flagged_whatever_the_stands_pose_error(pose_error_deg):
    # One pooled spread flagged 8-10 % of such runs at 0.025-0.05°: the poses across gravity carry the stand's error.
    flagged = [seed for seed in range(200) if calibrate(seed, pose_error_deg).diagnostics["outliers"]]
    assert flagged == []


@pytest.mark.parametrize("slip_at", [4, 12, 20, 30])  # positions 5, 13, 21, 31: inclination −50°, 10°, 50°, 40°
def test_a_slipped_pose_is_flagged_and_its_neighbours_are_not(slip_at):
    for seed in range(10):
        outliers = calibrate(seed, 0.025, slip_at=slip_at).diagnostics["outliers"]
        assert {o["pose_index"] for o in outliers} == {slip_at}, (seed, outliers)
        assert all(abs(o["studentized_residual"]) > 4.5 for o in outliers)


def test_the_estimated_spreads_are_the_simulated_ones():
    quiet_stand = [calibrate(seed, 0.0).diagnostics["residual_spread"] for seed in range(30)]
    noise_g = np.median([s["probe_noise"] for s in quiet_stand])
    assert noise_g == pytest.approx(SAMPLE_NOISE_G / np.sqrt(SAMPLES), rel=0.2)  # 37.5 µg a pose
    assert np.median([s["pose_error_deg"] for s in quiet_stand]) < 0.003
    # The stand errs about two axes (inclination, toolface); the test models a rotation about any axis, so
    # its per-axis figure reads a little under the stand's.
    tx3s = np.median([calibrate(seed, 0.025).diagnostics["residual_spread"]["pose_error_deg"] for seed in range(30)])
    assert 0.015 < tx3s < 0.03


def test_no_verdict_without_two_degrees_of_freedom_or_where_one_pose_fixes_a_term():
    inclination, toolface = [0.0, 90.0, -90.0], [0.0, 90.0, 180.0]
    true = gravity_vector(inclination, toolface)
    too_few = fit(LINEAR6, true, true * 1.01 + 0.001)  # 3 poses, 2 coefficients an axis: 1 degree of freedom
    assert too_few.diagnostics["outliers"] == []
    assert "residual_spread" not in too_few.diagnostics
    # A pose whose leverage is 1 has a residual of 0 that says nothing: its standardized residual is 0, not NaN.
    basis = np.zeros((5, 2))
    basis[0, 0] = 1.0
    basis[1:, 1] = 0.5
    residuals = np.array([0.0, 1e-4, -1e-4, 2e-4, -2e-4])
    z, spread = standardized_residuals([AxisResiduals(residuals, basis, 3)] * 3,
                                       np.tile([0.0, 0.0, 1.0], (5, 1)), 4.5)
    assert np.all(np.isfinite(z)) and np.all(z[0] == 0.0)
    assert spread is not None and spread.probe_noise > 0


def test_the_two_variance_fit_is_scipys_nonnegative_least_squares():
    # The server does not import scipy.optimize (50 MB, 0.5 s); its two-unknown solver must agree with it.
    from scipy.optimize import nnls

    from rig.calibration.outliers import _nonnegative_lstsq

    rng = np.random.default_rng(11)
    for _ in range(500):
        design = np.abs(rng.normal(size=(30, 2))) * rng.uniform(0, 3, size=2)
        target = design @ rng.normal(size=2) + rng.normal(size=30) * rng.uniform(0, 2)
        ours, theirs = _nonnegative_lstsq(design, target), nnls(design, target)[0]
        assert np.all(ours >= 0)
        assert np.sum((design @ ours - target) ** 2) == pytest.approx(np.sum((design @ theirs - target) ** 2),
                                                                     rel=1e-9, abs=1e-12)
