r"""`bilo calibrate`: fit a few of the tracking person's gains to one subject's gait.

The shared gains (`sim.person.TrackingGains`, from `experiments/gait_search/`) put most
subjects' gaits inside the accepted ranges of `physiology.md`, some only just and not all at the
belt's speed (with the gains of 2026-12-21 subjects 6 and 7 walked at 1.151 m/s), and leave each
subject's effort at whatever they happen to give it (4.34-4.54 W/kg net for subjects 0-15 then;
`experiments/calibration/README.md`). A calibration searches the
factors :math:`f_i` on the shared value of the gains in `CALIBRATED` (the stance knee's and
ankle's stiffness, the trunk's lean, the push-off and the swing thigh's offset: the gains that
move toe off and speed, measured one at a time) with CMA-ES (the `cma` package), for the
least

.. math::

    C = \sum_k \left(\frac{\mathrm{miss}_k}{s_k}\right)^2
        + \sum_w 100\,(1.2 - \mathrm{walked}_w)
        + \lambda \sum_i \left(\frac{f_i - 1}{0.1}\right)^2
        + \frac{E}{0.1\,\mathrm{W/kg}} \cdot \frac{1.2\,\mathrm{m/s}}{v}

* :math:`\mathrm{miss}_k`: how far figure k of an unassisted walk without a device
  (`CalibrationConfig.warmup_s` of warm-up, then `measure_s` scored) lies outside its target
  in `TARGETS`, the accepted range (`ACCEPTED`) narrowed by a margin, so that the figures of
  an hour-long walk stay inside the range; :math:`s_k` the miss that costs 1;
* :math:`\mathrm{walked}_w`: the fraction walked of each walk that fell, the unassisted one and
  one per onset in `ASSISTED_ONSETS` (the fitted device switched on after the warm-up);
* :math:`\lambda` (`REGULARIZATION`): keeps the subject near the shared gains;
* :math:`E \cdot 1.2/v`: the unassisted walk's net metabolic power E (W/kg) at its speed v,
  taken to the belt's 1.2 m/s (the cost per metre walked, times 1.2), weighted by
  `EFFORT_WEIGHT`: among gaits inside the targets, the person takes the least effortful one,
  as people do (Selinger et al. 2015, Curr Biol 25:2452, who found walkers re-optimizing their
  gait for energy within minutes), as the shared gains' search has net power in its cost
  (`experiments/gait_search/`). Per metre rather than per second so that walking slower is not
  a way to spend less.

The factors are held within `MAX_CHANGE` of 1. Net metabolic power is a slope in the cost, never
a target range: the search lowers it where it can without leaving the gait's targets, and the
figure it ends on is what the model measures of that person. The walks are deterministic, so a
calibration is reproducible from its subject, key and `CalibrationConfig`.
"""

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from typing import Any

import cma
import numpy as np

from bilo.progress import Progress
from bilo.validation import check_int, check_range
from sim import calibration
from sim.calibration import Calibration
from sim.exo import ExoConfig
from sim.gait import summarize
from sim.person import BELT_SPEED_MPS, TrackingGains
from sim.subjects import subject as make_subject
from sim.walk import walk_until
from sim.walker import Walker, WalkerConfig

CALIBRATED = (
    "stance_knee_kp",
    "stance_ankle_kp",
    "torso_lean_deg",
    "push_off",
    "swing_thigh_offset_deg",
)
MAX_CHANGE = 0.2
REGULARIZATION = 0.05
# The accepted ranges of physiology.md for unassisted walking (issue 3's figures).
ACCEPTED = {
    "speed_mps": (1.15, 1.25),
    "stride_time_s": (0.95, 1.25),
    "toe_off_fraction": (0.58, 0.68),
    "peak_ankle_moment_nm_per_kg": (1.2, 1.8),
    "peak_ankle_power_w_per_kg": (2.0, 4.5),
}
# figure: (low, high, s): the accepted range narrowed by a margin, and the miss that costs 1.
# Toe off's margin (0.003) is several times the difference between a 2-minute window's figure
# and an hour's (at most 0.0005 for subjects 0-7 on the shared gains). Speed's is the belt's
# speed within 0.02 m/s: a person on a treadmill walks at the belt's speed, and the model's cost
# per metre rises with speed over 1.15-1.25 m/s, so that with a band as wide as the accepted
# range the least effort walks at its slow edge (subject 0 at 1.157 m/s and subject 2 at 1.158
# over an hour, 1.185 and 1.166 before the effort was in the cost).
TARGETS = {
    "speed_mps": (BELT_SPEED_MPS - 0.02, BELT_SPEED_MPS + 0.02, 0.01),
    "stride_time_s": (0.97, 1.23, 0.01),
    "toe_off_fraction": (0.583, 0.677, 0.001),
    "peak_ankle_moment_nm_per_kg": (1.25, 1.75, 0.02),
    "peak_ankle_power_w_per_kg": (2.2, 4.3, 0.1),
}
ASSISTED_ONSETS = (0.10, 0.35)
# Cost per W/kg of effort (taken to 1.2 m/s): 0.1 W/kg weighs as a 0.01 m/s miss of speed, and
# 0.01 W/kg as much as moving one factor by 14% from the shared gains.
EFFORT_WEIGHT = 10.0
FALL_COST = 100.0
TICKS = 250


