"""A probe model's fleet: how one coefficient spreads over the model's certificates, and which stand out (no I/O).

Robust statistics, because a fleet is exactly where a few bad probes sit among many good ones: centre =
median, spread = MAD (median absolute deviation), and a certificate is an outlier when its modified z-score
0.6745·(x − median)/MAD is beyond ±3.5 (Iglewicz and Hoaglin, 1993). With MAD = 0 nothing is judged.
"""

from __future__ import annotations

import statistics

OUTLIER_Z = 3.5
#: The coefficients the fleet view shows (eq. 5): bias b_i, scale k_ii, misalignment k_ij (i ≠ j).
BIAS = ("b1", "b2", "b3")
SCALE = ("k11", "k22", "k33")
MISALIGNMENT = ("k12", "k13", "k21", "k23", "k31", "k32")


def distribution(values: list[float]) -> dict:
    """{"count", "median", "mad", "min", "max", "z": [modified z-score per value], "outliers": [indexes]}."""
    if not values:
        return {"count": 0, "median": None, "mad": None, "min": None, "max": None, "z": [], "outliers": []}
    median = statistics.median(values)
    mad = statistics.median(abs(v - median) for v in values)
    z = [0.6745 * (v - median) / mad if mad > 0 else 0.0 for v in values]
    return {"count": len(values), "median": median, "mad": mad, "min": min(values), "max": max(values), "z": z,
            "outliers": [i for i, score in enumerate(z) if abs(score) > OUTLIER_Z]}
