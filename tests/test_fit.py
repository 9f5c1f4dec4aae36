import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bilo.errors import ConfigError
from bilo.fit import design_matrix, fit_polynomial
from bilo.sensor import propagate


def test_design_matrix_of_a_four_breath_example():
    # tau = 40 s, h = (-, 2, 4, 3) s -> a = (-, 0.05, 0.1, 0.075); p = (0.2, 0.3, 0.4, 0.5).
    a = design_matrix([3.0, 2.0, 4.0, 3.0], [0.2, 0.3, 0.4, 0.5], tau_s=40.0, order=1)
    expected = [
        [1.0, 0.0, 0.0],
        [0.95, 0.05, 0.015],
        [0.855, 0.145, 0.0535],
        [0.790875, 0.209125, 0.0869875],
    ]
    np.testing.assert_allclose(a, expected, rtol=0, atol=1e-12)


def test_constant_model_uses_the_first_two_columns():
    h, p = [3.0, 2.0, 4.0, 3.0], [0.2, 0.3, 0.4, 0.5]
    np.testing.assert_array_equal(design_matrix(h, p, 40.0, 0), design_matrix(h, p, 40.0, 1)[:, :2])


@settings(max_examples=40, deadline=None)
@given(
    y1=st.floats(1.0, 8.0),
    lam0=st.floats(1.0, 6.0),
    lam1=st.floats(-5.0, 5.0),
    tau=st.floats(20.0, 90.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_noise_free_breaths_are_recovered_exactly(y1, lam0, lam1, tau, seed):
    rng = np.random.default_rng(seed)
    h = rng.uniform(2.0, 5.0, 90)
    p = np.repeat([0.22, 0.30, 0.38], 30)
    y = propagate(lam0 + lam1 * p, h, tau, y1)
    fit = fit_polynomial(h, p, y, tau, order=1)
    np.testing.assert_allclose(fit.theta, [y1, lam0, lam1], rtol=0, atol=1e-7)
    assert fit.sse < 1e-18


def test_quadratic_model_recovers_a_quadratic():
    rng = np.random.default_rng(1)
    h = rng.uniform(2.0, 5.0, 150)
    p = np.repeat([0.2, 0.3, 0.4, 0.5, 0.3], 30)
    y = propagate(3.0 - 2.0 * p + 4.0 * p**2, h, 45.0, 5.0)
    fit = fit_polynomial(h, p, y, 45.0, order=2)
    assert fit.model_size == 3
    np.testing.assert_allclose(fit.coefficients, [3.0, -2.0, 4.0], atol=1e-6)


def test_linear_model_in_two_parameters_recovers_the_gradient():
    rng = np.random.default_rng(2)
    h = rng.uniform(2.0, 5.0, 150)
    # The coordinate-wise exploration of the seed's method in two parameters.
    blocks = [(0.22, 0.5), (0.3, 0.42), (0.3, 0.5), (0.3, 0.58), (0.38, 0.5)]
    p = np.repeat(np.array(blocks), 30, axis=0)
    y = propagate(4.0 + 1.5 * p[:, 0] - 2.5 * p[:, 1], h, 45.0, 6.0)
    fit = fit_polynomial(h, p, y, 45.0, order=1)
    assert fit.model_size == 3
    np.testing.assert_allclose(fit.theta, [6.0, 4.0, 1.5, -2.5], atol=1e-7)
    # The constant model of the same breaths is the column pair (y1, 1) of the linear one.
    a0, a1 = design_matrix(h, p, 45.0, 0), design_matrix(h, p, 45.0, 1)
    np.testing.assert_array_equal(a0, a1[:, :2])
    with pytest.raises(ConfigError, match="order is 0 or 1"):
        design_matrix(h, p, 45.0, 2)
