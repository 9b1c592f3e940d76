"""`rig serve`: the web service (REST API, live events, the browser UI) on uvicorn.

Registered into `rig` through the entry point rig.commands:serve (pyproject.toml), so that rig/ does
not import server/. Users and tokens are managed by rig.cli.user_commands and rig.cli.token_commands.
The options that matter behind a reverse proxy are --forwarded-allow-ips (whose X-Forwarded-For /
X-Forwarded-Proto to believe; by default nobody's, so the audit log and the sign-in limit see the
real peer) and --secure-cookies (the session cookie only over HTTPS); --request-timeout-s closes
requests whose headers or body do not arrive in time (408). docs/security.md says why.
"""

from __future__ import annotations

import ipaddress
import socket
import sys
from contextlib import closing
from pathlib import Path

from rig.cli.audit import audit_cli
from rig.cli.db_commands import permission_warnings
from rig.cli.errors import CommandError
from rig.runner.keyring import default_key_dir
from rig.store import add_user, count_users, open_db, write_transaction

FIRST_ADMIN = "admin"
SIM_PROTOCOLS = ("modbus_tcp", "modbus_rtu", "ascii")


def register(subparsers) -> None:
    serve = subparsers.add_parser("serve", help="run the web service: REST API, live events and the browser UI")
    serve.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    serve.add_argument("--port", type=int, default=8000, help="port (default 8000; 0: a free one)")
    serve.add_argument("--db", default=None, help="database file (default $RIG_DB, else calibrations.db)")
    serve.add_argument("--simulate", type=int, default=0, metavar="N",
                       help="start N simulated stands in this process (instead of --stations)")
    serve.add_argument("--time-scale", type=float, default=1.0,
                       help="simulated seconds per wall second: of --simulate's stands, or of a simulator "
                            "behind --stations; every run's own waits shrink with it (default 1)")
    serve.add_argument("--seed", type=int, default=1, help="seed of the simulated probes (default 1)")
    serve.add_argument("--sim-protocols", default="modbus_tcp", metavar="LIST",
                       help="with --simulate: the stands' wire protocols, comma-separated and cycled over the "
                            "stands: modbus_tcp, modbus_rtu, ascii (default modbus_tcp)")
    serve.add_argument("--probe-format", default=None, metavar="FILE",
                       help="with --simulate: the simulated probes speak this probe format (a shipped name such "
                            "as vendor-c, or a TOML path; it needs a [simulator] table) instead of the project's "
                            "own sentences, and the stands' probe URLs carry ?format= (a stations file names "
                            "each stand's probe_format itself)")
    serve.add_argument("--max-body-kib", type=int, default=1024, metavar="KIB",
                       help="largest request body accepted, KiB (default 1024); larger ones get 413")
    serve.add_argument("--stations", default=None, metavar="FILE", help="the line's stations file (TOML)")
    serve.add_argument("--no-resume", action="store_true", help="do not resume runs a crash left unfinished")
    serve.add_argument("--forwarded-allow-ips", default="", metavar="LIST",
                       help="comma-separated addresses or networks of reverse proxies whose X-Forwarded-For and "
                            "X-Forwarded-Proto headers are believed (default: none; the peer address is the "
                            "client's, in the audit log and the sign-in limit)")
    serve.add_argument("--secure-cookies", action="store_true",
                       help="send the session cookie only over HTTPS (give it behind a TLS proxy)")
    serve.add_argument("--request-timeout-s", type=float, default=30.0, metavar="S",
                       help="a request's headers, and then its body, must each arrive within S seconds, "
                            "else 408 and the connection is closed (default 30)")
    serve.set_defaults(handler=run_serve)


# ----- the service ----------------------------------------------------------------------------------
def ensure_first_admin(db_path) -> tuple[str, str] | None:
    """With no users at all, make the first admin; returns (name, password) to print once, else None."""
    with closing(open_db(db_path)) as db:
        if count_users(db):
            return None
        with write_transaction(db):
            password = add_user(db, FIRST_ADMIN, "admin")
            audit_cli(db, "user.add", FIRST_ADMIN, role="admin", password_generated=True, first_admin=True)
        return FIRST_ADMIN, password


