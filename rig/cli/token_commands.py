"""`rig tokens create|list|revoke`: bearer tokens for machines (an MES, a script), each tied to a user.

`rig tokens create` prints the token once, as the last word of its output, so a script can take it with
`| awk '{print $NF}'`. Every change is written to the audit log as `cli:<os user>` (rig.cli.audit).
"""

from __future__ import annotations

from rig.cli.audit import audit_cli
from rig.cli.errors import CommandError
from rig.cli.user_commands import DB_HELP, args_db, printable_name
from rig.store import DEFAULT_TOKEN_DAYS, NotFound, create_token, list_tokens, revoke_token, utc_now, write_transaction


def register(subparsers) -> None:
    tokens = subparsers.add_parser("tokens", help="manage bearer tokens for machines: create, list, revoke")
    token_actions = tokens.add_subparsers(dest="action", metavar="ACTION", required=True)
    create = token_actions.add_parser("create", help="make a token (printed once, as the last word)")
    create.add_argument("--user", required=True)
    create.add_argument("--label", default=None, help="what the token is for, e.g. 'MES line 2'")
    create.add_argument("--expires-days", type=int, default=DEFAULT_TOKEN_DAYS, metavar="N",
                        help=f"the token's lifetime in days (default {DEFAULT_TOKEN_DAYS})")
    create.set_defaults(handler=run_tokens_create)
    listing = token_actions.add_parser("list", help="list tokens and sessions (without their secrets)")
    listing.add_argument("--user", default=None)
    listing.set_defaults(handler=run_tokens_list)
    revoke = token_actions.add_parser("revoke", help="revoke a token by its id")
    revoke.add_argument("id", type=int)
    revoke.set_defaults(handler=run_tokens_revoke)
    for sub in token_actions.choices.values():
        sub.add_argument("--db", default=None, help=DB_HELP)


def run_tokens_create(args) -> int:
    if args.expires_days < 1:
        raise CommandError("--expires-days must be 1 or more")
    with args_db(args) as db:
        try:
            with write_transaction(db):
                token = create_token(db, args.user, args.label, expires_in_s=args.expires_days * 86400.0)
                info = [t for t in list_tokens(db, args.user) if t["kind"] == "bearer"][-1]
                audit_cli(db, "token.create", args.user, token_id=info["id"], label=args.label,
                          expires_at=info["expires_at"])
        except NotFound as error:
            raise CommandError(str(error)) from None
    print(f"token {info['id']} for {printable_name(args.user)}, expires {info['expires_at'][:10]} "
          f"(shown once; keep it secret): {token}")
    return 0


def run_tokens_list(args) -> int:
    with args_db(args) as db:
        for token in list_tokens(db, args.user):
            if token["revoked_at"]:
                state = f"revoked {token['revoked_at']}"
            else:
                state = f"{'expired' if token['expires_at'] <= utc_now() else 'expires'} {token['expires_at']}"
            print(f"{token['id']:>5}  {printable_name(token['user']):<20} {token['kind']:<7} {token['created_at']}  "
                  f"{state}  {printable_name(token['label'] or '')}")
    return 0


def run_tokens_revoke(args) -> int:
    with args_db(args) as db:
        with write_transaction(db):
            if not revoke_token(db, token_id=args.id):
                raise CommandError(f"no live token {args.id}; `rig tokens list` shows them")
            audit_cli(db, "token.revoke", args.id)
    print(f"token {args.id} revoked")
    return 0
