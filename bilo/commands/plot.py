"""`bilo plot DIR`: PNG figures of a finished run, SSCM day or study, next to its records."""

import argparse
from pathlib import Path

from bilo.command import Command, Result
from bilo.errors import ConfigError
from bilo.progress import Progress


def _arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("folder", type=Path, metavar="RUN_DIR", help="a run, SSCM or study folder")


def _execute(args: argparse.Namespace, progress: Progress) -> Result:
    from bilo.plots import kind_of, plot  # matplotlib only when plotting

    if not args.folder.is_dir():
        raise ConfigError(f"RUN_DIR {str(args.folder)!r} is not a folder")
    return {
        "folder": str(args.folder),
        "kind": kind_of(args.folder),
        "figures": [str(p) for p in plot(args.folder)],
    }


def summarize(r: Result) -> str:
    return f"{r['kind']} figures:\n" + "\n".join(f"  {p}" for p in r["figures"])


PLOT = Command(
    name="plot",
    help="PNG figures of a run, an SSCM day or a study, next to its records",
    add_arguments=_arguments,
    execute=_execute,
    summarize=summarize,
)
