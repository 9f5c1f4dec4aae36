"""The exoskeleton's shaping parameters: what a setting can hold, and on what range.

A setting maps parameter names to values (`bilo.backend.Setting`). The seed optimizes one, the
actuation onset; the actuation end is the second, so that multi-parameter optimizers have a
real problem (issue 8). A session optimizes a subset of them (``--param``); the others keep
the device's default behaviour.

Both are phases of the stride, :math:`S = (t - t_{HS}) / \\bar T` (`sim.controller`):

* ``onset``, the seed's :math:`p`: actuation begins when :math:`S \\ge p`. Its range is the
  seed's mapped range [0.13, 0.58], where the SSCM protocol measures the landscape.
* ``end``: actuation ends when :math:`S` reaches it, and at the latest at the leg's toe off,
  as it always does on the seed's device (no ``end`` in a setting: until toe off). Range
  [0.30, 0.65]: from early mid-stance to past every simulated subject's toe off (0.55-0.57;
  people's 0.60-0.65), where it no longer changes anything. An end at or before the onset
  never opens the valve: the device is worn unpowered.

Values are in the parameter's own units (both: fractions of a stride), so distances between
settings (e.g. "within 0.05 of the optimum") are distances in stride phase.
"""

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from bilo.errors import ConfigError
from bilo.sensor import FloatArray
from bilo.validation import check_range

# Settings such as 0.21 - 0.08 are 0.12999999999999998 in floating point.
_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Parameter:
    """One shaping parameter.

    Attributes:
        name: its key in a setting and on the command line (``--param``).
        low, high: the range a landscape is defined and measured on.
        bounds: the default search bounds of an optimizer's recommendation, inside the range
            by the seed's exploration c = 0.08 on either side (options ``<name>_min`` and
            ``<name>_max``; for the onset the seed's ``p_min`` and ``p_max``).
        unit: what its values are.
        description: one line for help texts.
    """

    name: str
    low: float
    high: float
    bounds: tuple[float, float]
    unit: str
    description: str

    @property
    def option_names(self) -> tuple[str, str]:
        """The optimizer options that override `bounds`."""
        return (
            ("p_min", "p_max") if self.name == "onset" else (f"{self.name}_min", f"{self.name}_max")
        )

    def check(self, value: float) -> float:
        """`value` if it lies in [low, high], else `ValueError` naming the parameter."""
        return check_range(self.name, value, self.low - _TOLERANCE, self.high + _TOLERANCE)

    def axis(self, step: float) -> FloatArray:
        """[low, high] at spacing `step` (the nearest that divides it), rounded to 1e-6."""
        count = round((self.high - self.low) / step)
        axis: FloatArray = np.round(np.linspace(self.low, self.high, count + 1), 6)
        return axis


# The onset's bounds are the seed's safety bounds (Koller et al. 2016, Sec. IV-C).
ONSET = Parameter(
    "onset", 0.13, 0.58, (0.21, 0.50), "stride phase", "phase at which actuation begins (p)"
)
END = Parameter(
    "end", 0.30, 0.65, (0.38, 0.57), "stride phase", "phase at which actuation ends (or toe off)"
)
#: Every parameter, in the order settings list them.
CATALOGUE: dict[str, Parameter] = {p.name: p for p in (ONSET, END)}


def never_opens(setting: Mapping[str, float]) -> bool:
    """Whether `setting`'s end comes at or before its onset, so that the valve never opens
    (module docstring). A setting without both is not judged here: False."""
    if ONSET.name in setting and END.name in setting:
        return setting[END.name] <= setting[ONSET.name]
    return False


def grid_points(axes: Sequence[ArrayLike]) -> FloatArray:
    """Every combination of the axes' values, one per row, the first axis varying slowest."""
    mesh = np.meshgrid(*(np.asarray(a, dtype=float) for a in axes), indexing="ij")
    return np.stack([m.reshape(-1) for m in mesh], axis=1)


def parameter_set(names: Iterable[str]) -> tuple[str, ...]:
    """Validated names of the parameters a session optimizes, in catalogue order."""
    chosen = list(names)
    unknown = [n for n in chosen if n not in CATALOGUE]
    if unknown:
        raise ConfigError(f"unknown parameter {unknown[0]!r}; known: {', '.join(CATALOGUE)}")
    if len(set(chosen)) != len(chosen):
        raise ConfigError(f"parameters named twice: {chosen}")
    if not chosen:
        raise ConfigError(f"no parameter to optimize; known: {', '.join(CATALOGUE)}")
    return tuple(n for n in CATALOGUE if n in chosen)


def check_setting(
    setting: Mapping[str, float], parameters: tuple[str, ...], who: str
) -> tuple[float, ...]:
    """The values of `setting` in the order of `parameters`, each checked against its range.

    `ConfigError` (naming `who`) when the setting holds other parameters than `parameters`.
    """
    if set(setting) != set(parameters):
        raise ConfigError(f"{who} takes the parameters {list(parameters)} (got {sorted(setting)})")
    return tuple(CATALOGUE[name].check(float(setting[name])) for name in parameters)


def require_parameters(
    parameters: tuple[str, ...], supported: tuple[tuple[str, ...], ...], who: str
) -> None:
    """`ConfigError` unless `parameters` is one of the sets `who` supports."""
    if parameters not in supported:
        choices = " or ".join("+".join(s) for s in supported)
        raise ConfigError(f"{who} takes settings of {choices} (got {'+'.join(parameters)})")
