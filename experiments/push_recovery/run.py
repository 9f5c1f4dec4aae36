"""Pushes on the trunk while walking: how large a shove does the walker recover from?

Per subject, push size and moment: 30 s of walking (`FIRST_PUSH_S`), then a horizontal push
on the trunk lasting 0.1 s at one of `--moments` moments 0.2 s apart (together about one stride,
so the push lands at different phases of the gait), then `--after` seconds of walking
(`sim.walk.push`). A push's size is the change of velocity it gives the whole body, impulse /
body mass (m/s; `--dv`, forward and backward). With `--p P` the walker wears the device, idle
through the 20 s warm-up and powered at onset P from then on. `--factors FILE` walks the
tracking person with each subject's gains times the factors of a `../gait_search/frontier.py`
result (`sim.calibration.scaled_gains`); `--belt-gain G` makes it keep its place on the
treadmill's belt (`sim.walker.WalkerConfig.belt_gain`). Each walk is deterministic.
Writes one JSON line per walk and prints, per subject and direction, how many of the moments
each push survived and the largest push survived at every moment:

    python experiments/push_recovery/run.py --out experiments/push_recovery/tracking.jsonl
"""

import argparse
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from bilo.errors import ConfigError
from bilo.records import collect
from sim import calibration
from sim.commands import add_belt_gain, walker_config_of
from sim.subjects import subject
from sim.walk import SWITCH_WARMUP_S, push, walk_until
from sim.walker import Walker, WalkerConfig

MOMENT_STEP_S = 0.2
# The first push comes 10 s after the warm-up, with or without the device, so that the person
# has adapted its push-off to a device powered at the warm-up's end (over a few strides).
FIRST_PUSH_S = SWITCH_WARMUP_S + 10.0


def shove(
    job: tuple[str, int, float | None, float, float, float, dict[str, float], float],
) -> dict[str, Any]:
    """One walk: a push of `dv` m/s (whole-body equivalent) at `at_s`, `after` s more; with the
    device powered at onset `p` from the warm-up's end if `p` is not None; the subject's own
    gains scaled by the log factors, if any (`sim.calibration.scaled_gains`); the person
    keeping its place on the belt with `belt_gain`."""
    person, number, p, dv, at_s, after, log_factors, belt_gain = job
    who = subject(number)
    config = WalkerConfig(person=person, belt_gain=belt_gain)
    gains = calibration.scaled_gains(number, log_factors) if log_factors else None
    walker = Walker(who, config, gains=gains, exo=None if p is None else config.fitted_exo())
    if p is not None:
        walk_until(walker, SWITCH_WARMUP_S)
        walker.set_device("powered", p)
    outcome = push(walker, dv * who.body.mass_kg, at_s, after_s=after)
    return {
        "person": person,
        "belt_gain": belt_gain,
        "subject": number,
        "p": p,
        "dv_mps": dv,
        "impulse_ns": dv * who.body.mass_kg,
        "at_s": at_s,
        "phase": outcome.phase,
        "fell_before": outcome.fell_before,
        "fell": outcome.fell,
        "fell_s_after": outcome.fell_s_after,
    }


def table(rows: list[dict[str, Any]], sizes: list[float]) -> str:
    """Moments survived per push size, and the largest size survived at every moment."""
    lines = [
        "| subject | direction | "
        + " | ".join(f"{dv:g} m/s" for dv in sizes)
        + " | largest survived at every moment |",
        "| --- | --- |" + " --- |" * (len(sizes) + 1),
    ]
    for number in sorted({r["subject"] for r in rows}):
        for name, sign in (("forward", 1.0), ("backward", -1.0)):
            cells = []
            largest = "none"
            # The largest size that it and every smaller size survived at every moment.
            clean = True
            for dv in sizes:
                walks = [r for r in rows if r["subject"] == number and r["dv_mps"] == sign * dv]
                kept = sum(not r["fell"] for r in walks)
                cells.append(f"{kept}/{len(walks)}")
                clean = clean and kept == len(walks)
                if clean:
                    largest = f"{dv:g} m/s"
            lines.append(f"| {number} | {name} | " + " | ".join(cells) + f" | {largest} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--person", choices=("tracking", "reflex"), default="tracking")
    parser.add_argument("--subjects", type=int, nargs="+", default=list(range(8)))
    parser.add_argument(
        "--dv",
        type=float,
        nargs="+",
        default=[0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5],
        help="push sizes, m/s of whole-body velocity, each forward and backward",
    )
    parser.add_argument("--moments", type=int, default=6, help="push moments, 0.2 s apart")
    parser.add_argument("--p", type=float, default=None, help="wear the device, powered at P")
    parser.add_argument("--after", type=float, default=10.0)
    add_belt_gain(parser)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--factors",
        type=Path,
        metavar="FILE",
        help="walk the tracking person with each subject's gains times a frontier result's factors",
    )
    args = parser.parse_args()
    if any(dv <= 0 for dv in args.dv):
        parser.error("--dv takes push sizes > 0 (each is walked forward and backward)")
    try:
        log_factors = {} if args.factors is None else calibration.frontier_factors(args.factors)
    except ConfigError as exc:
        parser.error(str(exc))
    if log_factors and args.person != "tracking":
        parser.error("--factors changes the tracking person's gains; the person is " + args.person)
    walker_config_of(parser, args.person, args.belt_gain)
    sizes = sorted(args.dv)
    jobs = [
        (
            args.person,
            n,
            args.p,
            sign * dv,
            FIRST_PUSH_S + MOMENT_STEP_S * k,
            args.after,
            log_factors,
            args.belt_gain,
        )
        for n in args.subjects
        for sign in (1.0, -1.0)
        for dv in sizes
        for k in range(args.moments)
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = collect(pool.map(shove, jobs), args.out)
    falls = sum(r["fell"] for r in rows)
    device = "no device" if args.p is None else f"device powered at p = {args.p:g}"
    if args.factors is not None:
        device += f", factors of {args.factors}"
    if args.belt_gain:
        device += f", keeping its place on the belt (gain {args.belt_gain:g})"
    print(f"{args.person} person, {device}: {falls} of {len(rows)} pushed walks fell")
    print(table(rows, sizes))


if __name__ == "__main__":
    main()
