"""Every optimizer on the same simulated subjects, starts and noise (issue 8).

    python experiments/optimizer_comparison/run.py                          # surrogate, 16 x 3
    python experiments/optimizer_comparison/run.py --backend analytic --subjects 50 --seeds 1

Each seed is a study over subjects 0..N-1 (the surrogate's shipped subjects are 0-15, so more
subjects come from more seeds: other starts and other noise on the same people). Prints one
Markdown row per optimizer: mean and median |p error|, the median time to come within 0.05 of
the true optimum for good, the fraction that did, and the mean metabolic regret.
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np

from bilo.study import StudySpec, run_study

OPTIMIZERS = ("koller", "felt", "cmaes", "bo", "sscm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="surrogate")
    parser.add_argument("--subjects", type=int, default=16)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--minutes", type=float, default=50.0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="bilo-optimizers-"))
    rows: list[dict] = []
    for seed in range(args.seeds):
        study = run_study(
            StudySpec(
                backend=args.backend,
                subjects=args.subjects,
                optimizers=OPTIMIZERS,
                minutes=args.minutes,
                seed=seed,
                out_dir=out / f"seed-{seed}",
                sscm=False,
            )
        )
        rows += study["per_run"]
    print(f"{args.backend}, {args.subjects} subjects x {args.seeds} seeds, {args.minutes:g} min\n")
    print(
        "| optimizer | runs | |p error| mean | median | start error mean | median minutes to "
        "within 0.05 | reached | regret kJ/kg |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in OPTIMIZERS:
        runs = [r for r in rows if r.get("optimizer") == name and "failed" not in r]
        error = np.array([r["p_error"] for r in runs])
        start = np.array([abs(r["p_start"] - r["p_optimum"]) for r in runs])
        times = [r["time_to_within_005_min"] for r in runs]
        ranked = sorted(t if t is not None else np.inf for t in times)
        median = float(np.median(ranked))
        regret = np.mean([r["regret_j_per_kg"] for r in runs]) / 1000.0
        reached = np.mean([t is not None for t in times])
        print(
            f"| {name} | {len(runs)} | {error.mean():.3f} | {np.median(error):.3f} | "
            f"{start.mean():.3f} | {'never' if not np.isfinite(median) else f'{median:.1f}'} | "
            f"{100 * reached:.0f}% | {regret:.2f} |"
        )


if __name__ == "__main__":
    main()
