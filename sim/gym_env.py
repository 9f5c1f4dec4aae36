"""A Gymnasium environment over the simulated subjects: one step is one breath.

``gymnasium.make("bilo/ExoWalk-v0")`` (registered on ``import sim``) puts an agent where the
optimizer sits: it chooses the device's settings for the next breath and sees what the metabolic
cart reports, breath by breath, as the seed's optimizer does through `bilo.backend.Backend`.

Spaces:
    action: ``Box(low=[0.13], high=[0.58])``, the actuation onset p for the next breath (the
        mapped range of the landscapes; the walker's controller takes it at its next tick).
    observation: ``Box`` of ``[y, h_s, p]``: the breath's measured gross metabolic power
        (W/kg, noisy; bounds +-200), its length (s; bounds 0-600), and the onset in effect.
    reward: ``-y``, minus the measured power (so the integral of reward is the measured cost).

`reset(seed=...)` draws a subject among ``subjects`` (default the 16 whose landscapes ship
with the package) and the breath noise from the seed; an episode is `minutes` of walking,
powered from its first breath at `start` (default: the middle of the range), then truncated.
``info`` carries the breath's time, the subject, and the ground truth a simulation knows: the
noise-free net cost of the present setting and the subject's true optimum.

``backend="surrogate"`` (the default) steps the subject's landscape without physics (thousands
of breaths a second); ``backend="sim"`` walks the MuJoCo walker breath by breath.
"""

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from bilo import plugins
from bilo.backend import Backend, BackendRequest, Mode
from bilo.backends.steady import MAPPED_RANGE
from bilo.errors import ConfigError
from bilo.validation import check_range

ENV_ID = "bilo/ExoWalk-v0"
SHIPPED_SUBJECTS = tuple(range(16))
BACKENDS = ("surrogate", "sim")
# Bounds of the observation far outside anything a cart reports (W/kg, s), finite for agents
# that normalise by them: tens of W/kg even with outlier breaths, a breath of seconds (a missed
# breath's gap adds its length to the next).
Y_BOUND = 200.0
H_BOUND = 600.0


class ExoWalkEnv(gym.Env[np.ndarray, np.ndarray]):
    """See the module docstring."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        backend: str = "surrogate",
        subjects: tuple[int, ...] = SHIPPED_SUBJECTS,
        minutes: float = 50.0,
        start: float | None = None,
        backend_options: dict[str, Any] | None = None,
    ) -> None:
        if backend not in BACKENDS:
            raise ConfigError(f"backend must be one of {BACKENDS} (got {backend!r})")
        if not subjects:
            raise ConfigError("subjects must name at least one subject")
        self._backend_name = backend
        self._subjects = tuple(subjects)
        self._minutes = check_range("minutes", minutes, 0.0, 24 * 60.0, low_open=True)
        lo, hi = MAPPED_RANGE
        self._start = 0.5 * (lo + hi) if start is None else check_range("start", start, lo, hi)
        self._options = dict(backend_options or {})
        self.action_space = spaces.Box(np.float32(lo), np.float32(hi), shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Box(
            low=np.array([-Y_BOUND, 0.0, lo], dtype=np.float32),
            high=np.array([Y_BOUND, H_BOUND, hi], dtype=np.float32),
            dtype=np.float32,
        )
        self._world: Backend | None = None
        self._p = self._start
        self._subject = self._subjects[0]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if self._world is not None:
            self._world.close()
        self._subject = int(self._subjects[self.np_random.integers(len(self._subjects))])
        entropy = int(self.np_random.integers(2**63))
        factory = plugins.load(plugins.BACKENDS, self._backend_name)
        self._world = factory(
            BackendRequest(subject=self._subject, seed=entropy, options=self._options)
        )
        self._p = self._start
        self._world.set_mode(Mode.POWERED, {"onset": self._p})
        return self._breathe()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._world is None:
            raise ConfigError("call reset() before step()")
        lo, hi = MAPPED_RANGE
        self._p = float(np.clip(np.asarray(action, dtype=float).reshape(-1)[0], lo, hi))
        self._world.apply({"onset": self._p})
        observation, info = self._breathe()
        truncated = info["t_s"] >= 60.0 * self._minutes
        return observation, -float(observation[0]), False, truncated, info

    def _breathe(self) -> tuple[np.ndarray, dict[str, Any]]:
        assert self._world is not None
        breath = self._world.next_breath()
        observation = np.array([breath.y, breath.h_s, self._p], dtype=np.float32)
        truth = self._world.subject.truth
        info: dict[str, Any] = {"t_s": breath.t_s, "subject": self._subject}
        if truth is not None:
            info["net_cost_true"] = float(truth.net_cost(np.array([self._p]))[0])
            info["p_optimum"] = truth.p_optimum
        return observation, info

    def close(self) -> None:
        if self._world is not None:
            self._world.close()
            self._world = None


def register() -> None:
    """Register `ENV_ID` with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point=ExoWalkEnv)
