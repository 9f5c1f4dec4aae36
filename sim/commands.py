"""The simulation's commands of bilo (entry points): `bilo walk` walks a simulated subject at a
fixed device setting; `bilo calibrate` fits a subject's gait gains (`sim.calibrate`)."""

import argparse
import time

from bilo.command import Command, Result
from bilo.commands.common import add_rerun
from bilo.errors import ConfigError
from bilo.progress import Progress
from sim import calibration
from sim.body import build_model
from sim.calibrate import ACCEPTED, CALIBRATED, TARGETS, CalibrationConfig, calibrate
from sim.person import MAX_BELT_GAIN, MAX_MOTOR_NOISE
from sim.recording import WalkRecorder
from sim.subjects import subject
from sim.walk import WalkConfig, walk
from sim.walker import PersonKind, WalkerConfig


def add_belt_gain(parser: argparse.ArgumentParser) -> None:
    """The ``--belt-gain`` option of `bilo walk` and the experiment scripts
    (`WalkerConfig.belt_gain`)."""
    parser.add_argument(
        "--belt-gain",
        type=float,
        default=0.0,
        help="the tracking person keeps its place on the treadmill's belt, its push-off rising "
        f"by this much per metre behind, 0-{MAX_BELT_GAIN:g} (default 0: it keeps its own pace)",
    )


def add_motor_noise(parser: argparse.ArgumentParser) -> None:
    """The ``--motor-noise`` option of `bilo walk` and the landscape scripts
    (`WalkerConfig.motor_noise`)."""
    parser.add_argument(
        "--motor-noise",
        type=float,
        default=0.0,
        help="torque fluctuations on each of the tracking person's joints, SD as a fraction of "
        f"body weight x leg length, 0-{MAX_MOTOR_NOISE:g} (default 0: none)",
    )


def add_strap_slack(parser: argparse.ArgumentParser) -> None:
    """The ``--slack-deg`` option of `bilo walk` and the landscape scripts
    (`WalkerConfig.fitted_exo`)."""
    parser.add_argument(
        "--slack-deg",
        type=float,
        default=None,
        help="fit the device's strap to be slack at OFF pressure only up to this ankle "
        "dorsiflexion, 0-30 degrees (default: the person's fit, 25 for the tracking person)",
    )


def walker_config_of(
    parser: argparse.ArgumentParser,
    person: PersonKind,
    belt_gain: float,
    slack_deg: float | None = None,
    motor_noise: float = 0.0,
) -> WalkerConfig:
    """The walker's config from a script's options, its device's fit (`slack_deg`,
    `WalkerConfig.fitted_exo`) checked too, or the parser's exit 2 with the config's reason,
    before any walk starts in a worker."""
    try:
        config = WalkerConfig(person=person, belt_gain=belt_gain, motor_noise=motor_noise)
        config.fitted_exo(slack_dorsiflexion_deg=slack_deg)
    except ConfigError as exc:
        parser.error(str(exc))
    return config


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--subject", type=int, default=0, help="subject number (default 0)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--p",
        type=float,
        default=None,
        help="powered: actuation onset p in [0, 0.63] of the stride",
    )
    mode.add_argument("--unpowered", action="store_true", help="wear the device, unpowered")
    mode.add_argument("--no-exo", action="store_true", help="walk without a device (default)")
    parser.add_argument(
        "--minutes",
        type=float,
        default=1.0,
        help="scored walking time after a 20 s warm-up (default 1)",
    )
    parser.add_argument(
        "--person",
        choices=("tracking", "reflex"),
        default="tracking",
        help="the gait controller: tracking (default) or reflex (muscles with compliant "
        "tendons under Geyer and Herr's reflexes; slower, experimental)",
    )
    add_belt_gain(parser)
    add_motor_noise(parser)
    add_strap_slack(parser)
    parser.add_argument(
        "--assist-fraction",
        type=float,
        default=0.5,
        help="device sizing: its torque at 600 kPa and late-stance dorsiflexion as a "
        "fraction of 1.6 N m/kg x body mass (default 0.5)",
    )
    add_rerun(parser)
    parser.add_argument(
        "--rerun-body-hz",
        type=float,
        default=60.0,
        help="with --rerun: how often the bodies' poses are recorded (default 60 Hz)",
    )
    parser.add_argument(
        "--rerun-scalar-hz",
        type=float,
        default=62.5,
        help="with --rerun: how often the forces, the device and the metabolics are recorded, "
        "10-1000 Hz, at most every control tick (default 62.5 Hz; the tracking person ticks "
        "every 8 ms, the reflex person every 4 ms)",
    )


