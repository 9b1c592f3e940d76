"""What a run may be told: every knob of the sequencer, with units in the names and stated defaults,
and the calibration's own options (rig.calibration.procedure.CalibrationOptions) as one member.

Options are stored with the run (runs.options, JSON, one flat object: the calibration's names beside
the sequencer's), so a resumed run behaves exactly as it started, and the certificate can state them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

from rig.calibration.procedure import CalibrationOptions


@dataclass(frozen=True)
class RunOptions:
    calibration: CalibrationOptions = field(default_factory=CalibrationOptions)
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
    time_scale: float = 1.0  # divides the runner's own waits (settle, retry): for simulated stands
    probe_model: str = ""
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
        _check_adaptive_sampling(self)
        if isinstance(self.verification, list):  # JSON gives a list back: keep the options hashable and equal
            object.__setattr__(self, "verification", tuple(self.verification))
        if not isinstance(self.verification, (str, tuple)) or \
                not all(isinstance(name, str) for name in (self.verification if isinstance(self.verification, tuple)
                                                           else [self.verification])):
            raise ValueError("verification must be a verification sequence name or a list of them")
        if self.release not in ("automatic", "qa"):
            raise ValueError(f"release must be 'automatic' or 'qa', not {self.release!r}")
        if self.samples_per_pose < 2:
            raise ValueError("samples_per_pose must be at least 2 (the spread needs two samples)")
        for name in ("move_timeout_s", "time_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"option {name} must be positive, not {getattr(self, name)!r}")
        if self.settle_attempts < 1:
            raise ValueError("settle_attempts must be at least 1")

    @classmethod
    def option_names(cls) -> list[str]:
        """Every name a run's options object may hold: the calibration's and the sequencer's."""
        return [*CalibrationOptions.names(), *(f.name for f in fields(cls) if f.name != "calibration")]

    @classmethod
    def from_dict(cls, data: dict | None) -> "RunOptions":
        data = dict(data or {})
        known = set(cls.option_names())
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown run option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        calibration = CalibrationOptions(**{name: data.pop(name) for name in CalibrationOptions.names() if name in data})
        return cls(calibration=calibration, **data)

    def to_dict(self) -> dict:
        data = {**self.calibration.to_dict(),
                **{f.name: getattr(self, f.name) for f in fields(self) if f.name != "calibration"}}
        if isinstance(self.verification, tuple):
            data["verification"] = list(self.verification)
        return data

    def verification_sequences(self) -> list[str]:
        if self.qualification:
            return ["verify-fig4a", "verify-fig4b"]
        if isinstance(self.verification, tuple):
            return list(self.verification)
        return [self.verification] if self.verification else []

    def scaled(self, seconds: float) -> float:
        return seconds / self.time_scale


def _check_adaptive_sampling(options: RunOptions) -> None:
    """The adaptive-sampling options make sense together (a floor of at least 6: spread and drift need thirds)."""
    if not options.sampling_target_g > 0:
        raise ValueError(f"option sampling_target_g must be a positive number of g, not {options.sampling_target_g!r}")
    if not 6 <= options.samples_min <= options.samples_max:
        raise ValueError(f"options samples_min ({options.samples_min!r}) and samples_max ({options.samples_max!r}) "
                         "need 6 <= samples_min <= samples_max")
