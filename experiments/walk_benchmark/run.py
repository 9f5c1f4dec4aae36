"""The 60-minute walks of issue 3: subjects 0-7, unassisted and with ankle assistance.

Runs `--workers` walks at a time (one by default: the machine is shared) and writes one JSON
object per walk to `results.jsonl` next to this file, in the order of the walks, then prints the
gait table in Markdown, then where each walk's work and net cost go (`work_table`). Usage:

    python experiments/walk_benchmark/run.py [--person tracking|reflex] [--minutes 60]
        [--subjects 0 1 ... 7] [--onsets 0.1 0.35 0.6] [--assist-fraction 0.5] [--events-minutes 10]
        [--belt-gain 0] [--workers 1] [--out FILE]

`--belt-gain G` walks the tracking person keeping its place on the treadmill's belt
(`sim.walker.WalkerConfig.belt_gain`; 0, the default: its own pace).

It first checks the force plates' gait events against the simulator's contact changes over
`--events-minutes` of subject 0's walk.
"""

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from sim.commands import add_belt_gain, walker_config_of
from sim.eventcheck import check_events
from sim.subjects import subject
from sim.walk import WalkConfig, walk
from sim.walker import Walker

HERE = Path(__file__).resolve().parent
COLUMNS = [
    ("subject", "subject", "{}"),
    ("exo", "exo", "{}"),
    ("p", "p", "{}"),
    ("fell", "fell", "{}"),
    ("speed_mps", "speed m/s", "{:.3f}"),
    ("stride_time_s", "stride s", "{:.3f}"),
    ("toe_off_fraction", "toe off", "{:.3f}"),
    ("peak_ankle_moment_nm_per_kg", "ankle moment N m/kg", "{:.2f}"),
    ("peak_ankle_power_w_per_kg", "ankle power W/kg", "{:.2f}"),
    ("exo_peak_torque_nm_per_kg", "device N m/kg", "{:.2f}"),
    ("metabolic_net_w_per_kg", "net W/kg", "{:.2f}"),
    ("metabolic_raw_rigid_net_w_per_kg", "rigid-joint net W/kg", "{:.2f}"),
    ("ankle_share", "ankle share late stance", "{:.2f}"),
    ("ratio", "steps/s vs bare", "{:.2f}"),
    ("realtime_factor", "x real time", "{:.0f}"),
]


def table(rows: list[dict]) -> str:
    lines = [
        "| " + " | ".join(title for _, title, _ in COLUMNS) + " |",
        "|" + " --- |" * len(COLUMNS),
    ]
    for row in rows:
        row = dict(
            row,
            ankle_share=row["late_stance_positive_work_share"]["ankle"],
            ratio=row["steps_per_s"] / row["bare_steps_per_s"],
        )
        cells = []
        for key, _, fmt in COLUMNS:
            value = row.get(key)
            cells.append("-" if value is None else fmt.format(value))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# Where the work goes: each joint's share of the net cost (both legs), then its work per stride of
# one leg in stance and swing (`bilo walk`'s `joint_work_j_per_kg_per_stride`).
WORK_COLUMNS = [
    ("net", "hip"),
    ("net", "knee"),
    ("net", "ankle"),
    ("hip", "stance_positive"),
    ("hip", "swing_positive"),
    ("knee", "stance_negative"),
    ("knee", "swing_negative"),
    ("ankle", "stance_positive"),
    ("ankle", "stance_negative"),
]


def work_table(rows: list[dict]) -> str:
    """Where each walk's net cost (W/kg) and joint work (J/kg per stride of a leg) go."""
    titles = [
        f"{joint} W/kg" if kind == "net" else f"{kind} {joint.replace('_', ' ')} J/kg"
        for kind, joint in WORK_COLUMNS
    ]
    lines = [
        "| subject | exo | p | " + " | ".join(titles) + " |",
        "|" + " --- |" * (3 + len(WORK_COLUMNS)),
    ]
    for row in rows:
        shares = row["metabolic_net_by_joint_w_per_kg"] or {}
        work = row["joint_work_j_per_kg_per_stride"]
        cells = [str(row["subject"]), row["exo"], "-" if row["p"] is None else str(row["p"])]
        for kind, name in WORK_COLUMNS:
            value = shares.get(name) if kind == "net" else work[kind][name]
            cells.append("-" if value is None else f"{value:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--subjects", type=int, nargs="+", default=list(range(8)))
    parser.add_argument("--onsets", type=float, nargs="*", default=[0.10, 0.35, 0.60])
    parser.add_argument(
        "--assist-fraction",
        type=float,
        default=0.5,
        help="device sizing (ExoConfig.assist_fraction): torque at 600 kPa and 15 deg "
        "dorsiflexion as a fraction of 1.6 N m/kg x body mass",
    )
    parser.add_argument("--events-minutes", type=float, default=10.0)
    parser.add_argument(
        "--no-unassisted", dest="unassisted", action="store_false", help="skip the unassisted walks"
    )
    parser.add_argument("--person", choices=("tracking", "reflex"), default="tracking")
    add_belt_gain(parser)
    parser.add_argument("--workers", type=int, default=1, help="walks at a time")
    parser.add_argument("--out", type=Path, default=HERE / "results.jsonl")
    args = parser.parse_args()
    config = walker_config_of(parser, args.person, args.belt_gain)
    if args.events_minutes > 0:
        walker = Walker(subject(0), config)
        check = check_events(walker, 60.0 * args.events_minutes)
        print(
            f"events over {args.events_minutes:g} min, subject 0: {check} ok={check.ok} "
            f"fell={walker.fell}",
            flush=True,
        )
    configs = []
    for number in args.subjects:
        common: dict[str, Any] = {
            "subject": number,
            "minutes": args.minutes,
            "person": args.person,
            "assist_fraction": args.assist_fraction,
            "belt_gain": args.belt_gain,
        }
        if args.unassisted:
            configs.append(WalkConfig(**common))
        configs += [WalkConfig(exo="powered", p=p, **common) for p in args.onsets]
    rows = []
    with args.out.open("w") as out, ProcessPoolExecutor(args.workers) as pool:
        for result in pool.map(walk, configs):
            print(json.dumps(result), flush=True)
            rows.append(result)
            out.write(json.dumps(result) + "\n")
            out.flush()
    print(table(rows))
    print()
    print(work_table(rows))


if __name__ == "__main__":
    main()
