"""Argument helpers shared by the sub-commands."""

import argparse
from pathlib import Path

from bilo import plugins
from bilo.errors import ConfigError
from bilo.optimizers.koller import KollerSettings
from bilo.parameters import CATALOGUE
from bilo.session import PARAMETERS


def add_backend(parser: argparse.ArgumentParser, default: str = "sim") -> None:
    """`--backend`, defaulting to `default` when installed, else the first installed backend."""
    installed = plugins.available(plugins.BACKENDS)
    chosen = default if default in installed else installed[0]
    parser.add_argument(
        "--backend",
        default=chosen,
        help=f"where the subject lives (default {chosen}; installed: {', '.join(installed)})",
    )


def add_out(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder for the records (new or empty)",
    )


def add_optimizer(parser: argparse.ArgumentParser, *, several: bool = False) -> None:
    """`--optimizer NAME` (or several names to compare) and `--minutes`, the session length."""
    installed = ", ".join(plugins.available(plugins.OPTIMIZERS))
    parser.add_argument(
        "--optimizer",
        nargs="+" if several else None,
        default=["koller"] if several else "koller",
        metavar="NAME",
        help=f"optimizer{'s to compare' if several else ''} (installed: {installed})",
    )
    default_minutes = KollerSettings().t_end_min
    parser.add_argument(
        "--minutes",
        type=float,
        default=default_minutes,
        help=f"session length (default {default_minutes:g}, the seed's t_end)",
    )


def add_param(parser: argparse.ArgumentParser) -> None:
    """`--param NAME ...`: the shaping parameters optimized."""
    described = "; ".join(f"{p.name}: {p.description}" for p in CATALOGUE.values())
    parser.add_argument(
        "--param",
        nargs="+",
        choices=list(CATALOGUE),
        default=list(PARAMETERS),
        metavar="NAME",
        help=f"shaping parameters to optimize, the others at their defaults ({described}; "
        f"default: {' '.join(PARAMETERS)})",
    )


def format_setting(setting: dict[str, float] | None) -> str:
    """A setting as ``onset 0.300, end 0.520``."""
    if setting is None:
        return "n/a"
    return ", ".join(f"{name} {value:.3f}" for name, value in setting.items())


def add_optimizer_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--opt",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override an optimizer setting, e.g. --opt c=0.1 --opt n1=60 (repeatable)",
    )


def parse_options(pairs: list[str], flag: str = "--opt") -> dict[str, float | int | str]:
    """``["c=0.1", "n1=60", "noise=student-t"]`` as ``{"c": 0.1, "n1": 60, "noise": ...}``.

    Integers stay integers, other numbers become floats, anything else stays text; the
    receiving settings dataclass checks types and ranges.
    """
    options: dict[str, float | int | str] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise ConfigError(f"{flag} takes KEY=VALUE (got {pair!r})")
        value: float | int | str
        try:
            value = int(text)
        except ValueError:
            try:
                value = float(text)
            except ValueError:
                value = text
        options[key] = value
    return options


def add_backend_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--backend-opt",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a backend option, e.g. --backend-opt noise=student-t --backend-opt "
        "outlier_rate=0.02 (repeatable)",
    )


def format_p(value: float | None) -> str:
    return cell(value, ".3f")


def cell(value: float | None, fmt: str) -> str:
    """A figure for a readable summary; n/a where there is none."""
    return "n/a" if value is None else format(value, fmt)


def add_rerun(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--rerun", type=Path, default=None, metavar="FILE.rrd", help="record to a rerun file"
    )
    parser.add_argument(
        "--rerun-spawn", action="store_true", help="stream to a live rerun viewer (needs a display)"
    )
    parser.add_argument(
        "--rerun-rate",
        action="append",
        default=[],
        metavar="NAME=HZ",
        help="how often the backend samples what it records (sim: body_hz, default 60; "
        "scalar_hz, default 62.5, 125 for every control tick); repeatable",
    )


def rerun_rates(args: argparse.Namespace) -> dict[str, float]:
    """The `--rerun-rate` pairs as numbers."""
    rates = parse_options(args.rerun_rate, "--rerun-rate")
    bad = [k for k, v in rates.items() if not isinstance(v, int | float)]
    if bad:
        raise ConfigError(f"--rerun-rate {bad[0]} must be a number of Hz")
    return {k: float(v) for k, v in rates.items()}
