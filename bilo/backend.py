"""The interface between an optimizer's loop and the world: simulated, analytic or the rig.

The loop only ever sets a mode or a setting and asks for the next breath, so `analytic`,
`surrogate`, `sim` and `hardware` are interchangeable. Backends are found by name in the entry
point group ``bilo.backends``; each entry point is a factory ``create(request) -> Backend``.
"""

import enum
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from bilo.errors import ConfigError
from bilo.sensor import FloatArray


class Mode(enum.Enum):
    """What the subject is doing: the conditions of the seed's protocols."""

    STANDING = "standing"
    UNPOWERED = "unpowered"
    POWERED = "powered"


Setting = Mapping[str, float]


def onset_of(setting: Setting, who: str) -> float:
    """The onset of a one-parameter setting; `ConfigError` if it holds anything else."""
    if set(setting) != {"onset"}:
        raise ConfigError(f"{who} takes the parameter 'onset' only (got {sorted(setting)})")
    return float(setting["onset"])


@dataclass(frozen=True)
class Breath:
    """One breath as the metabolic cart reports it.

    Attributes:
        t_s: time at the end of the breath (s, the backend's clock).
        h_s: time since the previous breath (s).
        y: measured metabolic power (W/kg, gross).
        resumed: the first breath after an interruption (a rig fault that unpowered the
            device): what came before it no longer describes the subject's state.
    """

    t_s: float
    h_s: float
    y: float
    resumed: bool = False


@dataclass(frozen=True)
class GroundTruth:
    """What only a simulation knows about its subject: the noise-free steady-state costs.

    Attributes:
        net_cost: steady-state net cost (W/kg, standing subtracted) of powered walking at onset p.
        standing_w_per_kg: gross standing cost.
        unpowered_net_w_per_kg: net cost of walking in the unpowered device.
        p_optimum: the minimiser of `net_cost` on the mapped range [0.13, 0.58].
    """

    net_cost: Callable[[FloatArray], FloatArray]
    standing_w_per_kg: float
    unpowered_net_w_per_kg: float
    p_optimum: float

    def gross(self, mode: Mode, p: float | None = None) -> float:
        """Steady-state gross cost of a condition."""
        if mode is Mode.STANDING:
            return self.standing_w_per_kg
        if mode is Mode.UNPOWERED:
            return self.standing_w_per_kg + self.unpowered_net_w_per_kg
        if p is None:
            raise ValueError("a powered condition needs a setting p")
        return self.standing_w_per_kg + float(self.net_cost(np.array([p]))[0])

    def to_json(self, low: float = 0.13, high: float = 0.58, step: float = 0.005) -> dict[str, Any]:
        """The ground truth on a grid, for the records (plots need no backend to redraw it)."""
        grid = np.round(np.arange(low, high + step / 2, step), 6)
        return {
            "p": grid.tolist(),
            "net_w_per_kg": [float(v) for v in self.net_cost(grid)],
            "standing_w_per_kg": self.standing_w_per_kg,
            "unpowered_net_w_per_kg": self.unpowered_net_w_per_kg,
            "p_optimum": self.p_optimum,
        }

    def reduction_pct(self, p: float, low: float = 0.13, high: float = 0.58) -> float:
        """Net cost saved at `p` relative to the worst setting on [low, high], in percent."""
        worst = float(self.net_cost(np.linspace(low, high, 1001)).max())
        return 100.0 * (worst - float(self.net_cost(np.array([p]))[0])) / worst

    def possible_reduction_pct(self, low: float = 0.13, high: float = 0.58) -> float:
        """The landscape's max-to-min relative to its max on [low, high], in percent."""
        return self.reduction_pct(self.p_optimum, low, high)


@dataclass(frozen=True)
class SubjectInfo:
    """Who is in the loop.

    Attributes:
        index: subject number (stable across commands and releases of the same model version).
        mass_kg: body mass.
        tau_s: the metabolic time constant if the backend knows it (simulations), else None.
        truth: the ground truth if the backend knows it, else None (hardware).
    """

    index: int
    mass_kg: float
    tau_s: float | None = None
    truth: GroundTruth | None = None


@dataclass(frozen=True)
class BackendRequest:
    """What the command line asks of a backend factory.

    Attributes:
        subject: subject number.
        seed: entropy for this backend's random streams (noise, breath timing).
        options: backend-specific options (e.g. a hardware port), by name.
        record_dir: the run's folder, for a backend that keeps records of its own (the rig's
            link log); None when the caller keeps none.
    """

    subject: int = 0
    seed: int | tuple[int, ...] = 0
    options: Mapping[str, Any] = field(default_factory=dict)
    record_dir: Path | None = None


class Flushable(Protocol):
    """Something holding data back for a stream, sent on `flush`."""

    def flush(self) -> None: ...


class Backend(ABC):
    """A subject whose metabolic cost is measured breath by breath."""

    @property
    @abstractmethod
    def subject(self) -> SubjectInfo:
        """The subject in the loop."""

    @abstractmethod
    def set_mode(self, mode: Mode, setting: Setting | None = None) -> Setting | None:
        """Switch the condition (standing, walking unpowered, walking powered at `setting`).

        Returns the powered setting actually in effect, as `apply` does (None unless powered).
        """

    @abstractmethod
    def apply(self, setting: Setting) -> Setting:
        """Change the powered setting; it takes effect from now on.

        Returns the setting actually in effect (a rig may clamp or round what it was asked).
        """

    @abstractmethod
    def next_breath(self) -> Breath:
        """Advance the world until the next breath ends and return its measurement."""

    def record(self, stream: Any) -> Flushable | None:
        """Log what this backend sees beyond the breaths to a run's rerun recording.

        A simulation has its bodies, forces and device to show; most backends have nothing
        more (the default). Returns what to `flush` before the recording closes, or None.
        """
        return None

    def close(self) -> None:  # noqa: B027 - most backends hold nothing to release
        """Release what the backend holds (files, ports, physics)."""

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
