"""`bilo rig-emulator`: the lab rig emulated, a simulated subject behind a virtual serial port and a
local breath stream, for testing and trying the `hardware` backend without the rig.

It prints where to connect as soon as both are open (one JSON object with `--json`), streams
until SIGINT/SIGTERM or until `--minutes` of cart time have been sent, and reports counts of
what happened on stderr. The subject of `--backend B --subject N --seed S` is the one of
`bilo run --backend B --subject N --seed S`, breath for breath.
"""

import argparse
import json
import signal
import sys
import threading
from pathlib import Path
from types import FrameType

import numpy as np

from bilo.command import Command, Result
from bilo.commands.common import add_backend
from bilo.errors import ConfigError
from bilo.hardware.emulator import GLITCH_KINDS, EmulatorSettings, FaultPlan, RigEmulator
from bilo.progress import Progress
from bilo.session import RunSpec, make_backend

# The fault draws' stream, apart from those `bilo.session` gives the start setting (1) and the
# backend (2), so that adding faults never changes the subject.
_STREAM_FAULTS = 3
_POLL_S = 0.1


def _arguments(parser: argparse.ArgumentParser) -> None:
    add_backend(parser)
    parser.add_argument("--subject", type=int, default=0, help="subject number (default 0)")
    parser.add_argument(
        "--speed",
        type=float,
        default=1.0,
        help="simulated seconds per wall second (default 1: real time); cart times stay simulated",
    )
    parser.add_argument(
        "--port", type=int, default=0, help="the cart's TCP port on 127.0.0.1 (default 0: any free)"
    )
    parser.add_argument(
        "--mass", type=float, default=None, metavar="KG", help="body mass (default: the subject's)"
    )
    parser.add_argument("--rer", type=float, default=0.85, help="VCO2/VO2 (default 0.85)")
    parser.add_argument(
        "--decimals",
        type=int,
        default=None,
        metavar="N",
        help="round the cart's numbers to N decimals (default: exact)",
    )
    parser.add_argument(
        "--minutes",
        type=float,
        default=None,
        metavar="T",
        help="stop after the first breath past T minutes of cart time (default: when killed)",
    )
    parser.add_argument(
        "--gate-timeout",
        type=float,
        default=1.0,
        metavar="S",
        help="wall seconds the subject waits for the host's SET after a breath (default 1)",
    )
    parser.add_argument(
        "--linger",
        type=float,
        default=2.0,
        metavar="S",
        help="wall seconds the board keeps answering after the last breath (default 2)",
    )
    parser.add_argument(
        "--breaths-file",
        type=Path,
        default=None,
        metavar="PATH",
        help="also append the cart's lines to this new file (for a host reading file:PATH)",
    )
    parser.add_argument(
        "--no-gait-events", action="store_true", help="send no EVT heel-strike/toe-off lines"
    )
    f = parser.add_argument_group(
        "faults", "board times are simulated s since start; cart times since the first MODE"
    )
    for link in ("serial", "cart"):
        f.add_argument(
            f"--{link}-drop", type=float, default=0.0, metavar="F", help=f"drop F of {link} lines"
        )
        f.add_argument(
            f"--{link}-corrupt",
            type=float,
            default=0.0,
            metavar="F",
            help=f"corrupt F of {link} lines (cut or garbled)",
        )
    f.add_argument(
        "--board-error-at", type=float, default=None, metavar="S", help="the board sends an ERR"
    )
    f.add_argument(
        "--board-error",
        default="3 pressure-low",
        metavar="'CODE TEXT'",
        help="the error sent at --board-error-at (default '3 pressure-low')",
    )
    f.add_argument(
        "--board-silent-at",
        type=float,
        default=None,
        metavar="S",
        help="the board stops answering entirely (no replies, no heartbeats)",
    )
    f.add_argument(
        "--board-silent-for", type=float, default=None, metavar="S", help="(default: for good)"
    )
    f.add_argument(
        "--acks-lost-at",
        type=float,
        default=None,
        metavar="S",
        help="the board applies SET/MODE but its ACKs are lost (heartbeats go on)",
    )
    f.add_argument(
        "--acks-lost-for", type=float, default=None, metavar="S", help="(default: for good)"
    )
    f.add_argument(
        "--stall-at", type=float, default=None, metavar="S", help="no cart lines from cart time S"
    )
    f.add_argument("--stall-for", type=float, default=30.0, metavar="S", help="(default 30)")
    f.add_argument(
        "--glitch-rate",
        type=float,
        default=0.0,
        metavar="R",
        help="probability per breath of a glitch line (repeat, zero, absurd, ...)",
    )
    f.add_argument(
        "--glitch-kinds",
        default=",".join(GLITCH_KINDS),
        metavar="K,K",
        help=f"glitches to draw from (default all: {','.join(GLITCH_KINDS)})",
    )


