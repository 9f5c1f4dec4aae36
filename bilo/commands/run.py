"""`bilo run`: one online optimization session."""

import argparse

from bilo.command import Command, Result
from bilo.commands.common import (
    add_backend,
    add_optimizer,
    add_optimizer_options,
    add_out,
    format_p,
    parse_options,
)
from bilo.progress import Progress
from bilo.session import RunSpec, run


def _arguments(parser: argparse.ArgumentParser) -> None:
    add_backend(parser)
    parser.add_argument("--subject", type=int, default=0, help="subject number (default 0)")
    add_optimizer(parser)
    parser.add_argument(
        "--start", type=float, default=None, metavar="P", help="initial onset (default: random)"
    )
    parser.add_argument(
        "--tau",
        type=float,
        default=None,
        metavar="S",
        help="tau of the optimizer's sensor model (default: the subject's, else 42 s)",
    )
    add_optimizer_options(parser)
    add_out(parser)


def _execute(args: argparse.Namespace, progress: Progress) -> Result:
    spec = RunSpec(
        backend=args.backend,
        subject=args.subject,
        optimizer=args.optimizer,
        minutes=args.minutes,
        seed=args.seed,
        start=args.start,
        tau_s=args.tau,
        out_dir=args.out,
        optimizer_options=parse_options(args.opt),
    )
    return run(spec, progress)


def summarize(r: Result) -> str:
    lines = [
        f"{r['optimizer']} on {r['backend']} subject {r['subject']}, {r['minutes']:g} min, "
        f"seed {r['seed']}",
        f"  onset p: start {format_p(r['p_start'])} -> final {format_p(r['p_final'])} "
        f"after {r['steps']} steps ({r['breaths']} breaths)",
    ]
    if r["p_optimum"] is not None:
        lines.append(
            f"  true optimum {format_p(r['p_optimum'])}: error {r['p_error']:.3f}; "
            f"metabolic reduction reached {r['reduction_final_pct']:.1f}% "
            f"of {r['reduction_optimal_pct']:.1f}% possible"
        )
    rtf = r["realtime_factor"]
    speed = f" ({rtf:,.0f}x real time)" if rtf else ""
    lines.append(f"  records in {r['out_dir']}; took {r['wall_s']:.2f} s{speed}")
    return "\n".join(lines)


RUN = Command(
    name="run",
    help="one online optimization of the actuation onset",
    add_arguments=_arguments,
    execute=_execute,
    summarize=summarize,
)
