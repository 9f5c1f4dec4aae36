"""The reflex person (route (b) of issue 3): muscle maths, reflex timing and a short walk."""

import math

import numpy as np
import pytest

from bilo.errors import ConfigError
from sim import reflex
from sim.gait import summarize
from sim.reflex import MUSCLES, Muscles, ReflexGains, ReflexPerson, _force_velocity
from sim.subjects import subject
from sim.walker import Walker, WalkerConfig

ANGLES = [0.2, 0.3, 0.05, -0.1, 0.1, -0.05]


def test_force_velocity_is_hill_and_its_slope_is_its_derivative() -> None:
    v = [-1.0, -0.5, 0.0, 0.5, 50.0]
    f_v, slope = np.array([_force_velocity(x, -1.0) for x in v]).T
    # Shortening at v_max gives no force; isometric gives the isometric force; lengthening
    # approaches N = 1.5 (module docstring).
    assert f_v[0] == pytest.approx(0.0, abs=1e-12)
    assert f_v[1] == pytest.approx((-1.0 + 0.5) / (-1.0 - 2.5))
    assert f_v[2] == pytest.approx(1.0)
    assert 1.4 < f_v[3] < 1.5 < f_v[4] + 0.02
    h = 1e-7
    numeric = (np.array([_force_velocity(x + h, -1.0)[0] for x in v]) - f_v) / h
    np.testing.assert_allclose(slope[:4], numeric[:4], rtol=1e-4)
    assert np.all(slope > 0)


def test_moment_arms_are_the_length_derivatives() -> None:
    """Virtual work: each unit's torque per newton is minus its length change per radian."""
    muscles = Muscles(72.0, 1.79)
    length, arms = muscles.lengths_and_arms(ANGLES)
    h = 1e-6
    for joint in range(6):
        moved = list(ANGLES)
        moved[joint] += h
        numeric = -(muscles.lengths_and_arms(moved)[0] - length) / h
        np.testing.assert_allclose(arms[:, joint], numeric, atol=1e-6)


def test_muscles_pull_the_way_anatomy_says() -> None:
    arms = Muscles(72.0, 1.79).lengths_and_arms(ANGLES)[1]
    sign = {name: np.sign(arms[i, :3]) for i, name in enumerate(MUSCLES)}
    # Joint order hip, knee, ankle; positive is hip flexion, knee flexion, dorsiflexion.
    assert list(sign["SOL"]) == [0, 0, -1]
    assert list(sign["TA"]) == [0, 0, 1]
    assert list(sign["GAS"]) == [0, 1, -1]
    assert list(sign["VAS"]) == [0, -1, 0]
    assert list(sign["HAM"]) == [-1, 1, 0]
    assert list(sign["GLU"]) == [-1, 0, 0]
    assert list(sign["HFL"]) == [1, 0, 0]


def test_activation_follows_its_time_constant_and_isometric_force_settles() -> None:
    muscles = Muscles(72.0, 1.79)
    length = muscles.lengths_and_arms(ANGLES)[0]
    muscles.settle(length)
    muscles.step(reflex.TAU_ACT_S, np.ones(14), length)
    expected = 1.0 - (1.0 - reflex.MIN_STIM) * math.exp(-1.0)
    np.testing.assert_allclose(muscles.activation, expected, rtol=1e-12)
    for _ in range(200):
        force = muscles.step(0.004, np.ones(14), length)
    # Held at a fixed length, the fibre stops and carries its isometric force at full activation.
    f_l = np.exp(
        reflex.C_FL * np.abs((muscles.l_ce - muscles.l_opt) / (reflex.W_FL * muscles.l_opt)) ** 3
    )
    np.testing.assert_allclose(force, muscles.f_max * f_l, rtol=0.01)
    assert np.all(np.abs(muscles.v_ce) < 1e-3)


def test_four_newton_iterations_agree_with_a_converged_step() -> None:
    """Over a stretch-and-release at 1 Hz with stimulations drifting as reflexes drive them."""
    rng = np.random.default_rng(5)
    fast, exact = Muscles(72.0, 1.79), Muscles(72.0, 1.79)
    length = fast.lengths_and_arms(ANGLES)[0]
    fast.settle(length)
    exact.settle(length)
    stim = np.full(14, 0.05)
    worst = 0.0
    for k in range(1000):
        l_mtc = length + 0.02 * math.sin(2 * math.pi * k * 0.004) * np.linspace(0.5, 1.0, 14)
        stim = np.clip(stim + rng.uniform(-0.05, 0.05, 14), 0.01, 1.0)
        f_fast = fast.step(0.004, stim, l_mtc)
        f_exact = exact.step(0.004, stim, l_mtc, iterations=40)
        worst = max(worst, float(np.max(np.abs(f_fast - f_exact) / fast.f_max)))
        fast.l_ce[:] = exact.l_ce
        fast.v_ce[:] = exact.v_ce
    assert worst < 0.005


