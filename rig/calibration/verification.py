"""Verification: corrected angles against the stand's angles, and the pass/fail decision rule.

The paper's acceptance (Fig. 4) is the absolute error of inclination and toolface over sweeps the
calibration did not see; the stated result is 0.2° for both. Toolface is not verified where
|inclination| > TOOLFACE_MAX_INCLINATION_DEG: near vertical, gravity barely defines it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from rig.calibration.frames import (
    TOOLFACE_MAX_INCLINATION_DEG,
    angle_difference_deg,
    inclination_deg,
    toolface_deg,
)
from rig.calibration.solver import Solution


@dataclass(frozen=True)
class DecisionRule:
    """Pass when the largest absolute errors are within these limits (simple acceptance, no guard band)."""

    max_inclination_error_deg: float = 0.2
    max_toolface_error_deg: float = 0.2

    @property
    def text(self) -> str:
        return (
            f"pass when max |inclination error| <= {self.max_inclination_error_deg} deg and max |toolface error| "
            f"<= {self.max_toolface_error_deg} deg over the verification poses (toolface where |inclination| <= "
            f"{TOOLFACE_MAX_INCLINATION_DEG:g} deg); simple acceptance, no guard band"
        )

    def to_dict(self) -> dict:
        return {**asdict(self), "text": self.text}


def angle_errors(solution: Solution | None, inclination_deg_true, toolface_deg_true, measured) -> dict[str, np.ndarray]:
    """Corrected angles and their errors at each pose; ``solution`` None means uncorrected readings."""
    readings = np.asarray(measured, dtype=float)
    corrected = readings if solution is None else solution.correct(readings)
    calc_inclination = inclination_deg(corrected)
    calc_toolface = toolface_deg(corrected)
    stand_inclination = np.asarray(inclination_deg_true, dtype=float)
    inclination_error = calc_inclination - stand_inclination
    toolface_error = angle_difference_deg(calc_toolface, toolface_deg_true)
    toolface_error = np.where(np.abs(stand_inclination) <= TOOLFACE_MAX_INCLINATION_DEG, toolface_error, np.nan)
    return {
        "calc_inclination_deg": calc_inclination,
        "calc_toolface_deg": calc_toolface,
        "inclination_error_deg": inclination_error,
        "toolface_error_deg": toolface_error,
    }


def verify(
    solution: Solution,
    sequence_name: str,
    positions,
    inclination_deg_true,
    toolface_deg_true,
    measured,
    rule: DecisionRule = DecisionRule(),
) -> dict:
    """The verification record that goes on the certificate (shape in docs/certificate-schema.md)."""
    errors = angle_errors(solution, inclination_deg_true, toolface_deg_true, measured)
    inclination_stats = _stats(errors["inclination_error_deg"])
    toolface_stats = _stats(errors["toolface_error_deg"])
    passed = (
        inclination_stats["max_abs"] is not None
        and inclination_stats["max_abs"] <= rule.max_inclination_error_deg
        and (toolface_stats["max_abs"] is None or toolface_stats["max_abs"] <= rule.max_toolface_error_deg)
    )
    points = []
    for i, position in enumerate(positions):
        toolface_error = errors["toolface_error_deg"][i]
        points.append({
            "position": int(position),
            "inclination_deg": float(np.asarray(inclination_deg_true)[i]),
            "toolface_deg": float(np.asarray(toolface_deg_true)[i]),
            "calc_inclination_deg": float(errors["calc_inclination_deg"][i]),
            "calc_toolface_deg": float(errors["calc_toolface_deg"][i]),
            "inclination_error_deg": float(errors["inclination_error_deg"][i]),
            "toolface_error_deg": None if np.isnan(toolface_error) else float(toolface_error),
        })
    return {
        "sequence": sequence_name,
        "poses": len(points),
        "inclination_error_deg": inclination_stats,
        "toolface_error_deg": toolface_stats,
        "points": points,
        "decision_rule": rule.to_dict(),
        "result": "pass" if passed else "fail",
    }


def _stats(errors_deg: np.ndarray) -> dict:
    finite = errors_deg[np.isfinite(errors_deg)]
    if finite.size == 0:
        return {"max_abs": None, "rms": None, "count": 0}
    return {"max_abs": float(np.max(np.abs(finite))), "rms": float(np.sqrt(np.mean(finite**2))), "count": int(finite.size)}
