"""CMA-ES search of the tracking person's shared gains (issue 3): human-like and robust to assist.

Each candidate walks a few subjects, each wearing the pneumatic exoskeleton (`sim.exo`, sized
at 50% of the reference moment): per walk an unpowered warm-up, then an unpowered scored window,
and walks from the same start powered at two onsets per subject. (The first gains were found
before the physical device existed, with an ideal ankle torque in its place; the shipped ones
come from three later stages with the device and `--switches`: see README.md.) The cost adds
squared distances outside the accepted ranges of `physiology.md`, an angle-tracking penalty
(without it the search finds a crouch, issue 3), penalties for flight phases, short double
support, landing impacts and irregular strides, and heavy penalties for falls, unassisted or
assisted. Usage:

    python experiments/gait_search/search.py [--seed 3] [--evaluations 600] [--sigma 0.2]
        [--plan short|long] [--switches] [--workers 1] [--start gains.json]
        [--out experiments/gait_search/best.json]

`--switches` adds the abrupt changes of assistance of `../switch_robustness/` to the cost (the
assistance lost after minutes at p = 0.13, and switched on in mid-stance), the cases that fell
with earlier gains or with a raised foot-placement gain; `--workers` evaluates that many
candidates at a time.

The search is reproducible for a seed (CMA-ES draws from its own seeded generator and the walks
are deterministic); its log goes to `--out` with a `.log` suffix.
"""

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, fields, replace
from pathlib import Path

import cma
import numpy as np

from sim import reference
from sim.exo import ExoConfig
from sim.gait import summarize
from sim.person import DEG, PHASE_BINS, TrackingGains
from sim.subjects import Subject, subject
from sim.walk import SWITCH_WARMUP_S, switch
from sim.walker import Walker

HERE = Path(__file__).resolve().parent
# (subject, assisted onsets) per walk, and the scored seconds of each. "short": the tallest, the
# shortest and the heaviest of subjects 0-7, two onsets each, so that [0.1, 0.6] is covered;
# "long": four subjects and onsets where the short plan's result still fell in 60 s walks.
PLANS = {
    "short": (((5, (0.1, 0.45)), (7, (0.2, 0.6)), (3, (0.3, 0.5))), 15.0),
    "long": (((0, (0.3, 0.5)), (1, (0.1, 0.4)), (5, (0.2, 0.3)), (6, (0.4, 0.6))), 30.0),
}
WARMUP_S = 12.0
ASSIST_FRACTION = 0.5
# Abrupt changes of assistance (`--switches`), walked by `sim.walk.switch` as
# `../switch_robustness/run.py` walks them (20 s with the device idle first): the assistance
# lost, 0.13 to 0.58 after (subject, hold s), scored on the 15 s after the switch, and switched
# on, from 0.58 (idle) to (subject, onset) at (switch time s), scored on the (s) after it
# (subject 5 fell 59 s after, README.md).
SWITCH_OFF_AFTER_S = 15.0
SWITCH_OFF = ((6, 140.0), (6, 200.0), (6, 300.0), (7, 300.0))
SWITCH_ON = (
    (4, 0.365, 20.3, 15.0),
    (0, 0.355, 20.3, 15.0),
    (2, 0.345, 20.0, 15.0),
    (6, 0.355, 20.0, 15.0),
    (5, 0.37, 20.3, 60.0),
    (5, 0.38, 20.0, 60.0),
    (3, 0.38, 20.0, 15.0),
)
# Ticks between samples of angles and forces: enough for means, cheap in Python.
SAMPLE_TICKS = 4
# Accepted ranges (physiology.md), narrowed a little so that the subjects not searched fit too.
RANGES = {
    "speed": (1.17, 1.23, 0.03),
    "stride": (0.98, 1.20, 0.05),
    "toe_off": (0.60, 0.66, 0.02),
    "moment": (1.3, 1.7, 0.1),
    "power": (2.3, 4.0, 0.5),
    "net": (2.5, 4.5, 1.0),
}


def _outside(value: float, low: float, high: float, scale: float) -> float:
    if not math.isfinite(value):
        return 100.0
    gap = max(low - value, value - high, 0.0)
    return (gap / scale) ** 2


