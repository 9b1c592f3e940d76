"""Angles from gravity (eq. 2-4): round trips, wrapping, and the azimuth of a known field."""

import numpy as np
from hypothesis import given, strategies as st

from rig.calibration.frames import (
    angle_difference_deg,
    azimuth_deg,
    gravity_vector,
    inclination_deg,
    toolface_deg,
    wrap_360,
)

inclinations = st.floats(-89.9, 89.9)
toolfaces = st.floats(0.0, 359.999)


def test_gravity_vector_matches_paper_axes():
    # level, toolface 0: gravity along +z; nose down (θ = −90°): along +y
    assert np.allclose(gravity_vector(0, 0), [0, 0, 1])
    assert np.allclose(gravity_vector(-90, 0), [0, 1, 0])
    assert np.allclose(gravity_vector(0, 90), [-1, 0, 0])
    assert np.allclose(gravity_vector(0, 0, g0=9.81), [0, 0, 9.81])


@given(inclinations, toolfaces, st.floats(0.1, 20.0))
def test_angles_round_trip(theta, phi, g0):
    g = gravity_vector(theta, phi, g0)
    assert abs(inclination_deg(g) - theta) < 1e-6
    assert abs(angle_difference_deg(toolface_deg(g), phi)) < 1e-6


@given(st.floats(-1e4, 1e4))
def test_toolface_wraps_into_0_360(angle):
    wrapped = wrap_360(angle)
    assert 0.0 <= wrapped < 360.0
    assert abs(angle_difference_deg(wrapped, angle)) < 1e-6


@given(st.floats(-720, 720), st.floats(-720, 720))
def test_angle_difference_is_in_half_open_range(a, b):
    d = angle_difference_deg(a, b)
    assert -180.0 < d <= 180.0


def test_toolface_is_in_range_for_every_quadrant():
    for phi in (0, 45, 90, 135, 180, 225, 270, 315, 359.5):
        assert abs(toolface_deg(gravity_vector(30, phi)) - phi) < 1e-9


def test_azimuth_of_a_known_field():
    # A vertical-plane check: inclination 0, toolface 0 (z down), tool axis y horizontal.
    # Field with a north component along -y and a down component along +z gives azimuth 0 or 180.
    g = gravity_vector(0, 0)
    north_along_y = azimuth_deg(g, [0.0, 0.5, 0.8])
    north_along_x = azimuth_deg(g, [0.5, 0.0, 0.8])
    assert min(abs(angle_difference_deg(north_along_y, 0)), abs(angle_difference_deg(north_along_y, 180))) < 1e-9
    assert min(abs(angle_difference_deg(north_along_x, 90)), abs(angle_difference_deg(north_along_x, 270))) < 1e-9
