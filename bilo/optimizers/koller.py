r"""The seed's optimizer: gradient descent with oscillating exploration, growing windows and
Akaike-weight confidence (Koller, Gates, Ferris and Remy, RSS 2016, Sec. IV-B, eqs. 2-13).

About the current setting :math:`p_k` the method measures breaths in thirds below, at and above
:math:`p_k` (eq. 2); after :math:`n_{f+1}` breaths it fits a constant and a linear cost model
through the sensor dynamics (eqs. 4-8) to *all* breaths about :math:`p_k` and compares them by
Akaike weights (eqs. 10-11). If the linear model's weight :math:`w_1` exceeds
:math:`w_\mathrm{thresh}` it steps along the gradient :math:`\lambda_1^*` (eq. 12) with the
decaying gain of eq. 13; otherwise it collects a longer window (eq. 3) in the reverse order and
tries again.

Units: :math:`p` is a fraction of the stride and :math:`\lambda_1` is in W/kg per unit
:math:`p`, so the seed's garbled Table I entry "500 per percent of stride" is read as
:math:`\alpha_0 = 0.05\ (\mathrm{W\,kg^{-1}})^{-1}` (`../shared/spec/algorithm.md` Sec. 5).
"""

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from bilo.aic import aic, akaike_weights
from bilo.errors import ConfigError
from bilo.fit import Fit, fit_polynomial
from bilo.optimizers.base import Optimizer, OptimizerRequest, StateValue, as_setting
from bilo.sensor import FloatArray, propagate
from bilo.validation import check_int, check_range

# The board refuses SET outside this range (hardware-protocol.md); host bounds must lie inside.
BOARD_RANGE = (0.05, 0.95)


