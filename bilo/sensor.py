r"""The breath-by-breath sensor model of the seed (Koller et al. 2016, eq. 1).

Breath :math:`i` ends :math:`h_i` seconds after breath :math:`i-1`. The instantaneous energetic
cost :math:`x_i` reaches the measured metabolic power through first-order dynamics:

.. math::

    y_i = \left(1 - \frac{h_i}{\tau}\right) y_{i-1} + \frac{h_i}{\tau} x_i

The first breath of a sequence carries the free initial value :math:`y_1`; :math:`x_1` and
:math:`h_1` do not enter. This matches the first row :math:`A_1 = (1, 0, 0)` of the fit's design
matrix (eqs. 4-8), so fitting and simulating use one convention.
"""

import numpy as np
from numpy.typing import ArrayLike, NDArray

from bilo.errors import ConfigError

FloatArray = NDArray[np.float64]


def gains(h_s: ArrayLike, tau_s: float) -> FloatArray:
    """The per-breath weights :math:`a_i = h_i / \\tau`, checked to lie in [0, 1].

    A breath longer than tau would make eq. 1 overshoot (a negative weight on the past), which the
    seed's model does not describe; that is reported as an error, never clipped silently.
    """
    if not tau_s > 0:
        raise ConfigError(f"tau_s must be > 0 (got {tau_s})")
    h = np.asarray(h_s, dtype=float)
    if np.any(h < 0) or not np.all(np.isfinite(h)):
        raise ConfigError("breath intervals h_s must be finite and >= 0")
    a: FloatArray = h / tau_s
    if np.any(a > 1):
        raise ConfigError(f"breath intervals must not exceed tau_s = {tau_s} s (max h = {h.max()})")
    return a


def propagate(x: ArrayLike, h_s: ArrayLike, tau_s: float, y1: float) -> FloatArray:
    """Noise-free measurements :math:`y_1 \\dots y_n` of eq. 1 for inputs :math:`x_i`.

    Args:
        x: the cost input of each breath (W/kg); `x[0]` is not used.
        h_s: each breath's interval since the previous breath (s); `h_s[0]` is not used.
        tau_s: the time constant of the metabolic dynamics (s).
        y1: the value of the first breath.
    """
    x = np.asarray(x, dtype=float)
    h = np.asarray(h_s, dtype=float)
    if x.shape != h.shape or x.ndim != 1:
        raise ConfigError(f"x and h_s must be 1-D of equal length (got {x.shape} and {h.shape})")
    y = np.empty_like(x)
    if y.size == 0:
        return y
    a = gains(h[1:], tau_s)
    y[0] = y1
    for i in range(1, y.size):
        y[i] = (1.0 - a[i - 1]) * y[i - 1] + a[i - 1] * x[i]
    return y


def step(y_prev: float, x: float, h_s: float, tau_s: float) -> float:
    """One breath of eq. 1: the new measurement from the previous one (for streaming use)."""
    a = float(gains(h_s, tau_s))
    return (1.0 - a) * y_prev + a * x
