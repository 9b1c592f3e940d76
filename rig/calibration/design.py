"""Pose sets designed for the model being fitted, by exchange over a grid of stand poses: I-optimal
for the angle errors over the sphere (what the procedures ship), or D-optimal.

Why I-optimal for the angle errors (and not D-optimal): eq. 5 is fitted axis by axis, each axis a
linear least-squares problem in its 8 coefficients (models.py), with Mⱼ = Xⱼᵀ·Xⱼ axis j's information.
A certificate judges inclination and toolface, not coefficients. The fit's error in axis j's corrected
reading at a pose p is xⱼ(p)ᵀ·δcⱼ, of variance σ²·xⱼ(p)ᵀ·Mⱼ⁻¹·xⱼ(p); the inclination error is that
reading error along ∂g/∂inclination, the toolface error along ∂g/∂toolface divided by cos(inclination).
So the mean over the sphere of the two angle errors' variance is σ²·Σⱼ tr(Wⱼ·Mⱼ⁻¹), with Wⱼ the
sphere's average of sⱼ(p)·xⱼ(p)·xⱼ(p)ᵀ and sⱼ(p) how much axis j's reading moves the angles at p
(ANGLE_SPHERE_STEP_DEG grid, weighted by area; the toolface where it is judged, |inclination| ≤
TOOLFACE_LIMIT_DEG, as verify-production and verify-fast judge it). The I design minimises that.
The D criterion Σⱼ log det Mⱼ weighs every direction of the coefficients alike, also those that
barely move an angle, and its Kiefer-Wolfowitz bound on the largest prediction variance is about the
readings of each axis, not about toolface, whose errors grow as 1/cos(inclination) toward the
vertical. On the benchmark's independent probes (docs/benchmarks-throughput.md) 30 I-optimal poses
give smaller mean angle errors than 30 D-optimal ones at about the same stand time. D stays available: it
needs no sphere, and it is what yan2017-fast version 1 measured.

Algorithm: exchange. D: Fedorov's, from a seeded random start of N distinct candidates, swap the
design point and candidate pair that increases the criterion most, by the rank-one determinant
update det(M − xxᵀ + yyᵀ) / det M = (1 − d(x))(1 + d(y)) + d(x, y)² with d(u, v) = uᵀM⁻¹v, until
no swap gains; a few random starts, the best kept. I: from the D-optimal design and from a few
seeded random starts, replace each design point in turn by the candidate that lowers Σⱼ tr(Wⱼ·Mⱼ⁻¹)
most (every candidate's Mⱼ inverted at once), until a pass gains nothing. Everything is pure numpy,
no I/O.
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
#: The I design's random starts (besides the D-optimal one) and its passes over the design, at most.
I_STARTS = 3
I_MAX_PASSES = 50
#: The I criterion's sphere: a grid this fine, area-weighted; the toolface error counted up to this inclination.
ANGLE_SPHERE_STEP_DEG = 5.0
TOOLFACE_LIMIT_DEG = 75.0
#: The design criteria `rig sequences design --criterion` takes, and what a sequence file calls them.
CRITERIA = {"i": "I-optimal for the angle errors", "d": "D-optimal"}


class DesignError(RigError, ValueError):
    """A design that cannot be made: too few poses for the model, or too few candidates."""


@dataclass(frozen=True)
class Design:
    inclination_deg: np.ndarray
    toolface_deg: np.ndarray
    log_det: float  # Σ over the axes of log det(Xⱼᵀ Xⱼ), columns scaled to unit norm over the candidates
    rank: tuple[int, int, int]  # per axis, of the scaled design matrix
    #: rms over the sphere of the angle errors the fit makes from 100 µg of reading error a pose, degrees
    angle_error_deg_per_100ug: float = float("nan")
    criterion: str = "d"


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
    return Design(inc[chosen], tf[chosen], best[0], ranks,
                  angle_error_deg_per_100ug(model, inc[chosen], tf[chosen]), "d")


def design(model: ErrorModel, poses: int, criterion: str = "i", seed: int = 1,
           inclination_range_deg: tuple[float, float] = (-90.0, 90.0)) -> Design:
    """The design of ``poses`` grid poses by ``criterion`` ("i" or "d", see CRITERIA)."""
    if criterion == "d":
        return d_optimal(model, poses, seed, inclination_range_deg)
    if criterion == "i":
        return i_optimal(model, poses, seed, inclination_range_deg)
    raise DesignError(f"unknown design criterion {criterion!r}; use one of {', '.join(CRITERIA)}")


def angle_weights(model: ErrorModel) -> list[np.ndarray]:
    """Per axis, Wⱼ: the sphere's area-weighted mean of sⱼ(p)·xⱼ(p)·xⱼ(p)ᵀ (the module docstring's I criterion).

    sⱼ(p) = e_θⱼ² + e_φⱼ²/cos²θ: with e_θ = ∂g/∂θ and e_φ = ∂g/∂φ / cos θ unit vectors (frames.gravity_vector),
    an error δ in axis j's corrected reading moves the inclination by e_θⱼ·δ and the toolface by e_φⱼ·δ/cos θ.
    """
    step = ANGLE_SPHERE_STEP_DEG
    inclination, toolface = np.meshgrid(np.arange(-90.0 + step / 2, 90.0, step), np.arange(0.0, 360.0, step),
                                        indexing="ij")
    inclination, toolface = inclination.ravel(), toolface.ravel()
    theta, phi = np.radians(inclination), np.radians(toolface)
    area = np.cos(theta) / np.sum(np.cos(theta))
    e_theta = np.stack([np.sin(theta) * np.sin(phi), -np.cos(theta), -np.sin(theta) * np.cos(phi)], axis=-1)
    e_phi = np.stack([-np.cos(phi), np.zeros_like(phi), -np.sin(phi)], axis=-1)
    judged = np.abs(inclination) <= TOOLFACE_LIMIT_DEG
    toolface_gain = np.where(judged, 1.0 / np.cos(theta) ** 2, 0.0)
    sensitivity = e_theta**2 + e_phi**2 * toolface_gain[:, None]
    return [(matrix * (area * sensitivity[:, j])[:, None]).T @ matrix
            for j, matrix in enumerate(axis_matrices(model, inclination, toolface))]


def angle_error_deg_per_100ug(model: ErrorModel, inclination_deg, toolface_deg) -> float:
    """rms over the sphere of the angle errors a fit at these poses makes from 100 µg of reading error a pose."""
    weights = angle_weights(model)
    total = 0.0
    for matrix, weight in zip(axis_matrices(model, inclination_deg, toolface_deg), weights):
        total += float(np.trace(weight @ np.linalg.pinv(matrix.T @ matrix)))
    return float(np.degrees(np.sqrt(total / 2.0) * 100e-6))  # the mean of the two angles' variance


def i_optimal(model: ErrorModel, poses: int, seed: int = 1,
              inclination_range_deg: tuple[float, float] = (-90.0, 90.0)) -> Design:
    """The I-optimal set of ``poses`` distinct grid poses for the angle errors; DesignError if it cannot be made."""
    start = d_optimal(model, poses, seed, inclination_range_deg)  # checks the count and the range, and a start
    inc, tf, scaled, weights = i_criterion(model, inclination_range_deg)
    starts = [candidate_indices(inc, tf, start.inclination_deg, start.toolface_deg)]
    rng = np.random.default_rng([seed, 0x1])
    starts += [rng.choice(len(inc), poses, replace=False) for _ in range(I_STARTS)]
    best: tuple[float, np.ndarray] | None = None
    for chosen in starts:
        value, chosen = _i_exchange(scaled, weights, chosen)
        if np.isfinite(value) and (best is None or value < best[0]):
            best = (value, chosen)
    chosen = np.sort(best[1])  # the D start is finite, so best is set
    ranks = rank_check(model, inc[chosen], tf[chosen])
    if min(ranks) < model.parameters_per_axis:
        raise DesignError(f"the design's rank is {min(ranks)} of {model.parameters_per_axis} on some axis: "
                          "these poses cannot determine the model; widen the inclination range or add poses")
    return Design(inc[chosen], tf[chosen], _log_det(scaled, chosen), ranks,
                  angle_error_deg_per_100ug(model, inc[chosen], tf[chosen]), "i")


def i_criterion(model: ErrorModel, inclination_range_deg: tuple[float, float] = (-90.0, 90.0)
                ) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """The candidates and the I criterion's pieces: per axis the column-scaled design matrix and Wⱼ, scaled alike.

    Scaling the columns to unit norm over the candidates keeps the 8×8 inversions well conditioned; it
    changes neither the criterion's value nor which set minimises it.
    """
    inc, tf = candidate_poses(inclination_range_deg)
    matrices = axis_matrices(model, inc, tf)
    scale = [np.where(n > 0, n, 1.0) for n in (np.linalg.norm(m, axis=0) for m in matrices)]
    scaled = [m / s for m, s in zip(matrices, scale)]
    weights = [w / np.outer(s, s) for w, s in zip(angle_weights(model), scale)]  # the same columns, scaled
    return inc, tf, scaled, weights


def candidate_indices(candidate_inclination_deg, candidate_toolface_deg, inclination_deg, toolface_deg) -> np.ndarray:
    """Indices into the candidates of these grid poses."""
    index = {(a, b): k for k, (a, b) in enumerate(zip(np.asarray(candidate_inclination_deg, float).tolist(),
                                                      np.asarray(candidate_toolface_deg, float).tolist()))}
    return np.array([index[(a, b)] for a, b in zip(np.asarray(inclination_deg, float).tolist(),
                                                   np.asarray(toolface_deg, float).tolist())])


def i_value(scaled: list[np.ndarray], weights: list[np.ndarray], chosen: np.ndarray) -> float:
    """Σⱼ tr(Wⱼ·Mⱼ⁻¹) of the candidates ``chosen`` (np.inf where the information is singular)."""
    total = 0.0
    for matrix, weight in zip(scaled, weights):
        information = matrix[chosen].T @ matrix[chosen]
        sign, log_det = np.linalg.slogdet(information)
        if sign <= 0 or log_det < -200:
            return np.inf
        total += float(np.trace(weight @ np.linalg.inv(information)))
    return total


def _i_exchange(scaled: list[np.ndarray], weights: list[np.ndarray], start: np.ndarray) -> tuple[float, np.ndarray]:
    """Point by point, the candidate that lowers Σⱼ tr(Wⱼ·Mⱼ⁻¹) most, until a pass gains nothing."""
    chosen = np.array(start)
    value = i_value(scaled, weights, chosen)
    for _ in range(I_MAX_PASSES):
        improved = False
        for i in range(len(chosen)):
            values = swap_i_values(scaled, weights, chosen, i)
            k = int(np.argmin(values))
            if values[k] < value * (1 - 1e-9) and k != chosen[i]:
                chosen[i], value = k, float(values[k])
                improved = True
        if not improved:
            break
    return value, chosen


def swap_i_values(scaled: list[np.ndarray], weights: list[np.ndarray], chosen: np.ndarray, i: int) -> np.ndarray:
    """The I criterion with each candidate in place of design point i, all at once (np.inf: singular or chosen)."""
    values = np.zeros(len(scaled[0]))
    for matrix, weight in zip(scaled, weights):
        rest = matrix[chosen].T @ matrix[chosen] - np.outer(matrix[chosen[i]], matrix[chosen[i]])
        information = rest[None] + np.einsum("ni,nj->nij", matrix, matrix)  # each candidate in place of i
        sign, log_det = np.linalg.slogdet(information)
        usable = (sign > 0) & (log_det > -200)
        inverse = np.linalg.inv(np.where(usable[:, None, None], information, np.eye(len(rest))[None]))
        values += np.where(usable, np.einsum("ij,nji->n", weight, inverse), np.inf)
    values[np.delete(chosen, i)] = np.inf  # no pose twice
    return values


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
