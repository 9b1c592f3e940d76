"""`rig serve` (the web service), `rig users add|list|disable` and `rig tokens create|list|revoke`.

Secrets are printed once and never asked for interactively: `rig users add` without --password
generates one, and `rig tokens create` prints the token as the last word of its output, so a
script can take it with `| awk '{print $NF}'`.
"""

from __future__ import annotations

import socket
import sys
from contextlib import closing
from pathlib import Path

from rig.certificates.signing import default_key_dir
from rig.cli.main import CommandError
from rig.store import (ROLES, NotFound, StoreError, add_user, count_users, create_token, list_tokens, list_users,
                       open_db, revoke_token, set_disabled)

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
    serve.add_argument("--max-body-kib", type=int, default=1024, metavar="KIB",
                       help="largest request body accepted, KiB (default 1024); larger ones get 413")
    serve.add_argument("--stations", default=None, metavar="FILE", help="the line's stations file (TOML)")
    serve.add_argument("--no-resume", action="store_true", help="do not resume runs a crash left unfinished")
    serve.set_defaults(handler=run_serve)

    users = subparsers.add_parser("users", help="manage users: add, list, disable, enable")
    user_actions = users.add_subparsers(dest="action", metavar="ACTION", required=True)
    add = user_actions.add_parser("add", help="add a user (a generated password is printed once)")
    add.add_argument("name")
    add.add_argument("--role", required=True, choices=ROLES)
    add.add_argument("--password", default=None, help="the password (default: generate one and print it)")
    add.set_defaults(handler=run_users_add)
    for action, help_text in (("list", "list users"), ("disable", "disable a user"), ("enable", "enable a user")):
        sub = user_actions.add_parser(action, help=help_text)
        if action != "list":
            sub.add_argument("name")
        sub.set_defaults(handler=run_users_list if action == "list" else run_users_disable)
    for sub in user_actions.choices.values():
        sub.add_argument("--db", default=None, help="database file (default $RIG_DB, else calibrations.db)")

    tokens = subparsers.add_parser("tokens", help="manage bearer tokens for machines: create, list, revoke")
    token_actions = tokens.add_subparsers(dest="action", metavar="ACTION", required=True)
    create = token_actions.add_parser("create", help="make a token (printed once, as the last word)")
    create.add_argument("--user", required=True)
    create.add_argument("--label", default=None, help="what the token is for, e.g. 'MES line 2'")
    create.set_defaults(handler=run_tokens_create)
    listing = token_actions.add_parser("list", help="list tokens (without their secrets)")
    listing.add_argument("--user", default=None)
    listing.set_defaults(handler=run_tokens_list)
    revoke = token_actions.add_parser("revoke", help="revoke a token by its id")
    revoke.add_argument("id", type=int)
    revoke.set_defaults(handler=run_tokens_revoke)
    for sub in token_actions.choices.values():
        sub.add_argument("--db", default=None, help="database file (default $RIG_DB, else calibrations.db)")


# ----- users and tokens ---------------------------------------------------------------------------
def _db(args):
    return closing(open_db(getattr(args, "db", None)))


def run_users_add(args) -> int:
    with _db(args) as db:
        try:
            password = add_user(db, args.name, args.role, args.password)
        except StoreError as error:
            raise CommandError(str(error)) from None
    if args.password is None:
        print(f"user {args.name} ({args.role}) added; password (shown once): {password}")
    else:
        print(f"user {args.name} ({args.role}) added")
    return 0


def run_users_list(args) -> int:
    with _db(args) as db:
        for user in list_users(db):
            flag = "  (disabled)" if user["disabled"] else ""
            print(f"{user['name']:<20} {user['role']:<9} {user['created_at']}{flag}")
    return 0


def run_users_disable(args) -> int:
    with _db(args) as db:
        try:
            set_disabled(db, args.name, args.action == "disable")
        except NotFound as error:
            raise CommandError(str(error)) from None
    print(f"user {args.name} {args.action}d")
    return 0


def run_tokens_create(args) -> int:
    with _db(args) as db:
        try:
            token = create_token(db, args.user, args.label)
        except NotFound as error:
            raise CommandError(str(error)) from None
    print(f"token for {args.user} (shown once; keep it secret): {token}")
    return 0


def run_tokens_list(args) -> int:
    with _db(args) as db:
        for token in list_tokens(db, args.user):
            state = f"revoked {token['revoked_at']}" if token["revoked_at"] else "live"
            print(f"{token['id']:>5}  {token['user']:<20} {token['created_at']}  {state}  {token['label'] or ''}")
    return 0


def run_tokens_revoke(args) -> int:
    with _db(args) as db:
        if not revoke_token(db, token_id=args.id):
            raise CommandError(f"no live token {args.id}; `rig tokens list` shows them")
    print(f"token {args.id} revoked")
    return 0


# ----- the service ----------------------------------------------------------------------------------
def ensure_first_admin(db_path) -> tuple[str, str] | None:
    """With no users at all, make the first admin; returns (name, password) to print once, else None."""
    with closing(open_db(db_path)) as db:
        if count_users(db):
            return None
        return FIRST_ADMIN, add_user(db, FIRST_ADMIN, "admin")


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


def run_serve(args) -> int:
    import uvicorn

    from server.app import create_app
    from server.config import ServerSettings
    from server.engine_process import EngineStartError
    from server.runtime import Runtime

    from rig.gc_pauses import freeze_startup_objects

    if args.simulate and args.stations:
        raise CommandError("give either --simulate N or --stations FILE, not both")
    if args.simulate < 0 or args.time_scale <= 0:
        raise CommandError("--simulate must be 0 or more and --time-scale positive")
    protocols = tuple(p.strip() for p in args.sim_protocols.split(",") if p.strip())
    unknown = [p for p in protocols if p not in SIM_PROTOCOLS]
    if not protocols or unknown:
        raise CommandError(f"--sim-protocols {args.sim_protocols!r}: use a comma-separated list of "
                           f"{', '.join(SIM_PROTOCOLS)}")
    if args.max_body_kib < 1:
        raise CommandError("--max-body-kib must be 1 or more")
    settings = ServerSettings(db_path=Path(args.db) if args.db else None, simulate=args.simulate,
                              time_scale=args.time_scale, seed=args.seed, sim_protocols=protocols,
                              max_body_bytes=args.max_body_kib * 1024,
                              stations_file=Path(args.stations) if args.stations else None,
                              resume_unfinished=not args.no_resume)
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
              f"protocols {','.join(protocols)}", flush=True)
    if not runtime.stations:
        print("rig serve: no stands: start with --simulate N or --stations FILE", file=sys.stderr, flush=True)
    if runtime.resumed:
        print(f"rig serve: resumed unfinished runs {', '.join(map(str, runtime.resumed))}", flush=True)
    if first_admin:
        print(f"rig serve: first admin created (shown once): user {first_admin[0]}  password {first_admin[1]}",
              flush=True)
    else:
        print("rig serve: sign in with your user (add one: rig users add NAME --role operator|qa|admin)", flush=True)
    print(f"rig serve: open http://{shown_host}:{port}/  (API docs: http://{shown_host}:{port}/docs)", flush=True)
    config = uvicorn.Config(create_app(settings, runtime), log_level="warning", access_log=False)
    freeze_startup_objects()
    try:
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        runtime.stop()
        sock.close()
    return 0
