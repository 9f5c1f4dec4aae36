import numpy as np
import pytest

from bilo.errors import ConfigError
from bilo.sensor import propagate, step


def test_propagate_matches_hand_computed_breaths():
    # y2 = 0.95 * 5 + 0.05 * 3 = 4.9; y3 = 0.9 * 4.9 + 0.1 * 4 = 4.81
    y = propagate([99.0, 3.0, 4.0], [99.0, 2.0, 4.0], tau_s=40.0, y1=5.0)
    np.testing.assert_allclose(y, [5.0, 4.9, 4.81], rtol=0, atol=1e-12)


def test_first_breath_inputs_do_not_enter():
    a = propagate([1.0, 2.0, 2.0], [3.0, 3.0, 3.0], 40.0, 1.5)
    b = propagate([7.0, 2.0, 2.0], [30.0, 3.0, 3.0], 40.0, 1.5)
    np.testing.assert_array_equal(a, b)


def test_constant_input_converges_to_it():
    y = propagate(np.full(500, 4.0), np.full(500, 3.0), 45.0, y1=1.0)
    assert abs(y[-1] - 4.0) < 1e-9
    assert np.all(np.diff(y) >= 0)


def test_step_agrees_with_propagate():
    x, h = [0.0, 3.3, 2.2], [0.0, 2.5, 3.5]
    y = propagate(x, h, 50.0, 4.0)
    assert step(step(4.0, 3.3, 2.5, 50.0), 2.2, 3.5, 50.0) == pytest.approx(y[-1], abs=1e-15)


@pytest.mark.parametrize(
    ("h", "tau", "message"),
    [([1.0, -1.0], 40.0, "h_s"), ([1.0, 50.0], 40.0, "exceed"), ([1.0, 1.0], 0.0, "tau_s")],
)
def test_bad_inputs_are_refused(h, tau, message):
    with pytest.raises(ConfigError, match=message):
        propagate([1.0, 1.0], h, tau, 1.0)