def _faults(args: argparse.Namespace) -> FaultPlan:
    code, _, text = args.board_error.partition(" ")
    if not code.isdigit():
        raise ConfigError(f"board_error must be 'CODE TEXT', e.g. '3 pressure-low' (got {code!r})")
    return FaultPlan(
        serial_drop=args.serial_drop,
        serial_corrupt=args.serial_corrupt,
        cart_drop=args.cart_drop,
        cart_corrupt=args.cart_corrupt,
        board_error_at_s=args.board_error_at,
        board_error_code=int(code),
        board_error_text=text,
        board_silent_at_s=args.board_silent_at,
        board_silent_for_s=args.board_silent_for,
        acks_lost_at_s=args.acks_lost_at,
        acks_lost_for_s=args.acks_lost_for,
        stall_at_s=args.stall_at,
        stall_for_s=args.stall_for,
        glitch_rate=args.glitch_rate,
        glitch_kinds=tuple(k.strip() for k in args.glitch_kinds.split(",") if k.strip()),
    )


def _settings(args: argparse.Namespace) -> EmulatorSettings:
    return EmulatorSettings(
        speed=args.speed,
        port=args.port,
        mass_kg=args.mass,
        rer=args.rer,
        decimals=args.decimals,
        minutes=args.minutes,
        gate_timeout_s=args.gate_timeout,
        linger_s=args.linger,
        gait_events=not args.no_gait_events,
        breaths_file=args.breaths_file,
        keep_log=False,
    )


def _announce(emu: RigEmulator, as_json: bool) -> None:
    if as_json:
        ready = {"device": emu.device, "breaths": emu.url, "mass_kg": emu.mass_kg}
        if emu.settings.breaths_file is not None:
            ready["breaths_file"] = f"file:{emu.settings.breaths_file}"
        sys.stdout.write(json.dumps(ready) + "\n")
    else:
        sys.stdout.write(
            f"rig emulator ready: board on {emu.device}, cart on {emu.url}"
            + (f" and file:{emu.settings.breaths_file}" if emu.settings.breaths_file else "")
            + "\n"
            f"  bilo run --backend hardware --port {emu.device} --breaths {emu.url} "
            f"--mass {emu.mass_kg:g}\n"
        )
    sys.stdout.flush()


def _execute(args: argparse.Namespace, progress: Progress) -> Result:
    faults, settings = _faults(args), _settings(args)
    spec = RunSpec(backend=args.backend, subject=args.subject, seed=args.seed)
    rng = np.random.default_rng([args.seed, args.subject, _STREAM_FAULTS])
    interrupted = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        interrupted.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with make_backend(spec) as backend:
            emu = RigEmulator(backend, faults=faults, rng=rng, settings=settings)
            with emu:
                _announce(emu, args.json)
                if settings.minutes is not None:
                    progress.start("rig emulator", settings.minutes, "min")
                # Signals are handled in this thread between waits, never inside the loop.
                while not emu.wait(_POLL_S) and not interrupted.is_set():
                    if settings.minutes is not None:
                        progress.update(emu.summary()["simulated_s"] / 60.0)
            summary = emu.summary()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if interrupted.is_set():
        summary["stopped_by"] = "signal"
    return {
        **summary,
        "backend": args.backend,
        "subject": args.subject,
        "seed": args.seed,
        "mass_kg": emu.mass_kg,
    }


def summarize(r: Result) -> str:
    faults = r["faults"]
    injected = {k: v for k, v in faults.items() if k != "glitches" and v}
    injected.update({f"glitch {k}": v for k, v in faults["glitches"].items() if v})
    commands = ", ".join(f"{n} {k}" for k, n in r["commands"].items())
    return "\n".join(
        [
            f"rig emulator ({r['backend']} subject {r['subject']}, seed {r['seed']}, "
            f"{r['speed']:g}x) stopped by {r['stopped_by']} after {r['wall_s']:.1f} s",
            f"  {r['breaths_sent']} breaths sent of {r['breaths_taken']} taken, "
            f"{r['simulated_s']:.1f} s of cart time; board ended {r['final_mode']}",
            f"  host lines received {r['lines_received']} ({commands})",
            "  faults: " + (", ".join(f"{k} {v}" for k, v in injected.items()) or "none"),
        ]
    )


RIG_EMULATOR = Command(
    name="rig-emulator",
    help="emulate the lab rig (board on a pty, cart on TCP) with a simulated subject",
    add_arguments=_arguments,
    execute=_execute,
    summarize=summarize,
    streams_output=True,
)
