"""Abrupt changes of assistance: does the walker keep its feet when the device's setting jumps?

Per subject, first onset (`--from`, one or several), hold time (`--holds`, s) and new onset
(`--to`, one or several): the 20 s warm-up with the device worn unpowered, then the hold powered
at the first onset, then the onset jumps to the new one and the walk goes on for `--after`
seconds. The SSCM protocol makes such jumps
between its conditions; its largest, from the most to the least assisted, is 0.13 to 0.58 (the
default). From 0.58, where the device never pulls, a jump is the assistance switched on. Each
walk is deterministic. `--gain NAME=VALUE` (repeatable) walks the tracking person with that one
of each subject's `TrackingGains` (its calibration's, `sim.calibration`) changed; `--factors
FILE` with each subject's gains times the factors of a `../gait_search/frontier.py` result
(`sim.calibration.scaled_gains`), before any `--gain`. `--at-heel-strike`: each leg takes the new
onset at its next heel strike, as the sim backend gives its settings, instead of at the next
control tick. `--belt-gain G`: the tracking person keeps its place on the treadmill's belt
(`sim.walker.WalkerConfig.belt_gain`). `--slack-deg D`: the device's strap fitted so that its
muscle is slack at OFF pressure only up to D degrees of dorsiflexion
(`sim.walker.WalkerConfig.fitted_exo`). Writes one JSON line per walk and prints a Markdown
table (subjects, first and new onsets by hold times):

    python experiments/switch_robustness/run.py --person tracking \\
        --holds 100 150 200 250 300 350 400 --out experiments/switch_robustness/tracking.jsonl
"""

import argparse
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from bilo.errors import ConfigError
from bilo.records import collect
from sim import calibration
from sim.commands import add_belt_gain, add_strap_slack, walker_config_of
from sim.person import TrackingGains
from sim.subjects import subject
from sim.walk import switch
from sim.walker import Walker, WalkerConfig


@dataclass(frozen=True)
class Jump:
    """One walk: `hold` seconds at onset `first`, then `after` seconds at `second` (taken at
    each leg's heel strike if `at_heel_strike`); the subject's own gains scaled by the log
    factors (`sim.calibration.scaled_gains`), then fields replaced by `changes`; the person
    keeping its place on the belt with `belt_gain`, in the device whose strap is slack up to
    `slack_deg` (None: the person's fit)."""

    person: str
    number: int
    hold: float
    first: float
    second: float
    after: float
    log_factors: dict[str, float]
    changes: dict[str, float]
    at_heel_strike: bool
    belt_gain: float = 0.0
    slack_deg: float | None = None


def jump(job: Jump) -> dict[str, Any]:
    """Walk `job` and say whether and when it fell."""
    gains = None
    if job.changes or job.log_factors:
        gains = replace(calibration.scaled_gains(job.number, job.log_factors), **job.changes)
    config = WalkerConfig(person=job.person, belt_gain=job.belt_gain)
    exo = config.fitted_exo(slack_dorsiflexion_deg=job.slack_deg)
    walker = Walker(subject(job.number), config, gains=gains, exo=exo)
    outcome = switch(
        walker, job.first, job.hold, job.second, job.after, at_heel_strike=job.at_heel_strike
    )
    return {
        "person": job.person,
        "subject": job.number,
        "from": job.first,
        "to": job.second,
        "hold_s": job.hold,
        "at_heel_strike": job.at_heel_strike,
        "belt_gain": job.belt_gain,
        "slack_dorsiflexion_deg": exo.slack_dorsiflexion_deg,
        "fell_before_jump": outcome.fell_before,
        "fell": outcome.fell,
        "fell_s_after_jump": outcome.fell_s_after,
        "gains": None if gains is None else asdict(gains),
    }


