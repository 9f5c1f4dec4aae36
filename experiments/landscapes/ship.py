"""Measure the landscapes of subjects 0..N-1 and ship them in the package (sim/landscapes/).

Run after any change to the physics (tests/simulation/test_landscape.py says when they are stale):

    python experiments/landscapes/ship.py                 # 50 onset landscapes, 50 surfaces
    python experiments/landscapes/ship.py --subjects 8 --surfaces 0 --table
    python experiments/landscapes/ship.py --person reflex --subjects 16 --surfaces 16  # reflex-*
    python experiments/landscapes/ship.py --only 2 6      # just these subjects' two files
    python experiments/landscapes/ship.py --belt-gain 1 --slack-deg 15 --subjects 16 \
        --surfaces 0                                      # belt1-slack15-subject-*
    python experiments/landscapes/ship.py --belt-gain 1 --slack-deg 15 --motor-noise 0.005 \
        --subjects 16 --surfaces 0                        # belt1-slack15-noise0.005-subject-*

`--subjects N` ships the onset landscapes of subjects 0..N-1, `--surfaces M` the two-parameter
(onset, end) surfaces of subjects 0..M-1; `--person` whose (`LandscapeConfig.person`);
`--belt-gain`, `--slack-deg` and `--motor-noise` a walker held on the belt, a device fitted
otherwise and a person whose torques fluctuate (files
named by `landscape.file_name`, beside the default walker's: `rekey.py` leaves them to this
script); `--table` prints the Markdown tables (README.md here holds the last ones).
"""

import argparse
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from bilo import records
from sim import landscape
from sim.commands import add_belt_gain, add_motor_noise, add_strap_slack, walker_config_of
from sim.landscape import Config, Landscape, LandscapeConfig, Measured, Surface, SurfaceConfig
from sim.subjects import subject

PACKAGE_DIR = Path(__file__).resolve().parents[2] / "sim" / landscape.SHIPPED


def measure(job: tuple[int, bool, LandscapeConfig]) -> Measured:
    number, surface, walks = job
    if surface:
        return landscape.load_surface(subject(number), SurfaceConfig(walks=walks))
    return landscape.load(subject(number), walks)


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
            f"{smooth.minimiser():.3f} | {100 * smooth.depth_fraction():.1f} | "
            f"{smooth.interior_minima()} | {' '.join(f'{x:.2f}' for x in ls.net_w_per_kg)} |"
        )
    return "\n".join(lines)


def surface_table(surfaces: list[Surface]) -> str:
    lines = [
        "| subject | unpowered net W/kg | min net W/kg | optimum (onset, end) | depth % "
        "| onset optimum at end 0.65 |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for surface in surfaces:
        truth = surface.truth()
        _, _, z = surface.smooth().grid(0.005)
        edge = surface.smooth()(np.column_stack([np.linspace(0.13, 0.58, 451), np.full(451, 0.65)]))
        lines.append(
            f"| {surface.subject} | {surface.unpowered_net_w_per_kg:.2f} | {z.min():.2f} | "
            f"({truth.optimum[0]:.3f}, {truth.optimum[1]:.3f}) | "
            f"{100 * (z.max() - z.min()) / z.max():.1f} | "
            f"{np.linspace(0.13, 0.58, 451)[int(np.argmin(edge))]:.3f} |"
        )
    return "\n".join(lines)


def shipped_files(config: Config) -> list[Path]:
    """The package's files of this kind of landscape (`landscape.file_name`), every subject."""
    return sorted(PACKAGE_DIR.glob(landscape.file_name(0, config).replace("0000", "*")))


def ship(found: list[Measured], config: Config, replace_all: bool = True) -> None:
    """Write `found` into the package; with `replace_all`, remove the other subjects' files."""
    if replace_all:
        for old in shipped_files(config):
            old.unlink()
    for item in found:
        assert item.key == landscape.code_key(config, item.subject)
        records.write_json(PACKAGE_DIR / landscape.file_name(item.subject, config), item.to_json())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", type=int, default=50)
    parser.add_argument("--surfaces", type=int, default=50)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--person", choices=("tracking", "reflex"), default="tracking")
    parser.add_argument(
        "--only",
        type=int,
        nargs="+",
        help="measure these subjects' landscapes and surfaces and replace only their files "
        "(e.g. after they were calibrated anew, `../calibration/`)",
    )
    add_belt_gain(parser)
    add_strap_slack(parser)
    add_motor_noise(parser)
    parser.add_argument("--table", action="store_true")
    args = parser.parse_args()
    walker_config_of(parser, args.person, args.belt_gain, args.slack_deg, args.motor_noise)
    walks = LandscapeConfig(
        person=args.person,
        belt_gain=args.belt_gain,
        slack_dorsiflexion_deg=args.slack_deg,
        motor_noise=args.motor_noise,
    )
    if args.only:
        jobs = [(n, surface, walks) for n in args.only for surface in (True, False)]
    else:
        # Interleaved, so that a stopped run has left both kinds cached for the first subjects.
        jobs = [
            (n, surface, walks)
            for n in range(max(args.subjects, args.surfaces))
            for surface, count in ((True, args.surfaces), (False, args.subjects))
            if n < count
        ]
    with ProcessPoolExecutor(args.workers) as pool:
        found = list(pool.map(measure, jobs))
    landscapes = [f for f in found if isinstance(f, Landscape)]
    surfaces = [f for f in found if isinstance(f, Surface)]
    PACKAGE_DIR.mkdir(exist_ok=True)
    ship(landscapes, walks, replace_all=not args.only)
    ship(surfaces, SurfaceConfig(walks=walks), replace_all=not args.only)
    if args.table:
        print(table(landscapes))
        print()
        print(surface_table(surfaces))


if __name__ == "__main__":
    main()
