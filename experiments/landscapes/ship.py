"""Measure the landscapes of subjects 0..N-1 and ship them in the package (sim/landscapes/).

Run after any change to the physics (tests/simulation/test_landscape.py says when they are stale):

    python experiments/landscapes/ship.py                 # subjects 0-15, all cores
    python experiments/landscapes/ship.py --subjects 8 --table

`--table` prints the Markdown table of the landscapes (README.md here holds the last one).
"""

import argparse
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from bilo import records
from sim import landscape
from sim.landscape import Landscape, LandscapeConfig
from sim.subjects import subject

PACKAGE_DIR = Path(__file__).resolve().parents[2] / "sim" / landscape.SHIPPED


def measure(number: int) -> Landscape:
    found = landscape.find(number)
    return found if found is not None else landscape.compute(subject(number))


def table(landscapes: list[Landscape]) -> str:
    lines = [
        "| subject | unpowered net W/kg | min net W/kg | p_optimum | depth % | interior minima "
        "| net W/kg at p = 0.13, 0.155, ..., 0.58 |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    fine = np.linspace(0.13, 0.58, 1001)
    for ls in landscapes:
        smooth = ls.smooth()
        curve = smooth(fine)
        lines.append(
            f"| {ls.subject} | {ls.unpowered_net_w_per_kg:.2f} | {curve.min():.2f} | "
            f"{smooth.minimiser():.3f} | {100 * (curve.max() - curve.min()) / curve.max():.1f} | "
            f"{smooth.interior_minima()} | {' '.join(f'{x:.2f}' for x in ls.net_w_per_kg)} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", type=int, default=16)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--table", action="store_true")
    args = parser.parse_args()
    with ProcessPoolExecutor(args.workers) as pool:
        landscapes = list(pool.map(measure, range(args.subjects)))
    PACKAGE_DIR.mkdir(exist_ok=True)
    for old in PACKAGE_DIR.glob("subject-*.json"):
        old.unlink()
    key = landscape.code_key(LandscapeConfig())
    for ls in landscapes:
        assert ls.key == key
        records.write_json(PACKAGE_DIR / f"subject-{ls.subject:04d}.json", ls.to_json())
    if args.table:
        print(table(landscapes))


if __name__ == "__main__":
    main()
