"""The `rig` command: one sub-command module per group of operations, each with register(subparsers).

Every command exits non-zero with one clear message on bad input (no traceback): commands raise
`CommandError` or another project error (rig.errors.RigError), and main() prints it and exits with its
kind's code (1). An unexpected exception is a bug: main() prints it as an internal error with its
traceback and exits with rig.errors.INTERNAL_EXIT_CODE, never as a polite message.

Commands of a higher floor register themselves through the entry-point group COMMAND_GROUP: `rig serve`
is the server's (server/serve_command.py, named in pyproject.toml), so rig/ never imports server/, and an
installed wheel finds it the same way (its metadata carries the entry point).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tomllib
import traceback

from rig import __version__
from rig.cli import (calibration_commands, db_commands, device_commands, key_commands, procedure_commands,
                     run_commands, token_commands, user_commands)
from rig.cli.errors import CommandError
from rig.errors import INTERNAL_EXIT_CODE, ErrorKind, RigError, kind_of
from rig.transport.plugins import describe, installed

#: The modules that add sub-commands, in the order `rig --help` lists them (those of COMMAND_GROUP follow).
COMMAND_MODULES = [calibration_commands, run_commands, procedure_commands, device_commands, user_commands,
                   token_commands, db_commands, key_commands]
#: Entry points NAME = "package.module:register": register(subparsers) adds the sub-command NAME.
COMMAND_GROUP = "rig.commands"

__all__ = ["CommandError", "main", "build_parser"]


#: Builtin errors that are the user's to fix without being a project error: a file the user named that
#: cannot be read or written (OSError), or that is not TOML / JSON / text at all. Every check of the
#: project's own raises a project error (rig.errors); any other ValueError, KeyError, TypeError... is a bug.
USER_BUILTIN_ERRORS = (OSError, tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError, csv.Error)


def exit_code_of(error: BaseException) -> int:
    """The exit code for an exception that ended a command: its kind's (rig.errors), the one place it is decided."""
    if isinstance(error, USER_BUILTIN_ERRORS) and not isinstance(error, RigError):
        return ErrorKind.INVALID.exit_code
    return kind_of(error).exit_code


def report(command: str, error: BaseException) -> int:
    """Print an error that ended a command; returns the exit code."""
    code = exit_code_of(error)
    if code == INTERNAL_EXIT_CODE:
        traceback.print_exception(error, file=sys.stderr)
        print(f"rig {command}: internal error: {type(error).__name__}: {error}; this is a bug, please report it "
              "with the lines above", file=sys.stderr)
    else:
        print(f"rig {command}: error: {error}", file=sys.stderr)
    return code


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
    except Exception as error:  # noqa: BLE001 - every error is printed; its kind decides the exit code
        return report(args.command, error)


if __name__ == "__main__":
    sys.exit(main())
