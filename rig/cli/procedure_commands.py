"""rig procedures list | show NAME [--json] | add FILE: the procedures QA owns (procedures/*.toml and the database).

`add` records a new procedure or a new version of one (its version must be the next number); it is
audited as `cli:<os user>`. Nothing edits a version in place.
"""

from __future__ import annotations

import json
from contextlib import closing
from pathlib import Path

from rig import store
from rig.cli.audit import audit_cli, cli_actor
from rig.cli.errors import CommandError
from rig.cli.options import db_parent
from rig.cli.printing import escape
from rig.store.procedures import (add_procedure_version, get_procedure, list_procedures, procedure_versions,
                                  sync_shipped)


def register(subparsers) -> None:
    db = db_parent()
    procedures = subparsers.add_parser("procedures", help="the calibration procedures: list, show, add a version")
    actions = procedures.add_subparsers(dest="procedures_command", metavar="ACTION")
    procedures.set_defaults(handler=run_list, json=False)
    listing = actions.add_parser("list", parents=[db], help="each procedure's latest version")
    listing.add_argument("--json", action="store_true")
    listing.set_defaults(handler=run_list)
    show = actions.add_parser("show", parents=[db], help="one procedure: what it measures and how it decides")
    show.add_argument("name")
    show.add_argument("--version", type=int, default=None, help="an earlier version (default: the latest)")
    show.add_argument("--json", action="store_true")
    show.set_defaults(handler=run_show)
    add = actions.add_parser("add", parents=[db], help="record a new procedure version from a TOML file (audited)")
    add.add_argument("file")
    add.set_defaults(handler=run_add)



def _open(args):
    db = store.open_db(getattr(args, "db", None))
    for problem in sync_shipped(db):
        print(f"warning: {escape(problem)}")
    return db


def run_list(args) -> int:
    with closing(_open(args)) as db:
        rows = list_procedures(db)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for row in rows:
        if "problem" in row:
            print(f"{row['name']:<26} v{row['version']:<3} cannot be used: {escape(row['problem'])}")
            continue
        limits = row["decision"]
        print(f"{row['name']:<26} v{row['version']:<3} {row['calibration']} + {' + '.join(row['verification'])}; "
              f"{row['model']}; ±{limits['max_inclination_error_deg']:g}° incl, "
              f"±{limits['max_toolface_error_deg']:g}° toolface; release {row['release']}")
    return 0


def run_show(args) -> int:
    with closing(_open(args)) as db:
        procedure = get_procedure(db, args.name, args.version)
        versions = procedure_versions(db, procedure.name)
    if args.json:
        print(json.dumps({**procedure.summary(), "versions": versions}, indent=2))
        return 0
    print(f"{procedure.name} version {procedure.version}  sha256 {procedure.sha256}")
    print(f"  {escape(procedure.description)}")
    if procedure.description_zh:
        print(f"  {escape(procedure.description_zh)}")
    print(f"  calibration {procedure.calibration}; verification {', '.join(procedure.verification)}")
    print(f"  model {procedure.model}; {procedure.samples_per_pose} samples a pose; release {procedure.release}")
    print("  decision: " + ", ".join(f"{key} {value:g}" for key, value in procedure.decision.items()))
    if procedure.field_reference:
        print(f"  field reference: {procedure.field_reference['field_nT']:g} nT, dip {procedure.field_reference['dip_deg']:g}°")
    print(f"  unreferenced stands {'allowed' if procedure.allow_unreferenced_stand else 'refused'}; "
          f"out-of-control stands {'block runs' if procedure.block_on_out_of_control else 'are shown only'}")
    for key, text in procedure.instructions.items():
        print(f"  on {key}: {escape(text)}")
    print("  versions: " + ", ".join(f"v{v['version']} ({v['source']}, {v['created_at'][:10]})" for v in versions))
    return 0


def run_add(args) -> int:
    path = Path(args.file)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise CommandError(f"cannot read {path}: {error}") from None
    with closing(_open(args)) as db:
        procedure = add_procedure_version(db, text, created_by=cli_actor())
        audit_cli(db, "procedure.add", f"{procedure.name} v{procedure.version}", sha256=procedure.sha256,
                  source=str(path))
    print(f"recorded {procedure.name} version {procedure.version} (sha256 {procedure.sha256[:16]}…)")
    return 0
