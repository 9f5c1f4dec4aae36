"""The `bilo` console command.

Every sub-command comes from the ``bilo.commands`` entry-point group (bilo's own `run`, `study`
and `sscm` included), so that sim-only commands such as `walk` plug in without bilo importing sim.
Conventions of `interface.md`: `--json` prints exactly one JSON object on stdout; progress and
logs go to stderr; bad arguments exit 2 with a one-line reason; a failed run exits 1.
"""

import argparse
import json
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import NoReturn, TextIO

from bilo import __version__, plugins
from bilo.command import Command
from bilo.errors import ConfigError, RunError
from bilo.progress import Progress

EXIT_FAILED = 1
EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, as `interface.md` asks."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _load_commands() -> list[Command]:
    commands = []
    for name in plugins.available(plugins.COMMANDS):
        obj = plugins.load(plugins.COMMANDS, name)
        command = obj if isinstance(obj, Command) else obj()
        if not isinstance(command, Command):
            raise RunError(
                f"entry point {name!r} in {plugins.COMMANDS} is not a bilo.command.Command"
            )
        commands.append(command)
    return commands


def _warning_line(name: str) -> Callable[..., None]:
    """A `warnings.showwarning` that writes a warning as one line on stderr, as the command's
    errors are (Python's own adds the source file and line, which tell a lab user nothing)."""

    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None:
        (file or sys.stderr).write(f"bilo {name}: warning: {message}\n")

    return show


def build_parser(commands: Sequence[Command]) -> argparse.ArgumentParser:
    """The top-level parser with one sub-parser per command."""
    parser = _Parser(prog="bilo", description="Body-in-the-loop optimization testbed.")
    parser.add_argument("--version", action="version", version=f"bilo {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for command in commands:
        p = sub.add_parser(command.name, help=command.help, description=command.help)
        p.add_argument("--seed", type=int, default=0, help="random seed (same seed, same result)")
        p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
        command.add_arguments(p)
        p.set_defaults(_command=command, _parser=p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    try:
        commands = _load_commands()
    except (ConfigError, RunError) as exc:
        print(f"bilo: error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    args, extra = build_parser(commands).parse_known_args(argv)
    if extra:
        # Said by the command's own parser, so the line names the command (`bilo walk: error`).
        args._parser.error(f"unrecognized arguments: {' '.join(extra)}")
    command: Command = args._command
    progress = Progress(enabled=not args.quiet)
    try:
        if args.seed < 0:
            raise ConfigError(f"seed must be an integer >= 0 (got {args.seed})")
        with warnings.catch_warnings():
            warnings.showwarning = _warning_line(command.name)
            result = command.execute(args, progress)
    except ConfigError as exc:
        print(f"bilo {command.name}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except RunError as exc:
        print(f"bilo {command.name}: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except Exception as exc:  # a bug or an unforeseen failure: still one clear line, exit 1
        if os.environ.get("BILO_TRACEBACK"):
            raise
        print(
            f"bilo {command.name}: failed: {type(exc).__name__}: {exc} "
            "(set BILO_TRACEBACK=1 for the traceback)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    except KeyboardInterrupt:
        print(f"bilo {command.name}: interrupted; records written so far are kept", file=sys.stderr)
        return 130
    finally:
        progress.finish()
    if command.streams_output:
        sys.stderr.write(command.summarize(result).rstrip("\n") + "\n")
    elif args.json:
        sys.stdout.write(json.dumps(result, allow_nan=False) + "\n")
    else:
        sys.stdout.write(command.summarize(result).rstrip("\n") + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
