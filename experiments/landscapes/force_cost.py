"""Would a cost of muscle force give the seed's landscapes? The person's moments, onset by onset.

The metabolic model charges the person's joint work (`sim.metabolics`); people also spend
energy holding muscle force, whether or not the fibres shorten, and that is what an ankle
exoskeleton relieves in them. This study asks how the landscapes would look with such a term,
without changing the model: per subject, unpowered and at every onset of the landscape grid,
it walks `sim.landscape`'s protocol (`settled`: warm-up, the setting, 60 s to settle) and then,
tick by tick over the scored window, sums the model's net cost, the distance walked and the
person's own moments (the tick's mean from `sim.meter`, no device torque), the last as two
impulses per second of walking:

* plantarflexor: the ankles' plantarflexion moment, both legs;
* every joint: |moment| summed over hip, knee and ankle, both legs;

each N m s per kg per s (a mean moment, N m/kg). A force term c * impulse (c in W per N m)
added to the model charges these very walks exactly that: the tracking person follows its
reference whatever the model charges, so its gait does not depend on the term (a calibration
searched under the new model could choose other gains; not done here). There is no agreed
joint-level coefficient, so c is set per subject by `--shares`: the share of the unpowered
net cost (the model's) that the term adds when unpowered. Writes one JSON line per walk and
prints, per term and share, each subject's smooth landscape (`sim.smoothing`, as the shipped
ones'): its depth, where its minimum lies and how many local minima it has inside the range;
then each walk's mean speed:

    python experiments/landscapes/force_cost.py --out experiments/landscapes/force_cost.jsonl

With `--belt-gain` the person keeps its place on the treadmill's belt
(`LandscapeConfig.belt_gain`) instead of its own pace, which moves with the onset; the share 0
rows are then the landscapes of a person held at the belt's speed:

    python experiments/landscapes/force_cost.py --belt-gain 1 \
        --out experiments/landscapes/belt.jsonl

With `--slack-deg` the device's strap is fitted shorter or longer (slack at OFF pressure up to
that dorsiflexion, `LandscapeConfig.slack_dorsiflexion_deg`; the tracking person's fit is 25
degrees); `experiments/landscapes/README.md`, "The strap's fit":

    python experiments/landscapes/force_cost.py --belt-gain 1 --slack-deg 15 \
        --out experiments/landscapes/belt-slack15.jsonl
"""

import argparse
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from bilo.records import collect, read_records
from sim.commands import add_belt_gain, add_strap_slack, walker_config_of
from sim.landscape import Fell, LandscapeConfig, settled
from sim.person import TrackingPerson
from sim.smoothing import SmoothCost
from sim.subjects import subject
from sim.walker import DEVICE_FIT_DEG

TERMS = ("plantarflexor", "every_joint")
# A smoothing spline needs five points (scipy's make_smoothing_spline).
MIN_ONSETS = 5
ANKLES = [2, 5]


def walk(job: tuple[int, float | None, float, float | None]) -> dict[str, Any]:
    """One landscape point of subject `number` (unpowered if `p` is None) with the person's
    `belt_gain`, in the device whose strap is slack up to `slack` degrees (None: the person's
    fit): the model's net cost, the person's impulses and the speed over the scored window, and
    how far the person ended behind its place on the belt (module docstring)."""
    number, p, belt_gain, slack = job
    config = LandscapeConfig(belt_gain=belt_gain, slack_dorsiflexion_deg=slack)
    who = subject(number)
    fit = {
        "subject": number,
        "p": p,
        "belt_gain": belt_gain,
        "slack_dorsiflexion_deg": config.exo.slack_dorsiflexion_deg,
    }
    try:
        walker = settled(who, config, p)
    except Fell:
        return {**fit, "fell": True}
    walker.metabolics.reset_totals()
    start, x = walker.time, float(walker.data.qpos[0])
    impulse = dict.fromkeys(TERMS, 0.0)
    while walker.time < start + config.measure_s - 1e-9 and not walker.fell:
        walker.step()
        torques = walker.meter.torques
        impulse["plantarflexor"] += float(np.maximum(-torques[ANKLES], 0.0).sum()) * walker.tick_s
        impulse["every_joint"] += float(np.abs(torques).sum()) * walker.tick_s
    duration = walker.time - start
    scale = 1.0 / (duration * who.body.mass_kg)
    assert isinstance(walker.person, TrackingPerson)
    return {
        **fit,
        "fell": walker.fell,
        "net_w_per_kg": walker.metabolics.net_w_per_kg(),
        "speed_mps": (float(walker.data.qpos[0]) - x) / duration,
        "behind_m": walker.person.behind_m,
        **{f"{term}_nm_per_kg": value * scale for term, value in impulse.items()},
    }


