"""Options many `rig` sub-commands share, defined once (argparse parent parsers)."""

from __future__ import annotations

import argparse

DB_HELP = ("database file (default: $RIG_DB, else calibrations.db at the checkout's root, or in the working "
           "directory when installed)")


def db_parent(extra_help: str = "") -> argparse.ArgumentParser:
    """A parent parser with --db; extra_help is appended to its help (e.g. where the key folder is)."""
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument("--db", default=None, help=DB_HELP + extra_help)
    return parent
