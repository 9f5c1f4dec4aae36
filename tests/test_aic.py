import math

import numpy as np
import pytest

from bilo.aic import aic, akaike_weights
from bilo.fit import fit_polynomial
from bilo.optimizers.koller import linear_model_weight
from bilo.sensor import propagate


def test_aic_by_hand():
    # 4 ln(2/4) + 2 (1 + 1)
    assert aic(sse=2.0, n=4, m=1) == pytest.approx(4 * math.log(0.5) + 4, abs=1e-12)


def test_weights_by_hand_and_sum_to_one():
    w = akaike_weights([10.0, 12.0])
    assert w[0] == pytest.approx(1 / (1 + math.exp(-1)), abs=1e-12)
    assert w.sum() == pytest.approx(1.0, abs=1e-15)
    w3 = akaike_weights([3.0, -7.5, 100.0])
    assert w3.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.argmax(w3) == 1


def test_perfect_fit_keeps_aic_finite():
    assert math.isfinite(aic(0.0, 10, 2))


def _breaths(slope, n, seed):
    rng = np.random.default_rng(seed)
    h = rng.uniform(2.0, 4.5, n)
    p = np.resize(np.repeat([0.22, 0.30, 0.38], 30), n)
    y = propagate(4.0 + slope * p, h, 45.0, 4.5) + rng.normal(0.0, 1.0, n)
    return h, p, y


def test_long_data_favour_the_true_model():
    h, p, y = _breaths(slope=3.0, n=900, seed=3)
    fits = [fit_polynomial(h, p, y, 45.0, order) for order in (0, 1)]
    assert linear_model_weight(*fits) > 0.99
    # A flat landscape: the linear model's extra parameter is not worth it, most of the time.
    weights = []
    for seed in range(200):
        h, p, y = _breaths(slope=0.0, n=900, seed=seed)
        weights.append(linear_model_weight(*(fit_polynomial(h, p, y, 45.0, q) for q in (0, 1))))
    assert np.median(weights) < 0.5
