"""The field's other optimizers behind the same ask/tell interface (issue 8)."""

import numpy as np
import pytest

from bilo import plugins
from bilo.errors import ConfigError
from bilo.optimizers.base import OptimizerRequest
from bilo.optimizers.bo import BayesianOptimizer, BoSettings, GaussianProcess
from bilo.optimizers.cmaes import CmaesOptimizer, CmaesSettings
from bilo.optimizers.sscm_grid import SscmOptimizer, SscmSettings
from bilo.optimizers.windowed import Bounds, steady_estimate
from bilo.sensor import propagate
from bilo.study import StudySpec, run_study

NAMES = ("koller", "felt", "cmaes", "bo", "sscm")


def test_steady_estimate_recovers_the_cost_a_window_was_heading_to():
    h = np.full(38, 3.2)
    y = propagate(np.full(38, 8.0), h, tau_s=45.0, y1=5.0)
    assert steady_estimate(h, y, 45.0) == pytest.approx(8.0, rel=1e-9)


def test_bounds_of_the_onset_and_errors():
    b = Bounds.of(("onset",), {"p_min": 0.2, "p_max": 0.4})
    np.testing.assert_allclose(b.from_unit(b.to_unit([0.33])), [0.33])
    assert b.clip([0.9])[0] == 0.4
    with pytest.raises(ConfigError, match="no search bounds"):
        Bounds.of(("stiffness",), {})
    with pytest.raises(ConfigError, match="low < high"):
        Bounds.of(("onset",), {"p_min": 0.4, "p_max": 0.3})


@pytest.mark.parametrize("name", NAMES)
def test_unknown_options_are_config_errors(name):
    factory = plugins.load(plugins.OPTIMIZERS, name)
    with pytest.raises(ConfigError, match="unknown"):
        factory(OptimizerRequest(("onset",), (0.3,), 45.0, {"nonsense": 1}))


def _drive(optimizer, cost, n, tau=45.0, noise=0.0, seed=0):
    """Breaths of a subject whose steady cost is `cost(setting)`, eq. 1 with noise."""
    rng = np.random.default_rng(seed)
    y = cost(optimizer.ask())
    asked = []
    for _ in range(n):
        setting = optimizer.ask()
        asked.append(setting)
        y = y + 3.2 / tau * (cost(setting) - y)
        optimizer.tell(setting, 3.2, y + rng.normal(0.0, noise))
    return np.array(asked)


@pytest.mark.parametrize("name", ["cmaes", "bo", "sscm"])
def test_windowed_methods_find_a_two_dimensional_minimum(name):
    """Two parameters, a bowl at (0.3, 0.7), little noise: each ends near its bottom.

    CMA-ES needs more evaluations than the others (25 generations of 6 here): an evolution
    strategy's mean wanders for the first generations while its step size adapts.
    """

    def cost(x):
        return 4.0 + 6.0 * (x[0] - 0.3) ** 2 + 6.0 * (x[1] - 0.7) ** 2

    request = OptimizerRequest(("a", "b"), (0.8, 0.2), 45.0, seed=3)
    bounds = Bounds(np.zeros(2), np.ones(2))
    make = {
        "cmaes": lambda: CmaesOptimizer(request, CmaesSettings(window_breaths=20), bounds),
        "bo": lambda: BayesianOptimizer(request, BoSettings(window_breaths=20), bounds),
        "sscm": lambda: SscmOptimizer(request, SscmSettings(condition_breaths=40), bounds),
    }
    optimizer = make[name]()
    asked = _drive(optimizer, cost, 3000 if name == "cmaes" else 900, noise=0.02)
    assert np.all((asked >= 0.0) & (asked <= 1.0))
    assert np.linalg.norm(optimizer.recommendation - [0.3, 0.7]) < 0.12
    assert optimizer.steps >= 1


@pytest.mark.parametrize("name", ["koller", "felt"])
def test_gradient_methods_descend_a_two_dimensional_bowl(name):
    """Onset and end, a bowl at (0.3, 0.5) from (0.45, 0.40), little noise: the seed's method
    and Felt's, exploring one parameter at a time, end near its bottom."""

    def cost(x):
        return 4.0 + 20.0 * (x[0] - 0.3) ** 2 + 20.0 * (x[1] - 0.5) ** 2

    factory = plugins.load(plugins.OPTIMIZERS, name)
    optimizer = factory(OptimizerRequest(("onset", "end"), (0.45, 0.40), 45.0))
    asked = _drive(optimizer, cost, 2400, noise=0.02)
    # Exploration stays within c = 0.08 of the bounds [0.21, 0.50] x [0.38, 0.57].
    assert asked[:, 0].min() >= 0.13 - 1e-9 and asked[:, 1].max() <= 0.65 + 1e-9
    assert optimizer.steps >= 1
    assert np.linalg.norm(optimizer.recommendation - [0.3, 0.5]) < 0.04


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_choices(name):
    def choices(seed):
        factory = plugins.load(plugins.OPTIMIZERS, name)
        optimizer = factory(OptimizerRequest(("onset",), (0.3,), 45.0, seed=seed))
        return _drive(optimizer, lambda x: 5.0 + 10.0 * (x[0] - 0.35) ** 2, 500, noise=0.5)

    np.testing.assert_array_equal(choices(1), choices(1))


def test_gaussian_process_interpolates_what_it_saw():
    u = np.linspace(0.0, 1.0, 9)[:, None]
    z = np.sin(3.0 * u[:, 0])
    gp = GaussianProcess.fit(u, (z - z.mean()) / z.std())
    mean, sd = gp.predict(u)
    np.testing.assert_allclose(mean * z.std() + z.mean(), z, atol=0.05)
    _, far_sd = gp.predict(np.array([[3.0]]))
    assert far_sd[0] > sd.max()


@pytest.mark.slow
def test_every_optimizer_converges_on_the_analytic_subjects(tmp_path):
    """Seeded bounds, 30 subjects, 50 minutes, SNR 4 (measured with this code; see the note)."""
    study = run_study(
        StudySpec(
            backend="analytic",
            subjects=30,
            optimizers=NAMES,
            minutes=50.0,
            seed=0,
            out_dir=tmp_path / "study",
            sscm=False,
        )
    )
    start_error = np.mean(
        [abs(r["p_start"] - r["p_optimum"]) for r in study["per_run"] if r["optimizer"] == "koller"]
    )
    for name in NAMES:
        r = study["results"][name]
        assert r["p_error_mean"] < start_error, name
        assert r["p_error_mean"] <= BOUNDS[name], name
        assert r["regret_mean_j_per_kg"] > 0.0


# Each optimizer's mean |p error| on the 30 subjects above, measured, with about one standard
# error of margin (the runs' SD over sqrt(30)).
BOUNDS = {"koller": 0.07, "felt": 0.06, "cmaes": 0.09, "bo": 0.07, "sscm": 0.07}
