"""What a run may be told: three kinds of option, three types, composed here.

- the calibration's (rig.calibration.procedure.CalibrationOptions: model, G0, outlier rule, field reference,
  decision rule), what the fit, the verification and the decision are told;
- the sequencer's knobs (rig.plans.sequencer_options.SequencerOptions: verification, samples, dwell, settling,
  timeouts, retries, adaptive sampling, release), what a procedure fixes besides;
- the line's (LineOptions: the simulated line's clock and the probe's model), set by the station or the
  simulator, never by a procedure.

Options are stored with the run (runs.options, JSON, one flat object of all three kinds' names), so a
resumed run behaves exactly as it started, and the certificate can state them.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

from rig.calibration.procedure import CalibrationOptions, check_option_types
from rig.errors import InvalidInput
from rig.plans.sequencer_options import SequencerOptions, calibration_and_sequencer, fixable_names


@dataclass(frozen=True)
class LineOptions:
    """The line's own: what a station or the simulator sets, never a procedure."""

    time_scale: float = 1.0  # divides the runner's own waits (settle, retry): for simulated stands
    probe_model: str = ""

    def __post_init__(self):
        check_option_types(self)
        if not self.time_scale > 0:
            raise InvalidInput(f"option time_scale must be positive, not {self.time_scale!r}")

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]


@dataclass(frozen=True)
class RunOptions:
    calibration: CalibrationOptions = field(default_factory=CalibrationOptions)
    sequencer: SequencerOptions = field(default_factory=SequencerOptions)
    line: LineOptions = field(default_factory=LineOptions)

    @classmethod
    def option_names(cls) -> list[str]:
        """Every name a run's options object may hold: the calibration's, the sequencer's and the line's."""
        return [*fixable_names(), *LineOptions.names()]

    @classmethod
    def from_dict(cls, data: dict | None) -> "RunOptions":
        data = dict(data or {})
        known = set(cls.option_names())
        unknown = sorted(set(data) - known)
        if unknown:
            raise InvalidInput(f"unknown run option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        line = {name: data.pop(name) for name in LineOptions.names() if name in data}
        calibration, sequencer = calibration_and_sequencer(data)
        return cls(calibration=calibration, sequencer=sequencer, line=LineOptions(**line))

    def to_dict(self) -> dict:
        return {**self.calibration.to_dict(), **self.sequencer.to_dict(),
                **{name: getattr(self.line, name) for name in LineOptions.names()}}

    def scaled(self, seconds: float) -> float:
        """One of the runner's own waits on this line's clock."""
        return seconds / self.line.time_scale
