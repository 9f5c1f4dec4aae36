r"""Bayesian optimization over evaluation windows (Ding et al. 2018, Science Robotics 3:eaar5438;
Kim et al. 2017, PLoS One 12:e0184054).

Ding et al. tuned two hip-assistance parameters with a Gaussian process of the metabolic cost
and expected improvement, each condition two minutes scored by a first-order fit to its breaths,
and converged in about 21 minutes. Here each candidate is scored by
`bilo.optimizers.windowed.steady_estimate` over `window_breaths` breaths (38, two minutes).

The GP is a small numpy/scipy one: bilo/ runs on the rig PC with numpy and scipy only, and the
well-kept GP libraries (scikit-learn, BoTorch/GPyTorch) would bring a large or a GPU stack for
what is a few dozen points. Inputs are scaled to the unit box, outputs standardised; the kernel
is Matern 5/2 with one length scale per parameter,

.. math::

    k(u, u') = \sigma_f^2 \left(1 + \sqrt5 r + \tfrac53 r^2\right) e^{-\sqrt5 r}, \qquad
    r^2 = \sum_j (u_j - u'_j)^2 / \ell_j^2,

plus white noise :math:`\sigma_n^2`; :math:`(\ell, \sigma_f, \sigma_n)` maximise the log
marginal likelihood: :math:`\ell_j` on a grid of 12 values in [0.05, 5] and
:math:`\sigma_n / \sigma_f` of 8 in [0.05, 3] (window estimates are noisy), with
:math:`\sigma_f^2 = z^\top \tilde K^{-1} z / n` in closed form for each. A grid rather than
a gradient search: it is deterministic and cheap for a few dozen points and parameters. The first
`initial` candidates are the start and evenly spread points of a seeded Latin hypercube; then
each candidate maximises expected improvement over the best posterior mean,

.. math::

    \mathrm{EI}(u) = (\mu^* - \mu(u)) \Phi(z) + s(u) \varphi(z), \qquad
    z = (\mu^* - \mu(u)) / s(u),

on a grid of 201 points in 1-D, else 2000 seeded random points. The recommendation is the
posterior mean's minimiser on the same points (the start until the initial design is done).
"""

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor, cho_solve
from scipy.stats import norm

from bilo.optimizers.base import OptimizerRequest
from bilo.optimizers.windowed import WINDOW_BREATHS, Bounds, WindowedOptimizer, split_options
from bilo.sensor import FloatArray
from bilo.validation import check_int

# The hyperparameter grid: length scales (unit box) and noise-to-signal SD ratios.
_LENGTHS = tuple(np.geomspace(0.05, 5.0, 12))
_NOISE_RATIOS = tuple(np.geomspace(0.05, 3.0, 8))
_RANDOM_CANDIDATES = 2000
_GRID_1D = 201


@dataclass(frozen=True)
class BoSettings:
    """Attributes:
    window_breaths: breaths per candidate.
    initial: candidates of the initial design (the start included) before expected improvement.
    """

    window_breaths: int = WINDOW_BREATHS
    initial: int = 4

    def __post_init__(self) -> None:
        check_int("window_breaths", self.window_breaths, 6, None)
        check_int("initial", self.initial, 2, 100)


def matern52(a: FloatArray, b: FloatArray, length: FloatArray, sigma_f: float) -> FloatArray:
    """The Matern 5/2 kernel matrix between the rows of `a` and `b`."""
    r = np.sqrt(np.sum(((a[:, None, :] - b[None, :, :]) / length) ** 2, axis=-1))
    s5r = np.sqrt(5.0) * r
    k: FloatArray = sigma_f**2 * (1.0 + s5r + 5.0 / 3.0 * r**2) * np.exp(-s5r)
    return k


