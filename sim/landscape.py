r"""A simulated subject's exact steady-state cost landscape, measured by walking it.

The "exact" cost at an onset p is what an SSCM day would find with no breath noise and no limit
on time: the subject walks with the device at p until its gait has adapted, and the mean net
metabolic power of the metabolic model (`sim.metabolics`) over a long window is the cost. Each
onset of the grid is a walk of its own from the same start (the walker is deterministic), so
the landscape does not depend on the order of conditions:

1. ``warmup_s`` unassisted walking (the start-up transient);
2. the device switched on at p, ``settle_s`` for the person to adapt (about 20 strides, see
   `sim.subjects.ADAPT_STRIDES`);
3. ``measure_s`` scored, in ``chunks`` equal parts whose spread gives the standard error of the
   mean (the gait's stride-to-stride variability: the landscape's only noise).

Unpowered walking is measured the same way with the device worn at its OFF pressure (it never
pulls); its scored strides give the subject's unassisted peak ankle moment. Every walk wears the
device (`sim.exo`, sized by its own rules), unpowered through the warm-up.

The measured points are smoothed with a cubic smoothing spline (scipy's
``make_smoothing_spline``, smoothing chosen by generalised cross-validation; equal weights, as
the standard errors from a few chunks are themselves too uncertain to weight by), which is the
`GroundTruth`'s net cost; its minimiser on the mapped range is the subject's true optimum
``p_optimum``. Nothing in the metabolic model knows p: the shape
comes from how the person's own joint work changes with the device's timing.

Computed landscapes are cached by subject and by a key of everything that shapes them (the sim
sources, the model files, MuJoCo's version and the `LandscapeConfig`), so any change to the
physics computes them anew; the landscapes shipped in the package are used when their key
matches.
"""

import hashlib
import json
import math
import os
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import make_smoothing_spline

from bilo import records
from bilo.backend import GroundTruth
from bilo.backends.steady import MAPPED_RANGE
from bilo.errors import RunError
from bilo.progress import Progress
from bilo.sensor import FloatArray
from bilo.validation import check_int, check_range
from sim.exo import ExoConfig
from sim.gait import summarize
from sim.metabolics import MetabolicConfig
from sim.subjects import Subject
from sim.walker import Walker, WalkerConfig

# Sources that do not shape a landscape: editing them must not invalidate the caches.
_NOT_PHYSICS = frozenset(
    {
        "__init__.py",
        "backend.py",
        "commands.py",
        "eventcheck.py",
        "gym_env.py",
        "recording.py",
        "surrogate.py",
        "walk.py",
    }
)
SHIPPED = "landscapes"
TICKS_PER_CHUNK = 250
OPTIMUM_RESOLUTION = 0.001


@dataclass(frozen=True)
class LandscapeConfig:
    """How a landscape is measured.

    Attributes:
        grid_step: spacing of the onsets measured on the mapped range [0.13, 0.58].
        warmup_s: unassisted walking before the device is switched on.
        settle_s: walking at the setting before the scored window (adaptation).
        measure_s: the scored window.
        chunks: parts of the scored window for the standard error.
        exo: the device every walk wears.
    """

    grid_step: float = 0.025
    warmup_s: float = 20.0
    settle_s: float = 60.0
    measure_s: float = 120.0
    chunks: int = 4
    exo: ExoConfig = field(default_factory=ExoConfig)

    def __post_init__(self) -> None:
        check_range("grid_step", self.grid_step, 0.005, 0.225)
        check_range("warmup_s", self.warmup_s, 5.0, 600.0)
        check_range("settle_s", self.settle_s, 0.0, 600.0)
        check_range("measure_s", self.measure_s, 10.0, 3600.0)
        check_int("chunks", self.chunks, 2, 100)

    def grid(self) -> FloatArray:
        lo, hi = MAPPED_RANGE
        count = round((hi - lo) / self.grid_step)
        grid: FloatArray = np.round(np.linspace(lo, hi, count + 1), 6)
        return grid


