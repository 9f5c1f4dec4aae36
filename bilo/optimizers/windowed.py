r"""Optimizers that evaluate one setting at a time over a window of breaths.

CMA-ES (Zhang et al. 2017), Bayesian optimization (Ding et al. 2018; Kim et al. 2017) and the
SSCM brute force hold each candidate setting for a window of breaths and score it by the
window's estimate of its steady-state cost: the constant model of the seed's eqs. 4-8 through
the sensor dynamics (`bilo.fit`, order 0), whose :math:`\lambda_0` is the cost the breaths were
heading to, :math:`\bar y_1` absorbing where they started (the previous setting's level). Zhang
et al. scored their two-minute conditions the same way, by a first-order fit to the breaths.

`WindowedOptimizer` holds the bookkeeping; a method supplies `_propose` (the next candidate)
and `_observe` (what a scored candidate teaches it) and its `recommendation`.
"""

from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from bilo.errors import ConfigError
from bilo.fit import fit_polynomial
from bilo.optimizers.base import Optimizer, OptimizerRequest, StateValue, as_setting
from bilo.parameters import CATALOGUE
from bilo.sensor import FloatArray
from bilo.validation import check_int, check_range, split_known

#: Search bounds per shaping parameter when a run gives none (`bilo.parameters`).
DEFAULT_BOUNDS = {name: parameter.bounds for name, parameter in CATALOGUE.items()}
#: The options that override them.
BOUND_OPTIONS = tuple(n for parameter in CATALOGUE.values() for n in parameter.option_names)
# Two minutes of breaths at about 19 a minute: the condition length of Zhang et al. 2017 and
# Ding et al. 2018.
WINDOW_BREATHS = 38


def steady_estimate(h_s: ArrayLike, y: ArrayLike, tau_s: float) -> float:
    """The steady-state cost a window of breaths at one setting was heading to (W/kg)."""
    h = np.asarray(h_s, dtype=float)
    fit = fit_polynomial(h, np.zeros(h.size), y, tau_s, order=0)
    return float(fit.coefficients[0])


@dataclass(frozen=True)
class Bounds:
    """Box bounds of the search, one (low, high) per parameter."""

    low: FloatArray
    high: FloatArray

    @classmethod
    def of(cls, parameters: tuple[str, ...], options: Mapping[str, Any]) -> "Bounds":
        """Bounds from ``p_min``/``p_max`` (the onset, as for the seed's optimizer),
        ``<name>_min``/``<name>_max`` (the others) or the defaults of `DEFAULT_BOUNDS`;
        `ConfigError` for a parameter with neither."""
        low, high = [], []
        for name in parameters:
            if name not in DEFAULT_BOUNDS:
                raise ConfigError(f"no search bounds known for parameter {name!r}")
            lo, hi = DEFAULT_BOUNDS[name]
            low_option, high_option = CATALOGUE[name].option_names
            lo = float(options.get(low_option, lo))
            hi = float(options.get(high_option, hi))
            check_range(f"{name} lower bound", lo, 0.0, 1.0)
            check_range(f"{name} upper bound", hi, 0.0, 1.0)
            if lo >= hi:
                raise ConfigError(f"the bounds of {name} must have low < high (got {lo}, {hi})")
            low.append(lo)
            high.append(hi)
        return cls(np.array(low), np.array(high))

    def clip(self, x: ArrayLike) -> FloatArray:
        clipped: FloatArray = np.clip(np.asarray(x, dtype=float), self.low, self.high)
        return clipped

    def to_unit(self, x: ArrayLike) -> FloatArray:
        unit: FloatArray = (np.asarray(x, dtype=float) - self.low) / (self.high - self.low)
        return unit

    def from_unit(self, u: ArrayLike) -> FloatArray:
        x: FloatArray = self.low + np.asarray(u, dtype=float) * (self.high - self.low)
        return x


def split_options(
    options: Mapping[str, Any], own: tuple[str, ...], method: str
) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the method's own options, the bounds options such as p_min/p_max); unknown names are an
    error."""
    return split_known(options, own, BOUND_OPTIONS, f"{method} setting")


class WindowedOptimizer(Optimizer):
    """One candidate per window of `window_breaths` breaths, scored by `steady_estimate`."""

    decision_keys = ("estimate", "window_breaths", "evaluation")

    def __init__(
        self, request: OptimizerRequest, bounds: Bounds, window_breaths: int = WINDOW_BREATHS
    ) -> None:
        self.parameters = request.parameters
        self.bounds = bounds
        self.tau_s = check_range("tau_s", request.tau_s, 0.0, None, low_open=True)
        self.window_breaths = check_int("window_breaths", window_breaths, 6, None)
        self.evaluations = 0
        self.updates = 0
        self._start = bounds.clip(request.start)
        self._candidate: FloatArray | None = None
        self._h: list[float] = []
        self._y: list[float] = []

    @abstractmethod
    def _propose(self) -> FloatArray:
        """The next candidate to evaluate (within the bounds)."""

    @abstractmethod
    def _observe(self, candidate: FloatArray, estimate: float) -> None:
        """Learn from a candidate's steady-cost estimate."""

    def _score(self, h_s: list[float], y: list[float]) -> float:
        """A window's cost: by default the steady state its breaths were heading to."""
        return steady_estimate(h_s, y, self.tau_s)

    def ask(self) -> FloatArray:
        if self._candidate is None:
            self._candidate = self.bounds.clip(self._propose())
        return self._candidate.copy()

    def tell(self, setting: FloatArray, h_s: float, y: float) -> dict[str, StateValue] | None:
        if self._candidate is None:
            self._candidate = self.bounds.clip(as_setting(setting))
        self._h.append(float(h_s))
        self._y.append(float(y))
        if len(self._y) < self.window_breaths:
            return None
        estimate = self._score(self._h, self._y)
        candidate = self._candidate
        self._candidate = None
        self._h.clear()
        self._y.clear()
        self.evaluations += 1
        before = self.recommendation.copy()
        self._observe(candidate, estimate)
        if not np.array_equal(before, self.recommendation):
            self.updates += 1
        return {
            "estimate": estimate,
            "window_breaths": self.window_breaths,
            "evaluation": self.evaluations,
        }

    def interrupted(self) -> None:
        """Breaths before a disturbance say nothing about the candidate: measure it anew."""
        self._h.clear()
        self._y.clear()

    @property
    def steps(self) -> int:
        """Changes of the recommendation."""
        return self.updates

    def state(self) -> dict[str, StateValue]:
        return {"evaluations": self.evaluations, "updates": self.updates, "i": len(self._y)}

    @property
    def start(self) -> FloatArray:
        return self._start.copy()
