"""Keys and the laboratory: rig keys list|rotate|export|trust|untrust, rig lab show|set.

The installation signs with one key (the key folder's signing_key.pem) and trusts its own current and
retired keys plus the keys in its trust store (table signing_keys); docs/security.md says how to
publish, rotate and trust keys. Every change is written to the audit log as `cli:<os user>`.
"""

from __future__ import annotations

import argparse
import sys
from contextlib import closing
from pathlib import Path

from rig import store
from rig.certificates import signing
from rig.runner import keyring
from rig.runner import laboratory as lab
from rig.cli.audit import audit_cli, cli_actor
from rig.cli.options import db_parent
from rig.cli.errors import CommandError
from rig.cli.printing import escape, json_text
from rig.store import keys as key_table
from rig.store.laboratory import set_laboratory


def _db_parent() -> argparse.ArgumentParser:
    return db_parent("; the key folder is $RIG_KEY_DIR, else .rig/ beside it")


def register(subparsers) -> None:
    db = _db_parent()
    keys = subparsers.add_parser("keys", help="the signing keys and the trusted keys of other laboratories")
    keys_sub = keys.add_subparsers(dest="keys_command", metavar="ACTION", required=True)
    listing = keys_sub.add_parser("list", parents=[db], help="every key: own (current, retired), trusted, untrusted")
    listing.add_argument("--json", action="store_true")
    listing.set_defaults(handler=run_keys_list)
    rotate = keys_sub.add_parser("rotate", parents=[db],
                                 help="make a new signing key; the old one is retired (still trusted for what it "
                                      "signed before now) and its private key is destroyed")
    rotate.set_defaults(handler=run_keys_rotate)
    export = keys_sub.add_parser("export", parents=[db], help="write a public key as PEM, to publish it")
    export.add_argument("key_id", nargs="?", default=None, metavar="KEY_ID",
                        help="which key (default: the current signing key)")
    export.add_argument("-o", "--output", required=True, metavar="LAB.pub.pem")
    export.set_defaults(handler=run_keys_export)
    trust = keys_sub.add_parser("trust", parents=[db], help="trust another laboratory's public key (PEM file)")
    trust.add_argument("pem", metavar="KEY.pub.pem")
    trust.add_argument("--label", default=None, help="whose key it is, e.g. the laboratory's name")
    trust.set_defaults(handler=run_keys_trust)
    untrust = keys_sub.add_parser("untrust", parents=[db],
                                  help="withdraw trust from a key: what it signed verifies as INVALID from now on")
    untrust.add_argument("key_id", metavar="KEY_ID", help="the key id (or its first 8+ hex digits)")
    untrust.set_defaults(handler=run_keys_untrust)

    labs = subparsers.add_parser("lab", help="the laboratory's name, address and code (on every certificate)")
    labs_sub = labs.add_subparsers(dest="lab_command", metavar="ACTION", required=True)
    show = labs_sub.add_parser("show", parents=[db], help="the laboratory identity the next certificate carries")
    show.add_argument("--json", action="store_true")
    show.set_defaults(handler=run_lab_show)
    setter = labs_sub.add_parser("set", parents=[db], help="set the name, address or code (each optional)")
    setter.add_argument("--name", default=None)
    setter.add_argument("--address", default=None)
    setter.add_argument("--code", default=None,
                        help="2-10 capital letters and digits; certificate numbers become CODE-YYYY-NNNNNN")
    setter.set_defaults(handler=run_lab_set)


# ----- keys ------------------------------------------------------------------------------------------------------
def _ensure_signing_key(db) -> None:
    """An installation always has its key (made and recorded at first use); a key folder that does not match
    the database is reported, not fatal, so that the keys can still be listed and exported."""
    try:
        keyring.current_signing_key(db)
    except keyring.SigningKeyRefused as error:
        print(f"rig keys: warning: {error}", file=sys.stderr)


