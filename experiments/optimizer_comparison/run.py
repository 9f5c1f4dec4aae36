"""Every optimizer on the same simulated subjects, starts and noise (issue 8).

    python experiments/optimizer_comparison/run.py                        # surrogate, 50, onset
    python experiments/optimizer_comparison/run.py --param onset end      # the same in 2-D
    python experiments/optimizer_comparison/run.py --backend analytic --subjects 50

Each seed is a study over subjects 0..N-1 with an SSCM day per subject (its fitted tau drives
the optimizers, as in the seed's validation study). Prints one Markdown row per optimizer:

* the distance of the final setting to the true optimum (|p error| in one parameter), mean and
  median, and to the best setting inside the search bounds (the optima of most simulated
  subjects lie outside them, where no method may go);
* the metabolic reduction reached, as a fraction of what the subject's landscape allows;
* the median minutes until the recommendation stays within 0.05, and within 0.03, of the true
  optimum (runs that never do rank last), and the fraction that reach 0.05;
* the mean metabolic regret (excess energy over the session).
"""

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from bilo import records
from bilo.metrics import time_to_within
from bilo.optimizers.windowed import Bounds
from bilo.parameters import grid_points
from bilo.study import StudySpec, run_study

OPTIMIZERS = ("koller", "felt", "cmaes", "bo", "sscm")


def _median_minutes(times: list[float | None]) -> str:
    ranked = sorted(t if t is not None else np.inf for t in times)
    median = float(np.median(ranked))
    return "never" if not np.isfinite(median) else f"{median:.1f}"


def _reachable(run: dict, bounds: Bounds) -> np.ndarray:
    """The best setting of the run's ground truth (its record's grid) inside `bounds`."""
    truth = json.loads((Path(run["out_dir"]) / records.TRUTH).read_text())
    if "axes" in truth:
        grid = grid_points(truth["axes"])
        cost = np.asarray(truth["net_w_per_kg"]).ravel()
    else:
        grid = np.asarray(truth["p"])[:, None]
        cost = np.asarray(truth["net_w_per_kg"])
    inside = np.all((grid >= bounds.low - 1e-9) & (grid <= bounds.high + 1e-9), axis=1)
    best: np.ndarray = grid[inside][int(np.argmin(cost[inside]))]
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="surrogate")
    parser.add_argument("--subjects", type=int, default=50)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--minutes", type=float, default=50.0)
    parser.add_argument("--param", nargs="+", default=["onset"])
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="bilo-optimizers-"))
    parameters = tuple(args.param)
    bounds = Bounds.of(parameters, {})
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
                parameters=parameters,
            )
        )
        rows += study["per_run"]
    print(
        f"{args.backend}, {args.subjects} subjects x {args.seeds} seeds, {args.minutes:g} min, "
        f"optimizing {' and '.join(parameters)}; records in {out}\n"
    )
    print(
        "| optimizer | runs | error mean | median | error to best in bounds, mean | reduction "
        "reached / possible | median min to 0.05 | to 0.03 | reached 0.05 | regret kJ/kg |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in OPTIMIZERS:
        runs = [r for r in rows if r.get("optimizer") == name and "failed" not in r]
        failed = sum(1 for r in rows if r.get("optimizer") == name and "failed" in r)
        error = np.array([r["setting_error"] for r in runs])
        final = [np.array(list(r["setting_final"].values())) for r in runs]
        in_bounds = np.array(
            [np.linalg.norm(f - _reachable(r, bounds)) for f, r in zip(final, runs, strict=True)]
        )
        reduction = np.array([r["reduction_final_pct"] / r["reduction_optimal_pct"] for r in runs])
        times_005 = [r["time_to_within_005_min"] for r in runs]
        times_003 = []
        for r in runs:
            breaths = list(records.read_records(Path(r["out_dir"]) / records.BREATHS))
            optimum = list(r["setting_optimum"].values())
            times_003.append(time_to_within(breaths, optimum, 0.03))
        regret = np.mean([r["regret_j_per_kg"] for r in runs]) / 1000.0
        reached = np.mean([t is not None for t in times_005])
        print(
            f"| {name} | {len(runs)}{f' ({failed} failed)' if failed else ''} | "
            f"{error.mean():.3f} | {np.median(error):.3f} | {in_bounds.mean():.3f} | "
            f"{100 * reduction.mean():.0f}% | {_median_minutes(times_005)} | "
            f"{_median_minutes(times_003)} | {100 * reached:.0f}% | {regret:.2f} |"
        )


if __name__ == "__main__":
    main()
