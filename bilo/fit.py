r"""Linear-in-parameters fits through the sensor dynamics (seed eqs. 4-8).

The steady-state cost near the current setting is modelled as a polynomial of order :math:`q`,
:math:`\bar x(\lambda, p) = \sum_{j=0}^{q} \lambda_j p^j` (the seed uses :math:`q = 1`, the
linear model, against :math:`q = 0`, the constant one). The predicted breaths follow eq. 1 with
:math:`\bar x` as input and a free first value :math:`\bar y_1`, which is linear in
:math:`\theta = (\bar y_1, \lambda_0, \dots, \lambda_q)`: :math:`\bar y = A \theta` with

.. math::

    A_{1} = (1, 0, \dots, 0), \qquad
    A_{i,0} = (1 - a_i) A_{i-1,0}, \qquad
    A_{i,1+j} = (1 - a_i) A_{i-1,1+j} + a_i p_i^j,

:math:`a_i = h_i / \tau`. Each column is eq. 1 driven by one basis input, so the matrix is built
with the sensor model itself. :math:`\theta^* = A^+ \hat y` (least squares).

With several parameters (settings :math:`p_i \in \mathbb{R}^d`) the linear model is
:math:`\bar x = \lambda_0 + \sum_{j=1}^{d} \lambda_j p_{i,j}`: one column per parameter,
each eq. 1 driven by that parameter's values, and :math:`\lambda_{1..d}` is the gradient.
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from bilo.errors import ConfigError
from bilo.sensor import FloatArray, propagate


def design_matrix(h_s: ArrayLike, p: ArrayLike, tau_s: float, order: int) -> FloatArray:
    """The matrix :math:`A` of eqs. 4-8 for breaths with settings `p`.

    `p` of shape (n,): one parameter, a polynomial of order `order`, n x (order + 2). `p` of
    shape (n, d): d parameters, the constant (order 0, n x 2) or the linear model (order 1,
    n x (d + 2)).
    """
    if order < 0:
        raise ConfigError(f"order must be >= 0 (got {order})")
    p = np.asarray(p, dtype=float)
    n = p.shape[0]
    columns = [propagate(np.zeros(n), h_s, tau_s, y1=1.0)]
    if p.ndim == 1:
        columns += [propagate(p**j, h_s, tau_s, y1=0.0) for j in range(order + 1)]
    else:
        if order > 1:
            raise ConfigError(f"with several parameters the order is 0 or 1 (got {order})")
        columns.append(propagate(np.ones(n), h_s, tau_s, y1=0.0))
        if order == 1:
            columns += [propagate(p[:, j], h_s, tau_s, y1=0.0) for j in range(p.shape[1])]
    return np.column_stack(columns)


@dataclass(frozen=True)
class Fit:
    """A least-squares fit of :math:`\\theta = (\\bar y_1, \\lambda_0, \\dots, \\lambda_q)`.

    Attributes:
        theta: the fitted parameters.
        sse: the sum of squared residuals :math:`e = \\sum_i (\\hat y_i - \\bar y_i)^2`.
        n: the number of breaths.
    """

    theta: FloatArray
    sse: float
    n: int

    @property
    def y1(self) -> float:
        return float(self.theta[0])

    @property
    def coefficients(self) -> FloatArray:
        """:math:`\\lambda_0, \\dots, \\lambda_q`, lowest power first."""
        return self.theta[1:]

    @property
    def model_size(self) -> int:
        """The number m of lambda coefficients (for the AIC)."""
        return int(self.theta.size - 1)


def fit_polynomial(h_s: ArrayLike, p: ArrayLike, y: ArrayLike, tau_s: float, order: int) -> Fit:
    """Fit the order-`order` model through the sensor dynamics to measured breaths `y`
    (`p` of shape (n,) or (n, d), as for `design_matrix`)."""
    y = np.asarray(y, dtype=float)
    a_matrix = design_matrix(h_s, p, tau_s, order)
    if y.shape != (a_matrix.shape[0],):
        raise ConfigError(f"y must have one value per breath ({a_matrix.shape[0]}), got {y.shape}")
    theta, *_ = np.linalg.lstsq(a_matrix, y, rcond=None)
    residual = y - a_matrix @ theta
    return Fit(theta=theta, sse=float(residual @ residual), n=int(y.size))