def table(rows: list[dict[str, Any]], holds: list[float]) -> str:
    lines = [
        "| subject | from | to | " + " | ".join(f"{h:g} s" for h in holds) + " |",
        "| --- | --- | --- |" + " --- |" * len(holds),
    ]
    for number, first, second in sorted({(r["subject"], r["from"], r["to"]) for r in rows}):
        cells = []
        for h in holds:
            r = next(
                r
                for r in rows
                if (r["subject"], r["from"], r["to"], r["hold_s"]) == (number, first, second, h)
            )
            if r["fell_before_jump"]:
                cells.append("fell before")
            elif r["fell"]:
                cells.append(f"fell {r['fell_s_after_jump']:.1f} s after")
            else:
                cells.append("walks")
        lines.append(f"| {number} | {first:g} | {second:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _gains(changes: list[str]) -> dict[str, float]:
    """The NAME=VALUE changes of TrackingGains fields, each checked against its range."""
    names = {f.name for f in fields(TrackingGains)}
    values: dict[str, float] = {}
    for change in changes:
        name, sep, value = change.partition("=")
        try:
            if not sep or name not in names:
                raise ValueError
            values[name] = float(value)
        except ValueError:
            raise SystemExit(
                f"--gain takes NAME=VALUE, a number, with NAME one of {', '.join(sorted(names))} "
                f"(got {change!r})"
            ) from None
    replace(TrackingGains(), **values)
    return values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--person", choices=("tracking", "reflex"), default="tracking")
    parser.add_argument("--subjects", type=int, nargs="+", default=list(range(8)))
    parser.add_argument("--holds", type=float, nargs="+", default=[100.0, 200.0, 300.0, 400.0])
    parser.add_argument("--from", dest="firsts", type=float, nargs="+", default=[0.13])
    parser.add_argument("--to", dest="seconds", type=float, nargs="+", default=[0.58])
    parser.add_argument("--after", type=float, default=60.0)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--at-heel-strike",
        action="store_true",
        help="each leg takes the new onset at its next heel strike (the sim backend's way)",
    )
    add_belt_gain(parser)
    add_strap_slack(parser)
    parser.add_argument(
        "--gain",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="walk the tracking person with this field of each subject's TrackingGains changed",
    )
    parser.add_argument(
        "--factors",
        type=Path,
        metavar="FILE",
        help="walk the tracking person with each subject's gains times a frontier result's factors",
    )
    args = parser.parse_args()
    changes = _gains(args.gain)
    try:
        log_factors = {} if args.factors is None else calibration.frontier_factors(args.factors)
    except ConfigError as exc:
        parser.error(str(exc))
    if (changes or log_factors) and args.person != "tracking":
        parser.error(
            "--gain and --factors change the tracking person's gains; the person is " + args.person
        )
    walker_config_of(parser, args.person, args.belt_gain, args.slack_deg)
    jobs = [
        Jump(
            args.person,
            n,
            h,
            first,
            second,
            args.after,
            log_factors,
            changes,
            args.at_heel_strike,
            args.belt_gain,
            args.slack_deg,
        )
        for n in args.subjects
        for first in args.firsts
        for second in args.seconds
        for h in args.holds
    ]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = collect(pool.map(jump, jobs), args.out)
    # A walk that fell before its jump fell too: counted, and said apart.
    falls = sum(r["fell"] for r in rows)
    before = sum(r["fell_before_jump"] for r in rows)
    sources = " ".join(f"{x:g}" for x in args.firsts)
    targets = " ".join(f"{x:g}" for x in args.seconds)
    changed = ", ".join(
        ([f"factors of {args.factors}"] if args.factors else [])
        + args.gain
        + (["at heel strike"] if args.at_heel_strike else [])
        + ([f"keeping its place on the belt (gain {args.belt_gain:g})"] if args.belt_gain else [])
        + ([f"strap slack to {args.slack_deg:g} degrees"] if args.slack_deg is not None else [])
    )
    changed = f" ({changed})" if changed else ""
    print(
        f"{args.person} person{changed}, onset {sources} -> {targets}: {falls} of {len(rows)} fell,"
        f" {before} of them before the jump"
    )
    print(table(rows, args.holds))


if __name__ == "__main__":
    main()
