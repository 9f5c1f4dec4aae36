"""Argument helpers shared by the sub-commands."""

import argparse
from pathlib import Path

from bilo import plugins


def add_backend(parser: argparse.ArgumentParser, default: str = "sim") -> None:
    """`--backend`, defaulting to `default` when installed, else the first installed backend."""
    installed = plugins.available(plugins.BACKENDS)
    parser.add_argument(
        "--backend",
        default=default if default in installed else installed[0],
        help=f"where the subject lives (installed: {', '.join(installed)})",
    )


def add_out(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder for the records (new or empty)",
    )


def format_p(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.3f}"
