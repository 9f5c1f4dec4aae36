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

A walk that falls is walked again (up to `RETRIES` times), the device switched on
`RETRY_SHIFT_S` later each time, so at another moment of the stride, as a lab repeats a
condition in which its subject stumbled; the falls are counted per point and kept with the
landscape, so nobody mistakes a setting that trips the walker for a safe one. A point where
every walk fell has no cost (NaN; null in the JSON) and the smoothing leaves it out.

Unpowered walking is measured the same way with the device worn at its OFF pressure (it never
pulls), once: without a switch-on there is nothing to move, and a later start of the scored
window only walks the same walk longer, to the same fall. Its scored strides give the subject's
unassisted peak ankle moment. Every walk wears the
device (`sim.exo`) fitted to the walking person's gait, unpowered through the warm-up.

The tracking person (`sim.person`) walks by default; the reflex person (`sim.reflex`,
``LandscapeConfig(person="reflex")``), whose response to the device emerges from its muscles
and reflexes, has landscapes of its own, shipped and cached under their own names and keys.

The measured points are smoothed (`sim.smoothing.SmoothCost`, a smoothing spline), which is the
`GroundTruth`'s net cost; its minimiser on the mapped range is the subject's true optimum
``p_optimum``. Nothing in the metabolic model knows p: the shape comes from how the person's
own joint work changes with the device's timing.

Computed landscapes are cached by subject and by a key of everything that shapes them (the sim
sources, the model files, MuJoCo's version, the `LandscapeConfig` and, for a subject with a
calibration of its own, the gains it walks with), so any change to the physics computes them
anew; the landscapes shipped in the package are used when their key matches.

