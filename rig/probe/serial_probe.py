"""A probe on a serial line (or socket://) speaking the protocol its format file describes.

The format (rig.probe.probe_format) says how the probe is identified, what a data line is, and
whether frames come on request (``$S,n`` in the default rig-sentences format) or stream without
being asked. Either way ``sample(n)`` keeps only good frames: a checksum failure, a line that
matches neither the frame nor a reply, or a missing frame (timeout) is counted under ``rejected``
and never averaged in; a reply that arrives between data lines (``SN=...``) is skipped.

Request mode: frames lost that way are asked for again, up to ``rounds`` requests, so a noisy line
costs time, not accuracy. Stream mode: what arrived before the call (frames of the move the stand
just finished) is discarded, and the first line after that too, since the discard may have cut it;
then the next n good frames are the sample. A frame counts only when it is a whole line that the
pattern matches, so a line cut at a buffer boundary (or by a UART overrun) is rejected, not read.
"""

from __future__ import annotations

import time

from rig.errors import InvalidInput
from rig.probe.base import DRIFT_LIMIT_G, SPREAD_LIMIT_G, Probe, ProbeIdentity, ProbeSample, summarise
from rig.probe.probe_format import ACCEL, RATE_RANGE_HZ, Parsed, ProbeFormat, load_probe_format
from rig.transport.errors import DeviceError, DeviceTimeout, LinkLost
from rig.transport.serial_line import SerialLine

NOMINAL_RATE_HZ = 100.0
#: Lines kept by ``trace`` (rig probe read --raw): enough for the first hour with a new probe.
TRACE_LIMIT = 10_000
#: The Parsed kind of the line read and dropped after a discard.
SKIPPED = Parsed("skipped", detail="first line after discarding the backlog: may be cut, not used")


