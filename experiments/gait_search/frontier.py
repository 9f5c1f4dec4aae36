"""How little can the tracking person spend? Its lowest net metabolic power with the gait in range.

Issue 3 asks for 2.5-4.5 W/kg net; the shipped gains walk subjects 0-7 at 6.9-7.7. This search
asks whether that is the gains or the controller: CMA-ES (the `cma` package) over factors on
`--gains` of each subject's own gains (its calibration, `sim.calibration.gains_for`), one set
of factors for all `--subjects`, with net metabolic power itself as the objective. A candidate's
cost is the mean over the subjects' walks (`--warmup` s, then `--seconds` s scored, no device) of

    net W/kg + 2000 * sum over issue 3's ranges of (distance outside / range width)^2
             + sum over hip, knee, ankle of max(RMS angle error - 8 deg, 0)^2
             + 20 * max(0.15 - double support fraction, 0),

and 100 + 100 * (1 - fraction walked) for a fall. The angle term keeps the search off the
crouched gaits that a joint-work cost favours (issue 3); 8 degrees is just above the shipped
gait's worst joint (the hip, 7.0-8.1 degrees RMS). No assisted walk and no abrupt switch is in
the cost, so the result is a lower bound for this controller, not a set of gains to ship.

    python experiments/gait_search/frontier.py --workers 2             # about 12 min
    python experiments/gait_search/frontier.py --workers 2 --start frontier.json --out F2
    python experiments/gait_search/frontier.py --check frontier.json   # subjects 0-7, 1 min each

Writes `--out` (default `frontier.json` here) after every generation: the best factors, their
cost and their walks. `--check FILE` walks `--check-subjects` with FILE's factors and prints the
figures.
"""

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import fields
from pathlib import Path
from typing import Any

import cma
import numpy as np
from search import _run  # the gait search's scored walk: figures, angle errors, support phases

from sim.calibrate import ACCEPTED
from sim.calibration import frontier_factors, scaled_gains
from sim.person import TrackingGains
from sim.subjects import subject
from sim.walker import Walker

HERE = Path(__file__).resolve().parent
# Issue 3's accepted ranges (`sim.calibrate.ACCEPTED`) under the names of `search._run`.
RANGES = {
    short: ACCEPTED[key]
    for short, key in (
        ("speed", "speed_mps"),
        ("stride", "stride_time_s"),
        ("toe_off", "toe_off_fraction"),
        ("moment", "peak_ankle_moment_nm_per_kg"),
        ("power", "peak_ankle_power_w_per_kg"),
    )
}
# Every gain but the foot placement's and the timing's (the balance the switch searches set).
DEFAULT_GAINS = [
    f.name
    for f in fields(TrackingGains)
    if f.name not in ("foot_cd", "foot_cv", "min_swing_s", "startup_push")
]
BOUND = 0.7  # factors between exp(-0.7) = 0.5 and exp(0.7) = 2


def walk(number: int, log_factors: dict[str, float], warmup: float, seconds: float) -> dict:
    """One unassisted walk with the factors: `search._run`'s figures of the scored window."""
    walker = Walker(subject(number), gains=scaled_gains(number, log_factors))
    while walker.time < warmup and not walker.fell:
        walker.step(25)
    if walker.fell:
        return {"subject": number, "fell": True, "fraction_walked": 0.0}
    figures = _run(walker, seconds)
    figures["angle_rms_deg"] = [float(e) for e in figures["angle_rms_deg"]]
    return {"subject": number, **{k: _plain(v) for k, v in figures.items()}}


def _plain(value: Any) -> Any:
    return float(value) if isinstance(value, np.floating) else value