def run_keys_list(args) -> int:
    with closing(store.open_db(args.db)) as db:
        _ensure_signing_key(db)
        rows = key_table.list_keys(db)
    if args.json:
        print(json_text([{k: v for k, v in row.items() if k != "public_key"} for row in rows], indent=2))
        return 0
    print(f"{'key id':<64}  {'origin':<7} {'state':<9} {'since':<20} {'retired':<20} label")
    for row in rows:
        print(f"{row['key_id']:<64}  {row['origin']:<7} {row['state']:<9} {row['created_at'][:19]:<20} "
              f"{(row['retired_at'] or '')[:19]:<20} {escape(row['label'] or '')}")
    return 0


def run_keys_rotate(args) -> int:
    with closing(store.open_db(args.db)) as db:
        old, new = keyring.rotate(db)
        audit_cli(db, "key.rotate", new["key_id"], retired=old["key_id"] if old else None,
                  retired_at=new["created_at"])
    if old:
        print(f"retired key {old['key_id']} (still trusted for certificates signed before {new['created_at']})")
    print(f"new signing key {new['key_id']}; publish it: rig keys export -o LAB.pub.pem")
    return 0


def run_keys_export(args) -> int:
    output = Path(args.output)
    with closing(store.open_db(args.db)) as db:
        _ensure_signing_key(db)
        row = key_table.current_key(db) if args.key_id is None else key_table.find_key(db, args.key_id)
        if row is None:
            raise CommandError("this installation has no current signing key; give the KEY_ID to export")
        output.write_text(row["public_key"], encoding="ascii")
        audit_cli(db, "key.export", row["key_id"], output=str(output.resolve()))
    print(f"wrote the public key {row['key_id']} ({row['origin']}, {row['state']}) to {escape(output)}")
    return 0


def _read_public_key(path: Path) -> tuple[str, str]:
    """(key id, PEM) of a public key file; CommandError saying what is wrong with it."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise CommandError(f"cannot read {escape(path)}: {error.strerror or error}") from None
    if b"PRIVATE KEY" in data:
        raise CommandError(f"{escape(path)} holds a private key; trust the public key (the .pub.pem file) instead, "
                           "and keep private keys where they are")
    try:
        key = signing.TrustedKey.of(data).public_key
    except (ValueError, TypeError) as error:
        raise CommandError(f"{escape(path)} is not an Ed25519 public key in PEM form ({error})") from None
    return signing.key_id(key), signing.public_key_pem(key)


def run_keys_trust(args) -> int:
    kid, pem = _read_public_key(Path(args.pem))
    with closing(store.open_db(args.db)) as db:
        row, what = key_table.trust_key(db, kid, pem, args.label)
        if what != "already trusted":
            audit_cli(db, "key.trust", kid, label=args.label, origin=row["origin"], outcome=what)
    print(f"key {kid} ({row['origin']}): {what}; certificates it signed verify as VALID here")
    return 0


def run_keys_untrust(args) -> int:
    with closing(store.open_db(args.db)) as db:
        row = key_table.untrust_key(db, args.key_id)
        audit_cli(db, "key.untrust", row["key_id"], origin=row["origin"])
    print(f"key {row['key_id']} ({row['origin']}) is untrusted: certificates it signed now verify as INVALID")
    return 0


# ----- laboratory ------------------------------------------------------------------------------------------------
def run_lab_show(args) -> int:
    with closing(store.open_db(args.db)) as db:
        found = lab.identity(db)
    if args.json:
        print(json_text(found, indent=2))
        return 0
    print(f"name:    {escape(found['name'])}")
    print(f"address: {escape(found['address'])}")
    print(f"code:    {found['code']} ({found['code_source']}); numbers {found['code']}-YYYY-NNNNNN")
    return 0


def run_lab_set(args) -> int:
    if args.name is None and args.address is None and args.code is None:
        raise CommandError("give at least one of --name, --address, --code")
    with closing(store.open_db(args.db)) as db:
        before = lab.identity(db)
        row = set_laboratory(db, name=args.name, address=args.address, code=args.code, by=cli_actor(),
                             source="rig lab set")
        if row is None:
            print("the laboratory identity is already that; nothing changed")
            return 0
        after = lab.identity(db)
        audit_cli(db, "laboratory.set", after["code"],
                  before={k: before[k] for k in ("name", "address", "code")},
                  after={k: after[k] for k in ("name", "address", "code")})
    print(f"laboratory: {escape(after['name'])}, {escape(after['address'])}; code {after['code']}")
    return 0

