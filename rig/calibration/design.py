"""Pose sets designed for the model being fitted: D-optimal over a grid of stand poses, by exchange.

Why D-optimal (and not I-optimal for the angle errors): eq. 5 is fitted axis by axis, each axis a
linear least-squares problem in its 8 coefficients (models.py), so a design's information about
axis j is Mⱼ = Xⱼᵀ·Xⱼ with Xⱼ that axis' design matrix. The D criterion Σⱼ log det Mⱼ (the volume of
the coefficients' joint confidence ellipsoids, all three axes) does not depend on how the
coefficients are scaled or named, needs no weighting of inclination against toolface, and by the
Kiefer-Wolfowitz equivalence theorem a D-optimal design is also G-optimal: it minimises the largest
prediction variance over the candidate poses, which is what the acceptance test bounds (the largest
angle error over the Fig. 4 sweeps). An I-optimal design would weigh the average error instead,
depends on a chosen weighting over the sphere, and is no easier to compute. The benchmark
(docs/benchmarks-throughput.md) checks the angle errors the designs give.

Algorithm: Fedorov's exchange. From a seeded random start of N distinct candidates, swap the
design point and candidate pair that increases the criterion most, by the rank-one determinant
update det(M − xxᵀ + yyᵀ) / det M = (1 − d(x))(1 + d(y)) + d(x, y)² with d(u, v) = uᵀM⁻¹v, until
no swap gains; a few random starts, the best kept. Everything is pure numpy, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.calibration.frames import gravity_vector
from rig.calibration.models import ErrorModel
from rig.calibration.solver import RANK_TOLERANCE
from rig.errors import RigError

#: Candidate grid steps, degrees.
INCLINATION_STEP_DEG = 10.0
TOOLFACE_STEP_DEG = 15.0
#: Random starts of the exchange, and the most swaps one start may make.
STARTS = 6
MAX_SWAPS = 400


class DesignError(RigError, ValueError):
    """A design that cannot be made: too few poses for the model, or too few candidates."""


@dataclass(frozen=True)
class Design:
    inclination_deg: np.ndarray
    toolface_deg: np.ndarray
    log_det: float  # Σ over the axes of log det(Xⱼᵀ Xⱼ), columns scaled to unit norm over the candidates
    rank: tuple[int, int, int]  # per axis, of the scaled design matrix


def minimum_poses(model: ErrorModel) -> int:
    """The fewest poses that can determine one axis' coefficients: one equation per coefficient."""
    return model.parameters_per_axis


def candidate_poses(inclination_range_deg: tuple[float, float] = (-90.0, 90.0),
                    toolface_range_deg: tuple[float, float] = (0.0, 360.0)) -> tuple[np.ndarray, np.ndarray]:
    """The grid of stand poses a design chooses from, within the stand's limits.

    Inclination every INCLINATION_STEP_DEG, toolface every TOOLFACE_STEP_DEG; at ±90° every toolface
    gives the same gravity direction, so only toolface 0 is kept there.
    """
    low, high = inclination_range_deg
    if not -90.0 <= low < high <= 90.0:
        raise DesignError(f"the inclination range {low:g}..{high:g}° must lie within −90..90° with the lower first")
    inclinations = np.arange(np.ceil(low / INCLINATION_STEP_DEG) * INCLINATION_STEP_DEG, high + 1e-9,
                             INCLINATION_STEP_DEG)
    toolfaces = np.arange(toolface_range_deg[0], toolface_range_deg[1] - 1e-9, TOOLFACE_STEP_DEG)
    inc, tf = [], []
    for inclination in inclinations:
        for toolface in ([0.0] if abs(inclination) == 90.0 else toolfaces):
            inc.append(float(inclination))
            tf.append(float(toolface))
    return np.array(inc), np.array(tf)


def axis_matrices(model: ErrorModel, inclination_deg, toolface_deg) -> list[np.ndarray]:
    """The three axes' design matrices (eq. 5 columns) at these stand angles, readings normalised by G0."""
    true = gravity_vector(np.asarray(inclination_deg, float), np.asarray(toolface_deg, float), 1.0)
    return [model.design_matrix(true, axis) for axis in range(3)]