Two parameters (`Surface`): the onset and the actuation end (`bilo.parameters`) on a coarser
grid of both, each point a walk as above. Points whose end is at or before the onset are not
walked: the valve never opens there, so the walk is the unpowered one, point for point (the
walker is deterministic), and its cost is the unpowered cost. The surface is smoothed by
`sim.smoothing.SmoothSurface`, its minimiser the true optimum (onset, end).
"""

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from bilo.backend import GroundTruth
from bilo.backends.steady import MAPPED_RANGE
from bilo.errors import RunError
from bilo.parameters import END, ONSET, never_opens
from bilo.progress import Progress
from bilo.sensor import FloatArray
from bilo.validation import check_int, check_range
from sim import calibration
from sim.exo import ExoConfig
from sim.gait import summarize
from sim.metabolics import MetabolicConfig
from sim.person import TrackingGains
from sim.provenance import default_cache_dir, physics_digest, read_cached, write_cached
from sim.smoothing import SmoothCost, SmoothSurface
from sim.subjects import Subject
from sim.walker import PersonKind, Walker, WalkerConfig

SHIPPED = "landscapes"
TICKS_PER_CHUNK = 250
#: Walks of a point after a fall, each switching the device on RETRY_SHIFT_S later.
RETRIES = 3
RETRY_SHIFT_S = 0.5


# LandscapeConfig's ranged numbers: (field, low, high).
_RANGES = (
    ("grid_step", 0.005, 0.225),
    ("warmup_s", 5.0, 600.0),
    ("settle_s", 0.0, 600.0),
    ("measure_s", 10.0, 3600.0),
)


@dataclass(frozen=True)
class LandscapeConfig:
    """How a landscape is measured.

    Attributes:
        grid_step: spacing of the onsets measured on the mapped range [0.13, 0.58].
        warmup_s: unassisted walking before the device is switched on.
        settle_s: walking at the setting before the scored window (adaptation).
        measure_s: the scored window.
        chunks: parts of the scored window for the standard error.
        person: the gait controller that walks (`sim.walker.WalkerConfig.person`); every walk
            wears the device fitted to that person's gait (`WalkerConfig.fitted_exo`).
        activation_s: the tracking person's plantarflexor activation lag
            (`WalkerConfig.activation_s`; 0, the shipped landscapes').
        belt_gain: how hard the tracking person keeps its place on the belt
            (`WalkerConfig.belt_gain`; 0, the shipped landscapes').
        motor_noise: the tracking person's torque fluctuations (`WalkerConfig.motor_noise`; 0,
            the shipped landscapes'); every walk of a landscape draws the same fluctuations
            (noise seed 0), so that its points differ by the setting alone.
        slack_dorsiflexion_deg: the ankle angle up to which the device's strap is slack at OFF
            pressure (`ExoConfig.slack_dorsiflexion_deg`); None, the shipped landscapes': the
            person's fit (`sim.walker.DEVICE_FIT_DEG`).

    Numbers are stored as floats, so that a config given 1 and one given 1.0 are one config,
    under one cache key (`code_key`).
    """

    grid_step: float = 0.025
    warmup_s: float = 20.0
    settle_s: float = 60.0
    measure_s: float = 120.0
    chunks: int = 4
    person: PersonKind = "tracking"
    activation_s: float = 0.0
    belt_gain: float = 0.0
    slack_dorsiflexion_deg: float | None = None
    motor_noise: float = 0.0

    def __post_init__(self) -> None:
        # Frozen: the validated values are stored once, as floats.
        for name, low, high in _RANGES:
            object.__setattr__(self, name, check_range(name, getattr(self, name), low, high))
        # Their ranges are the walker's and the device's, checked with their messages below.
        for name in ("activation_s", "belt_gain", "slack_dorsiflexion_deg", "motor_noise"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, check_range(name, value))
        check_int("chunks", self.chunks, 2, 100)
        # The person's name, its activation lag and belt gain, and the device's fit.
        _ = self.exo

    @property
    def walker_config(self) -> WalkerConfig:
        """How each walk is run."""
        return WalkerConfig(
            person=self.person,
            activation_s=self.activation_s,
            belt_gain=self.belt_gain,
            motor_noise=self.motor_noise,
        )

    @property
    def exo(self) -> ExoConfig:
        """The device every walk wears."""
        return self.walker_config.fitted_exo(slack_dorsiflexion_deg=self.slack_dorsiflexion_deg)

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
        falls: the walks that fell before each onset's scored walk (module docstring).
        unpowered_falls: the same for the unpowered walk.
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
    falls: tuple[int, ...]
    unpowered_falls: int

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
        data = asdict(self)
        for name in ("net_w_per_kg", "sem_w_per_kg", "exo_peak_torque_nm_per_kg"):
            # JSON has no NaN: a point where every walk fell is null.
            data[name] = [None if math.isnan(v) else v for v in data[name]]
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "Landscape":
        fields = dict(data)
        for name in ("p", "net_w_per_kg", "sem_w_per_kg", "exo_peak_torque_nm_per_kg"):
            fields[name] = tuple(math.nan if v is None else float(v) for v in fields[name])
        fields["falls"] = tuple(int(v) for v in fields["falls"])
        return cls(**fields)


@dataclass(frozen=True)
class SurfaceConfig:
    """How a two-parameter landscape (onset by actuation end) is measured.

    Attributes:
        onset_step: spacing of the onsets on [0.13, 0.58] (0.075: 7 onsets).
        end_step: spacing of the ends on [0.30, 0.65] (0.05: 8 ends).
        walks: how each point is walked and scored (its `grid_step` is not used).
    """

    onset_step: float = 0.075
    end_step: float = 0.05
    walks: LandscapeConfig = field(default_factory=LandscapeConfig)

    def __post_init__(self) -> None:
        check_range("onset_step", self.onset_step, 0.01, 0.225)
        check_range("end_step", self.end_step, 0.01, 0.175)

    def axes(self) -> tuple[FloatArray, FloatArray]:
        axes = []
        for parameter, step in ((ONSET, self.onset_step), (END, self.end_step)):
            count = round((parameter.high - parameter.low) / step)
            axes.append(np.round(np.linspace(parameter.low, parameter.high, count + 1), 6))
        return axes[0], axes[1]


@dataclass(frozen=True)
class Surface:
    """One subject's measured two-parameter landscape (W/kg net unless said otherwise).

    Attributes:
        subject: subject number.
        key: the cache key it was computed under (`code_key`).
        onset, end: the grid's axes.
        net_w_per_kg: steady-state net cost, one row per onset, one column per end.
        sem_w_per_kg: its standard error.
        exo_peak_torque_nm_per_kg: the device's mean peak torque per stride at each point.
        falls: the walks that fell before each point's scored walk.
        unpowered_falls: the same for the unpowered walk.
        unpowered_net_w_per_kg, unpowered_sem_w_per_kg, standing_w_per_kg: as in `Landscape`.
    """

    subject: int
    key: str
    onset: tuple[float, ...]
    end: tuple[float, ...]
    net_w_per_kg: tuple[tuple[float, ...], ...]
    sem_w_per_kg: tuple[tuple[float, ...], ...]
    exo_peak_torque_nm_per_kg: tuple[tuple[float, ...], ...]
    falls: tuple[tuple[int, ...], ...]
    unpowered_falls: int
    unpowered_net_w_per_kg: float
    unpowered_sem_w_per_kg: float
    standing_w_per_kg: float

    def smooth(self) -> SmoothSurface:
        return SmoothSurface(
            (self.onset, self.end),
            np.array(self.net_w_per_kg),
            np.array(self.sem_w_per_kg),
            (ONSET, END),
        )

    def truth(self) -> GroundTruth:
        cost = self.smooth()
        optimum = cost.minimiser()
        return GroundTruth(
            net_cost=cost,
            standing_w_per_kg=self.standing_w_per_kg,
            unpowered_net_w_per_kg=self.unpowered_net_w_per_kg,
            p_optimum=optimum[0],
            parameters=(ONSET.name, END.name),
            optimum=optimum,
        )

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        for name in ("net_w_per_kg", "sem_w_per_kg", "exo_peak_torque_nm_per_kg"):
            # JSON has no NaN: a point where every walk fell is null.
            data[name] = [[None if math.isnan(v) else v for v in row] for row in data[name]]
        return data

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "Surface":
        fields = dict(data)
        for name in ("onset", "end"):
            fields[name] = tuple(float(v) for v in fields[name])
        for name in ("net_w_per_kg", "sem_w_per_kg", "exo_peak_torque_nm_per_kg"):
            fields[name] = tuple(
                tuple(math.nan if v is None else float(v) for v in row) for row in fields[name]
            )
        fields["falls"] = tuple(tuple(int(v) for v in row) for row in fields["falls"])
        return cls(**fields)


Measured = Landscape | Surface
Config = LandscapeConfig | SurfaceConfig


def code_key(config: Config, subject: int | None = None) -> str:
    """A digest of everything that shapes a landscape: sources, models, MuJoCo, the config, and
    for a subject of the tracking person with a calibration of its own (`sim.calibration`), the
    gains it walks with; a subject on the shared gains (or `subject` None) gets the shared key."""
    digest = hashlib.sha256()
    physics_digest(digest)
    digest.update(type(config).__name__.encode())
    digest.update(json.dumps(asdict(config), sort_keys=True).encode())
    walks = config.walks if isinstance(config, SurfaceConfig) else config
    if subject is not None and walks.person == "tracking":
        gains = calibration.gains_for(subject)
        if gains != TrackingGains():
            digest.update(json.dumps(asdict(gains), sort_keys=True).encode())
    return digest.hexdigest()[:16]


# The walker's options a landscape's file name carries where they differ from the default's, and
# the tag each is written with (`file_name`).
WALKER_TAGS = (
    ("activation_s", "activation"),
    ("belt_gain", "belt"),
    ("slack_dorsiflexion_deg", "slack"),
    ("motor_noise", "noise"),
)


def file_name(subject: int, config: Config) -> str:
    """The file a subject's landscape of this kind is shipped and cached as: ``subject-N`` and
    ``surface-N`` for the default walker, prefixed by the person's name for another person and
    by each walker option that differs from the default (`WALKER_TAGS`; ``belt1-slack15-subject-N``
    for `belt_gain` 1 and `slack_dorsiflexion_deg` 15). Every file of one kind then starts with
    its kind's prefix and no other kind's does, so one pattern finds a kind's files."""
    kind = "surface" if isinstance(config, SurfaceConfig) else "subject"
    walks = config.walks if isinstance(config, SurfaceConfig) else config
    default = LandscapeConfig()
    tags = [] if walks.person == default.person else [walks.person]
    tags += [
        f"{tag}{getattr(walks, name):g}"
        for name, tag in WALKER_TAGS
        if getattr(walks, name) != getattr(default, name)
    ]
    return "".join(f"{tag}-" for tag in tags) + f"{kind}-{subject:04d}.json"


def _parse(data: dict[str, Any], config: Config) -> Measured:
    if isinstance(config, SurfaceConfig):
        return Surface.from_json(data)
    return Landscape.from_json(data)


def shipped(subject: int, key: str, config: Config | None = None) -> Measured | None:
    """The landscape shipped in the package for `subject`, if it was computed under `key`."""
    config = config or LandscapeConfig()
    # One segment at a time: an editable install's package may be a MultiplexedPath, whose
    # joinpath takes one.
    entry = resources.files("sim") / SHIPPED / file_name(subject, config)
    if not entry.is_file():
        return None
    data = json.loads(entry.read_text())
    # The key first: a file of older code may not even parse as this code's landscape.
    return _parse(data, config) if data.get("key") == key else None


def cached_path(
    subject: int, key: str, cache_dir: Path | None = None, config: Config | None = None
) -> Path:
    """Where the landscape of `subject` computed under `key` is cached."""
    name = file_name(subject, config or LandscapeConfig())
    return (cache_dir or default_cache_dir()) / "landscapes" / key / name


def find(
    subject: int, config: Config | None = None, cache_dir: Path | None = None
) -> Measured | None:
    """The subject's landscape if shipped or cached under the present code, else None."""
    config = config or LandscapeConfig()
    key = code_key(config, subject)
    found = shipped(subject, key, config)
    if found is not None:
        return found
    return read_cached(cached_path(subject, key, cache_dir, config), lambda d: _parse(d, config))


def load(
    subject: Subject,
    config: LandscapeConfig | None = None,
    cache_dir: Path | None = None,
    progress: Progress | None = None,
) -> Landscape:
    """The subject's landscape: shipped, else cached, else computed (and cached)."""
    found = _load(subject, config or LandscapeConfig(), cache_dir, progress)
    assert isinstance(found, Landscape)
    return found


def load_surface(
    subject: Subject,
    config: SurfaceConfig | None = None,
    cache_dir: Path | None = None,
    progress: Progress | None = None,
) -> Surface:
    """The subject's two-parameter landscape: shipped, else cached, else computed (and cached)."""
    found = _load(subject, config or SurfaceConfig(), cache_dir, progress)
    assert isinstance(found, Surface)
    return found


def _load(
    subject: Subject, config: Config, cache_dir: Path | None, progress: Progress | None
) -> Measured:
    found = find(subject.number, config, cache_dir)
    if found is not None:
        return found
    key = code_key(config, subject.number)
    measured: Measured
    if isinstance(config, SurfaceConfig):
        measured = compute_surface(subject, config, key, progress)
    else:
        measured = compute(subject, config, key, progress)
    write_cached(cached_path(subject.number, key, cache_dir, config), measured.to_json())
    return measured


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
    unpowered = _walk(subject, config, None)
    points = []
    for done, p in enumerate(grid, start=1):
        if progress is not None:
            progress.update(done)
        points.append(_walk(subject, config, float(p)))
    if progress is not None:
        progress.finish()
    return Landscape(
        subject=subject.number,
        key=key or code_key(config, subject.number),
        p=tuple(float(p) for p in grid),
        net_w_per_kg=tuple(point.net for point in points),
        sem_w_per_kg=tuple(point.sem for point in points),
        unpowered_net_w_per_kg=unpowered.net,
        unpowered_sem_w_per_kg=unpowered.sem,
        standing_w_per_kg=MetabolicConfig().standing_w_per_kg,
        peak_ankle_moment_nm_per_kg=unpowered.peak_moment,
        exo_peak_torque_nm_per_kg=tuple(point.exo_peak for point in points),
        falls=tuple(point.falls for point in points),
        unpowered_falls=unpowered.falls,
    )


def compute_surface(
    subject: Subject,
    config: SurfaceConfig | None = None,
    key: str | None = None,
    progress: Progress | None = None,
) -> Surface:
    """Walk the subject unpowered and at every (onset, end) of the grid where the valve opens
    (`bilo.parameters.never_opens`: the end after the onset)."""
    config = config or SurfaceConfig()
    onsets, ends = config.axes()
    opening = [
        (float(p), float(e))
        for p in onsets
        for e in ends
        if not never_opens({ONSET.name: float(p), END.name: float(e)})
    ]
    if progress is not None:
        progress.start(f"surface of subject {subject.number}", len(opening) + 1, "walks")
    unpowered = _walk(subject, config.walks, None)
    walks = {}
    for p, e in opening:
        walks[p, e] = _walk(subject, config.walks, p, e)
        if progress is not None:
            progress.update(len(walks))
    if progress is not None:
        progress.finish()
    # The valve never opens where the end comes first: the unpowered walk (no device torque).
    empty = unpowered._replace(exo_peak=0.0)

    def table(column: int) -> tuple[tuple[Any, ...], ...]:
        return tuple(
            tuple(walks.get((float(p), float(e)), empty)[column] for e in ends) for p in onsets
        )

    return Surface(
        subject=subject.number,
        key=key or code_key(config, subject.number),
        onset=tuple(float(p) for p in onsets),
        end=tuple(float(e) for e in ends),
        net_w_per_kg=table(0),
        sem_w_per_kg=table(1),
        exo_peak_torque_nm_per_kg=table(3),
        falls=table(4),
        unpowered_falls=unpowered.falls,
        unpowered_net_w_per_kg=unpowered.net,
        unpowered_sem_w_per_kg=unpowered.sem,
        standing_w_per_kg=MetabolicConfig().standing_w_per_kg,
    )


class _Point(NamedTuple):
    net: float
    sem: float
    peak_moment: float
    exo_peak: float
    falls: int


def _walk(
    subject: Subject, config: LandscapeConfig, p: float | None, end: float | None = None
) -> _Point:
    """One point, walked again with the device switched on later after each fall (module
    docstring); NaN costs if every walk fell. Unpowered, once: with no switch-on to move, a
    second walk would be the first again to its fall (`RunError`: no landscape)."""
    for falls in range(RETRIES + 1 if p is not None else 1):
        try:
            point = _walk_once(subject, config, p, end, falls * RETRY_SHIFT_S)
            return point._replace(falls=falls)
        except Fell:
            continue
    if p is None:
        raise RunError(
            f"subject {subject.number} fell in its unpowered walk while its landscape was measured"
        )
    return _Point(math.nan, math.nan, math.nan, math.nan, RETRIES + 1)


class Fell(Exception):
    """A landscape walk fell (`settled`)."""


def settled(
    subject: Subject,
    config: LandscapeConfig,
    p: float | None,
    end: float | None = None,
    shift_s: float = 0.0,
) -> Walker:
    """A walker that has walked a landscape point's protocol up to its scored window: warm-up
    (`shift_s` longer), the device switched on at (p, end) (unpowered if p is None), then the
    settling time, in steps of `TICKS_PER_CHUNK` ticks, so that its clock reads the scored
    window's start or up to one step past it (see `scored_from`). `Fell` if it fell."""
    walker = Walker(subject, config.walker_config, exo=config.exo)
    _advance(walker, config.warmup_s + shift_s)
    if p is not None:
        walker.set_device("powered", p, end)
    _advance(walker, scored_from(config, shift_s))
    return walker


def scored_from(config: LandscapeConfig, shift_s: float = 0.0) -> float:
    """When a landscape point's scored window starts, s of walking."""
    return config.warmup_s + shift_s + config.settle_s


def _walk_once(
    subject: Subject,
    config: LandscapeConfig,
    p: float | None,
    end: float | None,
    shift_s: float,
) -> _Point:
    walker = settled(subject, config, p, end, shift_s)
    start = scored_from(config, shift_s)
    chunk_s = config.measure_s / config.chunks
    means = []
    for k in range(1, config.chunks + 1):
        walker.metabolics.reset_totals()
        _advance(walker, start + k * chunk_s)
        means.append(walker.metabolics.net_w_per_kg())
    gait = summarize(walker.gait.window(start), subject.body.mass_kg)
    se = float(np.std(means, ddof=1) / math.sqrt(len(means)))
    return _Point(
        float(np.mean(means)),
        se,
        gait.peak_ankle_moment_nm_per_kg,
        gait.exo_peak_torque_nm_per_kg,
        0,
    )


def _advance(walker: Walker, until: float) -> None:
    while walker.time < until - 1e-9:
        walker.step(TICKS_PER_CHUNK)
        if walker.fell:
            raise Fell
