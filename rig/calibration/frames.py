"""Probe frame and the angles computed from gravity and the magnetic field (paper eq. 2-4).

The y axis lies along the tool. A perfect probe at stand inclination θ and toolface φ reads
G(θ, φ) = G0 · (−cos θ · sin φ, −sin θ, cos θ · cos φ), which is consistent with eq. 2 and 3.
All angles are in degrees at the interfaces; arrays broadcast, so one call handles many readings.
"""

from __future__ import annotations

import numpy as np

#: Above this |inclination| the toolface is too poorly defined by gravity to verify (1/cos θ ≥ 5.8).
TOOLFACE_MAX_INCLINATION_DEG = 80.0


def gravity_vector(inclination_deg, toolface_deg, g0: float = 1.0) -> np.ndarray:
    """Theoretical accelerometer reading at stand angles; shape (..., 3) in the unit of ``g0``."""
    theta = np.radians(np.asarray(inclination_deg, dtype=float))
    phi = np.radians(np.asarray(toolface_deg, dtype=float))
    theta, phi = np.broadcast_arrays(theta, phi)
    cos_theta = np.cos(theta)
    return g0 * np.stack([-cos_theta * np.sin(phi), -np.sin(theta), cos_theta * np.cos(phi)], axis=-1)


def inclination_deg(gravity) -> np.ndarray:
    """Eq. 2, tan θ = −Gy / sqrt(Gx² + Gz²), in its atan2 form: θ in [−90°, +90°]."""
    g = np.asarray(gravity, dtype=float)
    return np.degrees(np.arctan2(-g[..., 1], np.hypot(g[..., 0], g[..., 2])))


def toolface_deg(gravity) -> np.ndarray:
    """Eq. 3, tan φ = −Gx / Gz, in its atan2 form: φ in [0°, 360°)."""
    g = np.asarray(gravity, dtype=float)
    return wrap_360(np.degrees(np.arctan2(-g[..., 0], g[..., 2])))


def azimuth_deg(gravity, field) -> np.ndarray:
    """Eq. 4 in its atan2 form: ψ in [0°, 360°).

    The paper writes G0 in the numerator; we use |G| of the reading itself, which equals G0 for a
    good reading and keeps the angle right when the readings are in another unit than G0's.
    (The OCR of eq. 4 has "Bz·Gx" in the last term; it is Bz·Gz.)
    """
    g = np.asarray(gravity, dtype=float)
    b = np.asarray(field, dtype=float)
    gx, gy, gz = g[..., 0], g[..., 1], g[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    g_total = np.sqrt(gx * gx + gy * gy + gz * gz)
    numerator = g_total * (bz * gx - bx * gz)
    denominator = by * (gx * gx + gz * gz) - gy * (bx * gx + bz * gz)
    return wrap_360(np.degrees(np.arctan2(numerator, denominator)))


def wrap_360(angle_deg) -> np.ndarray:
    """Angle into [0°, 360°), with −0 and 360 − ε rounding folded to 0."""
    wrapped = np.mod(np.asarray(angle_deg, dtype=float), 360.0)
    return np.where(wrapped >= 360.0, 0.0, wrapped) + 0.0


def angle_difference_deg(measured_deg, reference_deg) -> np.ndarray:
    """measured − reference, wrapped into (−180°, +180°]: the error of a toolface or azimuth."""
    diff = np.asarray(measured_deg, dtype=float) - np.asarray(reference_deg, dtype=float)
    wrapped = np.mod(diff + 180.0, 360.0) - 180.0
    return np.where(wrapped == -180.0, 180.0, wrapped)
