r"""CMA-ES over evaluation windows (Zhang et al. 2017, Science 356:1280-1284).

Zhang et al. optimized four torque parameters of an ankle exoskeleton with the covariance matrix
adaptation evolution strategy (Hansen and Ostermeier 2001), each candidate walked for two minutes
and scored by a first-order fit to its breaths, eight candidates a generation. Here each
candidate is scored by `bilo.optimizers.windowed.steady_estimate` over `window_breaths` breaths
(38, two minutes), and the strategy is pycma's (`cma` package) with its default population
:math:`4 + \lfloor 3 \ln n \rfloor` (4 in 1-D, 6 in 2-D; Zhang et al. used 8 for n = 4, which is
pycma's value there too), the start as the initial mean and `sigma0` (0.3 of the box by
default) as the initial step size. The search runs in the unit box, bounded by pycma's own
`BoundTransform` (pycma's built-in bounds handling needs n >= 2), so every candidate evaluated
lies within the safety bounds. The recommendation is the distribution's mean, within bounds.
"""

from dataclasses import dataclass
from typing import Any

import cma
import numpy as np

from bilo.optimizers.base import OptimizerRequest
from bilo.optimizers.windowed import WINDOW_BREATHS, Bounds, WindowedOptimizer, split_options
from bilo.sensor import FloatArray
from bilo.validation import check_int, check_range


@dataclass(frozen=True)
class CmaesSettings:
    """Attributes:
    window_breaths: breaths per candidate.
    sigma0: initial step size as a fraction of each bound's width.
    popsize: candidates per generation; 0 takes pycma's default.
    """

    window_breaths: int = WINDOW_BREATHS
    sigma0: float = 0.3
    popsize: int = 0

    def __post_init__(self) -> None:
        check_int("window_breaths", self.window_breaths, 6, None)
        check_range("sigma0", self.sigma0, 0.0, 1.0, low_open=True)
        check_int("popsize", self.popsize, 0, 1000)


class CmaesOptimizer(WindowedOptimizer):
    """CMA-ES, one candidate per window; see the module docstring."""

    name = "cmaes"

    def __init__(self, request: OptimizerRequest, settings: CmaesSettings, bounds: Bounds) -> None:
        super().__init__(request, bounds, settings.window_breaths)
        self.settings = settings
        n = len(request.parameters)
        options: dict[str, Any] = {"seed": request.seed + 1, "verbose": -9}
        if settings.popsize:
            options["popsize"] = settings.popsize
        # pycma's seed 0 means "from the clock"; + 1 keeps every run's seed deterministic.
        self._unit = cma.BoundTransform([[0.0] * n, [1.0] * n])
        self._es = cma.CMAEvolutionStrategy(
            list(bounds.to_unit(self.start)), settings.sigma0, options
        )
        self._generation: list[np.ndarray] = []
        self._scores: list[float] = []
        self._pending: list[np.ndarray] = []

    def _propose(self) -> FloatArray:
        if not self._pending:
            self._generation = [np.asarray(x, dtype=float) for x in self._es.ask()]
            self._scores = []
            self._pending = list(self._generation)
        return self.bounds.from_unit(self._unit.transform(self._pending[0]))

    def _observe(self, candidate: FloatArray, estimate: float) -> None:
        self._pending.pop(0)
        self._scores.append(estimate)
        if not self._pending:
            self._es.tell(self._generation, self._scores)

    @property
    def recommendation(self) -> FloatArray:
        return self.bounds.from_unit(self._unit.transform(np.asarray(self._es.mean, dtype=float)))


def create(request: OptimizerRequest) -> CmaesOptimizer:
    """Entry point of group ``bilo.optimizers``."""
    own, bounds = split_options(request.options, ("window_breaths", "sigma0", "popsize"), "cmaes")
    return CmaesOptimizer(request, CmaesSettings(**own), Bounds.of(request.parameters, bounds))