def rank_check(model: ErrorModel, inclination_deg, toolface_deg) -> tuple[int, int, int]:
    """The rank of each axis' column-scaled design matrix, as the solver judges it (solver.RANK_TOLERANCE)."""
    ranks = []
    for matrix in axis_matrices(model, inclination_deg, toolface_deg):
        norms = np.linalg.norm(matrix, axis=0)
        singular = np.linalg.svd(matrix / np.where(norms > 0, norms, 1.0), compute_uv=False)
        ranks.append(int(np.sum(singular > RANK_TOLERANCE * singular[0])) if singular[0] > 0 else 0)
    return tuple(ranks)  # type: ignore[return-value]


def d_optimal(model: ErrorModel, poses: int, seed: int = 1,
              inclination_range_deg: tuple[float, float] = (-90.0, 90.0)) -> Design:
    """The D-optimal set of ``poses`` distinct grid poses for ``model``; DesignError if it cannot be made."""
    need = minimum_poses(model)
    if poses < need:
        raise DesignError(
            f"model {model.name} has {model.parameters_per_axis} coefficients per axis ({len(model.coefficient_names)} "
            f"in all), fitted axis by axis: {poses} poses cannot determine them. Give at least {need} poses "
            f"(and a few more, so the fit has residuals to flag outliers with)")
    inc, tf = candidate_poses(inclination_range_deg)
    if poses > len(inc):
        raise DesignError(f"only {len(inc)} candidate poses lie in the inclination range "
                          f"{inclination_range_deg[0]:g}..{inclination_range_deg[1]:g}°; ask for fewer poses")
    matrices = axis_matrices(model, inc, tf)
    norms = [np.linalg.norm(m, axis=0) for m in matrices]
    scaled = [m / np.where(n > 0, n, 1.0) for m, n in zip(matrices, norms)]
    rng = np.random.default_rng([seed, 0xD0E])
    best: tuple[float, np.ndarray] | None = None
    for _ in range(STARTS):
        chosen = _exchange(scaled, rng.choice(len(inc), poses, replace=False))
        if chosen is None:
            continue
        value = _log_det(scaled, chosen)
        if best is None or value > best[0]:
            best = (value, chosen)
    if best is None:
        raise DesignError(f"no set of {poses} grid poses in the inclination range {inclination_range_deg[0]:g}.."
                          f"{inclination_range_deg[1]:g}° determines model {model.name}; widen the range")
    chosen = np.sort(best[1])
    ranks = rank_check(model, inc[chosen], tf[chosen])
    if min(ranks) < model.parameters_per_axis:
        raise DesignError(f"the design's rank is {min(ranks)} of {model.parameters_per_axis} on some axis: "
                          "these poses cannot determine the model; widen the inclination range or add poses")
    return Design(inc[chosen], tf[chosen], best[0], ranks)


def _log_det(scaled: list[np.ndarray], chosen: np.ndarray) -> float:
    total = 0.0
    for matrix in scaled:
        sign, value = np.linalg.slogdet(matrix[chosen].T @ matrix[chosen])
        if sign <= 0:
            return -np.inf
        total += value
    return total


def _exchange(scaled: list[np.ndarray], start: np.ndarray) -> np.ndarray | None:
    """Fedorov exchange from ``start`` (indices into the candidates); None if the start stays singular."""
    chosen = np.array(start)
    candidates = len(scaled[0])
    for _ in range(MAX_SWAPS):
        gains = np.zeros((len(chosen), candidates))
        for matrix in scaled:
            information = matrix[chosen].T @ matrix[chosen]
            try:
                inverse = np.linalg.inv(information + 1e-10 * np.eye(len(information)))
            except np.linalg.LinAlgError:
                return None
            projected = matrix @ inverse  # (candidates, p)
            d_candidate = np.einsum("ij,ij->i", projected, matrix)
            d_chosen = d_candidate[chosen]
            cross = projected[chosen] @ matrix.T  # (design, candidates): d(x, y)
            ratio = (1.0 - d_chosen)[:, None] * (1.0 + d_candidate)[None, :] + cross**2
            gains += np.log(np.maximum(ratio, 1e-300))
        gains[:, chosen] = -np.inf  # no pose twice
        i, j = np.unravel_index(np.argmax(gains), gains.shape)
        if gains[i, j] <= 1e-9:
            break
        chosen[i] = j
    if not np.isfinite(_log_det(scaled, chosen)):
        return None
    return chosen