@dataclass(frozen=True)
class Landscape:
    """One subject's measured landscape (W/kg net unless said otherwise).

    Attributes:
        subject: subject number.
        key: the cache key it was computed under (`code_key`).
        p: the onsets measured.
        net_w_per_kg: steady-state net cost at each onset.
        sem_w_per_kg: its standard error (stride-to-stride variability).
        unpowered_net_w_per_kg: net cost walking with the device worn and off.
        unpowered_sem_w_per_kg: its standard error.
        standing_w_per_kg: gross standing cost.
        peak_ankle_moment_nm_per_kg: the unassisted peak biological ankle moment (unpowered).
        exo_peak_torque_nm_per_kg: the device's mean peak torque per stride at each onset.
    """

    subject: int
    key: str
    p: tuple[float, ...]
    net_w_per_kg: tuple[float, ...]
    sem_w_per_kg: tuple[float, ...]
    unpowered_net_w_per_kg: float
    unpowered_sem_w_per_kg: float
    standing_w_per_kg: float
    peak_ankle_moment_nm_per_kg: float
    exo_peak_torque_nm_per_kg: tuple[float, ...]

    def smooth(self) -> "SmoothCost":
        return SmoothCost(self.p, self.net_w_per_kg)

    def truth(self) -> GroundTruth:
        cost = self.smooth()
        return GroundTruth(
            net_cost=cost,
            standing_w_per_kg=self.standing_w_per_kg,
            unpowered_net_w_per_kg=self.unpowered_net_w_per_kg,
            p_optimum=cost.minimiser(),
        )

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "Landscape":
        fields = dict(data)
        for name in ("p", "net_w_per_kg", "sem_w_per_kg", "exo_peak_torque_nm_per_kg"):
            fields[name] = tuple(float(v) for v in fields[name])
        return cls(**fields)


class SmoothCost:
    """The smoothing spline through a landscape's points: net cost (W/kg) at any onset."""

    def __init__(self, p: tuple[float, ...], cost: tuple[float, ...]) -> None:
        self._spline = make_smoothing_spline(np.asarray(p), np.asarray(cost))

    def __call__(self, p: ArrayLike) -> FloatArray:
        value: FloatArray = np.asarray(self._spline(np.asarray(p, dtype=float)), dtype=float)
        return value

    def minimiser(self) -> float:
        lo, hi = MAPPED_RANGE
        grid = np.linspace(lo, hi, round((hi - lo) / OPTIMUM_RESOLUTION) + 1)
        return float(np.round(grid[int(np.argmin(self(grid)))], 6))

    def interior_minima(self) -> int:
        """Local minima of the curve strictly inside the mapped range."""
        lo, hi = MAPPED_RANGE
        x = self(np.linspace(lo, hi, 1001))
        d = np.diff(x)
        return int(np.sum((d[:-1] < 0) & (d[1:] >= 0)))


def code_key(config: LandscapeConfig) -> str:
    """A digest of everything that shapes a landscape: sources, models, MuJoCo, the config."""
    digest = hashlib.sha256()
    package = resources.files("sim")
    for entry in sorted(package.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".py") and entry.name not in _NOT_PHYSICS:
            digest.update(entry.name.encode() + b"\0" + entry.read_bytes())
    for entry in sorted(resources.files("sim.models").iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".xml"):
            digest.update(entry.name.encode() + b"\0" + entry.read_bytes())
    digest.update(mujoco.__version__.encode())
    digest.update(json.dumps(asdict(config), sort_keys=True).encode())
    return digest.hexdigest()[:16]


