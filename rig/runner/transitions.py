"""The error of a run command that its run's state does not allow (kept apart so finish and engine share it)."""


class InvalidTransition(ValueError):
    """The command does not apply to the run's state (pause a completed run, release a running one, say)."""
