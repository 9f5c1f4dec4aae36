"""The reflex person's figures for subjects 0-7: `bilo walk --person reflex` walks, tabulated.

    python experiments/reflex_search/evaluate.py --minutes 1 --onsets 0.1 0.3 0.5 \\
        --out experiments/reflex_search/results.jsonl

Each walk (unassisted without a device, then powered at each onset, 50% assist) appends its
`bilo walk` JSON object to `--out`; the Markdown table goes to stdout. Walks run two at a time.
"""

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from sim.walk import WalkConfig, walk

COLUMNS = (
    ("subject", "subject", "{}"),
    ("exo", "exo", "{}"),
    ("p", "p", "{}"),
    ("fell", "fell", "{}"),
    ("speed m/s", "speed_mps", "{:.3f}"),
    ("stride s", "stride_time_s", "{:.3f}"),
    ("toe off", "toe_off_fraction", "{:.3f}"),
    ("ankle moment N m/kg", "peak_ankle_moment_nm_per_kg", "{:.2f}"),
    ("ankle power W/kg", "peak_ankle_power_w_per_kg", "{:.2f}"),
    ("device N m/kg", "exo_peak_torque_nm_per_kg", "{:.2f}"),
    ("net W/kg (fibres)", "metabolic_net_w_per_kg", "{:.2f}"),
    ("rigid-joint net W/kg", "metabolic_raw_rigid_net_w_per_kg", "{:.2f}"),
    ("x real time", "realtime_factor", "{:.0f}"),
)


def _walk(config: WalkConfig) -> dict[str, Any]:
    return walk(config)


def _cell(result: dict[str, Any], key: str, form: str) -> str:
    value = result.get(key)
    return "-" if value is None else form.format(value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--subjects", type=int, nargs="+", default=list(range(8)))
    parser.add_argument("--minutes", type=float, default=1.0)
    parser.add_argument("--onsets", type=float, nargs="*", default=[0.1, 0.3, 0.5])
    parser.add_argument("--out", type=Path, default=Path("experiments/reflex_search/results.jsonl"))
    args = parser.parse_args()
    configs = []
    for number in args.subjects:
        configs.append(WalkConfig(subject=number, minutes=args.minutes, person="reflex"))
        for p in args.onsets:
            configs.append(
                WalkConfig(
                    subject=number, exo="powered", p=p, minutes=args.minutes, person="reflex"
                )
            )
    print("| " + " | ".join(c[0] for c in COLUMNS) + " |")
    print("|" + " --- |" * len(COLUMNS))
    with args.out.open("a") as out, ProcessPoolExecutor(2) as pool:
        for result in pool.map(_walk, configs):
            out.write(json.dumps(result) + "\n")
            out.flush()
            print("| " + " | ".join(_cell(result, k, f) for _, k, f in COLUMNS) + " |", flush=True)


if __name__ == "__main__":
    main()