@dataclass(frozen=True)
class KollerSettings:
    """Table I of the seed, every value a field, validated on construction.

    Attributes:
        t_end_min: session length (min); the default of `bilo run --minutes`.
        c: perturbation about p_k (fraction of stride).
        n1: breaths of the first evaluation window about each p_k.
        delta: window growth after each failed confidence test (eq. 3).
        gamma: exponent of the step-size schedule (eq. 13), in (0, 1].
        alpha0: step gain (W/kg)^-1 with p as a fraction of the stride (see module docstring).
        a0: the schedule's offset A_0 (eq. 13).
        w_thresh: Akaike weight of the linear model needed to take a step; not readable in the
            seed (its Fig. 7 passes 0.91 and fails 0.50), 0.9 by default.
        p_min, p_max: the hardware safety bounds on p_k.
        tau_s: the metabolic time constant used in the sensor model; the seed used each subject's
            tau from the SSCM day, 42 s is the literature default.
    """

    t_end_min: float = 50.0
    c: float = 0.08
    n1: int = 90
    delta: float = 0.5
    gamma: float = 0.75
    alpha0: float = 0.05
    a0: float = 1.0
    w_thresh: float = 0.9
    p_min: float = 0.21
    p_max: float = 0.50
    tau_s: float = 42.0

    def __post_init__(self) -> None:
        check_range("t_end_min", self.t_end_min, 0, None, low_open=True)
        check_range("c", self.c, 0, 0.3, low_open=True)
        check_int("n1", self.n1, 6, None)
        check_range("delta", self.delta, 0, None)
        check_range("gamma", self.gamma, 0, 1, low_open=True)
        check_range("alpha0", self.alpha0, 0, None, low_open=True)
        check_range("a0", self.a0, 0, None, low_open=True)
        check_range("w_thresh", self.w_thresh, 0, 1, low_open=True, high_open=True)
        check_range("p_min", self.p_min, *BOARD_RANGE)
        check_range("p_max", self.p_max, *BOARD_RANGE)
        if self.p_min >= self.p_max:
            raise ConfigError(f"p_min must be < p_max (got {self.p_min} >= {self.p_max})")
        low, high = BOARD_RANGE
        if self.p_min - self.c < low or self.p_max + self.c > high:
            raise ConfigError(
                f"c must keep p_min - c and p_max + c within the board's [{low}, {high}] "
                f"(got c={self.c} with bounds [{self.p_min}, {self.p_max}])"
            )
        check_range("tau_s", self.tau_s, 0, None, low_open=True)

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> "KollerSettings":
        """Settings with the given fields overridden; unknown names are an error."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ConfigError(f"unknown koller setting(s) {unknown} (known: {sorted(known)})")
        return cls(**{**asdict(cls()), **options})


def exploration_sign(i: int, f: int, n_f: int, n_next: int) -> int:
    """Eq. 2: -1, 0 or +1 for breath `i` of the window (n_f, n_next] after `f` failed tests.

    A fresh evaluation (f = 0) runs below, at and above p_k in thirds; each re-evaluation runs in
    the reverse order of the previous one.
    """
    flip = -1 if f % 2 else 1
    if 3 * i <= n_next + 2 * n_f:
        return -flip
    if 3 * i > 2 * n_next + n_f:
        return flip
    return 0


def window_end(n1: int, delta: float, f: int, n_f: int) -> int:
    """Eq. 3: the breath count n_{f+1} = n1 (1 + delta f) + n_f at which the next test is due."""
    return n_f + round(n1 * (1.0 + delta * f))


def step_size(k: int, alpha0: float, a0: float, gamma: float) -> float:
    """Eq. 13: alpha_k = alpha0 A0 / (A0 + k^gamma)."""
    return alpha0 * a0 / (a0 + math.pow(k, gamma))


def linear_model_weight(fit0: Fit, fit1: Fit) -> float:
    """Eqs. 10-11 with R = 2: the Akaike weight w_1 of the linear against the constant model."""
    weights = akaike_weights([aic(fit0.sse, fit0.n, m=1), aic(fit1.sse, fit1.n, m=2)])
    return float(weights[1])


class KollerOptimizer(Optimizer):
    """The seed's method as a breath-level ask/tell object (one parameter, the onset p)."""

    name = "koller"
    decision_keys = ("w_1", "lambda_0", "lambda_1", "y_bar_1", "window_breaths", "passed", "alpha")

    def __init__(self, settings: KollerSettings, p_start: float, parameter: str = "onset") -> None:
        check_range("p_start", p_start, settings.p_min, settings.p_max)
        self.settings = settings
        self.parameters = (parameter,)
        self.k = 1
        self.f = 0
        self.n_f = 0
        self.n_next = window_end(settings.n1, settings.delta, 0, 0)
        self.p_k = float(p_start)
        self.last_fit: Fit | None = None
        self.w1: float | None = None
        self._h: list[float] = []
        self._p: list[float] = []
        self._y: list[float] = []

    @property
    def i(self) -> int:
        """Breaths measured about the current p_k."""
        return len(self._y)

    @property
    def recommendation(self) -> FloatArray:
        return as_setting(self.p_k)

    @property
    def steps(self) -> int:
        return self.k - 1

    def ask(self) -> FloatArray:
        sign = exploration_sign(self.i + 1, self.f, self.n_f, self.n_next)
        return as_setting(self.p_k + sign * self.settings.c)

    def interrupted(self) -> None:
        """Start a fresh evaluation about the same p_k (same k, f = 0, first window)."""
        self.f = 0
        self.n_f = 0
        self.n_next = window_end(self.settings.n1, self.settings.delta, 0, 0)
        self._drop_window()

    def _drop_window(self) -> None:
        self._h.clear()
        self._p.clear()
        self._y.clear()

    def tell(self, setting: FloatArray, h_s: float, y: float) -> dict[str, StateValue] | None:
        self._h.append(float(h_s))
        self._p.append(float(as_setting(setting)[0]))
        self._y.append(float(y))
        if self.i < self.n_next:
            return None
        return self._evaluate()

    def _evaluate(self) -> dict[str, StateValue]:
        s = self.settings
        fit0 = fit_polynomial(self._h, self._p, self._y, s.tau_s, order=0)
        fit1 = fit_polynomial(self._h, self._p, self._y, s.tau_s, order=1)
        self.last_fit = fit1
        self.w1 = linear_model_weight(fit0, fit1)
        gradient = float(fit1.coefficients[1])
        decision: dict[str, StateValue] = {
            "w_1": self.w1,
            "lambda_0": float(fit1.coefficients[0]),
            "lambda_1": gradient,
            "y_bar_1": fit1.y1,
            "window_breaths": self.i,
            "passed": self._confident(self.w1),
            "alpha": None,
        }
        if decision["passed"]:
            alpha = step_size(self.k, s.alpha0, s.a0, s.gamma)
            self.p_k = float(np.clip(self.p_k - alpha * gradient, s.p_min, s.p_max))
            self.k += 1
            self.f = 0
            self.n_f = 0
            self._drop_window()
            decision["alpha"] = alpha
        else:
            self.f += 1
            self.n_f = self.n_next
        self.n_next = window_end(s.n1, s.delta, self.f, self.n_f)
        return decision

    def _confident(self, w1: float) -> bool:
        """The seed's confidence test: take a step when the linear model's weight passes."""
        return w1 > self.settings.w_thresh

    def state(self) -> dict[str, StateValue]:
        return {
            "p_k": self.p_k,
            "k": self.k,
            "f": self.f,
            "n_f": self.n_f,
            "n_next": self.n_next,
            "i": self.i,
        }


def window_estimate(
    window: Sequence[Mapping[str, Any]], decision: Mapping[str, Any], tau_s: float
) -> FloatArray:
    """The linear model's breaths y_bar over an evaluation window, redrawn from the records.

    `window` are the window's breath records (``p_i``, ``h_s``), `decision` the record of the
    breath that closed it (``lambda_0``, ``lambda_1``, ``y_bar_1``).
    """
    p = np.array([r["p_i"] for r in window], dtype=float)
    h = np.array([r["h_s"] for r in window], dtype=float)
    x_bar = decision["lambda_0"] + decision["lambda_1"] * p
    estimate: FloatArray = propagate(x_bar, h, tau_s, decision["y_bar_1"])
    return estimate


def create(request: OptimizerRequest) -> KollerOptimizer:
    """Entry point of group ``bilo.optimizers``: the seed's optimizer for a run."""
    if len(request.parameters) != 1:
        raise ConfigError(
            f"koller optimizes one parameter (got {len(request.parameters)}: {request.parameters})"
        )
    settings = KollerSettings.from_options({"tau_s": request.tau_s, **request.options})
    return KollerOptimizer(settings, p_start=request.start[0], parameter=request.parameters[0])
