"""Errors that the command line turns into clean exits.

`ConfigError` is bad input (exit 2, one line naming the field and its allowed range);
`RunError` is a run that could not finish (exit 1 with a clear message).
"""


class BiloError(Exception):
    """Base of the errors that bilo reports to a user without a traceback."""


class ConfigError(BiloError, ValueError):
    """A setting or argument outside its allowed range."""


class RunError(BiloError, RuntimeError):
    """A run that failed for a reason outside the user's arguments (a backend, a file)."""
