r"""Akaike's information criterion and Akaike weights (seed eqs. 10-11).

For model :math:`l` with :math:`m` elements of :math:`\lambda` fitted to :math:`n` breaths with
sum of squared residuals :math:`e_l`:

.. math::

    \mathrm{AIC}_l = n \ln(e_l / n) + 2 (m + 1), \qquad
    w_l = \frac{\exp(-\Delta_l / 2)}{\sum_r \exp(-\Delta_r / 2)}, \quad
    \Delta_l = \mathrm{AIC}_l - \min_r \mathrm{AIC}_r .

The :math:`+1` counts the free initial value :math:`\bar y_1`.
"""

from collections.abc import Sequence

import numpy as np

from bilo.errors import ConfigError
from bilo.sensor import FloatArray

# A perfect fit (e = 0, noise-free data) would give ln(0); the floor keeps the AIC finite and
# still ranks an exact model far ahead of an inexact one.
_SSE_FLOOR = 1e-300


def aic(sse: float, n: int, m: int) -> float:
    """AIC of a least-squares fit with `m` model coefficients (plus the initial value)."""
    if n < 1:
        raise ConfigError(f"n must be >= 1 (got {n})")
    if sse < 0:
        raise ConfigError(f"sse must be >= 0 (got {sse})")
    return float(n * np.log(max(sse, _SSE_FLOOR) / n) + 2 * (m + 1))


def akaike_weights(aics: Sequence[float]) -> FloatArray:
    """The Akaike weights of a set of models; they sum to 1."""
    values = np.asarray(aics, dtype=float)
    if values.ndim != 1 or values.size == 0:
        raise ConfigError("akaike_weights needs a non-empty list of AIC values")
    relative = np.exp(-0.5 * (values - values.min()))
    weights: FloatArray = relative / relative.sum()
    return weights
