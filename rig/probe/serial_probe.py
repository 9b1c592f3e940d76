"""A probe on a serial line (or socket://) speaking the frame protocol of rig.probe.frames.

``sample(n)`` asks for n data frames and keeps only good ones: a checksum failure, a malformed
frame or a missing frame (timeout) is counted under ``rejected`` and never averaged in. Frames
lost that way are asked for again, up to ``rounds`` requests, so a noisy line costs time, not
accuracy.
"""

from __future__ import annotations

import time

from rig.probe import frames
from rig.probe.base import DRIFT_LIMIT_G, SPREAD_LIMIT_G, Probe, ProbeIdentity, ProbeSample, summarise
from rig.transport.errors import DeviceError, DeviceTimeout, LinkLost
from rig.transport.serial_line import SerialLine

NOMINAL_RATE_HZ = 100.0


class SerialProbe(Probe):
    def __init__(self, name: str, line: SerialLine, rounds: int = 3, spread_limit_g: float = SPREAD_LIMIT_G,
                 drift_limit_g: float = DRIFT_LIMIT_G):
        self.name = name
        self.line = line
        self.rounds = rounds
        self.spread_limit_g = spread_limit_g
        self.drift_limit_g = drift_limit_g
        self._identity: ProbeIdentity | None = None

    def _request(self, frame_type: str, *fields, expect: str, tries: int = 3) -> frames.Frame:
        """Send a command frame; return the first reply frame of type ``expect`` (retrying bad replies)."""
        problem = "no reply"
        for _ in range(tries):
            try:
                self.line.write_line(frames.encode(frame_type, *fields))
                deadline = time.monotonic() + self.line.timeout_s
                while time.monotonic() < deadline:
                    frame = frames.decode(self.line.read_line(max(0.01, deadline - time.monotonic())))
                    if frame.type == expect:
                        return frame
                    if frame.type == "ERR":
                        raise DeviceError(self.name, f"probe refused {frame_type}: {','.join(frame.fields)}")
            except frames.FrameError as error:
                problem = str(error)
            except DeviceTimeout as error:
                problem = str(error)
            except LinkLost as error:
                problem = str(error)
                self.line.drop()
        raise DeviceTimeout(self.name, f"{frame_type} request: {problem} ({tries} tries on {self.line.url})")

    def identify(self) -> ProbeIdentity:
        frame = self._request("ID", expect="ID")
        if len(frame.fields) < 3:
            raise DeviceError(self.name, f"identity frame has {len(frame.fields)} fields, expected serial, firmware, channels")
        rate = _sample_rate_hz(self.name, frame.fields[3]) if len(frame.fields) > 3 and frame.fields[3] else None
        self._identity = ProbeIdentity(frame.fields[0], frame.fields[1], frame.fields[2].split(";"), rate)
        return self._identity

    def sample(self, count: int) -> ProbeSample:
        if count < 1:
            raise ValueError(f"sample count must be at least 1, not {count}")
        identity = self._identity or self.identify()
        channel_names = identity.channels
        rate_hz = identity.sample_rate_hz or NOMINAL_RATE_HZ
        frame_timeout_s = max(0.1, 20.0 / rate_hz, self.line.timeout_s / 2)
        rows: list[list[float]] = []
        rejected = {"checksum": 0, "malformed": 0, "timeout": 0}
        lost_link: LinkLost | None = None
        with self.line.lock:
            for _ in range(self.rounds):
                missing = count - len(rows)
                if missing <= 0:
                    break
                try:
                    self._stream(missing, channel_names, frame_timeout_s, rows, rejected)
                    lost_link = None
                except LinkLost as error:
                    lost_link = error
                    self.line.drop()
        if len(rows) < count:
            tally = ", ".join(f"{k} {v}" for k, v in rejected.items())
            if lost_link is not None and not rows:
                raise LinkLost(self.name, f"sampling stopped: {lost_link}")
            raise DeviceTimeout(self.name, f"got {len(rows)} of {count} good readings in {self.rounds} requests "
                                           f"(rejected: {tally})")
        return summarise(channel_names, rows, rejected, self.spread_limit_g, self.drift_limit_g)

    def _stream(self, missing: int, channel_names, frame_timeout_s: float, rows, rejected) -> None:
        """One $S request: read frames until $END or a frame timeout, keeping the good ones."""
        self.line.write_line(frames.encode("S", missing))
        received = 0
        while True:
            try:
                line = self.line.read_line(frame_timeout_s)
            except DeviceTimeout:
                rejected["timeout"] += max(0, missing - received)
                return
            try:
                frame = frames.decode(line)
                if frame.type == "END":
                    rejected["timeout"] += max(0, missing - received)
                    return
                if frame.type == "ERR":
                    raise DeviceError(self.name, f"probe refused sampling: {','.join(frame.fields)}")
                _, values = frames.decode_data(frame, len(channel_names))
            except frames.FrameError as error:
                rejected[error.kind] += 1
                received += 1
                continue
            received += 1
            rows.append(values)
            if received >= missing:
                self._read_end(frame_timeout_s)
                return

    def _read_end(self, timeout_s: float) -> None:
        """Consume the $END that follows the last frame, so the next request starts clean."""
        try:
            self.line.read_line(timeout_s)
        except DeviceTimeout:
            pass

    def close(self) -> None:
        self.line.close()

    def __repr__(self) -> str:
        return f"SerialProbe({self.name!r}, {self.line.url})"


#: Sample rates a probe may announce; outside them the per-frame timeout would be absurd.
SAMPLE_RATE_RANGE_HZ = (0.1, 100_000.0)


def _sample_rate_hz(device: str, text: str) -> float:
    """The rate field of an identity frame, refused as a DeviceError unless a sane positive number."""
    try:
        rate = float(text)
    except ValueError:
        raise DeviceError(device, f"identity frame gives sample rate {text!r}, not a number") from None
    low, high = SAMPLE_RATE_RANGE_HZ
    if not low <= rate <= high:  # also refuses NaN and infinities
        raise DeviceError(device, f"identity frame gives sample rate {text} Hz, outside {low:g}..{high:g} Hz")
    return rate