@dataclass(frozen=True)
class CalibrationConfig:
    """How a subject is calibrated.

    Attributes:
        evaluations: candidates to walk, the shared gains first; the search (CMA-ES, 8
            candidates a generation) stops after the generation that reaches it, or sooner
            when CMA-ES has converged.
        sigma: CMA-ES's initial step on the factors.
        seed: CMA-ES's seed.
        warmup_s: walking before the scored window (start-up transients are not scored).
        measure_s: the unassisted walk's scored window.
        assisted_s: how long each assisted walk goes on after the device is switched on.
        workers: walks at a time (processes).
    """

    evaluations: int = 64
    sigma: float = 0.05
    seed: int = 0
    warmup_s: float = 20.0
    measure_s: float = 120.0
    assisted_s: float = 40.0
    workers: int = 1

    def __post_init__(self) -> None:
        check_int("evaluations", self.evaluations, 1, 10000)
        check_range("sigma", self.sigma, 0.0, 0.5, low_open=True)
        check_int("seed", self.seed, 0)
        check_range("warmup_s", self.warmup_s, 5.0, 600.0)
        check_range("measure_s", self.measure_s, 10.0, 3600.0)
        check_range("assisted_s", self.assisted_s, 0.0, 3600.0)
        check_int("workers", self.workers, 1, 256)


def gains_of(factors: Sequence[float], shared: TrackingGains | None = None) -> TrackingGains:
    """The shared gains with each gain of `CALIBRATED` multiplied by its factor."""
    shared = shared or TrackingGains()
    if len(factors) != len(CALIBRATED):
        raise ValueError(f"factors: expected {len(CALIBRATED)} (got {len(factors)})")
    for name, f in zip(CALIBRATED, factors, strict=True):
        check_range(f"factor of {name}", f, 1.0 - MAX_CHANGE, 1.0 + MAX_CHANGE)
    return replace(
        shared, **{n: getattr(shared, n) * f for n, f in zip(CALIBRATED, factors, strict=True)}
    )


def miss_cost(figures: dict[str, float]) -> float:
    """The targets' part of the cost: sum of (miss / s)^2; a missing figure costs 100."""
    cost = 0.0
    for name, (low, high, scale) in TARGETS.items():
        value = figures.get(name, math.nan)
        if not math.isfinite(value):
            cost += 100.0
            continue
        cost += (max(low - value, value - high, 0.0) / scale) ** 2
    return cost


def fall_cost(walks: Sequence[dict[str, Any]]) -> float:
    """The falls' part of the cost: FALL_COST * (1.2 - fraction walked) per walk that fell."""
    return sum(FALL_COST * (1.2 - w["fraction_walked"]) for w in walks if w["fell"])


def regularization(factors: Sequence[float]) -> float:
    return REGULARIZATION * sum(((f - 1.0) / 0.1) ** 2 for f in factors)


def effort_cost(figures: dict[str, float]) -> float:
    """The effort's part of the cost: `EFFORT_WEIGHT` * net W/kg * 1.2 m/s / speed; 0 for a
    walk without figures (it fell, and its fall costs)."""
    net, speed = figures.get("metabolic_net_w_per_kg"), figures.get("speed_mps")
    if net is None or speed is None or not (math.isfinite(net) and speed > 0.0):
        return 0.0
    return EFFORT_WEIGHT * net * BELT_SPEED_MPS / speed


