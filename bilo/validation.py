"""Small checks used by the configuration dataclasses at their edge.

Each raises `ConfigError` with the field's name and the allowed range, so that a user who passes
`--minutes -3` reads `minutes must be > 0 (got -3)` rather than a traceback from deep inside.
"""

import math
from collections.abc import Mapping
from typing import Any

from bilo.errors import ConfigError


def check_range(
    name: str,
    value: float,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """Return `value` if it is finite and within the given bounds, else raise `ConfigError`."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name} must be a number (got {value!r})")
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be finite (got {value})")
    too_low = low is not None and (value <= low if low_open else value < low)
    too_high = high is not None and (value >= high if high_open else value > high)
    if too_low or too_high:
        raise ConfigError(
            f"{name} must be in {_describe(low, high, low_open, high_open)} (got {value})"
        )
    return float(value)


def check_int(name: str, value: int, low: int | None = None, high: int | None = None) -> int:
    """Return `value` if it is an integer within [low, high], else raise `ConfigError`."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{name} must be an integer (got {value!r})")
    if (low is not None and value < low) or (high is not None and value > high):
        raise ConfigError(
            f"{name} must be an integer in {_describe(low, high, False, False)} (got {value})"
        )
    return value


def _describe(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    left = "(" if low_open or low is None else "["
    right = ")" if high_open or high is None else "]"
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    return f"{left}{lo}, {hi}{right}"


def split_known(
    options: Mapping[str, Any], first: tuple[str, ...], second: tuple[str, ...], what: str
) -> tuple[dict[str, Any], dict[str, Any]]:
    """`options` split into those named in `first` and those in `second`.

    Raises `ConfigError` naming any other option and every known one, e.g. ``unknown sim
    option(s) ['speed'] (known: [...])`` for `what` = ``"sim option"``.
    """
    unknown = sorted(set(options) - set(first) - set(second))
    if unknown:
        raise ConfigError(f"unknown {what}(s) {unknown} (known: {sorted(first + second)})")
    return (
        {k: v for k, v in options.items() if k in first},
        {k: v for k, v in options.items() if k in second},
    )
