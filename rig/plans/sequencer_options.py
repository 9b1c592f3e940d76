"""The sequencer's knobs: what a procedure fixes beyond the calibration's own options (the verification
sequences, samples, dwell, settling, timeouts, retries, adaptive sampling, the release rule).

They live with the procedures because they are the content of a procedure file's knobs: a procedure is
parsed and checked against this type without importing the runner, whose RunOptions composes it with the
calibration's options (rig.calibration.procedure.CalibrationOptions) and the line's (time_scale,
probe_model: the station's or the simulator's, never a procedure's). The names are those of a run's stored
options (runs.options), of `--option name=value` and of the API's `options`: contracts.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from rig.calibration.procedure import CalibrationOptions, check_option_types
from rig.errors import InvalidInput

RELEASES = ("automatic", "qa")


@dataclass(frozen=True)
class SequencerOptions:
    verification: str | tuple[str, ...] = "verify-production"  # verification sequence(s); "" or () for none
    qualification: bool = False  # True: verify over the Fig. 4 sweeps (verify-fig4a + verify-fig4b)
    samples_per_pose: int = 64
    remeasure_outliers: bool = True
    move_timeout_s: float = 120.0
    position_tolerance_deg: float = 0.01
    dwell_s: float = 0.2
    settle_attempts: int = 10  # samples taken before a pose fails as "never settled"
    settle_wait_s: float = 0.5  # pause between two settle attempts
    retry_interval_s: float = 1.0  # while suspended: first wait before asking the devices again
    retry_interval_max_s: float = 10.0
    release: str = "automatic"  # "automatic": the decision rule signs; "qa": the run awaits a QA user's release

    # --- adaptive sampling (throughput): a pose's sampling ends when the standard error of its mean reaches
    # sampling_target_g (in units of G0; a third of an SCA100T class probe's 300 µg sample noise, a fifth of the
    # 0.02° stand pose error's 350 µg), taking at least samples_min and at most samples_max readings;
    # samples_per_pose is used when it is off
    adaptive_sampling: bool = False
    sampling_target_g: float = 100e-6
    samples_min: int = 12
    samples_max: int = 64

    def __post_init__(self):
        check_option_types(self, checked_elsewhere=("verification",))  # a name or a list of names: below
        _check_adaptive_sampling(self)
        if isinstance(self.verification, list):  # JSON gives a list back: keep the options hashable and equal
            object.__setattr__(self, "verification", tuple(self.verification))
        if not isinstance(self.verification, (str, tuple)) or \
                not all(isinstance(name, str) for name in (self.verification if isinstance(self.verification, tuple)
                                                           else [self.verification])):
            raise InvalidInput("verification must be a verification sequence name or a list of them")
        if self.release not in RELEASES:
            raise InvalidInput(f"release must be 'automatic' or 'qa', not {self.release!r}")
        if self.samples_per_pose < 2:
            raise InvalidInput("samples_per_pose must be at least 2 (the spread needs two samples)")
        if not self.move_timeout_s > 0:
            raise InvalidInput(f"option move_timeout_s must be positive, not {self.move_timeout_s!r}")
        if self.settle_attempts < 1:
            raise InvalidInput("settle_attempts must be at least 1")

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    def to_dict(self) -> dict:
        data = {name: getattr(self, name) for name in self.names()}
        if isinstance(self.verification, tuple):
            data["verification"] = list(self.verification)
        return data

    def verification_sequences(self) -> list[str]:
        if self.qualification:
            return ["verify-fig4a", "verify-fig4b"]
        if isinstance(self.verification, tuple):
            return list(self.verification)
        return [self.verification] if self.verification else []


def fixable_names() -> list[str]:
    """Every option a procedure may fix: the calibration's and the sequencer's (flat, as stored)."""
    return [*CalibrationOptions.names(), *SequencerOptions.names()]


def calibration_and_sequencer(data: dict) -> tuple[CalibrationOptions, SequencerOptions]:
    """The two option types from one flat object of their names (a procedure's options, or a run's without
    the line's); each checks its values (ValueError, or TypeError for a name neither has)."""
    calibration_names = set(CalibrationOptions.names())
    return (CalibrationOptions(**{k: v for k, v in data.items() if k in calibration_names}),
            SequencerOptions(**{k: v for k, v in data.items() if k not in calibration_names}))


def _check_adaptive_sampling(options: SequencerOptions) -> None:
    """The adaptive-sampling options make sense together (a floor of at least 6: spread and drift need thirds)."""
    if not options.sampling_target_g > 0:
        raise InvalidInput(f"option sampling_target_g must be a positive number of g, not {options.sampling_target_g!r}")
    if not 6 <= options.samples_min <= options.samples_max:
        raise InvalidInput(f"options samples_min ({options.samples_min!r}) and samples_max ({options.samples_max!r}) "
                         "need 6 <= samples_min <= samples_max")
