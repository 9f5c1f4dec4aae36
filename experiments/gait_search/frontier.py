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
gait's worst joint (the hip, 7.0-8.1 degrees RMS). Without `--worn` no assisted walk and no
abrupt switch is in the cost, so the result is a lower bound for this controller, not a set of
gains to ship. `--worn P [P ...]` adds, per subject, onset P and delay D of `--worn-after` (s,
default 0), a walk wearing the device: idle through the warm-up and D s more, then switched on
at P for the scored window (the on-grid battery's switch, `../switch_robustness/`, made at
six moments of a stride because the phase of the switch matters); such a walk adds only its
fall's cost to its subject's.

`--references` searches the person's reference offsets too (`sim.person.REFERENCE_OFFSETS`,
the `*_ref_*_deg` gains, added to the subject's own in degrees, not multiplied): the result's
``offsets_deg`` beside its ``log_factors``.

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
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import cma
import numpy as np
from search import _run  # the gait search's scored walk: figures, angle errors, support phases

from bilo.errors import ConfigError
from bilo.validation import check_range
from sim.calibrate import ACCEPTED
from sim.calibration import frontier_factors, scaled_gains
from sim.person import REFERENCE_OFFSETS, TrackingGains
from sim.subjects import subject
from sim.walk import walk_until
from sim.walker import Walker, WalkerConfig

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
    if f.name not in ("foot_cd", "foot_cv", "min_swing_s", "startup_push", *REFERENCE_OFFSETS)
]
BOUND = 0.7  # factors between exp(-0.7) = 0.5 and exp(0.7) = 2
# `--references`: a search variable of 1 moves a reference offset by this many degrees.
OFFSET_SCALE_DEG = 10.0


def walk(
    number: int,
    log_factors: dict[str, float],
    warmup: float,
    seconds: float,
    onset: float | None = None,
    delay: float = 0.0,
    offsets: dict[str, float] | None = None,
) -> dict:
    """One walk with the factors (and the reference `offsets`, degrees, added to the subject's
    own), `search._run`'s figures of the scored window: unassisted, or with `onset` wearing the
    device, idle through the warm-up and `delay` s more, then powered at `onset`."""
    gains = scaled_gains(number, log_factors)
    if offsets:
        gains = replace(gains, **{n: getattr(gains, n) + v for n, v in offsets.items()})
    if onset is None:
        walker = Walker(subject(number), gains=gains)
    else:
        config = WalkerConfig()
        walker = Walker(subject(number), config, gains=gains, exo=config.fitted_exo())
    while walker.time < warmup and not walker.fell:
        walker.step(25)
    if onset is not None:
        walk_until(walker, warmup + delay)
    if walker.fell:
        return {
            "subject": number,
            "onset": onset,
            "delay_s": delay,
            "fell": True,
            "fraction_walked": 0.0,
        }
    if onset is not None:
        walker.set_device("powered", onset)
    figures = _run(walker, seconds)
    figures["angle_rms_deg"] = [float(e) for e in figures["angle_rms_deg"]]
    figures = {k: _plain(v) for k, v in figures.items()}
    return {"subject": number, "onset": onset, "delay_s": delay, **figures}


def _plain(value: Any) -> Any:
    return float(value) if isinstance(value, np.floating) else value


def cost(figures: dict) -> float:
    """The module docstring's cost of one walk (of a walk wearing the device: its fall's only)."""
    if figures["fell"]:
        return 100.0 + 100.0 * (1.0 - figures["fraction_walked"])
    if figures.get("onset") is not None:
        return 0.0
    total = figures["net"]
    for key, (low, high) in RANGES.items():
        value = figures[key]
        if not math.isfinite(value):
            return 100.0
        total += 2000.0 * (max(low - value, value - high, 0.0) / (high - low)) ** 2
    total += sum(max(e - 8.0, 0.0) ** 2 for e in figures["angle_rms_deg"])
    total += 20.0 * max(0.15 - figures["double_support"], 0.0)
    return total


def _walk_job(
    job: tuple[int, dict[str, float], float, float, float | None, float, dict[str, float]],
) -> dict:
    return walk(*job)


def result_offsets(path: Path) -> dict[str, float]:
    """The reference offsets (degrees) of a result file written with `--references`; none for
    one written without."""
    try:
        offsets = json.loads(path.read_text()).get("offsets_deg", {})
        values = {n: float(v) for n, v in offsets.items()}
    except (OSError, ValueError, AttributeError, TypeError) as exc:
        raise ConfigError(f"offsets: {path} is not a frontier result ({exc!r})") from None
    unknown = sorted(set(values) - set(REFERENCE_OFFSETS))
    if unknown:
        raise ConfigError(f"offsets: {path} names no such reference offsets: {', '.join(unknown)}")
    return values


