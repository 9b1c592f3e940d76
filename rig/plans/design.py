"""Making sequence files for one's own stand: design a pose set, order it for travel, write it as TOML.

`rig sequences design` (I- or D-optimal poses for the model, rig.calibration.design), `rig sequences order`
(the same poses in the order that takes the stand least motion time, by the one motion model of
rig.stand.motion) and `rig sequences time` (rig.runner.plan.pose_times) are built from these.

Ordering is a shortest open path from the stand's start pose through every pose, with the motion
model's move times as the distances: nearest neighbour (from the start, and the file's own order as a
second start), then 2-opt (reverse a stretch of the path while that shortens it) until no reversal
gains. Optimal tours are not needed: on 20-60 poses this lands within a few per cent of the best.
A calibration ordered `--before` its verification counts the move to the verification's first pose
as part of the path (its end fixed there), so the run as a whole moves least.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rig.calibration.design import CRITERIA, design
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
                    inclination_range_deg: tuple[float, float] = (-90.0, 90.0), criterion: str = "i") -> str:
    """A designed calibration sequence's TOML text (poses in grid order: order it for travel next)."""
    model = get_model(model_name)
    made = design(model, poses, criterion, seed, inclination_range_deg)
    low, high = inclination_range_deg
    optimal = CRITERIA[criterion]
    description = (f"{poses} poses {optimal} for model {model.name} ({len(model.coefficient_names)} coefficients), "
                   f"inclination {low:g}..{high:g} deg, seed {seed}")
    notes = [f"made by: rig sequences design --model {model.name} --poses {poses} --criterion {criterion} "
             f"--seed {seed} --inclination-range {low:g} {high:g}",
             f"rank per axis {'/'.join(str(r) for r in made.rank)} of {model.parameters_per_axis}; "
             f"sum over the axes of log det(information) {made.log_det:.3f}; rms angle error over the sphere "
             f"{made.angle_error_deg_per_100ug:.5f} deg per 100 ug of reading error a pose"]
    pose_list = [(float(i), float(t), 0.0) for i, t in zip(made.inclination_deg, made.toolface_deg)]
    source = f"rig sequences design ({optimal}, exchange)"
    return sequence_toml(name, description, "calibration", source, pose_list, notes)


def move_matrix_s(profile: MotionProfile, poses: list[tuple[float, float, float]],
                  start: tuple[float, float, float], end: tuple[float, float, float] | None = None) -> np.ndarray:
    """Move times between every pair, index 0 the start pose, 1..n the poses, n + 1 the end pose if given."""
    points = [tuple(start), *[tuple(p) for p in poses], *([tuple(end)] if end is not None else [])]
    n = len(points)
    matrix = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            matrix[i, j] = matrix[j, i] = profile.move_s(points[i], points[j])
    return matrix


def path_s(matrix: np.ndarray, order: list[int], end: int | None = None) -> float:
    """Motion time of visiting poses ``order`` (1-based indices into matrix) from the start (index 0), to ``end``."""
    path = [0, *order, *([end] if end is not None else [])]
    return float(sum(matrix[a, b] for a, b in zip(path, path[1:])))


def _nearest_neighbour(matrix: np.ndarray, poses: int) -> list[int]:
    left = set(range(1, poses + 1))
    order, here = [], 0
    while left:
        here = min(left, key=lambda j: (matrix[here, j], j))
        order.append(here)
        left.remove(here)
    return order


def _two_opt(matrix: np.ndarray, order: list[int], end: int | None = None) -> list[int]:
    """Reverse stretches path[i..j] while that shortens the open path (the start fixed, the end free or ``end``)."""
    path = [0, *order, *([end] if end is not None else [])]
    n = len(path)
    last = n - 1 if end is not None else n  # a fixed end never moves
    for _ in range(MAX_PASSES):
        improved = False
        for i in range(1, last - 1):
            for j in range(i + 1, last):
                before = matrix[path[i - 1], path[i]] + (matrix[path[j], path[j + 1]] if j + 1 < n else 0.0)
                after = matrix[path[i - 1], path[j]] + (matrix[path[i], path[j + 1]] if j + 1 < n else 0.0)
                if after < before - 1e-9:
                    path[i:j + 1] = path[i:j + 1][::-1]
                    improved = True
        if not improved:
            break
    return path[1:last]


def travel_order(profile: MotionProfile, poses: list[tuple[float, float, float]],
                 start: tuple[float, float, float] = HOME_POSE,
                 end: tuple[float, float, float] | None = None) -> list[int]:
    """0-based indices of ``poses`` in the order with the least motion time found from ``start`` (to ``end``)."""
    matrix = move_matrix_s(profile, poses, start, end)
    last = len(poses) + 1 if end is not None else None
    candidates = [_two_opt(matrix, _nearest_neighbour(matrix, len(poses)), last),
                  _two_opt(matrix, list(range(1, len(poses) + 1)), last)]
    best = min(candidates, key=lambda order: path_s(matrix, order, last))
    return [k - 1 for k in best]


def pose_tuple(pose: Pose) -> tuple[float, float, float]:
    return (pose.inclination_deg, pose.toolface_deg, pose.azimuth_deg)


def order_sequence(sequence: Sequence, name: str, profile: MotionProfile,
                   start: tuple[float, float, float] = HOME_POSE, start_label: str = "the stand's home",
                   end: tuple[float, float, float] | None = None, end_label: str = "") -> str:
    """The sequence's poses in travel order, as a sequence file's TOML text (the same poses, the same purpose).

    With ``end`` (the next sequence's first pose) the move there counts as the path's last.
    """
    poses = [pose_tuple(p) for p in sequence.poses]
    order = travel_order(profile, poses, start, end)
    tail = [end] if end is not None else []
    before = profile.path_s(poses + tail, start)
    after = profile.path_s([poses[k] for k in order] + tail, start)
    to = f", to {end_label}" if end is not None else ""
    notes = [f"made by: rig sequences order {sequence.name}, from {start_label}{to}",
             f"modelled motion time {before:.1f} s in the original order, {after:.1f} s in this one{to}"]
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