@dataclass(frozen=True)
class GaussianProcess:
    """A GP fitted to points `u` (unit box) and standardised values; see the module docstring."""

    u: FloatArray
    length: FloatArray
    sigma_f: float
    sigma_n: float
    factor: tuple[FloatArray, bool]
    alpha: FloatArray

    @classmethod
    def fit(cls, u: FloatArray, z: FloatArray) -> "GaussianProcess":
        best: tuple[float, FloatArray, float, float] | None = None
        for length in itertools.product(_LENGTHS, repeat=u.shape[1]):
            correlation = matern52(u, u, np.array(length), 1.0)
            for ratio in _NOISE_RATIOS:
                k = correlation + (ratio**2 + 1e-9) * np.eye(len(u))
                factor = cho_factor(k, lower=True)
                # The signal variance that maximises the likelihood for this shape, in closed
                # form; the rest of the likelihood is then a function of the shape alone.
                variance = max(float(z @ cho_solve(factor, z)) / len(u), 1e-12)
                log_det = 2.0 * np.sum(np.log(np.diag(factor[0])))
                nll = 0.5 * len(u) * np.log(variance) + 0.5 * log_det
                if best is None or nll < best[0]:
                    best = (nll, np.array(length), ratio, variance)
        assert best is not None
        _, length_best, ratio_best, variance_best = best
        sigma_f = float(np.sqrt(variance_best))
        sigma_n = ratio_best * sigma_f
        k = matern52(u, u, length_best, sigma_f) + (sigma_n**2 + 1e-9) * np.eye(len(u))
        factor = cho_factor(k, lower=True)
        return cls(u, length_best, sigma_f, sigma_n, factor, cho_solve(factor, z))

    def predict(self, v: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Posterior mean and SD of the latent cost at the rows of `v` (standardised units)."""
        k_star = matern52(v, self.u, self.length, self.sigma_f)
        mean = k_star @ self.alpha
        w = cho_solve(self.factor, k_star.T)
        variance = self.sigma_f**2 - np.sum(k_star * w.T, axis=1)
        sd: FloatArray = np.sqrt(np.maximum(variance, 1e-12))
        return mean, sd


def expected_improvement(mean: FloatArray, sd: FloatArray, best: float) -> FloatArray:
    """EI of minimisation below `best` (standardised units)."""
    z = (best - mean) / sd
    ei: FloatArray = (best - mean) * norm.cdf(z) + sd * norm.pdf(z)
    return ei


class BayesianOptimizer(WindowedOptimizer):
    """GP + expected improvement, one candidate per window; see the module docstring."""

    name = "bo"

    def __init__(self, request: OptimizerRequest, settings: BoSettings, bounds: Bounds) -> None:
        super().__init__(request, bounds, settings.window_breaths)
        self.settings = settings
        n_dim = len(request.parameters)
        rng = np.random.default_rng([request.seed, 0xB0])
        # A Latin hypercube: one point in each of `initial - 1` slices of every axis.
        count = settings.initial - 1
        design = np.arange(count)[:, None] + rng.random((count, n_dim))
        for j in range(n_dim):
            design[:, j] = rng.permutation(design[:, j])
        self._initial = [bounds.to_unit(self.start), *(design / count)]
        if n_dim == 1:
            self._points = np.linspace(0.0, 1.0, _GRID_1D)[:, None]
        else:
            self._points = rng.random((_RANDOM_CANDIDATES, n_dim))
        self._u: list[FloatArray] = []
        self._cost: list[float] = []
        self._posterior: tuple[FloatArray, FloatArray] | None = None
        self._best = self.start

    def _propose(self) -> FloatArray:
        if self._posterior is None:
            return self.bounds.from_unit(self._initial[len(self._u)])
        mean, sd = self._posterior
        ei = expected_improvement(mean, sd, float(mean.min()))
        return self.bounds.from_unit(self._points[int(np.argmax(ei))])

    def _observe(self, candidate: FloatArray, estimate: float) -> None:
        self._u.append(self.bounds.to_unit(candidate))
        self._cost.append(estimate)
        if len(self._u) < len(self._initial):
            return
        y = np.asarray(self._cost)
        scale = float(y.std()) or 1.0
        gp = GaussianProcess.fit(np.asarray(self._u), (y - y.mean()) / scale)
        self._posterior = gp.predict(self._points)
        self._best = self.bounds.from_unit(self._points[int(np.argmin(self._posterior[0]))])

    @property
    def recommendation(self) -> FloatArray:
        return self._best.copy()


def create(request: OptimizerRequest) -> BayesianOptimizer:
    """Entry point of group ``bilo.optimizers``."""
    own, bounds = split_options(request.options, ("window_breaths", "initial"), "bo")
    return BayesianOptimizer(request, BoSettings(**own), Bounds.of(request.parameters, bounds))
