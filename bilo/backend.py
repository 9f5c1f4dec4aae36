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
from numpy.typing import ArrayLike

from bilo.errors import ConfigError
from bilo.parameters import CATALOGUE, grid_points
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
        net_cost: steady-state net cost (W/kg, standing subtracted) of powered walking. With one
            parameter it takes an array of onsets; with several, an array of settings of shape
            (n, len(parameters)), values in the order of `parameters`.
        standing_w_per_kg: gross standing cost.
        unpowered_net_w_per_kg: net cost of walking in the unpowered device.
        p_optimum: the onset of the minimiser of `net_cost` on the parameters' ranges.
        parameters: the parameters `net_cost` is a function of (`bilo.parameters`).
        optimum: the whole minimiser, one value per parameter (empty: ``(p_optimum,)``).
    """

    net_cost: Callable[[FloatArray], FloatArray]
    standing_w_per_kg: float
    unpowered_net_w_per_kg: float
    p_optimum: float
    parameters: tuple[str, ...] = ("onset",)
    optimum: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not self.optimum:
            object.__setattr__(self, "optimum", (self.p_optimum,))
        if len(self.optimum) != len(self.parameters):
            raise ValueError(f"optimum {self.optimum} for parameters {self.parameters}")

    def cost(self, settings: ArrayLike) -> FloatArray:
        """Net cost of settings: one per row (or, with one parameter, one per element)."""
        u = np.asarray(settings, dtype=float)
        if len(self.parameters) == 1:
            return np.asarray(self.net_cost(u.reshape(-1)), dtype=float)
        return np.asarray(self.net_cost(u.reshape(-1, len(self.parameters))), dtype=float)

    def gross(self, mode: Mode, p: float | ArrayLike | None = None) -> float:
        """Steady-state gross cost of a condition (`p`: the powered setting's values)."""
        if mode is Mode.STANDING:
            return self.standing_w_per_kg
        if mode is Mode.UNPOWERED:
            return self.standing_w_per_kg + self.unpowered_net_w_per_kg
        if p is None:
            raise ValueError("a powered condition needs a setting p")
        return self.standing_w_per_kg + float(self.cost(p)[0])

    def box(self, step: float) -> FloatArray:
        """A grid over the parameters' ranges at `step`: shape (n,) or (n, len(parameters))."""
        axes = [CATALOGUE[name].axis(step) for name in self.parameters]
        return axes[0] if len(axes) == 1 else grid_points(axes)

    def to_json(self, step: float = 0.005) -> dict[str, Any]:
        """The ground truth on a grid, for the records (plots need no backend to redraw it).

        One parameter: ``p`` and ``net_w_per_kg`` on the onset's range. Several: also
        ``parameters``, ``optimum``, ``axes`` (one per parameter) and ``net_w_per_kg`` as nested
        lists over them (at 0.01 when `step` is left at its default: a grid of 0.005 in two
        dimensions is larger than a record needs).
        """
        common = {
            "standing_w_per_kg": self.standing_w_per_kg,
            "unpowered_net_w_per_kg": self.unpowered_net_w_per_kg,
            "p_optimum": self.p_optimum,
        }
        if len(self.parameters) == 1:
            grid = self.box(step)
            return {"p": grid.tolist(), "net_w_per_kg": self.cost(grid).tolist(), **common}
        step = max(step, 0.01)
        points = self.box(step)
        axes = [np.unique(points[:, j]) for j in range(len(self.parameters))]
        shape = tuple(a.size for a in axes)
        return {
            "parameters": list(self.parameters),
            "optimum": list(self.optimum),
            "axes": [a.tolist() for a in axes],
            "net_w_per_kg": self.cost(points).reshape(shape).tolist(),
            **common,
        }

    def _worst(self) -> float:
        if len(self.parameters) == 1:
            onset = CATALOGUE[self.parameters[0]]
            return float(self.cost(np.linspace(onset.low, onset.high, 1001)).max())
        return float(self.cost(self.box(0.01)).max())

    def reduction_pct(self, setting: float | ArrayLike) -> float:
        """Net cost saved at `setting` relative to the worst setting of the ranges, in percent."""
        worst = self._worst()
        return 100.0 * (worst - float(self.cost(setting)[0])) / worst

    def possible_reduction_pct(self) -> float:
        """The landscape's max-to-min relative to its max on the ranges, in percent."""
        return self.reduction_pct(self.optimum)


def net_from_json(truth: Mapping[str, Any], settings: ArrayLike) -> FloatArray:
    """The net cost of settings from a ground truth's record (`GroundTruth.to_json`): linear
    interpolation on its grid, one parameter or several (settings of shape (n, d))."""
    if "axes" not in truth:
        net: FloatArray = np.atleast_1d(
            np.interp(np.asarray(settings, dtype=float), truth["p"], truth["net_w_per_kg"])
        )
        return net
    from scipy.interpolate import RegularGridInterpolator

    axes = [np.asarray(a, dtype=float) for a in truth["axes"]]
    grid = RegularGridInterpolator(axes, np.asarray(truth["net_w_per_kg"], dtype=float))
    u = np.asarray(settings, dtype=float).reshape(-1, len(axes))
    # Settings a hair outside the grid (floating point) are on its edge.
    low = np.array([a[0] for a in axes])
    high = np.array([a[-1] for a in axes])
    inside: FloatArray = grid(np.clip(u, low, high))
    return inside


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
        parameters: the parameters the session's settings hold (`bilo.parameters`); a
            simulated backend's ground truth is over these.
    """

    subject: int = 0
    seed: int | tuple[int, ...] = 0
    options: Mapping[str, Any] = field(default_factory=dict)
    record_dir: Path | None = None
    parameters: tuple[str, ...] = ("onset",)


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

    def record(self, stream: Any, rates: Mapping[str, float] | None = None) -> Flushable | None:
        """Log what this backend sees beyond the breaths to a run's rerun recording.

        A simulation has its bodies, forces and device to show; most backends have nothing
        more (the default). `rates` are how often it samples them, by name (the sim backend's
        ``body_hz`` and ``scalar_hz``; None: its defaults). Returns what to `flush` before the
        recording closes, or None.
        """
        return None

    def close(self) -> None:  # noqa: B027 - most backends hold nothing to release
        """Release what the backend holds (files, ports, physics)."""

    def __enter__(self) -> "Backend":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
