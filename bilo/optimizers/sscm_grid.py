r"""The brute-force baseline: the SSCM protocol as an online method (seed Sec. IV-A).

The settings of a grid over the search bounds, each held for `condition_breaths` breaths (six
minutes, as the seed's SSCM conditions) in a seeded random order, each scored by the mean of its
last half (the seed's last three minutes of six). When the grid is done the recommendation is
the minimum, within the bounds, of a least-squares polynomial through the scores: the seed's
cubic in one dimension, a full quadratic in more (a cubic in n dimensions needs more settings
than a session holds); before that it is the start. Afterwards the method holds its
recommendation. With the defaults, the 7 settings of one dimension take 42 minutes of a 50-minute
session; in two, a 3 x 3 grid of 5-minute conditions takes 45.
"""

import itertools
from dataclasses import dataclass

import numpy as np

from bilo.optimizers.base import OptimizerRequest
from bilo.optimizers.windowed import Bounds, WindowedOptimizer, split_options
from bilo.sensor import FloatArray
from bilo.sscm import fit_cubic, minimum
from bilo.validation import check_int

_FINE = 101


@dataclass(frozen=True)
class SscmSettings:
    """Attributes:
    grid_points: settings per parameter (0: 7 in one dimension, 3 per parameter in more).
    condition_breaths: breaths per setting (0: 114, six minutes, in one dimension; 95 in more).
    """

    grid_points: int = 0
    condition_breaths: int = 0

    def __post_init__(self) -> None:
        if self.grid_points:
            check_int("grid_points", self.grid_points, 3, 50)
        if self.condition_breaths:
            check_int("condition_breaths", self.condition_breaths, 10, None)


def _quadratic_terms(u: FloatArray) -> FloatArray:
    """Columns 1, u_j, u_j u_k (j <= k) of a full quadratic in the rows of `u`."""
    n = u.shape[1]
    columns = [np.ones(len(u))] + [u[:, j] for j in range(n)]
    columns += [u[:, j] * u[:, k] for j, k in itertools.combinations_with_replacement(range(n), 2)]
    return np.column_stack(columns)


class SscmOptimizer(WindowedOptimizer):
    """The grid, then the fitted polynomial's minimum; see the module docstring."""

    name = "sscm"

    def __init__(self, request: OptimizerRequest, settings: SscmSettings, bounds: Bounds) -> None:
        n = len(request.parameters)
        points = settings.grid_points or (7 if n == 1 else 3)
        breaths = settings.condition_breaths or (114 if n == 1 else 95)
        super().__init__(request, bounds, breaths)
        self.settings = settings
        axes = [np.linspace(0.0, 1.0, points)] * n
        grid = np.array(list(itertools.product(*axes)))
        order = np.random.default_rng([request.seed, 0x55C]).permutation(len(grid))
        self._grid = [bounds.from_unit(u) for u in grid[order]]
        self._scored: list[tuple[FloatArray, float]] = []
        self._best = self.start

    def _score(self, h_s: list[float], y: list[float]) -> float:
        return float(np.mean(y[len(y) // 2 :]))

    def _propose(self) -> FloatArray:
        done = len(self._scored)
        return self._grid[done] if done < len(self._grid) else self._best

    def _observe(self, candidate: FloatArray, estimate: float) -> None:
        if len(self._scored) >= len(self._grid):
            return
        self._scored.append((candidate, estimate))
        if len(self._scored) == len(self._grid):
            self._best = self._fitted_minimum()

    def _fitted_minimum(self) -> FloatArray:
        x = np.array([c for c, _ in self._scored])
        cost = np.array([v for _, v in self._scored])
        if x.shape[1] == 1:
            lo, hi = float(self.bounds.low[0]), float(self.bounds.high[0])
            return np.array([minimum(fit_cubic(x[:, 0], cost), lo, hi)])
        u = self.bounds.to_unit(x)
        coefficients, *_ = np.linalg.lstsq(_quadratic_terms(u), cost, rcond=None)
        axes = [np.linspace(0.0, 1.0, _FINE)] * x.shape[1]
        fine = np.array(list(itertools.product(*axes)))
        return self.bounds.from_unit(fine[int(np.argmin(_quadratic_terms(fine) @ coefficients))])

    @property
    def recommendation(self) -> FloatArray:
        return self._best.copy()


def create(request: OptimizerRequest) -> SscmOptimizer:
    """Entry point of group ``bilo.optimizers``."""
    own, bounds = split_options(request.options, ("grid_points", "condition_breaths"), "sscm")
    return SscmOptimizer(request, SscmSettings(**own), Bounds.of(request.parameters, bounds))