def walk_figures(
    number: int, gains: TrackingGains, config: CalibrationConfig, onset: float | None
) -> dict[str, Any]:
    """One calibration walk: unassisted without a device (`onset` None), or wearing the fitted
    device switched on at `onset` after the warm-up. Returns its gait figures and fall."""
    person = make_subject(number)
    walker_config = WalkerConfig()
    exo: ExoConfig | None = None if onset is None else walker_config.fitted_exo()
    walker = Walker(person, walker_config, gains=gains, exo=exo)
    total = config.warmup_s + (config.measure_s if onset is None else config.assisted_s)
    walk_until(walker, config.warmup_s, TICKS)
    if onset is not None and not walker.fell:
        walker.set_device("powered", onset)
    # The start-up from standstill costs more than steady walking: like the gait figures, the
    # net power is of the scored window only.
    walker.metabolics.reset_totals()
    start_t, start_x = walker.time, float(walker.data.qpos[0])
    walk_until(walker, total, TICKS)
    out: dict[str, Any] = {
        "onset": onset,
        "fell": walker.fell,
        "fraction_walked": min(walker.time / total, 1.0),
    }
    if onset is None and not walker.fell:
        scored = summarize(walker.gait.window(start_t), person.body.mass_kg)
        out["figures"] = {
            "speed_mps": (float(walker.data.qpos[0]) - start_x) / (walker.time - start_t),
            "stride_time_s": scored.stride_time_s,
            "toe_off_fraction": scored.toe_off_fraction,
            "peak_ankle_moment_nm_per_kg": scored.peak_ankle_moment_nm_per_kg,
            "peak_ankle_power_w_per_kg": scored.peak_ankle_power_w_per_kg,
            "metabolic_net_w_per_kg": walker.metabolics.net_w_per_kg(),
        }
    return out


def _walk_job(job: tuple[int, TrackingGains, CalibrationConfig, float | None]) -> dict[str, Any]:
    return walk_figures(*job)


@dataclass(frozen=True)
class _Scored:
    factors: tuple[float, ...]
    cost: float
    figures: dict[str, float]


def _score(factors: tuple[float, ...], walks: list[dict[str, Any]]) -> _Scored:
    figures = next((w.get("figures", {}) for w in walks if w["onset"] is None), {})
    cost = miss_cost(figures) + fall_cost(walks) + effort_cost(figures) + regularization(factors)
    return _Scored(factors, cost, figures)


def calibrate(
    number: int, config: CalibrationConfig | None = None, progress: Progress | None = None
) -> Calibration:
    """Search subject `number`'s factors (module docstring), its walks in a process pool of
    `config.workers` (in this process for one)."""
    config = config or CalibrationConfig()
    check_int("subject", number, 0)
    onsets: tuple[float | None, ...] = (None, *ASSISTED_ONSETS)
    if config.workers > 1:
        with ProcessPoolExecutor(config.workers) as pool:
            return _search(number, config, onsets, pool.map, progress)
    return _search(number, config, onsets, map, progress)


def _search(
    number: int,
    config: CalibrationConfig,
    onsets: tuple[float | None, ...],
    mapper: Callable[..., Any],
    progress: Progress | None,
) -> Calibration:
    def score_all(candidates: list[tuple[float, ...]]) -> list[_Scored]:
        jobs = [(number, gains_of(c), config, onset) for c in candidates for onset in onsets]
        walks = list(mapper(_walk_job, jobs))
        n = len(onsets)
        return [_score(c, walks[i * n : (i + 1) * n]) for i, c in enumerate(candidates)]

    if progress is not None:
        progress.start(f"calibrate subject {number}", config.evaluations, "candidates")
    shared = (1.0,) * len(CALIBRATED)
    start = score_all([shared])[0]
    best, evaluations = start, 1
    if config.evaluations > 1:
        es = cma.CMAEvolutionStrategy(
            np.zeros(len(CALIBRATED)),
            config.sigma,
            {
                # cma draws an unseeded stream for seed 0.
                "seed": config.seed + 1,
                "bounds": [-MAX_CHANGE, MAX_CHANGE],
                "verbose": -9,
            },
        )
        while not es.stop() and evaluations < config.evaluations:
            xs = es.ask()
            found = score_all(
                [tuple(1.0 + float(np.clip(v, -MAX_CHANGE, MAX_CHANGE)) for v in x) for x in xs]
            )
            es.tell(xs, [s.cost for s in found])
            evaluations += len(found)
            best = min([best, *found], key=lambda s: s.cost)
            if progress is not None:
                progress.update(min(evaluations, config.evaluations), f"best {best.cost:.2f}")
    if progress is not None:
        progress.finish()
    return Calibration(
        subject=number,
        key=calibration.key(),
        factors=dict(zip(CALIBRATED, best.factors, strict=True)),
        gains=gains_of(best.factors),
        figures=best.figures,
        cost=best.cost,
        start_cost=start.cost,
        evaluations=evaluations,
        search=asdict(config),
    )
