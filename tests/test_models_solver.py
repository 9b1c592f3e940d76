"""Error models and the least-squares solver: exact recovery, inversion, rank checks, diagnostics."""

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from rig.plans import sequences
from rig.calibration.frames import gravity_vector, inclination_deg, toolface_deg
from rig.calibration.models import LINEAR6, LINEAR12, MODELS, YAN2017, CorrectionError, get_model
from rig.calibration.simprobe import SimulatedProbe, random_truth, simulate_mean_readings
from rig.calibration.solver import (
    CalibrationError,
    Solution,
    UnderdeterminedError,
    check_unit,
    fit,
    fit_at_angles,
)

TABLE1 = sequences.load("yan2017-36")


def test_yan2017_names_follow_the_paper():
    assert len(YAN2017.coefficient_names) == 24
    assert YAN2017.axis_coefficient_names(0) == ["k11", "k12", "k13", "b1", "k14", "k15", "k16", "k17"]
    assert set(YAN2017.coefficient_names) == {f"k{j}{m}" for j in (1, 2, 3) for m in range(1, 8)} | {"b1", "b2", "b3"}
    assert LINEAR12.coefficient_names == ["k11", "k12", "k13", "b1", "k21", "k22", "k23", "b2", "k31", "k32", "k33", "b3"]
    assert LINEAR6.coefficient_names == ["k11", "b1", "k22", "b2", "k33", "b3"]


def test_forward_is_eq5_written_out():
    truth = random_truth(np.random.default_rng(5))
    c = truth.coefficients
    t = np.array([[0.3, -0.5, 0.81]])
    expected = [
        c[f"k{j}1"] * t[0, 0] + c[f"k{j}2"] * t[0, 1] + c[f"k{j}3"] * t[0, 2] + c[f"b{j}"]
        + sum(c[f"k{j}{n + 2}"] * t[0, j - 1] ** n for n in (2, 3, 4, 5))
        for j in (1, 2, 3)
    ]
    assert np.allclose(truth.forward(t)[0], expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("g0", [1.0, 9.80665])
def test_noise_free_fit_recovers_truth(name, g0):
    model = get_model(name)
    truth = random_truth(np.random.default_rng(11), model, g0=g0)
    true_g = gravity_vector(TABLE1.inclinations_deg, TABLE1.toolfaces_deg, g0)
    solution = fit(model, true_g, truth.forward(true_g), g0=g0)
    for coefficient in model.coefficient_names:
        assert abs(solution.coefficients[coefficient] - truth.coefficients[coefficient]) < 1e-9, coefficient
    corrected = solution.correct(truth.forward(true_g))
    assert np.max(np.abs(inclination_deg(corrected) - TABLE1.inclinations_deg)) < 1e-6
    level = np.abs(TABLE1.inclinations_deg) < 89
    toolface_error = (toolface_deg(corrected) - TABLE1.toolfaces_deg + 180) % 360 - 180
    assert np.max(np.abs(toolface_error[level])) < 1e-6
    assert solution.diagnostics["outliers"] == []
    assert all(axis["rank"] == model.parameters_per_axis for axis in solution.diagnostics["axes"].values())


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31), st.floats(-89.0, 89.0), st.floats(0, 359.9), st.floats(0.5, 1.5))
def test_correction_inverts_forward_map(seed, theta, phi, magnitude):
    truth = random_truth(np.random.default_rng(seed))
    true_g = gravity_vector(theta, phi)[None, :] * magnitude
    back = truth.correct(truth.forward(true_g))
    assert np.max(np.abs(back - true_g)) < 1e-12


def test_correction_is_vectorised_and_keeps_shape():
    truth = random_truth(np.random.default_rng(2))
    one = gravity_vector(10, 20)
    assert truth.correct(truth.forward(one[None]))[0].shape == (3,)
    many = gravity_vector(np.linspace(-80, 80, 1000), np.linspace(0, 359, 1000))
    assert truth.correct(truth.forward(many)).shape == (1000, 3)


