"""Audit entries for what is done at the command line: who is the operating-system user.

The API writes `audit_log` rows under the signed-in user; the CLI has no sign-in, so its actions on
users, tokens, keys, procedures and the laboratory are recorded as `cli:<os user>`, which is what a
reviewer can trace back to a login on the line PC.
"""

from __future__ import annotations

import getpass
import os

from rig.store import audit


def cli_actor() -> str:
    """`cli:<os user>`: the audit log's name for whoever ran this command."""
    try:
        name = getpass.getuser()
    except (KeyError, OSError):  # no passwd entry (a bare container): fall back to the uid
        name = f"uid{os.getuid()}"
    return f"cli:{name}"


def audit_cli(db, action: str, target=None, **detail) -> int:
    """One audit entry for a CLI action (detail: what a reviewer needs to see what changed)."""
    return audit(db, cli_actor(), action, None if target is None else str(target), detail or None)
