"""What one `rig serve` process is configured with: where the data is and where the stands are."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class ServerSettings:
    """Settings of one server process (the CLI fills them from its options).

    simulate: number of simulated stands started in this process (0: take stands from stations_file).
    time_scale: simulated seconds per wall second; also passed to each run, so the runner's own waits
    shrink with the simulator's clock.
    """

    db_path: Path | None = None
    simulate: int = 0
    time_scale: float = 1.0
    stations_file: Path | None = None
    seed: int = 1
    #: Wire protocols of the simulated stands, cycled over them: modbus_tcp, modbus_rtu, ascii.
    sim_protocols: tuple[str, ...] = ("modbus_tcp",)
    #: With simulate: the probe format the simulated probes speak, as their probe URLs' format= names it (a
    #: file's absolute path or a shipped name; rig.runner.stations.checked_probe_format); None: rig-sentences.
    probe_format: str | None = None
    #: Largest request body accepted, bytes; a larger one is refused with 413 before it is read whole.
    max_body_bytes: int = 1024 * 1024
    #: Failed sign-ins allowed per user name, and per client address, in login_window_s.
    login_max_failures_per_name: int = 5
    login_max_failures_per_address: int = 20
    login_window_s: float = 60.0
    #: A browser session's lifetime; the cookie and its server-side token expire together.
    session_max_age_s: int = 12 * 3600
    #: Set the cookie's Secure flag (`rig serve --secure-cookies`, behind HTTPS); off for http://127.0.0.1
    #: on the line PC.
    secure_cookies: bool = False
    #: Addresses (or networks) of reverse proxies whose X-Forwarded-For / X-Forwarded-Proto are believed
    #: (`rig serve --forwarded-allow-ips`); empty: nobody's, the peer address is the client's.
    forwarded_allow_ips: tuple[str, ...] = ()
    #: A request's headers, and then its body, must each arrive within this many seconds, else 408
    #: (`rig serve --request-timeout-s`).
    request_timeout_s: float = 30.0
    resume_unfinished: bool = True
