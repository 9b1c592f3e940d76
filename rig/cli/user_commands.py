"""`rig users add|list|disable|enable|passwd|set|delete` (bearer tokens: rig.cli.token_commands).

A password is printed once: `rig users add` without --password generates one. `rig users passwd NAME`
asks for the new password twice (or takes --password, for scripts). Every change is written to the
audit log as `cli:<os user>` (rig.cli.audit), as the API writes the signed-in user's name.
"""

from __future__ import annotations

import getpass
import sys
from contextlib import closing

from rig.cli.audit import audit_cli
from rig.cli.errors import CommandError
from rig.store import (MIN_PASSWORD_LENGTH, ROLES, NotFound, StoreError, add_user, check_password_rule, delete_user,
                       get_user, list_users, open_db, set_disabled, set_full_name, set_password, write_transaction)

DB_HELP = "database file (default $RIG_DB, else calibrations.db)"


def register(subparsers) -> None:
    users = subparsers.add_parser("users", help="manage users: add, list, disable, enable, passwd, set, delete")
    user_actions = users.add_subparsers(dest="action", metavar="ACTION", required=True)
    add = user_actions.add_parser("add", help="add a user (a generated password is printed once)")
    add.add_argument("name")
    add.add_argument("--role", required=True, choices=ROLES)
    add.add_argument("--password", default=None,
                     help=f"the password, at least {MIN_PASSWORD_LENGTH} characters (default: generate one "
                          "and print it)")
    add.add_argument("--full-name", default=None, metavar="TEXT",
                     help="the printed name certificates use for this user, e.g. \"Olga Ivanova\"")
    add.set_defaults(handler=run_users_add)
    user_actions.add_parser("list", help="list users").set_defaults(handler=run_users_list)
    for action, help_text in (("disable", "disable a user: ends their browser sessions, blocks their tokens"),
                              ("enable", "enable a user again (old browser sessions stay ended)")):
        sub = user_actions.add_parser(action, help=help_text)
        sub.add_argument("name")
        sub.set_defaults(handler=run_users_disable)
    passwd = user_actions.add_parser("passwd", help="set a user's password (asked twice; ends their sessions)")
    passwd.add_argument("name")
    passwd.add_argument("--password", default=None, help="the new password, for scripts (default: ask)")
    passwd.set_defaults(handler=run_users_passwd)
    set_ = user_actions.add_parser("set", help="change a user's printed full name")
    set_.add_argument("name")
    set_.add_argument("--full-name", required=True, metavar="TEXT", help="the printed name (\"\" clears it)")
    set_.set_defaults(handler=run_users_set)
    delete = user_actions.add_parser("delete", help="delete a user (their tokens die with them, for good)")
    delete.add_argument("name")
    delete.set_defaults(handler=run_users_delete)
    for sub in user_actions.choices.values():
        sub.add_argument("--db", default=None, help=DB_HELP)


def args_db(args):
    """The database of --db (default $RIG_DB, else calibrations.db), closed when the block ends."""
    return closing(open_db(getattr(args, "db", None)))


def printable_name(text) -> str:
    """A stored name as one printable line (a name with control characters cannot garble the terminal)."""
    text = "" if text is None else str(text)
    return text if text.isprintable() else text.encode("unicode_escape").decode("ascii")


# ----- users ---------------------------------------------------------------------------------------
def run_users_add(args) -> int:
    with args_db(args) as db:
        try:
            with write_transaction(db):
                password = add_user(db, args.name, args.role, args.password, full_name=args.full_name)
                user = get_user(db, args.name)
                audit_cli(db, "user.add", user["name"], role=args.role, full_name=user["full_name"],
                          password_generated=args.password is None)
        except StoreError as error:
            raise CommandError(str(error)) from None
    printed = f" \"{printable_name(user['full_name'])}\"" if user["full_name"] else ""
    if args.password is None:
        print(f"user {printable_name(user['name'])}{printed} ({args.role}) added; password (shown once): {password}")
    else:
        print(f"user {printable_name(user['name'])}{printed} ({args.role}) added")
    return 0


def run_users_list(args) -> int:
    with args_db(args) as db:
        for user in list_users(db):
            flag = "  (disabled)" if user["disabled"] else ""
            full_name = f"  \"{printable_name(user['full_name'])}\"" if user["full_name"] else ""
            print(f"{printable_name(user['name']):<20} {user['role']:<9} {user['created_at']}{flag}{full_name}")
    return 0


def run_users_disable(args) -> int:
    disable = args.action == "disable"
    with args_db(args) as db:
        try:
            with write_transaction(db):
                ended = set_disabled(db, args.name, disable)
                audit_cli(db, "user.disable" if disable else "user.enable", args.name,
                          **({"sessions_ended": ended} if disable else {}))
        except NotFound as error:
            raise CommandError(str(error)) from None
    if disable:
        print(f"user {printable_name(args.name)} disabled; {ended} browser session(s) ended, tokens blocked")
    else:
        print(f"user {printable_name(args.name)} enabled (sign in again; old sessions stay ended)")
    return 0


def _ask_password(name: str) -> str:
    if not sys.stdin.isatty():
        raise CommandError("no terminal to ask for the password on: give --password (for scripts)")
    first = getpass.getpass(f"new password for {name} (at least {MIN_PASSWORD_LENGTH} characters): ")
    check_password_rule(first)
    if getpass.getpass("again: ") != first:
        raise CommandError("the two passwords differ; nothing was changed")
    return first


def run_users_passwd(args) -> int:
    with args_db(args) as db:
        try:
            get_user(db, args.name)
        except NotFound as error:
            raise CommandError(str(error)) from None
        password = args.password if args.password is not None else _ask_password(args.name)
        with write_transaction(db):
            set_password(db, args.name, password)
            audit_cli(db, "user.password", args.name)
    print(f"password of {printable_name(args.name)} changed; their browser sessions ended")
    return 0


def run_users_set(args) -> int:
    with args_db(args) as db:
        try:
            with write_transaction(db):
                set_full_name(db, args.name, args.full_name)
                full_name = get_user(db, args.name)["full_name"]
                audit_cli(db, "user.full_name", args.name, full_name=full_name)
        except NotFound as error:
            raise CommandError(str(error)) from None
    shown = f'"{printable_name(full_name)}"' if full_name else "cleared"
    print(f"user {printable_name(args.name)}: full name {shown}")
    return 0


def run_users_delete(args) -> int:
    with args_db(args) as db:
        try:
            with write_transaction(db):
                user = get_user(db, args.name)
                delete_user(db, args.name)
                audit_cli(db, "user.delete", args.name, user_id=user["id"], role=user["role"])
        except NotFound as error:
            raise CommandError(str(error)) from None
    print(f"user {printable_name(args.name)} deleted; their tokens and sessions no longer work, also for a new user "
          "of that name")
    return 0
