"""Calibrate subjects 0..N-1 (`sim.calibrate`) and ship the results in the package.

    python experiments/calibration/ship.py --subjects 16 --workers 2 --table

Writes ``sim/calibrations/subject-NNNN.json`` for each subject (a subject whose shared gains
already meet every target is shipped with factors of 1) and, with ``--table``, prints the
Markdown table of README.md here. Run again after any change to the physics or to
`sim/calibrate.py`: the calibrations' key (`sim.calibration.key`) then no longer matches, and
the subjects walk on the shared gains until it does.
"""

import argparse
import os
from pathlib import Path

from bilo import records
from sim import calibration
from sim.calibrate import CALIBRATED, CalibrationConfig, calibrate
from sim.calibration import Calibration

PACKAGE_DIR = Path(__file__).resolve().parents[2] / "sim" / calibration.SHIPPED
FIGURES = (
    ("speed_mps", "speed m/s", 3),
    ("stride_time_s", "stride s", 3),
    ("toe_off_fraction", "toe off", 4),
    ("peak_ankle_moment_nm_per_kg", "ankle moment N m/kg", 2),
    ("peak_ankle_power_w_per_kg", "ankle power W/kg", 2),
    ("metabolic_net_w_per_kg", "net W/kg", 2),
)


def table(found: list[Calibration]) -> str:
    head = ["subject", "start cost", "cost", *CALIBRATED, *(label for _, label, _ in FIGURES)]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for c in found:
        cells = [str(c.subject), f"{c.start_cost:.2f}", f"{c.cost:.2f}"]
        cells += [f"{c.factors[name]:.3f}" for name in CALIBRATED]
        cells += [f"{c.figures[key]:.{digits}f}" for key, _, digits in FIGURES]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", type=int, default=16)
    parser.add_argument("--evaluations", type=int, default=CalibrationConfig.evaluations)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--table", action="store_true")
    parser.add_argument(
        "--out", type=Path, default=PACKAGE_DIR, help="folder to write to (default: the package)"
    )
    args = parser.parse_args()
    config = CalibrationConfig(evaluations=args.evaluations, workers=args.workers)
    args.out.mkdir(exist_ok=True)
    found = []
    for number in range(args.subjects):
        result = calibrate(number, config)
        # Each subject as it is done, so that a stopped run keeps the ones it finished.
        records.write_json(args.out / calibration.file_name(number), result.to_json())
        found.append(result)
        print(f"subject {number}: cost {result.start_cost:.2f} -> {result.cost:.2f}", flush=True)
    if args.table:
        print(table(found))


if __name__ == "__main__":
    main()
