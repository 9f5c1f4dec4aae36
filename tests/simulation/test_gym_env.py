"""The Gymnasium environment: registered on import of sim, passes Gymnasium's checker."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim  # noqa: F401 - registers the environment
from bilo.errors import ConfigError
from sim.gym_env import ENV_ID, ExoWalkEnv


@pytest.fixture
def surrogate_of(terrain, monkeypatch):
    """The surrogate backend with subject 0's short test landscape for every subject."""
    from sim import surrogate

    monkeypatch.setattr(surrogate, "landscape_of", lambda person, walks: terrain)


def test_the_environment_passes_the_checker(surrogate_of):
    env = gym.make(ENV_ID, subjects=(0, 1))
    check_env(env.unwrapped)
    env.close()


def test_a_random_policy_episode(surrogate_of):
    env = gym.make(ENV_ID, subjects=(0,), minutes=3.0)
    observation, info = env.reset(seed=4)
    assert env.observation_space.contains(observation)
    rewards, steps, truncated = [], 0, False
    env.action_space.seed(4)
    while not truncated:
        action = env.action_space.sample()
        observation, reward, terminated, truncated, info = env.step(action)
        assert not terminated
        assert observation[2] == pytest.approx(float(action[0]), abs=1e-6)
        assert reward == -float(observation[0])
        rewards.append(reward)
        steps += 1
    # About 19 breaths a minute for 3 minutes; a walking person's gross cost, noisy.
    assert 45 <= steps <= 70 and info["t_s"] >= 180.0
    assert 2.0 < -np.mean(rewards) < 20.0
    assert 0.13 <= info["p_optimum"] <= 0.58
    env.close()


def test_same_seed_same_episode(surrogate_of):
    def episode(seed):
        env = ExoWalkEnv(subjects=(0, 1, 2), minutes=1.0)
        first, info = env.reset(seed=seed)
        return [first.tolist(), info["subject"]] + [
            env.step(np.array([0.3], dtype=np.float32))[0].tolist() for _ in range(5)
        ]

    assert episode(7) == episode(7)
    assert episode(7) != episode(8)


def test_bad_arguments_are_config_errors():
    with pytest.raises(ConfigError, match="backend"):
        ExoWalkEnv(backend="analytic")
    with pytest.raises(ConfigError, match=r"onset must be in \[0.13, 0.58\]"):
        ExoWalkEnv(start=0.9)
    with pytest.raises(ConfigError, match="one value per parameter"):
        ExoWalkEnv(start=0.3, parameters=("onset", "end"))
    with pytest.raises(ConfigError, match="must include the onset"):
        ExoWalkEnv(parameters=("end",))
    with pytest.raises(ConfigError, match="reset"):
        ExoWalkEnv().step(np.array([0.3], dtype=np.float32))


def test_two_parameters_act_on_onset_and_end(terrain, surface, monkeypatch):
    from sim import surrogate

    monkeypatch.setattr(surrogate, "landscape_of", lambda person, walks: terrain)
    monkeypatch.setattr(surrogate, "truth_of", lambda *_: surface.truth())
    env = ExoWalkEnv(subjects=(0,), minutes=1.0, parameters=("onset", "end"))
    check_env(env)
    assert env.action_space.shape == (2,) and env.observation_space.shape == (4,)
    np.testing.assert_allclose(env.action_space.high, [0.58, 0.65])
    env.reset(seed=1)
    observation, _, _, _, info = env.step(np.array([0.2, 0.5], dtype=np.float32))
    np.testing.assert_allclose(observation[2:], [0.2, 0.5], atol=1e-6)
    assert info["net_cost_true"] == pytest.approx(float(surface.truth().cost([0.2, 0.5])[0]))
    assert info["optimum"] == surface.truth().optimum


def test_backend_options_reach_the_backend(reflex_terrain, monkeypatch):
    from sim import surrogate

    asked = []

    def landscape_of(person, walks):
        asked.append((person.number, walks.person))
        return reflex_terrain

    monkeypatch.setattr(surrogate, "landscape_of", landscape_of)
    env = ExoWalkEnv(subjects=(3,), minutes=1.0, backend_options={"person": "reflex"})
    _, info = env.reset(seed=0)
    assert asked == [(3, "reflex")]
    assert info["p_optimum"] == reflex_terrain.truth().p_optimum
    env.close()