def default_cache_dir() -> Path:
    """``$BILO_CACHE_DIR``, else ``$XDG_CACHE_HOME/bilo``, else ``~/.cache/bilo``."""
    if "BILO_CACHE_DIR" in os.environ:
        return Path(os.environ["BILO_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "bilo"


def _file_name(subject: int) -> str:
    return f"subject-{subject:04d}.json"


def shipped(subject: int, key: str) -> Landscape | None:
    """The landscape shipped in the package for `subject`, if it was computed under `key`."""
    # One segment at a time: an editable install's package may be a MultiplexedPath, whose
    # joinpath takes one.
    entry = resources.files("sim") / SHIPPED / _file_name(subject)
    if not entry.is_file():
        return None
    landscape = Landscape.from_json(json.loads(entry.read_text()))
    return landscape if landscape.key == key else None


def cached_path(subject: int, key: str, cache_dir: Path | None = None) -> Path:
    """Where the landscape of `subject` computed under `key` is cached."""
    return (cache_dir or default_cache_dir()) / "landscapes" / key / _file_name(subject)


def find(
    subject: int, config: LandscapeConfig | None = None, cache_dir: Path | None = None
) -> Landscape | None:
    """The subject's landscape if shipped or cached under the present code, else None."""
    key = code_key(config or LandscapeConfig())
    found = shipped(subject, key)
    if found is not None:
        return found
    path = cached_path(subject, key, cache_dir)
    return Landscape.from_json(json.loads(path.read_text())) if path.exists() else None


def load(
    subject: Subject,
    config: LandscapeConfig | None = None,
    cache_dir: Path | None = None,
    progress: Progress | None = None,
) -> Landscape:
    """The subject's landscape: shipped, else cached, else computed (and cached)."""
    config = config or LandscapeConfig()
    found = find(subject.number, config, cache_dir)
    if found is not None:
        return found
    key = code_key(config)
    landscape = compute(subject, config, key, progress)
    path = cached_path(subject.number, key, cache_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    records.write_json(path, landscape.to_json())
    return landscape


def compute(
    subject: Subject,
    config: LandscapeConfig | None = None,
    key: str | None = None,
    progress: Progress | None = None,
) -> Landscape:
    """Walk the subject unpowered and at every onset of the grid (see the module docstring)."""
    config = config or LandscapeConfig()
    grid = config.grid()
    if progress is not None:
        progress.start(f"landscape of subject {subject.number}", grid.size + 1, "walks")
    unpowered, unpowered_sem, peak, _ = _walk(subject, config, None)
    cost, sem, device = [], [], []
    for done, p in enumerate(grid, start=1):
        if progress is not None:
            progress.update(done)
        mean, se, _, exo_peak = _walk(subject, config, float(p))
        cost.append(mean)
        sem.append(se)
        device.append(exo_peak)
    if progress is not None:
        progress.finish()
    return Landscape(
        subject=subject.number,
        key=key or code_key(config),
        p=tuple(float(p) for p in grid),
        net_w_per_kg=tuple(cost),
        sem_w_per_kg=tuple(sem),
        unpowered_net_w_per_kg=unpowered,
        unpowered_sem_w_per_kg=unpowered_sem,
        standing_w_per_kg=MetabolicConfig().standing_w_per_kg,
        peak_ankle_moment_nm_per_kg=peak,
        exo_peak_torque_nm_per_kg=tuple(device),
    )


def _walk(
    subject: Subject, config: LandscapeConfig, p: float | None
) -> tuple[float, float, float, float]:
    """(mean net W/kg, its standard error, peak ankle moment and device torque N m/kg)."""
    walker = Walker(subject, WalkerConfig(), exo=config.exo)
    _advance(walker, config.warmup_s, p)
    if p is not None:
        walker.set_device("powered", p)
    scored_from = config.warmup_s + config.settle_s
    _advance(walker, scored_from, p)
    chunk_s = config.measure_s / config.chunks
    means = []
    for k in range(1, config.chunks + 1):
        walker.metabolics.reset_totals()
        _advance(walker, scored_from + k * chunk_s, p)
        means.append(walker.metabolics.net_w_per_kg())
    gait = summarize(walker.gait.window(scored_from), subject.body.mass_kg)
    se = float(np.std(means, ddof=1) / math.sqrt(len(means)))
    return (
        float(np.mean(means)),
        se,
        gait.peak_ankle_moment_nm_per_kg,
        gait.exo_peak_torque_nm_per_kg,
    )


def _advance(walker: Walker, until: float, p: float | None) -> None:
    while walker.time < until - 1e-9:
        walker.step(TICKS_PER_CHUNK)
        if walker.fell:
            setting = "unpowered" if p is None else f"p = {p:.3f}"
            raise RunError(
                f"subject {walker.subject.number} fell at {walker.time:.1f} s ({setting}) while "
                "its landscape was measured"
            )