def test_correction_refuses_nan():
    truth = random_truth(np.random.default_rng(2))
    with pytest.raises(CorrectionError, match="index 1"):
        truth.correct(np.array([[0, 0, 1.0], [np.nan, 0, 1.0]]))


def test_six_axis_aligned_poses_cannot_determine_yan2017():
    six = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
    truth = random_truth(np.random.default_rng(1))
    with pytest.raises(UnderdeterminedError) as caught:
        fit(YAN2017, six, truth.forward(six))
    message = str(caught.value)
    assert caught.value.axis == "x"
    assert {"k14", "k15", "k16", "k17"} <= set(caught.value.coefficients)
    for word in ("axis x", "k15", "richer sequence", "smaller model"):
        assert word in message
    # ... while the linear baselines are determined by the same six poses
    assert fit(LINEAR12, six, six).diagnostics["axes"]["x"]["rank"] == 4


def test_table1_alone_without_toolface_half_is_underdetermined():
    """Poses 1-18 keep toolface 0: a_x is always 0 there, so nothing of axis x can be found."""
    first_half = TABLE1.poses[:18]
    incl = [p.inclination_deg for p in first_half]
    tf = [p.toolface_deg for p in first_half]
    with pytest.raises(UnderdeterminedError, match="axis x"):
        fit_at_angles(YAN2017, incl, tf, gravity_vector(incl, tf))


def test_noisy_fit_standard_errors_cover_truth_and_flag_a_slipped_pose():
    probe = SimulatedProbe.random(7)
    rng = np.random.default_rng(7)
    measured = simulate_mean_readings(probe, TABLE1.inclinations_deg, TABLE1.toolfaces_deg, rng)
    solution = fit_at_angles(YAN2017, TABLE1.inclinations_deg, TABLE1.toolfaces_deg, measured)
    z_scores = [
        (solution.coefficients[n] - probe.truth.coefficients[n]) / solution.standard_errors[n]
        for n in YAN2017.coefficient_names
    ]
    assert np.max(np.abs(z_scores)) < 5  # errors are of the size the covariance states
    assert all(solution.standard_errors[n] > 0 for n in YAN2017.coefficient_names)
    axes = solution.diagnostics["axes"]
    assert all(len(axes[a]["residuals"]) == 36 and axes[a]["rms_residual"] > 0 for a in "xyz")
    # the probe slips at position 23: 0.5° off on the toolface axis
    slipped = measured.copy()
    slipped[22] = probe.truth.forward(gravity_vector(TABLE1.inclinations_deg[22], TABLE1.toolfaces_deg[22] + 0.5))
    flagged = fit_at_angles(YAN2017, TABLE1.inclinations_deg, TABLE1.toolfaces_deg, slipped).diagnostics["outliers"]
    assert {o["position"] for o in flagged} == {23}


def test_solution_round_trips_through_its_file_format():
    truth = random_truth(np.random.default_rng(3))
    true_g = gravity_vector(TABLE1.inclinations_deg, TABLE1.toolfaces_deg)
    solution = fit(YAN2017, true_g, truth.forward(true_g))
    data = json.loads(json.dumps(solution.to_dict()))
    assert data["format"] == "rig-coefficients" and data["format_version"] == 1 and data["model"] == "yan2017"
    back = Solution.from_dict(data)
    assert back.coefficients == solution.coefficients
    data["format_version"] = 99
    with pytest.raises(CalibrationError, match="format_version"):
        Solution.from_dict(data)


def test_unit_check_refuses_m_per_s2_readings_with_g0_of_one():
    with pytest.raises(CalibrationError, match="m/s²"):
        check_unit(gravity_vector(TABLE1.inclinations_deg, TABLE1.toolfaces_deg, 9.81), 1.0)
    check_unit(gravity_vector(TABLE1.inclinations_deg, TABLE1.toolfaces_deg, 9.81), 9.81)


def test_fit_refuses_nan_readings():
    true_g = gravity_vector(TABLE1.inclinations_deg, TABLE1.toolfaces_deg)
    measured = true_g.copy()
    measured[4, 1] = np.nan
    with pytest.raises(CalibrationError, match="NaN"):
        fit(YAN2017, true_g, measured)
