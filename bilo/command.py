"""The contract for a `bilo` sub-command contributed by any package.

The CLI adds `--seed` and `--json` to every command, prints the JSON object or the human summary,
and turns `ConfigError`/`RunError` into exit codes 2 and 1. A command only declares its own
arguments and returns a JSON-ready dict.
"""

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from bilo.progress import Progress

Result = dict[str, Any]


@dataclass(frozen=True)
class Command:
    """A sub-command: its name, its arguments, what it does, and how to summarize its result.

    Attributes:
        name: the sub-command, e.g. ``"walk"``.
        help: one line for ``bilo --help``.
        add_arguments: adds the command's own options to its parser.
        execute: runs it with the parsed arguments and a progress reporter on stderr; returns the
            JSON object of `interface.md`. Raises `ConfigError` for bad input, `RunError`
            on failure.
        summarize: turns that object into a short human-readable text.
        streams_output: the command writes its own stdout while it runs (e.g. a service that
            announces where to connect); the CLI then prints neither the returned object nor
            its summary on stdout, and the human summary goes to stderr.
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    execute: Callable[[argparse.Namespace, Progress], Result]
    summarize: Callable[[Result], str]
    streams_output: bool = False