def _execute(args: argparse.Namespace, progress: Progress) -> Result:
    exo = "powered" if args.p is not None else "unpowered" if args.unpowered else "none"
    config = WalkConfig(
        subject=args.subject,
        exo=exo,
        p=args.p,
        minutes=args.minutes,
        assist_fraction=args.assist_fraction,
        person=args.person,
        belt_gain=args.belt_gain,
        slack_dorsiflexion_deg=args.slack_deg,
        motor_noise=args.motor_noise,
    )
    if args.rerun is None and not args.rerun_spawn:
        return walk(config, progress)
    from bilo.rerun_log import open_stream

    stream = open_stream(args.rerun, args.rerun_spawn, name=f"walk-s{args.subject}")
    recorder = WalkRecorder(
        stream, build_model(subject(args.subject).body), args.rerun_body_hz, args.rerun_scalar_hz
    )
    try:
        return walk(config, progress, recorder)
    finally:
        recorder.flush()
        stream.flush()
        stream.disconnect()


def _summarize(result: Result) -> str:
    def fmt(key: str, digits: int = 2) -> str:
        value = result[key]
        return "n/a" if value is None else f"{value:.{digits}f}"

    status = f"FELL at {result['fell_at_s']:.1f} s" if result["fell"] else "no fall"
    if result["diverged"]:
        status += " (the physics diverged: a numerical failure, not a fall)"
    return "\n".join(
        [
            f"subject {result['subject']} ({result['person']} person), exo {result['exo']}"
            + (f" p={result['p']:.2f}" if result["p"] is not None else "")
            + f", {result['minutes']:g} min: {status}",
            f"  speed {fmt('speed_mps')} m/s, stride {fmt('stride_time_s')} s, "
            f"toe off {fmt('toe_off_fraction')}",
            f"  peak ankle moment {fmt('peak_ankle_moment_nm_per_kg')} N m/kg, "
            f"power {fmt('peak_ankle_power_w_per_kg')} W/kg, "
            f"device {fmt('exo_peak_torque_nm_per_kg')} N m/kg",
            f"  metabolic net {fmt('metabolic_net_w_per_kg')} W/kg "
            f"(gross {fmt('metabolic_gross_w_per_kg')}, rigid-joint formula "
            f"{fmt('metabolic_raw_rigid_net_w_per_kg')})",
            *_by_joint(result),
            f"  {result['steps_per_s']:.0f} steps/s vs bare mj_step "
            f"{result['bare_steps_per_s']:.0f}; "
            f"{result['realtime_factor']:.0f}x real time",
        ]
    )


def _by_joint(result: Result) -> list[str]:
    """The summary's line on where the net cost goes, for a person driven by joint torques."""
    shares = result["metabolic_net_by_joint_w_per_kg"]
    if not shares:
        return []
    parts = ", ".join(f"{joint} {value:.2f}" for joint, value in shares.items())
    return [f"  net by joint (both legs): {parts} W/kg"]


WALK = Command(
    name="walk",
    help="walk a simulated subject at a fixed device setting",
    add_arguments=_add_arguments,
    execute=_execute,
    summarize=_summarize,
)