def search(args: argparse.Namespace) -> dict:
    names = args.gains
    references = list(REFERENCE_OFFSETS) if args.references else []
    options = {
        "seed": args.seed,
        "bounds": [-args.bound, args.bound],
        "popsize": args.popsize,
        "verbose": -9,
    }
    start = frontier_factors(args.start) if args.start else {}
    start_offsets = result_offsets(args.start) if args.start else {}
    x0 = [start.get(name, 0.0) for name in names]
    x0 += [start_offsets.get(name, 0.0) / OFFSET_SCALE_DEG for name in references]
    es = cma.CMAEvolutionStrategy(x0, args.sigma, options)
    best: dict = {"cost": math.inf}
    done = 0
    # Each subject's walks: (onset, delay) of the unassisted one, then of each worn one.
    conditions = [(None, 0.0), *((p, d) for p in args.worn for d in args.worn_after)]
    per = len(args.subjects) * len(conditions)
    with ProcessPoolExecutor(args.workers) as pool:
        while done < args.evaluations:
            candidates = es.ask()
            if done == 0:
                # The start (the subjects' own gains by default) is the first candidate.
                candidates[0] = np.array(x0)
            factors = [
                dict(zip(names, map(float, x[: len(names)]), strict=True)) for x in candidates
            ]
            offsets = [
                {
                    r: float(v) * OFFSET_SCALE_DEG
                    for r, v in zip(references, x[len(names) :], strict=True)
                }
                for x in candidates
            ]
            jobs = [
                (n, f, args.warmup, args.seconds, p, d, o)
                for f, o in zip(factors, offsets, strict=True)
                for n in args.subjects
                for p, d in conditions
            ]
            walks = list(pool.map(_walk_job, jobs))
            costs = []
            for i, f in enumerate(factors):
                mine = walks[i * per : (i + 1) * per]
                # Mean over subjects of the unassisted walk's cost plus the worn walks' falls.
                c = sum(cost(w) for w in mine) / len(args.subjects)
                costs.append(c)
                if c < best["cost"]:
                    best = {
                        "cost": c,
                        "evaluation": done + i + 1,
                        "log_factors": f,
                        "offsets_deg": offsets[i],
                        "walks": mine,
                    }
            es.tell(candidates, costs)
            done += len(candidates)
            unassisted = [w for w in best["walks"] if w["onset"] is None]
            nets = ", ".join("fell" if w["fell"] else f"{w['net']:.2f}" for w in unassisted)
            worn_falls = sum(w["fell"] for w in best["walks"] if w["onset"] is not None)
            if args.worn:
                nets += f"; {worn_falls} worn walks fell"
            print(f"{done} evaluations: best cost {best['cost']:.3f} (net {nets})", flush=True)
            settings = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
            record = {"settings": settings, "evaluations": done, **best}
            args.out.write_text(json.dumps(record, indent=1) + "\n")
    return best


def check(path: Path, numbers: list[int], args: argparse.Namespace) -> None:
    log_factors = frontier_factors(path)
    offsets = result_offsets(path)
    jobs = [(n, log_factors, args.warmup, args.seconds, None, 0.0, offsets) for n in numbers]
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
    parser.add_argument(
        "--worn",
        type=float,
        nargs="*",
        default=[],
        metavar="P",
        help="also walk each subject wearing the device, switched on at onset P after the warm-up",
    )
    parser.add_argument(
        "--worn-after",
        type=float,
        nargs="+",
        default=[0.0],
        metavar="D",
        help="switch the worn walks on D s after the warm-up (each D for each P)",
    )
    parser.add_argument(
        "--references",
        action="store_true",
        help="also search the person's reference offsets (`sim.person.REFERENCE_OFFSETS`), "
        f"added to the subjects' own, {OFFSET_SCALE_DEG:g} degrees per unit of the search",
    )
    parser.add_argument(
        "--bound", type=float, default=BOUND, help=f"search bound (default {BOUND})"
    )
    parser.add_argument("--start", type=Path, help="start from a result's factors (its JSON)")
    parser.add_argument("--out", type=Path, default=HERE / "frontier.json")
    parser.add_argument("--check", type=Path, help="walk a result's factors instead of searching")
    parser.add_argument("--check-subjects", type=int, nargs="+", default=list(range(8)))
    args = parser.parse_args()
    try:
        for onset in args.worn:
            check_range("--worn", onset, 0.0, 1.0)
        for delay in args.worn_after:
            check_range("--worn-after", delay, 0.0, 60.0)
    except ConfigError as exc:
        parser.error(str(exc))
    if args.check is not None:
        check(args.check, args.check_subjects, args)
        return
    best = search(args)
    json.dump(best["log_factors"], sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
