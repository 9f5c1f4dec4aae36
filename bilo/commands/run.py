"""`bilo run`: one online optimization session."""

import argparse
from pathlib import Path
from typing import Any

from bilo.command import Command, Result
from bilo.commands.common import (
    add_backend,
    add_backend_options,
    add_optimizer,
    add_optimizer_options,
    add_out,
    add_param,
    add_rerun,
    format_p,
    format_setting,
    parse_options,
    rerun_rates,
)
from bilo.parameters import never_opens
from bilo.progress import Progress
from bilo.session import RerunTarget, RunSpec, resume, run


def _arguments(parser: argparse.ArgumentParser) -> None:
    add_backend(parser)
    parser.add_argument("--subject", type=int, default=0, help="subject number (default 0)")
    add_optimizer(parser)
    add_param(parser)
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
    parser.add_argument(
        "--bounds",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        default=None,
        help="safety bounds on p_k (default 0.21 0.50, the seed's)",
    )
    add_optimizer_options(parser)
    add_backend_options(parser)
    add_out(parser)
    add_rerun(parser)
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="DIR",
        help="continue the interrupted session recorded in DIR (other options but the rig's "
        "links are taken from its records)",
    )
    rig = parser.add_argument_group("hardware backend (the lab rig)")
    rig.add_argument("--port", default=None, metavar="DEVICE", help="the board's serial device")
    rig.add_argument(
        "--breaths",
        default=None,
        metavar="URL",
        help="the cart's stream: tcp://HOST:PORT, file:PATH or a serial device",
    )
    rig.add_argument("--mass", type=float, default=None, metavar="KG", help="body mass (kg)")
    rig.add_argument(
        "--hard-limits",
        type=float,
        nargs=2,
        metavar=("LO", "HI"),
        default=None,
        help="every onset sent to the board is clamped to these (default 0.13 0.58)",
    )
    rig.add_argument(
        "--breath-timeout",
        type=float,
        default=None,
        metavar="S",
        help="no breath for S seconds unpowers the device and pauses (default 30)",
    )


def _rig_options(args: argparse.Namespace) -> dict[str, Any]:
    """The hardware backend's options that were given on the command line."""
    given = {
        "port": args.port,
        "breaths": args.breaths,
        "mass_kg": args.mass,
        "hard_limits": None if args.hard_limits is None else tuple(args.hard_limits),
        "breath_timeout_s": args.breath_timeout,
    }
    return {k: v for k, v in given.items() if v is not None}


def _rerun(args: argparse.Namespace) -> RerunTarget | None:
    rates = rerun_rates(args)  # a bad rate is an error with or without a recording
    if args.rerun is None and not args.rerun_spawn:
        return None
    return RerunTarget(args.rerun, args.rerun_spawn, rates)


def _execute(args: argparse.Namespace, progress: Progress) -> Result:
    if args.resume is not None:
        return resume(args.resume, _rig_options(args), progress, _rerun(args))
    options = parse_options(args.opt)
    if args.bounds is not None:
        options.update(p_min=args.bounds[0], p_max=args.bounds[1])
    spec = RunSpec(
        backend=args.backend,
        subject=args.subject,
        optimizer=args.optimizer,
        minutes=args.minutes,
        seed=args.seed,
        start=args.start,
        tau_s=args.tau,
        out_dir=args.out,
        optimizer_options=options,
        backend_options={**parse_options(args.backend_opt, "--backend-opt"), **_rig_options(args)},
        parameters=tuple(args.param),
    )
    return run(spec, progress, _rerun(args))


def summarize(r: Result) -> str:
    lines = [
        f"{r['optimizer']} on {r['backend']} subject {r['subject']}, {r['minutes']:g} min, "
        f"seed {r['seed']}",
    ]
    if len(r["parameters"]) > 1:
        lines.append(
            f"  setting: start {format_setting(r['setting_start'])} -> final "
            f"{format_setting(r['setting_final'])} after {r['steps']} steps "
            f"({r['breaths']} breaths)"
        )
        if r["setting_final"] is not None and never_opens(r["setting_final"]):
            lines.append(
                "  its end at or before its onset: the valve never opens (the idle device's cost)"
            )
        if r["setting_optimum"] is not None:
            lines += [
                f"  true optimum {format_setting(r['setting_optimum'])}: distance "
                f"{r['setting_error']:.3f}",
                f"  metabolic reduction reached {r['reduction_final_pct']:.1f}% "
                f"of {r['reduction_optimal_pct']:.1f}% possible",
            ]
    else:
        lines.append(
            f"  onset p: start {format_p(r['p_start'])} -> final {format_p(r['p_final'])} "
            f"after {r['steps']} steps ({r['breaths']} breaths)"
        )
    if r["steps"] == 0 and "w_1_max" in r:
        lines.append(f"  {_no_step(r)}")
    if r["p_optimum"] is not None and len(r["parameters"]) == 1:
        lines += [
            f"  true optimum {format_p(r['p_optimum'])} (SSCM cubic without noise "
            f"{format_p(r['p_optimum_sscm'])}): error {r['p_error']:.3f}",
            f"  metabolic reduction reached {r['reduction_final_pct']:.1f}% "
            f"of {r['reduction_optimal_pct']:.1f}% possible",
        ]
    rtf = r["realtime_factor"]
    speed = f" ({rtf:,.0f}x real time)" if rtf else ""
    lines.append(f"  records in {r['out_dir']}; took {r['wall_s']:.2f} s{speed}")
    return "\n".join(lines)


def _no_step(r: Result) -> str:
    """Why the seed's method did not step: its confidence test never passed."""
    if r["evaluations"] == 0:
        return "no step: the first window had not ended (no confidence test yet)"
    return (
        f"no step: the gradient's confidence w_1 peaked at {r['w_1_max']:.2f} in "
        f"{r['evaluations']} tests; a step needs more than {r['w_thresh']:g}"
    )


RUN = Command(
    name="run",
    help="one online optimization of the device's setting (the actuation onset unless --param)",
    add_arguments=_arguments,
    execute=_execute,
    summarize=summarize,
)
