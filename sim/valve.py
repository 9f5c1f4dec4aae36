"""Pressure in one pneumatic muscle behind a proportional valve and its tubing.

A valve command reaches the muscle's pressure after the seed's electromechanical delay (28 ms,
valve, tubing and load cell together), then the pressure moves towards 600 kPa (ON) or 150 kPa
(OFF) as a first-order lag. The lag is computed exactly between commands, so a step response
does not depend on how often it is sampled.

The time constant, 50 ms by default for filling and emptying alike, is our estimate, not a
figure from the seed: a muscle of about 0.2 l and 2 m of 6 mm tubing (about 0.06 l) behind a
valve of sonic conductance about 1.5 l/(s bar) (ISO 6358; a fast proportional spool valve)
passes, mostly choked from a 7 bar absolute supply, roughly 8 normal litres per second, so a
450 kPa step of that 0.26 l volume takes about 0.15 s, three time constants of 50 ms. (Gordon,
Sawicki and Ferris 2006, J. Biomech. 39:1832-1841, characterise such muscles on an ankle-foot
orthosis; a measured force response of the seed's device would replace this estimate.)
"""

import math
from collections import deque
from dataclasses import dataclass

from bilo.validation import check_range


@dataclass(frozen=True)
class ValveConfig:
    """The pneumatics of one leg.

    Attributes:
        on_pa: gauge pressure while the valve is ON (seed: 600 kPa).
        off_pa: gauge pressure while OFF (seed: 150 kPa, which fills the dead volume).
        delay_s: electromechanical delay from command to pressure change (seed: 28 ms).
        rise_s: time constant of filling towards `on_pa`.
        fall_s: time constant of emptying towards `off_pa`.
    """

    on_pa: float = 600.0e3
    off_pa: float = 150.0e3
    delay_s: float = 0.028
    rise_s: float = 0.05
    fall_s: float = 0.05

    def __post_init__(self) -> None:
        check_range("on_pa", self.on_pa, 0.0, 1.0e6, low_open=True)
        check_range("off_pa", self.off_pa, 0.0, self.on_pa)
        check_range("delay_s", self.delay_s, 0.0, 0.2)
        check_range("rise_s", self.rise_s, 0.001, 1.0)
        check_range("fall_s", self.fall_s, 0.001, 1.0)


class PressureLine:
    """The pressure of one muscle as a function of its valve commands; time only moves forward."""

    def __init__(self, config: ValveConfig | None = None, time: float = 0.0) -> None:
        self.config = config or ValveConfig()
        self._time = time
        self._pressure = self.config.off_pa
        self._on = False
        self._commanded = False
        # (time the command reaches the muscle, ON?) for commands still in the delay line.
        self._pending: deque[tuple[float, bool]] = deque()

    @property
    def pressure(self) -> float:
        """Gauge pressure (Pa) at the last time passed to `advance`."""
        return self._pressure

    def command(self, time: float, on: bool) -> None:
        """The valve is commanded ON or OFF at `time` (only changes matter)."""
        if on != self._commanded:
            self._commanded = on
            self._pending.append((time + self.config.delay_s, on))

    def advance(self, time: float) -> float:
        """Move to `time` and return the pressure there (Pa)."""
        pending = self._pending
        while pending and pending[0][0] <= time:
            at, on = pending.popleft()
            self._relax(at)
            self._on = on
        self._relax(time)
        return self._pressure

    def _relax(self, time: float) -> None:
        dt = time - self._time
        if dt <= 0.0:
            return
        config = self.config
        target, tau = (config.on_pa, config.rise_s) if self._on else (config.off_pa, config.fall_s)
        # A settled pressure stays exactly where it is: the exponential is skipped, not changed.
        if self._pressure != target:
            self._pressure = target + (self._pressure - target) * math.exp(-dt / tau)
        self._time = time