def _add_calibrate_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--subject", type=int, default=0, help="subject number (default 0)")
    parser.add_argument(
        "--evaluations",
        type=int,
        default=CalibrationConfig.evaluations,
        help=f"candidates walked at most (default {CalibrationConfig.evaluations})",
    )
    parser.add_argument(
        "--workers", type=int, default=2, help="walks at a time, in processes (default 2)"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="search again even where a calibration under the present code is shipped or cached",
    )


def _execute_calibrate(args: argparse.Namespace, progress: Progress) -> Result:
    config = CalibrationConfig(evaluations=args.evaluations, workers=args.workers, seed=args.seed)
    begin = time.perf_counter()
    # Shipped first, then cached (`calibration.find`'s order), keeping where it came from.
    found = None if args.force else calibration.shipped(args.subject)
    source = "shipped"
    if found is None and not args.force:
        found, source = calibration.cached(args.subject), "cached"
    path = None
    if found is None:
        found, source = calibrate(args.subject, config, progress), "computed"
        stored = calibration.store(found)
        path = None if stored is None else str(stored)
    return {
        **found.to_json(),
        "source": source,
        "path": path,
        "targets": {name: [low, high] for name, (low, high, _) in TARGETS.items()},
        "accepted": {name: list(bounds) for name, bounds in ACCEPTED.items()},
        "outside_targets": _outside(found.figures, {n: t[:2] for n, t in TARGETS.items()}),
        "outside_accepted": _outside(found.figures, ACCEPTED),
        "wall_s": time.perf_counter() - begin,
    }


def _outside(figures: dict[str, float], ranges: dict[str, tuple[float, float]]) -> list[str]:
    """The figures not inside their range (a missing figure is not inside)."""
    return [
        name
        for name, (low, high) in ranges.items()
        if not low <= figures.get(name, float("nan")) <= high
    ]


def _ranges_line(outside: list[str], what: str) -> str:
    if not outside:
        return f"every figure within its {what}"
    return f"OUTSIDE its {what}: " + ", ".join(outside)


def _summarize_calibrate(result: Result) -> str:
    figures = result["figures"]

    def fig(name: str, digits: int) -> str:
        value = figures.get(name)
        return "n/a" if value is None else f"{value:.{digits}f}"

    changed = [
        f"{name} x{result['factors'][name]:.3f}"
        for name in CALIBRATED
        if abs(result["factors"][name] - 1.0) > 5e-4
    ]
    where = {"shipped": "shipped with the package", "cached": "cached"}.get(
        result["source"], f"computed in {result['wall_s']:.0f} s, cached at {result['path']}"
    )
    return "\n".join(
        [
            f"subject {result['subject']}: calibration {where} (key {result['key']})",
            "  gains: "
            + (", ".join(changed) if changed else "the shared gains (no candidate did better)"),
            f"  cost {result['start_cost']:.2f} on the shared gains -> {result['cost']:.2f} "
            f"after {result['evaluations']} candidates",
            "  "
            + _ranges_line(result["outside_targets"], "target")
            + "; "
            + _ranges_line(result["outside_accepted"], "accepted range"),
            f"  unassisted: speed {fig('speed_mps', 3)} m/s, stride {fig('stride_time_s', 3)} s, "
            f"toe off {fig('toe_off_fraction', 4)}, ankle moment "
            f"{fig('peak_ankle_moment_nm_per_kg', 2)} N m/kg, power "
            f"{fig('peak_ankle_power_w_per_kg', 2)} W/kg, net {fig('metabolic_net_w_per_kg', 2)} "
            "W/kg",
        ]
    )


CALIBRATE = Command(
    name="calibrate",
    help="fit a simulated subject's gait gains: its least effortful gait inside the accepted "
    "ranges (tracking person)",
    add_arguments=_add_calibrate_arguments,
    execute=_execute_calibrate,
    summarize=_summarize_calibrate,
)
