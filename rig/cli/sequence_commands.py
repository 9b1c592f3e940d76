"""`rig sequences design|order|time`: pose sets for one's own stand (rig.plans.design, rig.runner.plan).

    rig sequences design --model yan2017 --poses N [--criterion i|d] [--seed S] [--inclination-range A B] -o FILE.toml
    rig sequences order NAME|FILE [--after NAME|FILE] [--before NAME|FILE] [--stations FILE --stand ID] -o FILE.toml
    rig sequences time NAME|FILE... [--stations FILE --stand ID] [--option NAME=VALUE ...]

The stand's speeds and accelerations are its stations entry's ``motion`` table (docs/stations.md), or
the TX-3S class defaults the simulator uses.
"""

from __future__ import annotations

import os
from pathlib import Path

from rig.plans import sequences
from rig.cli.errors import CommandError
from rig.runner.options import RunOptions
from rig.runner.plan import expected_samples, pose_times
from rig.calibration.design import CRITERIA
from rig.plans.design import design_sequence, name_for, order_sequence, pose_tuple
from rig.stand.motion import DEFAULT_PROFILE, HOME_POSE, MotionProfile


def add_arguments(parser) -> None:
    """The design/order/time options of the `rig sequences` group."""
    parser.add_argument("--model", default="yan2017", help="design: the error model the poses are for")
    parser.add_argument("--poses", type=int, default=None, help="design: how many poses")
    parser.add_argument("--criterion", choices=list(CRITERIA), default="i",
                        help="design: i, I-optimal for the angle errors over the sphere (default); d, D-optimal")
    parser.add_argument("--seed", type=int, default=1, help="design: seed of the exchange's random starts")
    parser.add_argument("--inclination-range", type=float, nargs=2, default=(-90.0, 90.0), metavar=("A", "B"),
                        help="design: the inclinations the stand may take, degrees (default -90 90)")
    parser.add_argument("-o", "--output", default=None, metavar="FILE.toml",
                        help="design, order: the sequence file to write (its name is FILE)")
    parser.add_argument("--after", default=None, metavar="NAME|FILE",
                        help="order: start where this sequence ends (a verification ordered after its calibration)")
    parser.add_argument("--before", default=None, metavar="NAME|FILE",
                        help="order: end with the move to this sequence's first pose (a calibration before its "
                             "verification)")
    parser.add_argument("--stations", default=os.environ.get("RIG_STATIONS"), metavar="FILE",
                        help="order, time: the stations file that gives --stand's speeds (default $RIG_STATIONS)")
    parser.add_argument("--stand", default=None, metavar="ID", help="order, time: the stand whose motion to use")
    parser.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                        help="time: a run option the time depends on (dwell_s, samples_per_pose, adaptive_sampling...)")


def motion_profile(args) -> tuple[MotionProfile, str]:
    """The stand's profile and a label for it."""
    if not args.stand:
        return DEFAULT_PROFILE, "TX-3S defaults"
    if not args.stations:
        raise CommandError(f"--stand {args.stand} needs --stations FILE (or $RIG_STATIONS) that describes it")
    from rig.runner.stations import load_stations  # the drivers are not needed to design or time a sequence

    stations = {station.id: station for station in load_stations(args.stations)}
    if args.stand not in stations:
        raise CommandError(f"{args.stations} has no stand {args.stand!r}; its stands: {', '.join(stations)}")
    return stations[args.stand].motion_profile(), f"stand {args.stand}"


def _write(text: str, output: str) -> None:
    path = Path(output)
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as error:
        raise CommandError(f"cannot write {output}: {error.strerror or error}") from None


def run_design(args) -> int:
    if args.poses is None or not args.output:
        raise CommandError("design needs --poses N and -o FILE.toml, e.g. rig sequences design --model yan2017 "
                           "--poses 24 -o my-24.toml")
    name = name_for(args.output)
    low, high = args.inclination_range
    text = design_sequence(name, args.model, args.poses, args.seed, (low, high), args.criterion)
    _write(text, args.output)
    designed = sequences.parse(text.encode(), args.output)
    print(f"wrote {args.output}: {len(designed.poses)} poses, {CRITERIA[args.criterion]} for {args.model}; "
          f"next: rig sequences order {args.output} -o {args.output}")
    return 0


def run_order(args) -> int:
    if len(args.name) != 1 or not args.output:
        raise CommandError("order needs one sequence and -o FILE.toml, e.g. rig sequences order yan2017-36 "
                           "-o yan2017-36-travel.toml")
    sequence = sequences.load(args.name[0])
    profile, label = motion_profile(args)
    start, start_label = HOME_POSE, "the stand's home"
    if args.after:
        before = sequences.load(args.after)
        start, start_label = pose_tuple(before.poses[-1]), f"the last pose of {before.name}"
    end, end_label, tail = None, "", []
    if args.before:
        after = sequences.load(args.before)
        end, end_label = pose_tuple(after.poses[0]), f"the first pose of {after.name}"
        tail = [end]
    text = order_sequence(sequence, name_for(args.output), profile, start, f"{start_label} ({label})", end, end_label)
    ordered = sequences.parse(text.encode(), args.output)
    was = profile.path_s([pose_tuple(p) for p in sequence.poses] + tail, start)
    now = profile.path_s([pose_tuple(p) for p in ordered.poses] + tail, start)
    _write(text, args.output)
    print(f"wrote {args.output}: {len(ordered.poses)} poses; modelled motion {was:.1f} s -> {now:.1f} s ({label})")
    return 0


def run_time(args, options: dict) -> int:
    if not args.name:
        raise CommandError("time needs one or more sequences, e.g. rig sequences time yan2017-36 verify-production")
    run_options = RunOptions.from_dict(options)
    knobs = run_options.sequencer
    profile, label = motion_profile(args)
    loaded = [sequences.load(name) for name in args.name]
    print(f"modelled stand time ({label}; dwell {knobs.dwell_s:g} s, {expected_samples(run_options)} readings "
          f"a pose{' (adaptive)' if knobs.adaptive_sampling else ''}); each sequence starts where the one "
          "before it ends, as in one run")
    header = f"{'sequence':<24} {'poses':>5} {'motion_s':>9} {'dwell_s':>8} {'settle_s':>9} {'sampling_s':>11} {'total_s':>8}"
    print(header)
    totals = [0, 0.0, 0.0, 0.0, 0.0, 0.0]
    start = HOME_POSE
    for sequence in loaded:
        times = pose_times(list(sequence.poses), run_options, profile, start)
        row = [len(times), sum(t.motion_s for t in times), sum(t.dwell_s for t in times),
               sum(t.settle_s for t in times), sum(t.sampling_s for t in times), sum(t.total_s for t in times)]
        totals = [a + b for a, b in zip(totals, row)]
        print(f"{sequence.name:<24} {row[0]:>5} {row[1]:>9.1f} {row[2]:>8.1f} {row[3]:>9.1f} {row[4]:>11.1f} "
              f"{row[5]:>8.1f}")
        start = pose_tuple(sequence.poses[-1])
    if len(loaded) > 1:
        print(f"{'total':<24} {totals[0]:>5} {totals[1]:>9.1f} {totals[2]:>8.1f} {totals[3]:>9.1f} {totals[4]:>11.1f} "
              f"{totals[5]:>8.1f}")
    return 0
