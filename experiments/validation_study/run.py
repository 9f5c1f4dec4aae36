"""The seed's validation study in silico: SSCM day and 50-minute optimization per subject.

    python experiments/validation_study/run.py                      # sim, 8 subjects
    python experiments/validation_study/run.py --backend surrogate --subjects 16
    python experiments/validation_study/run.py --backend-opt person=reflex  # the reflex person
    python experiments/validation_study/run.py --backend-opt belt_gain=1  # held to the belt

Prints the study's Table II analogue (as `bilo study` does) and a per-subject table in Markdown.
"""

import argparse
import tempfile
from pathlib import Path

from bilo.commands.common import parse_options
from bilo.commands.study import summarize
from bilo.study import StudySpec, run_study


def per_subject(study: dict) -> str:
    lines = [
        "| subject | tau true s | tau SSCM s | SSCM optimum | true optimum | start | final "
        "| steps | error vs true | error vs SSCM | reduction reached / possible % |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in study["per_run"]:
        if "failed" in r:
            lines.append(f"| {r['subject']} | failed: {r['failed']} |")
            continue
        # A failed SSCM day leaves its cells empty; the run went on with the literature's tau.
        day = "tau_sscm_s" in r
        tau = f"{r['tau_sscm_s']:.1f}" if day else "day failed"
        optimum = f"{r['p_optimum_sscm_day']:.3f}" if day else "-"
        error = f"{r['p_error_sscm']:.3f}" if day else "-"
        lines.append(
            f"| {r['subject']} | {r['tau_true_s']:.1f} | {tau} | {optimum} | "
            f"{r['p_optimum']:.3f} | {r['p_start']:.3f} | {r['p_final']:.3f} | {r['steps']} | "
            f"{r['p_error']:.3f} | {error} | "
            f"{r['reduction_final_pct']:.1f} / {r['reduction_optimal_pct']:.1f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="sim")
    parser.add_argument("--subjects", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--minutes", type=float, default=50.0)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--backend-opt", action="append", default=[], metavar="KEY=VALUE", help="as bilo study's"
    )
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="bilo-validation-study-"))
    study = run_study(
        StudySpec(
            backend=args.backend,
            subjects=args.subjects,
            minutes=args.minutes,
            seed=args.seed,
            out_dir=out,
            backend_options=parse_options(args.backend_opt, "--backend-opt"),
        )
    )
    print(summarize(study))
    print()
    print(per_subject(study))


if __name__ == "__main__":
    main()
