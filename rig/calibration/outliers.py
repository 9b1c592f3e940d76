"""Which poses a fit flags: each residual judged against the spread that reading should have.

Why not the textbook externally studentized residual, which pools one spread for every pose: on a
stand the spread differs from pose to pose. Two things scatter a pose's averaged reading, the probe's
own noise (alike at every pose) and the stand's pose error (TX-3S: ±0.05°). A pose error is a small
rotation δω of the probe, which moves a reading v by δω × v; for an error of σ per axis, component k
scatters by σ²·(|v|² − v_k²): not at all on an axis along gravity, most on an axis across it. With
one pooled spread, the poses whose axes lie across gravity looked like outliers: at the threshold 4.5,
8-9 % of clean simulated 36-pose runs flagged a pose (and the runner measured it again for nothing).
Here both parts are estimated from the run's own residuals (so a more or less accurate stand, or a
noisier probe, needs no setting), and each residual is divided by its own expected spread
(docs/benchmarks-outliers.md, 1000 runs a cell: no clean accelerometer run flagged at stand errors up
to σ 0.05°, at most 3 in 1000 magnetometer runs; a 0.5° slip found as often as by the pooled spread,
less a few percent, and no longer flagging its neighbours).

The residual of pose i is r = M·e with M = I − H (H the hat matrix of the fit), so its variance is
Σ_j M_ij² · Var(e_j) = σ_noise²·(1 − h_i) + σ_pose²·Σ_j M_ij²·(|v_j|² − v_jk²). The two variances
are fitted to the squared residuals of all axes at once by weighted non-negative least squares
(weights 1/variance², as Var(r²) = 2·variance² for a normal r), leaving out the residuals already
flagged, until the flagged set stops changing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Rounds of "estimate the spreads, flag, estimate again without the flagged": a bounded loop.
MAX_ROUNDS = 8
#: A residual whose leverage leaves it less freedom than this cannot be judged (its pose alone fixes a term).
MIN_FREEDOM = 1e-10


@dataclass
class AxisResiduals:
    """One axis of a fit: its residuals, the orthonormal basis of its design's columns, its degrees of freedom."""

    residuals: np.ndarray  # (n,), in units of G0
    column_basis: np.ndarray  # (n, rank): U of the scaled design's SVD; the hat matrix is U·Uᵀ
    dof: int


@dataclass
class Spread:
    """What the fit estimated to scatter the readings (both in the fit's normalised units, G0 = 1)."""

    probe_noise: float  # one standard deviation of an averaged reading, every pose alike
    pose_error_rad: float  # one standard deviation of the stand's pose error, per rotation axis


def standardized_residuals(axes: list[AxisResiduals], true_normalised: np.ndarray,
                           threshold: float) -> tuple[np.ndarray, Spread | None]:
    """Each residual over its expected standard deviation, shape (n, axes); zeros where it cannot be judged.

    ``true_normalised`` (n, 3) are the readings a perfect probe would give (|v| = 1 for gravity). Returns
    the spread estimate too, or None when some axis has fewer than two degrees of freedom (no test then).
    """
    poses = len(true_normalised)
    if any(axis.dof < 2 for axis in axes):
        return np.zeros((poses, len(axes))), None
    magnitude_sq = np.sum(true_normalised**2, axis=1)
    pose_sensitivity = [magnitude_sq - true_normalised[:, k] ** 2 for k in range(len(axes))]
    kept = np.ones(poses, dtype=bool)  # the poses the spreads (and the refit) are taken from
    z = np.zeros((poses, len(axes)))
    components = np.zeros(2)
    for _ in range(MAX_ROUNDS):
        residuals, shapes = _without(axes, pose_sensitivity, kept)
        judged = shapes[:, 0] > MIN_FREEDOM
        fitted = judged & np.tile(kept, len(axes))
        components = _nonnegative_lstsq(shapes[fitted], residuals[fitted] ** 2)  # a first, unweighted estimate
        for _ in range(2):  # then weighted by 1 / variance², as Var(r²) = 2·variance² for a normal r
            variance = shapes @ components
            weight = np.where(fitted & (variance > 0), 1.0 / np.where(variance > 0, variance, 1.0), 0.0)
            components = _nonnegative_lstsq(shapes * weight[:, None], residuals**2 * weight)
        variance = shapes @ components
        usable = judged & (variance > 0)
        flat = np.zeros_like(residuals)
        flat[usable] = residuals[usable] / np.sqrt(variance[usable])
        z = flat.reshape(len(axes), poses).T
        still_kept = np.all(np.abs(z) <= threshold, axis=1)
        if np.array_equal(still_kept, kept) or still_kept.sum() < max(a.column_basis.shape[1] for a in axes) + 2:
            break
        kept = still_kept
    spread = Spread(probe_noise=float(np.sqrt(components[0])), pose_error_rad=float(np.sqrt(components[1])))
    return z, spread


def _without(axes: list[AxisResiduals], pose_sensitivity: list[np.ndarray], kept: np.ndarray):
    """Residuals of the fit refitted on the kept poses only (for a left-out pose: its prediction error), and
    each residual's variance per unit of the two spreads: (all axes' residuals, (3n, 2) shapes).

    A gross error at one pose drags the fit towards it and so shows in the other poses' residuals too;
    judging them against a fit without it keeps one slip from flagging its neighbours. The refit needs
    only the residuals and the column basis U: the fitted part of a reading lies in U's span.
    e = L·r with L = I − U·(U_Kᵀ U_K)⁻¹·U_Kᵀ (U_K: U's kept rows, the rest zero), so
    Var(e_i) = Σ_j L_ij²·(σ_noise² + σ_pose²·s_j).
    """
    residuals, noise_shape, pose_shape = [], [], []
    for axis, sensitivity in zip(axes, pose_sensitivity):
        basis = axis.column_basis
        kept_basis = np.where(kept[:, None], basis, 0.0)
        projection = basis @ np.linalg.pinv(kept_basis)  # U·(U_Kᵀ U_K)⁻¹·U_Kᵀ
        refit = np.eye(len(kept)) - projection
        residuals.append(refit @ axis.residuals)
        squared = refit**2
        noise_shape.append(squared.sum(axis=1))
        pose_shape.append(squared @ sensitivity)
    return np.concatenate(residuals), np.column_stack([np.concatenate(noise_shape), np.concatenate(pose_shape)])


def _nonnegative_lstsq(design: np.ndarray, target: np.ndarray) -> np.ndarray:
    """min |design·x − target| over x ≥ 0 for two unknowns (two variances): the unconstrained solution if it
    is non-negative, else the better of the two one-variable fits with the other variance at zero.
    (Exact for two unknowns; scipy.optimize.nnls would do the same, at 50 MB and half a second of import.)"""
    solution, *_ = np.linalg.lstsq(design, target, rcond=None)
    if np.all(solution >= 0):
        return solution
    best, best_cost = np.zeros(2), float(target @ target)
    for k in range(2):
        column = design[:, k]
        norm_sq = float(column @ column)
        if norm_sq <= 0:
            continue
        candidate = np.zeros(2)
        candidate[k] = max(0.0, float(column @ target) / norm_sq)
        cost = float(np.sum((design @ candidate - target) ** 2))
        if cost < best_cost:
            best, best_cost = candidate, cost
    return best