def cost(figures: dict) -> float:
    """The module docstring's cost of one walk."""
    if figures["fell"]:
        return 100.0 + 100.0 * (1.0 - figures["fraction_walked"])
    total = figures["net"]
    for key, (low, high) in RANGES.items():
        value = figures[key]
        if not math.isfinite(value):
            return 100.0
        total += 2000.0 * (max(low - value, value - high, 0.0) / (high - low)) ** 2
    total += sum(max(e - 8.0, 0.0) ** 2 for e in figures["angle_rms_deg"])
    total += 20.0 * max(0.15 - figures["double_support"], 0.0)
    return total


def _walk_job(job: tuple[int, dict[str, float], float, float]) -> dict:
    return walk(*job)


def search(args: argparse.Namespace) -> dict:
    names = args.gains
    options = {
        "seed": args.seed,
        "bounds": [-BOUND, BOUND],
        "popsize": args.popsize,
        "verbose": -9,
    }
    start = frontier_factors(args.start) if args.start else {}
    x0 = [start.get(name, 0.0) for name in names]
    es = cma.CMAEvolutionStrategy(x0, args.sigma, options)
    best: dict = {"cost": math.inf}
    done = 0
    with ProcessPoolExecutor(args.workers) as pool:
        while done < args.evaluations:
            candidates = es.ask()
            if done == 0:
                # The start (the subjects' own gains by default) is the first candidate.
                candidates[0] = np.array(x0)
            factors = [dict(zip(names, map(float, x), strict=True)) for x in candidates]
            jobs = [(n, f, args.warmup, args.seconds) for f in factors for n in args.subjects]
            walks = list(pool.map(_walk_job, jobs))
            costs = []
            for i, f in enumerate(factors):
                mine = walks[i * len(args.subjects) : (i + 1) * len(args.subjects)]
                c = float(np.mean([cost(w) for w in mine]))
                costs.append(c)
                if c < best["cost"]:
                    best = {"cost": c, "evaluation": done + i + 1, "log_factors": f, "walks": mine}
            es.tell(candidates, costs)
            done += len(candidates)
            nets = ", ".join("fell" if w["fell"] else f"{w['net']:.2f}" for w in best["walks"])
            print(f"{done} evaluations: best cost {best['cost']:.3f} (net {nets})", flush=True)
            settings = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
            record = {"settings": settings, "evaluations": done, **best}
            args.out.write_text(json.dumps(record, indent=1) + "\n")
    return best


def check(path: Path, numbers: list[int], args: argparse.Namespace) -> None:
    log_factors = frontier_factors(path)
    jobs = [(n, log_factors, args.warmup, args.seconds) for n in numbers]
    with ProcessPoolExecutor(args.workers) as pool:
        walks = list(pool.map(_walk_job, jobs))
    print("| subject | fell | speed | stride | toe off | moment | power | net | double support |")
    print("|" + " --- |" * 9)
    for w in walks:
        if w["fell"]:
            print(f"| {w['subject']} | yes |" + " - |" * 7)
            continue
        cells = [w[k] for k in ("speed", "stride", "toe_off", "moment", "power", "net")]
        print(
            f"| {w['subject']} | no | "
            + " | ".join(f"{c:.3f}" for c in cells)
            + f" | {w['double_support']:.3f} |"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", type=int, nargs="+", default=[0, 1, 5, 6])
    parser.add_argument("--gains", nargs="+", default=DEFAULT_GAINS, choices=DEFAULT_GAINS)
    parser.add_argument("--evaluations", type=int, default=500)
    parser.add_argument("--popsize", type=int, default=10)
    parser.add_argument("--sigma", type=float, default=0.07)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--warmup", type=float, default=20.0)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--start", type=Path, help="start from a result's factors (its JSON)")
    parser.add_argument("--out", type=Path, default=HERE / "frontier.json")
    parser.add_argument("--check", type=Path, help="walk a result's factors instead of searching")
    parser.add_argument("--check-subjects", type=int, nargs="+", default=list(range(8)))
    args = parser.parse_args()
    if args.check is not None:
        check(args.check, args.check_subjects, args)
        return
    best = search(args)
    json.dump(best["log_factors"], sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