class SerialProbe(Probe):
    def __init__(self, name: str, line: SerialLine, rounds: int = 3, spread_limit_g: float = SPREAD_LIMIT_G,
                 drift_limit_g: float = DRIFT_LIMIT_G, probe_format: ProbeFormat | None = None):
        self.name = name
        self.line = line
        self.rounds = rounds
        self.spread_limit_g = spread_limit_g
        self.drift_limit_g = drift_limit_g
        self.format = probe_format or load_probe_format()
        self._identity: ProbeIdentity | None = None
        self._started = False
        #: When a list, every line sent (">", text, None) and received ("<", text, Parsed) is appended.
        self.trace: list | None = None

    # ---- the line -------------------------------------------------------------------------------------
    def _send(self, text: str) -> None:
        if self.trace is not None and len(self.trace) < TRACE_LIMIT:
            self.trace.append((">", text, None))
        self.line.write_line(text)

    def _next(self, timeout_s: float, channels) -> Parsed:
        try:
            text = self.line.read_line(timeout_s)
        except DeviceTimeout as error:  # the trace shows what did arrive: often a line end other than the format's
            if self.trace is not None and len(self.trace) < TRACE_LIMIT:
                self.trace.append(("!", str(error), None))
            raise
        parsed = self.format.parse(text, channels)
        if self.trace is not None and len(self.trace) < TRACE_LIMIT:
            self.trace.append(("<", text, parsed))
        return parsed

    def _start(self) -> None:
        """The format's start command, once per connection (a probe that streams only when told to)."""
        if self.format.start_command and not self._started:
            self._send(self.format.command(self.format.start_command))
            self._started = True

    def _drop(self) -> None:
        self.line.drop()
        self._started = False

    @property
    def _label(self) -> str:
        """The identify command as a short name for messages: ``$ID`` -> ``ID``, ``SN?`` -> ``SN``."""
        return self.format.identify_command.strip(" $?!#*.:;") or "identify"

    # ---- identify ---------------------------------------------------------------------------------------
    def identify(self, tries: int = 3) -> ProbeIdentity:
        """Send the identify command; the first reply that matches gives serial, firmware, channels (and rate).

        Data lines streaming meanwhile are skipped; a try lasts the line's timeout."""
        fmt = self.format
        problem = "no reply"
        for _ in range(tries):
            try:
                with self.line.lock:
                    self._start()
                    self._send(fmt.command(fmt.identify_command))
                    deadline = time.monotonic() + self.line.timeout_s
                    while time.monotonic() < deadline:
                        parsed = self._next(max(0.01, deadline - time.monotonic()), None)
                        if parsed.kind == "identify":
                            self._identity = self._identity_from(parsed.groups)
                            return self._identity
                        if parsed.kind == "error":
                            message = parsed.groups.get("message", "")
                            raise DeviceError(self.name, f"probe refused {self._label}: {message}")
                        if parsed.kind == "rejected":
                            problem = parsed.detail
            except DeviceTimeout as error:
                problem = str(error)
            except LinkLost as error:
                problem = str(error)
                self._drop()
        raise DeviceTimeout(self.name, f"{self._label} request: {problem} ({tries} tries on {self.line.url})")

    def _identity_from(self, groups: dict) -> ProbeIdentity:
        fmt = self.format
        serial = groups.get("serial", "").strip()
        if not serial:
            raise DeviceError(self.name, f"the identity reply gives no serial ({fmt.source}: identify.reply)")
        if "channels" in groups:
            channels = [c.strip() for c in groups["channels"].split(fmt.channels_separator) if c.strip()]
        else:
            channels = list(fmt.channels)
        missing = [c for c in ACCEL if c not in channels]
        if missing or len(set(channels)) != len(channels):
            raise DeviceError(self.name, f"the probe announces channels {', '.join(channels) or 'none'}: the error "
                                         "model needs ax, ay, az, each once")
        rate = _sample_rate_hz(self.name, groups["rate_hz"]) if groups.get("rate_hz") else None
        return ProbeIdentity(serial, groups.get("firmware", ""), channels, rate)

    # ---- sample -----------------------------------------------------------------------------------------
    def sample(self, count: int) -> ProbeSample:
        if count < 1:
            raise InvalidInput(f"sample count must be at least 1, not {count}")
        identity = self._identity or self.identify()
        channel_names = identity.channels
        rate_hz = identity.sample_rate_hz or self.format.rate_hz or NOMINAL_RATE_HZ
        frame_timeout_s = max(0.1, 20.0 / rate_hz, self.line.timeout_s / 2)
        rows: list[list[float]] = []
        rejected = {"checksum": 0, "malformed": 0, "timeout": 0}
        lost_link: LinkLost | None = None
        streaming = self.format.mode == "stream"
        with self.line.lock:
            for round_ in range(self.rounds):
                missing = count - len(rows)
                if missing <= 0:
                    break
                try:
                    if streaming:
                        self._collect(missing, channel_names, frame_timeout_s, rows, rejected,
                                      fresh=round_ == 0 or lost_link is not None)
                    else:
                        self._burst(min(missing, self.format.max_count), channel_names, frame_timeout_s, rows,
                                    rejected)
                    lost_link = None
                except LinkLost as error:
                    lost_link = error
                    self._drop()
        if len(rows) < count:
            tally = ", ".join(f"{k} {v}" for k, v in rejected.items())
            if lost_link is not None and not rows:
                raise LinkLost(self.name, f"sampling stopped: {lost_link}")
            rounds = f"{self.rounds} requests" if not streaming else f"{self.rounds} tries of the stream"
            raise DeviceTimeout(self.name, f"got {len(rows)} of {count} good readings in {rounds} "
                                           f"(rejected: {tally})")
        return summarise(channel_names, rows, rejected, self.spread_limit_g, self.drift_limit_g)

    def _burst(self, missing: int, channel_names, frame_timeout_s: float, rows, rejected) -> None:
        """One request for ``missing`` frames: read until the end line or a frame timeout, keeping the good ones.

        Every line that is not a reply fills one of the frames asked for, good or not."""
        self._start()
        self._send(self.format.command(self.format.request_command, n=missing))
        received = 0
        while True:
            try:
                parsed = self._next(frame_timeout_s, channel_names)
            except DeviceTimeout:
                rejected["timeout"] += max(0, missing - received)
                return
            if parsed.kind == "end":
                rejected["timeout"] += max(0, missing - received)
                return
            if parsed.kind == "error":
                raise DeviceError(self.name, f"probe refused sampling: {parsed.groups.get('message', '')}")
            if parsed.kind == "identify":
                continue
            received += 1
            if parsed.kind == "rejected":
                rejected[parsed.reason] += 1
                continue
            rows.append(list(parsed.values))
            if received >= missing:
                self._read_end(frame_timeout_s, channel_names)
                return

    def _read_end(self, timeout_s: float, channel_names) -> None:
        """Consume the end line that follows the last frame, so the next request starts clean."""
        try:
            self._next(timeout_s, channel_names)
        except DeviceTimeout:
            pass

    def _collect(self, missing: int, channel_names, frame_timeout_s: float, rows, rejected, fresh: bool) -> None:
        """Take the next ``missing`` good frames of a stream; ``fresh``: discard the backlog first.

        Ends when they are in, or when no good frame came for a frame timeout (a stream of garbage or of
        replies cannot hold it longer), counting the frames still missing as timeouts."""
        if fresh:
            self._start()
            self.line.discard_input()
            try:
                self.line.read_line(frame_timeout_s)
                if self.trace is not None and len(self.trace) < TRACE_LIMIT:
                    self.trace.append(("<", "", SKIPPED))
            except DeviceTimeout:
                rejected["timeout"] += missing
                return
        last_good = time.monotonic()
        got = 0
        while got < missing:
            remaining = last_good + frame_timeout_s - time.monotonic()
            if remaining <= 0:
                rejected["timeout"] += missing - got
                return
            try:
                parsed = self._next(remaining, channel_names)
            except DeviceTimeout:
                rejected["timeout"] += missing - got
                return
            if parsed.kind == "frame":
                rows.append(list(parsed.values))
                got += 1
                last_good = time.monotonic()
            elif parsed.kind == "rejected":
                rejected[parsed.reason] += 1

    def close(self) -> None:
        if self._started and self.format.stop_command:
            try:
                self.line.write_line(self.format.command(self.format.stop_command))
            except DeviceError:
                pass
        self._started = False
        self.line.close()

    def __repr__(self) -> str:
        return f"SerialProbe({self.name!r}, {self.line.url}, format {self.format.name!r})"


#: Sample rates a probe may announce; outside them the per-frame timeout would be absurd.
SAMPLE_RATE_RANGE_HZ = RATE_RANGE_HZ


def _sample_rate_hz(device: str, text: str) -> float:
    """The rate field of an identity reply, refused as a DeviceError unless a sane positive number."""
    try:
        rate = float(text)
    except ValueError:
        raise DeviceError(device, f"identity frame gives sample rate {text!r}, not a number") from None
    low, high = SAMPLE_RATE_RANGE_HZ
    if not low <= rate <= high:  # also refuses NaN and infinities
        raise DeviceError(device, f"identity frame gives sample rate {text} Hz, outside {low:g}..{high:g} Hz")
    return rate