def _run(walker: Walker, seconds: float) -> dict[str, float]:
    """Walk `seconds` more, sampling tracking errors, support phases and vertical forces."""
    end = walker.time + seconds
    start = walker.time
    person = walker.person
    hip_ref = reference.HIP.table(PHASE_BINS) * DEG
    knee_ref = reference.KNEE.table(PHASE_BINS) * DEG
    ankle_ref = reference.ANKLE.table(PHASE_BINS) * DEG
    weight = walker.subject.body.mass_kg * 9.81
    err = np.zeros(3)
    samples = 0
    flight = double = 0
    grf_peaks: list[float] = []
    walker.metabolics.reset_totals()
    x0 = float(walker.data.qpos[0])
    while walker.time < end - 1e-9 and not walker.fell:
        walker.step(SAMPLE_TICKS)
        q = walker.data.qpos
        t = walker.time
        for i, side in enumerate(("r", "l")):
            n = int(person.reference_phase(side, t) * PHASE_BINS)
            j = 3 + 3 * i
            err[0] += (q[j] - q[2] - hip_ref[n]) ** 2
            err[1] += (q[j + 1] - knee_ref[n]) ** 2
            err[2] += (q[j + 2] - ankle_ref[n]) ** 2
        samples += 2
        right, left = walker.vertical_grf()
        loaded = (right > 20.0) + (left > 20.0)
        flight += loaded == 0
        double += loaded == 2
        grf_peaks.append(max(right, left) / weight)
    duration = walker.time - start
    ticks = max(samples // 2, 1)
    strides = walker.gait.window(start)
    summary = summarize(strides, walker.subject.body.mass_kg)
    durations = np.array([s.duration for s in strides]) if strides else np.array([np.nan])
    return {
        "fell": walker.fell,
        "fraction_walked": duration / seconds,
        "speed": (float(walker.data.qpos[0]) - x0) / duration if duration > 0 else 0.0,
        "stride": summary.stride_time_s,
        "toe_off": summary.toe_off_fraction,
        "moment": summary.peak_ankle_moment_nm_per_kg,
        "power": summary.peak_ankle_power_w_per_kg,
        "net": walker.metabolics.net_w_per_kg() if walker.metabolics.duration_s > 0 else 99.0,
        "angle_rms_deg": list(np.sqrt(err / max(samples, 1)) / DEG),
        "flight": flight / ticks,
        "double_support": double / ticks,
        "grf_p99": float(np.percentile(grf_peaks, 99)) if grf_peaks else 9.0,
        "stride_cv": float(np.std(durations) / np.mean(durations)) if strides else 1.0,
        "ankle_share": summary.late_stance_work_share_ankle,
    }


def evaluate(gains: TrackingGains, plan: str = "short") -> tuple[float, list[dict]]:
    """The search's cost of `gains` on one of `PLANS` and the per-walk figures behind it."""
    walks, scored_s = PLANS[plan]
    cost = 0.0
    report = []
    for number, onsets in walks:
        person = subject(number)
        walker = _warmed_up(person, gains)
        if walker.fell:
            cost += 1000.0 + 1000.0 * (1.0 - walker.time / WARMUP_S)
            report.append({"subject": number, "fell_in_warmup": walker.time})
            continue
        free = _run(walker, scored_s)
        cost += _walk_cost(free, assisted=False)
        report.append({"subject": number, "p": None, **free})
        for p in onsets:
            # The walker is deterministic: the same warm-up again, then the device powered.
            assisted = _warmed_up(person, gains)
            assisted.set_device("powered", p)
            figures = _run(assisted, scored_s)
            cost += _walk_cost(figures, assisted=True)
            report.append({"subject": number, "p": p, **figures})
    return cost, report


def switches(gains: TrackingGains) -> tuple[float, list[dict]]:
    """The cost of falls in the `SWITCH_OFF` and `SWITCH_ON` walks, and what each walk did."""
    jobs = [(n, 0.13, hold, 0.58, SWITCH_OFF_AFTER_S) for n, hold in SWITCH_OFF]
    jobs += [(n, 0.58, t - SWITCH_WARMUP_S, p, after) for n, p, t, after in SWITCH_ON]
    cost = 0.0
    report = []
    for number, first, hold, second, after in jobs:
        walker = _wearing_the_device(subject(number), gains)
        outcome = switch(walker, first, hold, second, after, SWITCH_WARMUP_S)
        # Up to the switch as a fraction of its own time, then the window after it.
        switch_s = SWITCH_WARMUP_S + hold
        walked = min(walker.time / switch_s, 1.0) + max(walker.time - switch_s, 0.0) / after
        if outcome.fell:
            cost += 1000.0 * (2.2 - walked)
        report.append(
            {
                "subject": number,
                "from": first,
                "to": second,
                "switch_s": switch_s,
                "fell": outcome.fell,
                "time": walker.time,
            }
        )
    return cost, report


def _wearing_the_device(person: Subject, gains: TrackingGains) -> Walker:
    """Every walk of the search wears the device sized at `ASSIST_FRACTION`, idle until set."""
    return Walker(person, gains=gains, exo=ExoConfig(assist_fraction=ASSIST_FRACTION))


def _warmed_up(person: Subject, gains: TrackingGains) -> Walker:
    walker = _wearing_the_device(person, gains)
    while walker.time < WARMUP_S and not walker.fell:
        walker.step(250)
    return walker


def _walk_cost(f: dict, assisted: bool) -> float:
    if f["fell"]:
        # Falling later is better than falling early, so the search has a slope to follow.
        return (1000.0 if assisted else 2000.0) * (1.2 - f["fraction_walked"])
    cost = 0.0
    if assisted:
        cost += 3.0 * _outside(f["speed"], 1.05, 1.35, 0.05)
    else:
        for key, (low, high, scale) in RANGES.items():
            cost += _outside(f[key], low, high, scale)
        # Lower net cost is better inside the range as well: the person should not waste work.
        cost += 0.3 * max(f["net"] - 2.5, 0.0)
        cost += 0.5 * max(0.5 - f["ankle_share"], 0.0) * 10
    # Angle tracking: about the prototype's 6/4/7 deg is fine (issue 3).
    cost += sum(max(e - 6.0, 0.0) ** 2 / 16.0 for e in f["angle_rms_deg"])
    cost += 200.0 * f["flight"] + 20.0 * max(0.18 - f["double_support"], 0.0)
    cost += max(f["grf_p99"] - 1.4, 0.0) ** 2 * 2.0
    cost += (f["stride_cv"] / 0.03) ** 2 * 0.5
    return cost


class Score:
    """A candidate's cost on a plan, with the switch walks or without (picklable for a pool)."""

    def __init__(self, plan: str, with_switches: bool) -> None:
        self.plan = plan
        self.with_switches = with_switches

    def __call__(self, gains: TrackingGains) -> tuple[float, list[dict]]:
        cost, report = evaluate(gains, self.plan)
        if self.with_switches:
            extra, walks = switches(gains)
            cost += extra
            report += walks
        return cost, report


NAMES = [f.name for f in fields(TrackingGains)]
LOW = {
    name: (0.0 if name.endswith(("_kp", "_kd")) or name == "min_swing_s" else -9.9)
    for name in NAMES
}


def _scale(value: float, name: str) -> float:
    if name.endswith("_deg"):
        return 3.0
    return max(abs(value), 0.05)


def decode(x: np.ndarray, start: TrackingGains) -> TrackingGains:
    values = {}
    for name, xi in zip(NAMES, x, strict=True):
        g0 = getattr(start, name)
        bound = 29.9 if name.endswith("_deg") else 9.9
        values[name] = float(np.clip(g0 + _scale(g0, name) * xi, LOW[name], bound))
    values["min_swing_s"] = float(np.clip(values["min_swing_s"], 0.15, 0.45))
    return replace(start, **values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--evaluations", type=int, default=600)
    parser.add_argument("--sigma", type=float, default=0.2)
    parser.add_argument("--start", type=Path)
    parser.add_argument("--plan", choices=sorted(PLANS), default="short")
    parser.add_argument("--switches", action="store_true", help="add SWITCH_OFF and SWITCH_ON")
    parser.add_argument("--workers", type=int, default=1, help="candidates at a time")
    parser.add_argument("--out", type=Path, default=HERE / "best.json")
    args = parser.parse_args()
    start = TrackingGains(**json.loads(args.start.read_text())) if args.start else TrackingGains()
    es = cma.CMAEvolutionStrategy(
        np.zeros(len(NAMES)),
        args.sigma,
        {"seed": args.seed, "maxfevals": args.evaluations, "verbose": -9},
    )
    with ProcessPoolExecutor(args.workers) as pool:
        _search(es, Score(args.plan, args.switches), start, pool, args.out)


def _search(
    es: cma.CMAEvolutionStrategy,
    score: Score,
    start: TrackingGains,
    pool: ProcessPoolExecutor,
    out: Path,
) -> None:
    best = (math.inf, start)
    with out.with_suffix(".log").open("w") as log:
        cost0, report0 = score(start)
        log.write(json.dumps({"start_cost": cost0, "report": report0}) + "\n")
        while not es.stop():
            xs = es.ask()
            candidates = [decode(np.asarray(x), start) for x in xs]
            costs = []
            for gains, (cost, report) in zip(candidates, pool.map(score, candidates), strict=True):
                costs.append(cost)
                falls = sum(1 for walk in report if walk.get("fell", True))
                log.write(json.dumps({"cost": cost, "falls": falls, "gains": asdict(gains)}) + "\n")
                if cost < best[0]:
                    best = (cost, gains)
                    out.write_text(json.dumps(asdict(gains), indent=1) + "\n")
                    log.write(
                        json.dumps({"evals": es.countevals, "cost": cost, "report": report}) + "\n"
                    )
                    log.flush()
            es.tell(xs, costs)
            log.write(
                json.dumps(
                    {"evals": es.countevals, "median": float(np.median(costs)), "best": best[0]}
                )
                + "\n"
            )
            log.flush()


if __name__ == "__main__":
    main()
