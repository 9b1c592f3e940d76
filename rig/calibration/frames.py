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


# ---- the magnetic field (docs/magnetic-temperature.md, eq. M1-M5) ---------------------------------------

#: Above this |inclination| the azimuth is too poorly defined to verify (the tool axis is nearly vertical).
AZIMUTH_MAX_INCLINATION_DEG = 80.0


def field_vector(inclination_deg, toolface_deg, azimuth_deg, field_nT: float, dip_deg: float) -> np.ndarray:
    """Theoretical magnetometer reading at stand angles (θ, φ, ψ) in a local field; shape (..., 3), in nT.

    The local field has total intensity ``field_nT`` and dip ``dip_deg`` (positive downward); ψ is
    the magnetic azimuth of the tool's y axis. The probe frame is the one of `gravity_vector`: G is
    the accelerometer's reading, the *up* direction, so eq. 2-4 hold, and azimuth_deg(G, B) == ψ for
    every pose away from vertical (derivation: docs/magnetic-temperature.md, eq. M1-M4):

        Bx = F·(−cos δ·sin ψ·cos φ − (cos δ·sin θ·cos ψ − sin δ·cos θ)·sin φ)
        By = F·( cos δ·cos θ·cos ψ + sin δ·sin θ)
        Bz = F·(−cos δ·sin ψ·sin φ + (cos δ·sin θ·cos ψ − sin δ·cos θ)·cos φ)
    """
    theta, phi, psi = (np.radians(np.asarray(a, dtype=float)) for a in (inclination_deg, toolface_deg, azimuth_deg))
    theta, phi, psi = np.broadcast_arrays(theta, phi, psi)
    dip = np.radians(float(dip_deg))
    horizontal, vertical = np.cos(dip), np.sin(dip)
    b_x0 = -horizontal * np.sin(psi)  # along x at toolface 0: horizontal, east of the tool's heading
    b_y = horizontal * np.cos(theta) * np.cos(psi) + vertical * np.sin(theta)
    b_z0 = horizontal * np.sin(theta) * np.cos(psi) - vertical * np.cos(theta)  # along z at toolface 0
    b_x = np.cos(phi) * b_x0 - np.sin(phi) * b_z0
    b_z = np.sin(phi) * b_x0 + np.cos(phi) * b_z0
    return float(field_nT) * np.stack([b_x, b_y, b_z], axis=-1)


def total_gravity(gravity) -> np.ndarray:
    """|G|: a surveyor's first check of a reading (against G0)."""
    return np.linalg.norm(np.asarray(gravity, dtype=float), axis=-1)


def total_field(field) -> np.ndarray:
    """|B|, in the field's unit (nT): checked against the local reference total field."""
    return np.linalg.norm(np.asarray(field, dtype=float), axis=-1)


def dip_deg(gravity, field) -> np.ndarray:
    """Magnetic dip from G and B (eq. M5): δ = atan2(−G·B, |G×B|), positive when the field points down.

    G is the up direction, so −G·B/|G| is the field's downward component and |G×B|/|G| its horizontal one.
    """
    g = np.asarray(gravity, dtype=float)
    b = np.asarray(field, dtype=float)
    down = -np.sum(g * b, axis=-1)
    horizontal = np.linalg.norm(np.cross(g, b), axis=-1)
    return np.degrees(np.arctan2(down, horizontal))
