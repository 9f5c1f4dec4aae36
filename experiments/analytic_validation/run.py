"""The seed's optimizer on 200 analytic subjects for 50 minutes: the issue-2 regression figure.

Usage: ``python experiments/analytic_validation/run.py [--subjects 200] [--seed 0] [--out DIR]``

Prints the Table II-like summary of `bilo study`, plus what the study JSON alone does not say:
how far the runs would have ended had the optimizer never moved (the start's error), how many
steps the runs took, and how often the confidence test never passed.
"""

import argparse
import json
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np

from bilo.commands.study import summarize
from bilo.study import StudySpec, run_study


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--minutes", type=float, default=50.0)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="bilo-analytic-validation-"))
    study = run_study(
        StudySpec(
            backend="analytic",
            subjects=args.subjects,
            minutes=args.minutes,
            seed=args.seed,
            out_dir=out,
            # The optimizer's regression figure, with each subject's true tau (no SSCM day).
            sscm=False,
        )
    )
    runs = study["per_run"]
    error = np.array([r["p_error"] for r in runs])
    start_error = np.array([abs(r["p_start"] - r["p_optimum"]) for r in runs])
    steps = np.array([r["steps"] for r in runs])
    extra = {
        "p_error_mean": float(error.mean()),
        "p_error_p95": float(np.percentile(error, 95)),
        "start_error_mean": float(start_error.mean()),
        "improved_fraction": float(np.mean(error < start_error)),
        "steps_mean": float(steps.mean()),
        "steps_histogram": dict(Counter(steps.tolist())),
        "never_stepped_fraction": float(np.mean(steps == 0)),
    }
    print(summarize(study))
    print(json.dumps(extra, indent=2))


if __name__ == "__main__":
    main()
