"""The CLI's own error: in a module of its own so that `python -m rig.cli.main` and the `rig` script
see one class (run as __main__, main.py is a second module object with classes of its own)."""

from rig.errors import RigError


class CommandError(RigError):
    """A user-facing failure: the message says what is wrong and what to do."""
