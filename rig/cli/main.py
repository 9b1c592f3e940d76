"""The `rig` command: one sub-command module per group of operations, each with register(subparsers).

Every command exits non-zero with one clear message on bad input (no traceback): commands raise
`CommandError`, or any of the domain errors of expected_errors(), and main() prints them.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from rig import __version__
from rig.cli.errors import CommandError

#: The modules that add sub-commands, in the order `rig --help` lists them.
COMMAND_MODULES = [
    "rig.cli.calibration_commands",
    "rig.cli.run_commands",
    "rig.cli.procedure_commands",
    "rig.cli.device_commands",
    "server.serve_command",
    "rig.cli.user_commands",
    "rig.cli.db_commands",
    "rig.cli.key_commands",
]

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
    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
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