def landscape(rows: list[dict[str, Any]], term: str, share: float) -> tuple[float, SmoothCost]:
    """One subject's landscape with the term at `share` of its unpowered net: c (W per N m) and
    the smooth curve through the costs (`sim.smoothing`, as the shipped landscapes')."""
    unpowered = next(r for r in rows if r["p"] is None)
    grid = sorted((r for r in rows if r["p"] is not None), key=lambda r: r["p"])
    c = share * unpowered["net_w_per_kg"] / unpowered[f"{term}_nm_per_kg"]
    costs = tuple(r["net_w_per_kg"] + c * r[f"{term}_nm_per_kg"] for r in grid)
    return c, SmoothCost(tuple(r["p"] for r in grid), costs)


def table(rows: list[dict[str, Any]], shares: list[float]) -> str:
    """Per term and share: each subject's depth (%) and optimum, as a markdown table."""
    numbers = sorted({r["subject"] for r in rows})
    by_subject = {n: [r for r in rows if r["subject"] == n] for n in numbers}
    head = "| term | share | " + " | ".join(f"subject {n}" for n in numbers) + " |"
    lines = [head, "|" + " --- |" * (len(numbers) + 2)]
    for term in TERMS:
        for share in [0.0, *shares]:
            cells = []
            for n in numbers:
                c, curve = landscape(by_subject[n], term, share)
                cells.append(
                    f"{100 * curve.depth_fraction():.1f}% at {curve.minimiser():.3f}, "
                    f"{curve.interior_minima()} inside (c {c:.2f})"
                )
            lines.append(f"| {term} | {share:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def speeds(rows: list[dict[str, Any]]) -> str:
    """Each subject's mean walking speed over the scored window, unpowered and per onset (m/s):
    the walker keeps its own pace, where a treadmill would hold one."""
    onsets = sorted({r["p"] for r in rows if r["p"] is not None})
    head = "| subject | unpowered | " + " | ".join(f"{p:g}" for p in onsets) + " |"
    lines = [head, "|" + " --- |" * (len(onsets) + 2)]
    for n in sorted({r["subject"] for r in rows}):
        at = {r["p"]: r["speed_mps"] for r in rows if r["subject"] == n}
        cells = [f"{at[p]:.3f}" for p in [None, *onsets]]
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--subjects", type=int, nargs="+", default=list(range(8)))
    parser.add_argument(
        "--onsets",
        type=float,
        nargs="+",
        default=None,
        help="onsets to walk (default: the landscape grid, 0.13-0.58 by 0.025)",
    )
    parser.add_argument(
        "--shares",
        type=float,
        nargs="+",
        default=[0.1, 0.25, 0.5],
        help="the force term's share of the unpowered net cost, each > 0",
    )
    add_belt_gain(parser)
    add_strap_slack(parser)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--table",
        type=Path,
        metavar="FILE",
        help="print the table of a finished run's rows (its --out) instead of walking",
    )
    args = parser.parse_args()
    if any(share <= 0 for share in args.shares):
        parser.error("--shares takes shares of the unpowered net cost > 0")
    onsets = args.onsets or [float(p) for p in LandscapeConfig().grid()]
    if len(set(onsets)) < MIN_ONSETS or not all(0.0 <= p <= 1.0 for p in onsets):
        parser.error(f"--onsets takes at least {MIN_ONSETS} stride phases in [0, 1]")
    if args.table is not None:
        rows = list(read_records(args.table))
    else:
        walker_config_of(parser, LandscapeConfig.person, args.belt_gain, args.slack_deg)
        jobs = [
            (n, p, args.belt_gain, args.slack_deg) for n in args.subjects for p in [None, *onsets]
        ]
        with ProcessPoolExecutor(args.workers) as pool:
            rows = collect(pool.map(walk, jobs), args.out)
    fell = [(r["subject"], r["p"]) for r in rows if r["fell"]]
    if fell:
        raise SystemExit(f"walks fell (subject, onset): {fell}; no landscape without them")
    # Rows of before the strap's fit was an option wore the tracking person's fit.
    fits = {
        (r["belt_gain"], r.get("slack_dorsiflexion_deg", DEVICE_FIT_DEG["tracking"][1]))
        for r in rows
    }
    if len(fits) != 1:
        raise SystemExit(
            f"rows of several (belt gain, strap slack) {sorted(fits)}: one run's rows at a time"
        )
    gain, slack = fits.pop()
    print(f"belt gain {gain:g}, strap slack to {slack:g} degrees")
    print(table(rows, args.shares))
    print()
    print(speeds(rows))


if __name__ == "__main__":
    main()
