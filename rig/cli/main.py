"""The `rig` command: one sub-command module per group of operations, each with register(subparsers).

Every command exits non-zero with one clear message on bad input (no traceback): commands raise
`CommandError`, or any of the domain errors of expected_errors(), and main() prints them.

Commands of a higher floor register themselves through the entry-point group COMMAND_GROUP: `rig serve`
is the server's (server/serve_command.py, named in pyproject.toml), so rig/ never imports server/, and an
installed wheel finds it the same way (its metadata carries the entry point).
"""

from __future__ import annotations

import argparse
import sys

from rig import __version__
from rig.cli import (calibration_commands, db_commands, device_commands, key_commands, procedure_commands,
                     run_commands, token_commands, user_commands)
from rig.cli.errors import CommandError
from rig.transport.plugins import describe, installed

#: The modules that add sub-commands, in the order `rig --help` lists them (those of COMMAND_GROUP follow).
COMMAND_MODULES = [calibration_commands, run_commands, procedure_commands, device_commands, user_commands,
                   token_commands, db_commands, key_commands]
#: Entry points NAME = "package.module:register": register(subparsers) adds the sub-command NAME.
COMMAND_GROUP = "rig.commands"

__all__ = ["CommandError", "main", "build_parser"]


def expected_errors() -> tuple[type[BaseException], ...]:
    """Errors that are the user's to fix: printed as one line, never as a traceback."""
    from rig.plans.procedures import ProcedureError
    from rig.runner.lock import RunLocked
    from rig.store.errors import StoreError
    from rig.transport.errors import DeviceError

    return (CommandError, ValueError, OSError, StoreError, DeviceError, RunLocked, ProcedureError)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rig", description="Calibration-stand automation for survey probes.")
    parser.add_argument("--version", action="version", version=f"rig {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMAND_MODULES:
        module.register(subparsers)
    for name, entry in installed(COMMAND_GROUP).items():
        if name in subparsers.choices:
            continue  # a package cannot take over a built-in command
        try:
            register = entry.load()
        except Exception as error:  # noqa: BLE001 - one broken package must not take every other command with it
            print(f"rig: warning: the command {name!r} of {describe(entry)['package'] or entry.value} cannot be "
                  f"loaded ({type(error).__name__}: {error}); reinstall that package", file=sys.stderr)
            continue
        register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 2
    try:
        return int(args.handler(args) or 0)
    except KeyboardInterrupt:
        print("rig: interrupted", file=sys.stderr)
        return 130
    except expected_errors() as error:
        print(f"rig {args.command}: error: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
