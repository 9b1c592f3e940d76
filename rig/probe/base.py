"""The Probe interface the sequencer codes against, and the statistics of one sample.

A sample is N accepted readings per channel reduced to mean, standard deviation and count, plus a
stationarity verdict (spread and drift of the accelerometer under thresholds), so the runner can
tell a settled probe from one still swinging on the stand without looking at raw readings.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

from rig.calibration.readings import ACCELEROMETER
from rig.transport.errors import DeviceError

#: The accelerometer's channel names, which are its reading's field names (rig.calibration.readings).
ACCEL_CHANNELS = ACCELEROMETER
#: Readings of a settled probe (SCA100T class, 300 µg noise) stay well within these.
SPREAD_LIMIT_G = 0.002
DRIFT_LIMIT_G = 0.0005


class ProbeNotSettled(DeviceError):
    """For the runner's use: the probe's readings were not stationary (the driver never raises it)."""


@dataclass
class ProbeIdentity:
    serial: str
    firmware: str
    channels: list[str]
    sample_rate_hz: float | None = None


@dataclass
class ChannelStats:
    mean: float
    std: float
    count: int


@dataclass
class ProbeSample:
    channels: dict[str, ChannelStats]
    raw: list[list[float]]  # accepted readings, rows in channel order
    rejected: dict[str, int] = field(default_factory=lambda: {"checksum": 0, "malformed": 0, "timeout": 0})
    stationary: bool = True
    spread_g: float = 0.0
    drift_g: float = 0.0

    def accel_mean(self) -> tuple[float, float, float]:
        return tuple(self.channels[c].mean for c in ACCEL_CHANNELS)  # type: ignore[return-value]


def summarise(channel_names: list[str], rows: list[list[float]], rejected: dict[str, int],
              spread_limit_g: float = SPREAD_LIMIT_G, drift_limit_g: float = DRIFT_LIMIT_G) -> ProbeSample:
    """Statistics of accepted readings. Drift: change of the accelerometer mean from the first to the last third."""
    data = np.asarray(rows, dtype=float).reshape(len(rows), len(channel_names))
    count = data.shape[0]
    channels = {name: ChannelStats(float(data[:, i].mean()), float(data[:, i].std(ddof=1)) if count > 1 else 0.0, count)
                for i, name in enumerate(channel_names)}
    accel = data[:, [channel_names.index(c) for c in ACCEL_CHANNELS]]
    spread = float(accel.std(axis=0, ddof=1).max()) if count > 1 else 0.0
    third = max(1, count // 3)
    drift = float(np.abs(accel[-third:].mean(axis=0) - accel[:third].mean(axis=0)).max()) if count > 1 else 0.0
    return ProbeSample(channels, data.tolist(), dict(rejected), spread <= spread_limit_g and drift <= drift_limit_g,
                       spread, drift)


class Probe(abc.ABC):
    """A survey probe on a serial line. Calls block for a bounded time.

    The interface a driver plugin implements too (entry points ``rig.probes``, docs/probe-formats.md):
    ``identify`` reads serial, firmware and channels (ax, ay, az at least); ``sample(n)`` returns n good
    readings reduced by ``summarise``, taken after the call began (a streaming probe drops what it sent
    before: the stand was still moving); ``close`` ends the connection, which the next call reopens.
    DeviceTimeout and LinkLost say "try again later"; any other DeviceError fails the run.
    """

    name: str

    @abc.abstractmethod
    def identify(self) -> ProbeIdentity: ...

    @abc.abstractmethod
    def sample(self, count: int) -> ProbeSample: ...

    @abc.abstractmethod
    def close(self) -> None: ...

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
