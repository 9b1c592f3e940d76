"""Exploration (issue 16's tail): a motion-aware I-optimal design, scored on the selection probes only.

A design of N poses is chosen by exchange for J = I/I₀ + λ·T/T₀: I the I criterion of rig.calibration.design
(Σⱼ tr(Wⱼ·Mⱼ⁻¹), the angle-error variance over the sphere), T the modelled motion time of the poses in
travel order from the stand's home to the first pose of verify-fast (rig.stand.motion, the order of
rig.plans.design), I₀ and T₀ those of the start (the I-optimal design of N poses). A candidate in place of
pose i is timed by taking i out of the current path and putting the candidate in at its cheapest place
(every candidate at once from the move matrix), the path re-ordered by travel_order after each pass. So
with λ > 0 more poses fit in the same stand time by sitting closer together along the path.

Each (N, λ) is then ordered, timed by the run plan (throughput.modelled) and its tail counted on the
selection probes (seeds from 5001, throughput.SELECTION_PROBE_SEED), never on the table's probes.

    .venv/bin/python benchmarks/motion_design.py --poses 36 40 44 --lam 0.5 1 2 --probes 500 --limit 0.11

What it found (2026-12-15; selection probes, 500 × 10 calibrations, above 0.11° as the steadier count of the
tail, the sweeps read against the commanded angles, as throughput.py then did): yan2017-fast-30 (N 30, λ 0) 94.5 s by the model, 13 above 0.11°, worst 0.118°; λ = 1 cuts its motion
from 75.9 to 57.9 s for 2 % more rms angle error, so more poses fit: N 36 λ 0.5..3 80-83 s, 20-55 above;
N 40 λ 0.5..3 86-96 s, 12-17; N 44 λ 0.5 98.1 s, 7; λ 1 91.2 s, 10; λ 2..3 87 s, 16-18; N 48 λ 0.5 99.6 s, 9;
every one of them worst 0.120..0.136°. The criterion falls (rms 0.00329 → 0.00278 °/100 µg at N 44) but the
tail barely follows: the benchmark's unmodelled cross-axis term aliases into the fit as a bias that the I
criterion (a variance) does not see, and it is about as large. N 44 λ 1, the best within the stand-time
budget, in one full `throughput.py --probes 100` run: 0.440 × default by the model, 0.453 measured, Fig. 4
0.963 / 0.901, U 0.993 / 0.913, but 1 of 1000 above 0.12° (0.123°); the second set 1 of 1000 (0.124°), the
selection set 1 of 5000. Not all targets, so not shipped.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import throughput as tp  # noqa: E402
from rig.calibration import design as dz  # noqa: E402
from rig.calibration.models import get_model  # noqa: E402
from rig.plans import sequences  # noqa: E402
from rig.plans.design import move_matrix_s, order_sequence, pose_tuple, sequence_toml, travel_order  # noqa: E402
from rig.stand.motion import DEFAULT_PROFILE, HOME_POSE  # noqa: E402


def path_time(moves: np.ndarray, path: list[int], home: int, end: int) -> float:
    full = [home, *path, end]
    return float(sum(moves[a, b] for a, b in zip(full, full[1:])))


def motion_aware(poses: int, lam: float, seed: int = 1, max_passes: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """The poses (grid angles, in travel order before verify-fast) minimising I/I₀ + λ·T/T₀ by exchange."""
    model = get_model("yan2017")
    start = dz.i_optimal(model, poses, seed)
    inc, tf, scaled, weights = dz.i_criterion(model)
    verify_first = pose_tuple(sequences.load("verify-fast").poses[0])
    points = [(float(a), float(b), 0.0) for a, b in zip(inc, tf)]

    def ordered(chosen) -> list[int]:
        order = travel_order(DEFAULT_PROFILE, [points[k] for k in chosen], HOME_POSE, verify_first)
        return [int(chosen[k]) for k in order]

    moves = move_matrix_s(DEFAULT_PROFILE, points, HOME_POSE, verify_first)  # 0 home, 1..n candidates, n+1 end
    moves = np.roll(np.roll(moves, -1, 0), -1, 1)  # candidates 0..n-1, then the end at n, home at n+1
    home, end = len(points) + 1, len(points)
    path = ordered(dz.candidate_indices(inc, tf, start.inclination_deg, start.toolface_deg))
    i0 = dz.i_value(scaled, weights, np.array(path))
    t0 = path_time(moves, path, home, end)
    score = 1.0 + lam
    for _ in range(max_passes):
        improved = False
        for position in range(len(path)):
            values = dz.swap_i_values(scaled, weights, np.array(path), position)
            full = [home, *path, end]
            a, b, c = full[position], full[position + 1], full[position + 2]
            without = path_time(moves, path, home, end) - moves[a, b] - moves[b, c] + moves[a, c]
            rest = [home, *path[:position], *path[position + 1:], end]
            edges_a, edges_b = np.array(rest[:-1]), np.array(rest[1:])
            added = moves[:len(points), edges_a] + moves[:len(points), edges_b] - moves[edges_a, edges_b][None]
            scores = values / i0 + lam * (without + added.min(axis=1)) / t0
            k = int(np.argmin(scores))
            if scores[k] < score * (1 - 1e-9) and k != path[position]:
                j = int(np.argmin(added[k]))  # the cheapest place for it in the path without point i
                path = [*rest[1:j + 1], k, *rest[j + 1:-1]]
                score = float(scores[k])
                improved = True
        path = ordered(path)
        score = dz.i_value(scaled, weights, np.array(path)) / i0 + lam * path_time(moves, path, home, end) / t0
        if not improved:
            break
    chosen = np.array(path)
    return inc[chosen], tf[chosen]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--poses", type=int, nargs="+", default=[30])
    parser.add_argument("--lam", type=float, nargs="+", default=[0.0])
    parser.add_argument("--probes", type=int, default=100, help="selection probes (seeds from 5001)")
    parser.add_argument("--limit", type=float, default=tp.WORST_LIMIT_DEG,
                        help="count the calibrations above this, degrees (a lower one sees the tail on fewer probes)")
    parser.add_argument("--write", help="write the last design, ordered before verify-fast, to this sequence file")
    args = parser.parse_args(argv)
    tp.WORST_LIMIT_DEG = args.limit  # accuracy() reads it when called
    folder = Path(tempfile.mkdtemp(prefix="rig-motion-design-"))
    verify_first = pose_tuple(sequences.load("verify-fast").poses[0])
    model = get_model("yan2017")
    for poses in args.poses:
        for lam in args.lam:
            started = time.monotonic()
            inc, tf = motion_aware(poses, lam)
            name = f"md-{poses}-{lam:g}"
            raw = sequence_toml(name, "motion-aware design", "calibration", "exploration",
                                [(float(a), float(b), 0.0) for a, b in zip(inc, tf)])
            (folder / f"{name}.toml").write_text(raw, encoding="utf-8")
            text = order_sequence(sequences.load(folder / f"{name}.toml"), name, DEFAULT_PROFILE, end=verify_first,
                                  end_label="the first pose of verify-fast")
            (folder / f"{name}.toml").write_text(text, encoding="utf-8")
            os.environ["RIG_SEQUENCES_PATH"] = str(folder)
            config = tp.Config(name, name, "verify-fast", True)
            m = tp.modelled(config)
            acc = tp.accuracy(config, args.probes, folder, tp.SELECTION_PROBE_SEED)
            err = dz.angle_error_deg_per_100ug(model, inc, tf)
            print(f"N {poses} lam {lam:g}: model {m['total_s']:.1f} s (motion {m['motion_s']:.1f}), "
                  f"I-rms {err:.5f}, mean {acc['inclination_deg']:.4f}/{acc['toolface_deg']:.4f}, "
                  f"worst {acc['worst_deg']:.3f}, above {args.limit:g}° {acc['above']} of {args.probes * tp.DRAWS} "
                  f"(against the commanded sweep angles: worst {acc[tp.AS_COMMANDED]['worst_deg']:.3f}, above "
                  f"{acc[tp.AS_COMMANDED]['above']}), "
                  f"U {acc['u_inclination_deg']:.4f}/{acc['u_toolface_deg']:.4f} ({time.monotonic() - started:.0f} s)",
                  flush=True)
            if args.write:
                Path(args.write).write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
