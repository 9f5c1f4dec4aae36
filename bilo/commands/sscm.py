"""`bilo sscm`: the seed's steady-state cost mapping on a backend."""

import argparse
from pathlib import Path
from typing import Any

from bilo import records
from bilo.command import Command, Result
from bilo.commands.common import (
    add_backend,
    add_backend_options,
    add_out,
    add_rerun,
    cell,
    format_p,
    parse_options,
    rerun_rates,
)
from bilo.mapping import exact, schedule_rng, sscm_day
from bilo.progress import Progress
from bilo.records import default_dir, prepare_dir
from bilo.session import STREAM_SSCM, RunSpec, make_backend, run_label
from bilo.sscm import TAU_CONDITIONS


def _arguments(parser: argparse.ArgumentParser) -> None:
    add_backend(parser)
    add_backend_options(parser)
    parser.add_argument("--subject", type=int, default=0, help="subject number (default 0)")
    parser.add_argument(
        "--exact", action="store_true", help="noise-free steady-state costs instead of the protocol"
    )
    parser.add_argument(
        "--tau-from",
        choices=TAU_CONDITIONS,
        default="all",
        help="breaths used to fit tau: the whole protocol (default), or the seed's powered "
        "conditions only",
    )

    add_out(parser)
    add_rerun(parser)


def _execute(args: argparse.Namespace, progress: Progress) -> Result:
    spec = RunSpec(
        backend=args.backend,
        subject=args.subject,
        seed=args.seed,
        out_dir=args.out,
        backend_options=parse_options(args.backend_opt, "--backend-opt"),
    )
    recording = args.rerun is not None or args.rerun_spawn
    with make_backend(spec, stream=STREAM_SSCM) as backend:
        if args.exact:
            return {**exact(backend), "out_dir": None}
        out_dir = prepare_dir(args.out or default_dir(run_label(spec, "sscm")))
        stream = None
        live = None
        if recording:
            from bilo.rerun_log import open_stream  # rerun only when recording

            stream = open_stream(args.rerun, args.rerun_spawn, name=out_dir.name)
            # What the backend shows live (a walker), before the day's breaths are drawn.
            live = backend.record(stream, rerun_rates(args))
        result = sscm_day(
            backend,
            schedule_rng(args.seed, args.subject),
            out_dir,
            tau_conditions=args.tau_from,
            progress=progress,
        )
        if live is not None:
            live.flush()
    if stream is not None:
        _record(stream, out_dir, result)
    truth = backend.subject.truth
    result["p_optimum_true"] = None if truth is None else truth.p_optimum
    result["tau_true_s"] = backend.subject.tau_s
    result["out_dir"] = str(out_dir)
    return result


def _record(stream: Any, out_dir: Path, result: Result) -> None:
    from bilo.rerun_log import record_sscm

    config = records.read_json(out_dir / records.CONFIG)
    truth_path = out_dir / records.TRUTH
    truth = records.read_json(truth_path) if truth_path.exists() else None
    record_sscm(
        stream,
        list(records.read_records(out_dir / records.BREATHS)),
        result,
        config["protocol"],
        truth,
    )


def summarize(r: Result) -> str:
    pairs = ", ".join(f"{p:.2f}: {x:.2f}" for p, x in zip(r["settings"], r["x_bar"], strict=True))
    lines = [
        f"SSCM of subject {r['subject']}" + (" (exact, noise-free)" if r["tau_s"] is None else ""),
        f"  standing {r['standing_w_per_kg']:.2f} W/kg gross; "
        f"unpowered {r['unpowered_w_per_kg']:.2f} W/kg net",
        f"  net cost by onset (W/kg): {pairs}",
    ]
    depth = f"depth {100 * r['depth_fraction']:.1f}%"
    if r["tau_s"] is None:
        # Exact: `p_optimum` is the subject's true optimum, the cubic's is `p_optimum_sscm`.
        lines.append(
            f"  true optimum p = {format_p(r['p_optimum'])}; cubic through these costs: "
            f"optimum {format_p(r['p_optimum_sscm'])}, {depth}"
        )
    else:
        true_tau = r.get("tau_true_s")
        known = f" (true {true_tau:.1f} s)" if true_tau else ""
        lines += [
            f"  cubic optimum p = {format_p(r['p_optimum'])}; {depth}",
            f"  fitted tau {r['tau_s']:.1f} +- {cell(r['tau_se_s'], '.1f')} s{known}; "
            f"true optimum {format_p(r.get('p_optimum_true'))}",
        ]
    if r.get("out_dir"):
        lines.append(f"  records in {r['out_dir']}")
    return "\n".join(lines)


SSCM = Command(
    name="sscm",
    help="the seed's steady-state cost mapping protocol (or --exact noise-free costs)",
    add_arguments=_arguments,
    execute=_execute,
    summarize=summarize,
)
