"""Making sequence files for one's own stand: design a pose set, order it for travel, write it as TOML.

`rig sequences design` (D-optimal poses for the model, rig.calibration.design), `rig sequences order`
(the same poses in the order that takes the stand least motion time, by the one motion model of
rig.stand.motion) and `rig sequences time` (rig.runner.plan.pose_times) are built from these.

Ordering is a shortest open path from the stand's start pose through every pose, with the motion
model's move times as the distances: nearest neighbour (from the start, and the file's own order as a
second start), then 2-opt (reverse a stretch of the path while that shortens it) until no reversal
gains. Optimal tours are not needed: on 20-60 poses this lands within a few per cent of the best.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rig.calibration.design import d_optimal
from rig.calibration.models import get_model
from rig.errors import InvalidInput
from rig.plans.sequences import Pose, Sequence, parse
from rig.stand.motion import HOME_POSE, MotionProfile

#: 2-opt passes over the path, at most (each pass is O(n²) move times, looked up).
MAX_PASSES = 100


def _angle(value: float) -> str:
    text = f"{round(float(value), 2):g}"
    return "0" if text == "-0" else text


def sequence_toml(name: str, description: str, purpose: str, source: str, poses: list[tuple[float, float, float]],
                  notes: list[str] | None = None, comments: list[str] | None = None) -> str:
    """A sequence file's text (the format of sequences/*.toml), parsed back before it is returned."""
    lines = [f"name = {_quote(name)}", f"description = {_quote(description)}", f"purpose = {_quote(purpose)}",
             f"source = {_quote(source)}"]
    lines += [f"# {note}" for note in notes or []]
    lines.append("# each pose: [inclination_deg, toolface_deg, azimuth_deg], measured in this order")
    lines.append("poses = [")
    for k, pose in enumerate(poses):
        comment = f"  # {k + 1}" + (f" {comments[k]}" if comments and comments[k] else "")
        lines.append(f"  [{', '.join(_angle(v) for v in pose)}],{comment}")
    lines.append("]")
    text = "\n".join(lines) + "\n"
    parse(text.encode(), f"<{name}>")  # never write a file the runner would refuse
    return text


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def design_sequence(name: str, model_name: str, poses: int, seed: int = 1,
                    inclination_range_deg: tuple[float, float] = (-90.0, 90.0)) -> str:
    """A D-optimal calibration sequence's TOML text (poses in grid order: order it for travel next)."""
    model = get_model(model_name)
    design = d_optimal(model, poses, seed, inclination_range_deg)
    low, high = inclination_range_deg
    description = (f"{poses} poses D-optimal for model {model.name} ({len(model.coefficient_names)} coefficients), "
                   f"inclination {low:g}..{high:g} deg, seed {seed}")
    notes = [f"made by: rig sequences design --model {model.name} --poses {poses} --seed {seed} "
             f"--inclination-range {low:g} {high:g}",
             f"rank per axis {'/'.join(str(r) for r in design.rank)} of {model.parameters_per_axis}; "
             f"sum over the axes of log det(information) {design.log_det:.3f}"]
    pose_list = [(float(i), float(t), 0.0) for i, t in zip(design.inclination_deg, design.toolface_deg)]
    return sequence_toml(name, description, "calibration", "rig sequences design (D-optimal, Fedorov exchange)",
                         pose_list, notes)


def move_matrix_s(profile: MotionProfile, poses: list[tuple[float, float, float]],
                  start: tuple[float, float, float]) -> np.ndarray:
    """Move times between every pair, index 0 the start pose, 1..n the poses."""
    points = [tuple(start), *[tuple(p) for p in poses]]
    n = len(points)
    matrix = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            matrix[i, j] = matrix[j, i] = profile.move_s(points[i], points[j])
    return matrix


def path_s(matrix: np.ndarray, order: list[int]) -> float:
    """Motion time of visiting poses ``order`` (1-based indices into matrix) from the start (index 0)."""
    path = [0, *order]
    return float(sum(matrix[a, b] for a, b in zip(path, path[1:])))


def _nearest_neighbour(matrix: np.ndarray) -> list[int]:
    left = set(range(1, len(matrix)))
    order, here = [], 0
    while left:
        here = min(left, key=lambda j: (matrix[here, j], j))
        order.append(here)
        left.remove(here)
    return order


def _two_opt(matrix: np.ndarray, order: list[int]) -> list[int]:
    """Reverse stretches path[i..j] while that shortens the open path (the start fixed, the end free)."""
    path = [0, *order]
    n = len(path)
    for _ in range(MAX_PASSES):
        improved = False
        for i in range(1, n - 1):
            for j in range(i + 1, n):
                before = matrix[path[i - 1], path[i]] + (matrix[path[j], path[j + 1]] if j + 1 < n else 0.0)
                after = matrix[path[i - 1], path[j]] + (matrix[path[i], path[j + 1]] if j + 1 < n else 0.0)
                if after < before - 1e-9:
                    path[i:j + 1] = path[i:j + 1][::-1]
                    improved = True
        if not improved:
            break
    return path[1:]


def travel_order(profile: MotionProfile, poses: list[tuple[float, float, float]],
                 start: tuple[float, float, float] = HOME_POSE) -> list[int]:
    """0-based indices of ``poses`` in the order with the least motion time found from ``start``."""
    matrix = move_matrix_s(profile, poses, start)
    candidates = [_two_opt(matrix, _nearest_neighbour(matrix)), _two_opt(matrix, list(range(1, len(poses) + 1)))]
    best = min(candidates, key=lambda order: path_s(matrix, order))
    return [k - 1 for k in best]


def pose_tuple(pose: Pose) -> tuple[float, float, float]:
    return (pose.inclination_deg, pose.toolface_deg, pose.azimuth_deg)


def order_sequence(sequence: Sequence, name: str, profile: MotionProfile,
                   start: tuple[float, float, float] = HOME_POSE, start_label: str = "the stand's home") -> str:
    """The sequence's poses in travel order, as a sequence file's TOML text (the same poses, the same purpose)."""
    poses = [pose_tuple(p) for p in sequence.poses]
    order = travel_order(profile, poses, start)
    before = profile.path_s(poses, start)
    after = profile.path_s([poses[k] for k in order], start)
    notes = [f"made by: rig sequences order {sequence.name}, from {start_label}",
             f"modelled motion time {before:.1f} s in the original order, {after:.1f} s in this one"]
    comments = [f"(position {sequence.poses[k].position} of {sequence.name})" for k in order]
    description = f"{sequence.description} — in travel order"
    source = sequence.source or sequence.name
    return sequence_toml(name, description, sequence.purpose, f"{source}; travel order by rig sequences order",
                         [poses[k] for k in order], notes, comments)


def name_for(output: str | Path) -> str:
    """A sequence written to FILE.toml is named FILE (so `rig sequences` and the runner find it by that name)."""
    path = Path(output)
    if path.suffix != ".toml":
        raise InvalidInput(f"{output}: a sequence file's name ends in .toml")
    return path.stem
