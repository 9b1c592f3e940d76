"""A run's plan: the poses to measure, in order, derived from its stored sequence names and options.

Pose indices are 0-based and run on from the calibration poses into the verification poses, so
one `next_pose_index` in the journal says where any run, in any phase, goes on after a crash.
"""

from __future__ import annotations

from dataclasses import dataclass

from rig import sequences
from rig.runner.options import RunOptions
from rig.sequences import Pose, Sequence, SequenceError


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
        verifications = tuple(sequences.load(name) for name in options.verification_sequences())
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
