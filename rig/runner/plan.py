"""A run's plan: the poses to measure, in order, derived from its stored sequence names and options.

Pose indices are 0-based and run on from the calibration poses into the verification poses, so
one `next_pose_index` in the journal says where any run, in any phase, goes on after a crash.

A plan also has a cost: `pose_times` is each pose's modelled stand time (the one motion model of
rig.stand.motion, plus dwell and sampling), which `rig sequences time` tabulates and `remaining_s`
turns into a run's time left, corrected by the run's own measured pose times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rig.plans import sequences
from rig.calibration.simprobe import SAMPLE_NOISE_G
from rig.probe.serial_probe import NOMINAL_RATE_HZ
from rig.runner.options import RunOptions
from rig.plans.sequences import Pose, Sequence, SequenceError
from rig.stand.motion import DEFAULT_PROFILE, HOME_POSE, MotionProfile


@dataclass(frozen=True)
class PlannedPose:
    index: int
    phase: str  # "calibration" or the name of a verification sequence
    pose: Pose


@dataclass(frozen=True)
class RunPlan:
    calibration: Sequence
    verifications: tuple[Sequence, ...]
    poses: tuple[PlannedPose, ...]

    @classmethod
    def make(cls, sequence_name: str, options: RunOptions, expected_sha256: str | None = None) -> "RunPlan":
        calibration = sequences.load(sequence_name)
        if calibration.purpose != "calibration":
            raise SequenceError(f"{sequence_name} is a {calibration.purpose} sequence; start a run with a calibration "
                                "sequence such as yan2017-36")
        if expected_sha256 and calibration.sha256 != expected_sha256:
            raise SequenceError(
                f"sequence {sequence_name} has changed since the run started (sha256 {calibration.sha256[:12]}… "
                f"is not {expected_sha256[:12]}…); restore that file or start a new run"
            )
        verifications = tuple(sequences.load(name) for name in options.sequencer.verification_sequences())
        planned = [PlannedPose(i, "calibration", pose) for i, pose in enumerate(calibration.poses)]
        for verification in verifications:
            start = len(planned)
            planned += [PlannedPose(start + i, verification.name, pose) for i, pose in enumerate(verification.poses)]
        return cls(calibration, verifications, tuple(planned))

    @property
    def calibration_count(self) -> int:
        return len(self.calibration.poses)

    def indices_of(self, phase: str) -> list[int]:
        return [p.index for p in self.poses if p.phase == phase]


# ----- time: what a plan costs on a stand, and what is left of it ---------------------------------------------
#: The probe's rate when it does not say (the simulated probe's nominal rate; rig.probe.serial_probe).
NOMINAL_PROBE_RATE_HZ = NOMINAL_RATE_HZ
#: An SCA100T class probe's per-sample noise, g: what adaptive sampling's expected count assumes.
NOMINAL_PROBE_NOISE_G = SAMPLE_NOISE_G


@dataclass(frozen=True)
class PoseTime:
    """The modelled stand seconds of one pose (sim seconds on a simulated stand, real ones on a real stand)."""

    motion_s: float  # the slowest axis' trapezoidal travel from the previous pose
    dwell_s: float  # held in position before sampling
    settle_s: float  # the overshoot decaying into the in-position window
    sampling_s: float  # the readings averaged, at the probe's rate

    @property
    def total_s(self) -> float:
        return self.motion_s + self.dwell_s + self.settle_s + self.sampling_s


#: Adaptive sampling asks for this many times the readings its target needs at the noise seen so far, so
#: that a noise estimate a little low does not cost a second request to the probe.
ADAPTIVE_MARGIN = 1.2


def adaptive_count(options: RunOptions, noise: float) -> int:
    """Readings whose mean reaches the target at this per-reading noise (in the probe's unit), with the margin,
    between samples_min and samples_max: n = ⌈margin·(σ/target)²⌉ from σ/√n ≤ target."""
    target = options.sequencer.sampling_target_g * options.calibration.g0
    needed = math.ceil(ADAPTIVE_MARGIN * (noise / target) ** 2)
    return min(options.sequencer.samples_max, max(options.sequencer.samples_min, needed))


def expected_samples(options: RunOptions, noise_g: float = NOMINAL_PROBE_NOISE_G) -> int:
    """Readings a pose takes: samples_per_pose, or with adaptive sampling those its target needs for this noise."""
    if not options.sequencer.adaptive_sampling:
        return options.sequencer.samples_per_pose
    return adaptive_count(options, noise_g * options.calibration.g0)


def pose_times(poses: list[Pose], options: RunOptions, profile: MotionProfile = DEFAULT_PROFILE,
               start: tuple[float, float, float] = HOME_POSE, rate_hz: float = NOMINAL_PROBE_RATE_HZ) -> list[PoseTime]:
    """Each pose's modelled stand time, visiting ``poses`` in order from ``start`` (the one motion model)."""
    sampling_s = expected_samples(options) / rate_hz
    times, here = [], tuple(start)
    for pose in poses:
        target = (pose.inclination_deg, pose.toolface_deg, pose.azimuth_deg)
        move = profile.move(here, target)
        times.append(PoseTime(move.travel_s, options.sequencer.dwell_s, move.settle_s, sampling_s))
        here = target
    return times


def remaining_s(plan: RunPlan, options: RunOptions, next_index: int, measured_s: dict[int, float],
                elapsed_in_pose_s: float = 0.0, profile: MotionProfile = DEFAULT_PROFILE) -> float:
    """Wall seconds left of a run: the model's time of the poses from ``next_index`` on, corrected by this run.

    The model (pose_times: motion by each axis' speed and acceleration, dwell, settle, sampling; all
    divided by the time scale, as a simulated stand's clock and the runner's waits are) is scaled by the
    ratio of this run's measured pose times (``measured_s``: pose index → wall seconds from the move
    command to the committed reading) to the model's times of the same poses: what the model does not
    know (the probe's real rate, the wire, polling, the journal) shows in that ratio. The pose under
    way counts with what is left of it (``elapsed_in_pose_s`` since it began).
    """
    modelled = [t.total_s / options.line.time_scale for t in pose_times([p.pose for p in plan.poses], options, profile)]
    done = [(modelled[i], seconds) for i, seconds in measured_s.items() if 0 <= i < len(modelled) and seconds > 0]
    model_done = sum(m for m, _ in done)
    ratio = sum(s for _, s in done) / model_done if model_done > 0 else 1.0
    left = [ratio * m for m in modelled[next_index:]]
    if left:
        left[0] = max(0.0, left[0] - max(0.0, elapsed_in_pose_s))
    return float(sum(left))