def _listen(host: str, port: int) -> socket.socket:
    """Bind the port first, so the URL printed is the real one (also with --port 0).

    proto must be IPPROTO_TCP, not the default 0: asyncio sets TCP_NODELAY only on accepted sockets whose
    proto says TCP, and without it every answer written in two parts (headers, then body) waited for the
    client's delayed ACK: 40 ms a request on loopback (docs/benchmarks-load.md).
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as error:
        sock.close()
        raise CommandError(f"cannot listen on {host}:{port} ({error.strerror}); choose another --port") from None
    sock.listen(128)
    return sock


def parse_forwarded_allow_ips(text: str) -> tuple[str, ...]:
    """--forwarded-allow-ips as a tuple of addresses/networks; CommandError for anything else.

    "*" is refused: believing every client's X-Forwarded-For lets anyone choose the address the audit
    log records and the sign-in limit counts.
    """
    items = tuple(item.strip() for item in text.split(",") if item.strip())
    for item in items:
        try:
            ipaddress.ip_network(item, strict=False)
        except ValueError:
            raise CommandError(f"--forwarded-allow-ips: {item!r} is not an IP address or network; give the "
                               "proxy's address, e.g. 127.0.0.1 or 10.0.0.0/24 (\"*\" is not allowed)") from None
    return items


def checked_sim_probe_format(probe_format: str, simulate: int) -> str:
    """--probe-format as the simulated stands' probe URLs give it (format=): a file's absolute path or a shipped
    name; a missing, invalid or unservable format is refused here, before the port is bound."""
    from rig.errors import InvalidInput
    from rig.probe import ProbeFormatError
    from rig.runner.stations import checked_probe_format
    from rig.sim.line import servable_probe_format

    if not simulate:
        raise CommandError("--probe-format is for --simulate N (the simulated probes speak it); with --stations, "
                           "name each stand's format in the stations file (probe_format = \"FILE\", "
                           "docs/stations.md)")
    try:
        chosen = checked_probe_format(probe_format)
        servable_probe_format(chosen)
    except (ProbeFormatError, InvalidInput) as error:
        raise CommandError(f"--probe-format: {error}") from None
    return chosen


def uvicorn_config(app, settings):
    """uvicorn's settings: proxy headers only from --forwarded-allow-ips (uvicorn would believe 127.0.0.1
    by default), and the h11 protocol with a deadline on receiving each request (server/request_timeout.py)."""
    import uvicorn

    from server.request_timeout import header_timeout_protocol

    from server.security_headers import SecurityHeaders

    proxies = list(settings.forwarded_allow_ips)
    app = SecurityHeaders(app)  # outside Starlette's error middleware too, so a 500 has the headers as well
    return uvicorn.Config(app, log_level="warning", access_log=False, proxy_headers=bool(proxies),
                          forwarded_allow_ips=proxies or None, http=header_timeout_protocol(settings.request_timeout_s))


def run_serve(args) -> int:
    import uvicorn

    from server.app import create_app
    from server.config import ServerSettings
    from rig.runner.remote.client import EngineStartError
    from server.runtime import Runtime

    from rig.runner.gc_pauses import freeze_startup_objects

    if args.simulate and args.stations:
        raise CommandError("give either --simulate N or --stations FILE, not both")
    if args.simulate < 0 or args.time_scale <= 0:
        raise CommandError("--simulate must be 0 or more and --time-scale positive")
    protocols = tuple(p.strip() for p in args.sim_protocols.split(",") if p.strip())
    unknown = [p for p in protocols if p not in SIM_PROTOCOLS]
    if not protocols or unknown:
        raise CommandError(f"--sim-protocols {args.sim_protocols!r}: use a comma-separated list of "
                           f"{', '.join(SIM_PROTOCOLS)}")
    probe_format = None if args.probe_format is None else checked_sim_probe_format(args.probe_format, args.simulate)
    if args.max_body_kib < 1:
        raise CommandError("--max-body-kib must be 1 or more")
    if not 0 < args.request_timeout_s <= 3600:
        raise CommandError("--request-timeout-s must be more than 0 and at most 3600")
    proxies = parse_forwarded_allow_ips(args.forwarded_allow_ips)
    settings = ServerSettings(db_path=Path(args.db) if args.db else None, simulate=args.simulate,
                              time_scale=args.time_scale, seed=args.seed, sim_protocols=protocols,
                              probe_format=probe_format, max_body_bytes=args.max_body_kib * 1024,
                              stations_file=Path(args.stations) if args.stations else None,
                              resume_unfinished=not args.no_resume, secure_cookies=args.secure_cookies,
                              forwarded_allow_ips=proxies, request_timeout_s=args.request_timeout_s)
    sock = _listen(args.host, args.port)
    runtime = Runtime(settings)
    first_admin = ensure_first_admin(runtime.db_path)
    try:
        runtime.start()
    except EngineStartError as error:
        sock.close()
        raise CommandError(f"{error} (its messages are above)") from None
    host, port = sock.getsockname()[:2]
    shown_host = f"[{host}]" if ":" in host else host
    print(f"rig serve: {len(runtime.stations)} stand(s)"
          f"{' (simulated, time scale ' + format(args.time_scale, 'g') + ')' if runtime.simulated else ''}; "
          f"database {runtime.db_path.resolve()}", flush=True)
    print(f"rig serve: key folder {default_key_dir(runtime.db_path).resolve()} (the signing key: back it up "
          "with the database, keep it private)", flush=True)
    if runtime.simulated:
        print(f"rig serve: simulator control {runtime.control_address} (JSON lines, docs/protocols.md); "
              f"protocols {','.join(protocols)}"
              f"{'; probe format ' + probe_format if probe_format else ''}", flush=True)
    if not runtime.stations:
        print("rig serve: no stands: start with --simulate N or --stations FILE", file=sys.stderr, flush=True)
    if runtime.resumed:
        print(f"rig serve: resumed unfinished runs {', '.join(map(str, runtime.resumed))}", flush=True)
    if first_admin:
        print(f"rig serve: first admin created (shown once): user {first_admin[0]}  password {first_admin[1]}",
              flush=True)
    else:
        print("rig serve: sign in with your user (add one: rig users add NAME --role operator|qa|admin)", flush=True)
    if proxies:
        print(f"rig serve: X-Forwarded-For and X-Forwarded-Proto believed from {', '.join(proxies)} only", flush=True)
    for warning in permission_warnings(runtime.db_path):
        print(f"rig serve: warning: {warning}", file=sys.stderr, flush=True)
    print(f"rig serve: open http://{shown_host}:{port}/  (API docs: http://{shown_host}:{port}/docs)", flush=True)
    config = uvicorn_config(create_app(settings, runtime), settings)
    freeze_startup_objects()
    try:
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        runtime.stop()
        sock.close()
    return 0