def test_gains_and_walker_config_are_validated() -> None:
    with pytest.raises(ConfigError, match="g_sol"):
        ReflexGains(g_sol=-1.0)
    with pytest.raises(ConfigError, match="person"):
        WalkerConfig(person="robot")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="substeps"):
        WalkerConfig(person="reflex", substeps=4)
    assert WalkerConfig(person="reflex").ticks == 2
    assert WalkerConfig().ticks == 4
    with pytest.raises(ConfigError, match="gains are ReflexGains but the person is tracking"):
        Walker(subject(0), gains=ReflexGains())


@pytest.fixture(scope="module")
def walked() -> Walker:
    walker = Walker(subject(0), WalkerConfig(person="reflex"))
    walker.step(round(5.0 / walker.tick_s))
    walker.metabolics.reset_totals()
    walker.step(round(10.0 / walker.tick_s))
    return walker


def test_reflex_person_walks_at_the_treadmill_speed(walked: Walker) -> None:
    assert not walked.fell
    assert isinstance(walked.person, ReflexPerson)
    gait = summarize(walked.gait.window(5.0), walked.subject.body.mass_kg)
    speed = float(walked.data.qpos[0]) / walked.time
    # The accepted ranges (physiology.md).
    assert 1.15 < speed < 1.25
    assert 0.95 < gait.stride_time_s < 1.25
    assert 0.58 < gait.toe_off_fraction < 0.68
    assert 1.2 < gait.peak_ankle_moment_nm_per_kg < 1.8
    assert 2.0 < gait.peak_ankle_power_w_per_kg < 4.5


def test_reflex_metabolics_charge_the_fibres() -> None:
    """The metabolic figure is the fibres' work at Margaria's efficiencies, not the joints'."""
    walker = Walker(subject(0), WalkerConfig(person="reflex"))
    walker.step(round(2.0 / walker.tick_s))
    metabolics = walker.metabolics
    metabolics.reset_totals()
    expected = 0.0
    for _ in range(round(1.0 / walker.tick_s)):
        walker.step()
        power = walker.person.muscles.power
        positive = np.maximum(power, 0.0).sum()
        negative = np.maximum(-power, 0.0).sum()
        assert walker.person.fibre_power() == pytest.approx((positive, negative), rel=1e-12)
        expected += (positive / 0.25 + negative / 1.2) * walker.tick_s
    work = metabolics.energy_j - metabolics.standing_w * metabolics.duration_s
    assert work == pytest.approx(expected, rel=1e-9)
    assert metabolics.raw_energy_j != pytest.approx(metabolics.energy_j, rel=1e-3)


@pytest.mark.xfail(
    strict=True,
    reason="not met yet: net metabolic power 7.33-7.73 W/kg (fibres' work) for subjects 0-7 over "
    "60 minutes, experiments/reflex_search/README.md",
)
def test_reflex_net_metabolic_power_is_human(walked: Walker) -> None:
    assert 2.5 < walked.metabolics.net_w_per_kg() < 4.5


def test_reflex_walks_are_deterministic() -> None:
    def run() -> tuple[float, float]:
        walker = Walker(subject(1), WalkerConfig(person="reflex"))
        walker.step(round(2.0 / walker.tick_s))
        return float(walker.data.qpos[0]), walker.metabolics.energy_j

    assert run() == run()


@pytest.mark.xfail(
    strict=True,
    reason="not met yet: the fitted device pulls 0.40-0.46 N m/kg at p = 0.1 but the soleus' peak "
    "force falls by only 3.5%, experiments/reflex_search/README.md",
)
def test_the_device_unloads_the_plantarflexors() -> None:
    """Assistance is felt through the physics: the soleus carries less force with the device."""

    def soleus_peak(powered: bool) -> float:
        config = WalkerConfig(person="reflex")
        walker = Walker(subject(0), config, exo=config.fitted_exo())
        walker.step(round(4.0 / walker.tick_s))
        if powered:
            walker.set_device("powered", 0.1)
        peak = 0.0
        for _ in range(round(4.0 / walker.tick_s)):
            walker.step()
            assert isinstance(walker.person, ReflexPerson)
            peak = max(peak, float(walker.person.muscles.force[reflex.SOL]))
        assert not walker.fell
        return peak

    assert soleus_peak(True) < 0.9 * soleus_peak(False)
