"""An emulator of the lab rig: the controller board behind a pseudo-terminal and the metabolic cart
behind a local TCP port, with a simulated subject (any `Backend`) walking behind them.

The host opens the board's device with pyserial and reads the cart's ``tcp://`` stream exactly as
on the bench (``hardware-protocol.md``), so the `hardware` backend can be tested, and tried,
without the rig.

Clocks:
- Link timing runs in wall time: heartbeats every 100 ms, the board's 2 s watchdog, the wait for
  the host's reply to a breath.
- The board's ``t_ms`` is simulated milliseconds since the emulator started (wall time times
  `speed`). Board faults are scheduled on this clock.
- The cart's ``t_s`` is the subject's time, from 0 at the host's first ``MODE`` (the session's
  start); breath i is sent when wall time reaches ``t_s / speed`` after that. Cart faults are
  scheduled on this clock.

Determinism: the subject is only advanced in the order of the direct loop (ask, apply,
next_breath). Breath i+1 is computed when the host's first applied ``SET`` or ``MODE`` after
breath i arrives (or after `gate_timeout_s` of wall time without one), so a host that answers
every breath sees the same breaths as the direct backend fed the same (4-decimal) settings.

The session's first line on the cart is a clock line at ``t_s = 0`` (the breath that ended as the
session began) so that the first real breath gets ``h = t_s``. Its values are the subject's
noise-free steady-state cost in the first mode when the backend knows its truth, else the first
breath's measurement.

Random draws: one Generator, split into independent streams for the cart, host-to-board and
board-to-host lines, so the cart's faults depend only on the seed and the breath sequence (not on
wall-clock timing), and the host-to-board faults only on the sequence of host lines.
"""

import contextlib
import dataclasses
import enum
import math
import os
import selectors
import socket
import termios
import threading
import time
import tty
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from bilo.backend import Backend, Breath, Mode
from bilo.errors import ConfigError, RunError
from bilo.hardware import cart, protocol
from bilo.hardware.protocol import BoardMode
from bilo.validation import check_int, check_range

HEARTBEAT_S = 0.1
WATCHDOG_S = 2.0
BOOT_P = 0.5
# A steady gait for the board's EVT lines; the Backend interface has no gait to ask for.
STRIDE_S = 1.1
_GAIT = ((0.0, "L", "HS"), (0.12, "R", "TO"), (0.5, "R", "HS"), (0.62, "L", "TO"))
GLITCH_KINDS = ("repeat", "zero", "absurd", "out-of-order", "empty", "partial")
# Characters outside both links' grammar: a garbled field never parses as a number or a word.
# ('_' is not among them: Python's float() accepts "1_0".)
JUNK = "#%&*?~@!^$"
ABSURD_FACTOR = 40.0
_CART_BACKLOG_BYTES = 1 << 20
_MAX_LINE_BYTES = 512
_END_ACK_GRACE_S = 0.5
_IDLE_WAKE_S = 0.05
_GAIT_BATCH_S = 0.005
_GAIT_PER_TICK = 10  # with batches 5 ms apart: at most 2000 EVT lines per wall second


@dataclass(frozen=True)
class FaultPlan:
    """Faults the emulator injects; the default injects none.

    Fractions are per line: each line is dropped with probability `*_drop`, else corrupted with
    probability `*_corrupt`. A corrupted line is cut before its last field or has 1-3 characters
    replaced by junk, so that it never parses (except inside an ERR's free text). The serial
    fractions apply to each direction; a host line dropped or garbled is ignored by the board
    and does not feed its watchdog.

    Attributes:
        serial_drop, serial_corrupt: on the board's serial line, both directions.
        cart_drop, cart_corrupt: on the cart's breath lines (a lost breath is still breathed).
        board_error_at_s: board time (simulated s) at which the board sends ``ERR code text``.
        board_error_code, board_error_text: that error.
        board_silent_at_s: board time from which the board stops answering entirely: no
            replies, no heartbeats, host lines discarded unread (a hung controller).
        board_silent_for_s: how long (simulated s); None: for good. When it comes back, its
            watchdog fires at once if it was POWERED, as it heard nothing for that long.
        acks_lost_at_s, acks_lost_for_s: board time from which (for how long; None: for good)
            the board applies SET and MODE but its ACKs never reach the host; heartbeats,
            which show what it applied, and PONGs still do.
        stall_at_s, stall_for_s: cart time (simulated s) from which no cart line is sent for
            `stall_for_s` (a slipped mask); the breaths in between are lost.
        glitch_rate: probability per breath of one glitch line before the breath's line.
        glitch_kinds: which glitches to draw from, uniformly: ``repeat`` (the previous breath
            again), ``zero`` (0 mL/min), ``absurd`` (40 times the breath's values), ``out-of-order``
            (a time before the previous breath), ``empty`` and ``partial`` (cut before its last
            field). The timed glitches lie halfway between the two breaths around them.
    """

    serial_drop: float = 0.0
    serial_corrupt: float = 0.0
    cart_drop: float = 0.0
    cart_corrupt: float = 0.0
    board_error_at_s: float | None = None
    board_error_code: int = 3
    board_error_text: str = "pressure-low"
    board_silent_at_s: float | None = None
    board_silent_for_s: float | None = None
    acks_lost_at_s: float | None = None
    acks_lost_for_s: float | None = None
    stall_at_s: float | None = None
    stall_for_s: float = 30.0
    glitch_rate: float = 0.0
    glitch_kinds: tuple[str, ...] = GLITCH_KINDS

    def __post_init__(self) -> None:
        for link in ("serial", "cart"):
            drop = check_range(f"{link}_drop", getattr(self, f"{link}_drop"), 0, 1)
            corrupt = check_range(f"{link}_corrupt", getattr(self, f"{link}_corrupt"), 0, 1)
            if drop + corrupt > 1:
                raise ConfigError(
                    f"{link}_drop + {link}_corrupt must be in [0, 1] (got {drop + corrupt:g})"
                )
        for name in ("board_error_at_s", "board_silent_at_s", "acks_lost_at_s", "stall_at_s"):
            value = getattr(self, name)
            if value is not None:
                check_range(name, value, 0, None)
        for name in ("board_silent_for_s", "acks_lost_for_s"):
            if (value := getattr(self, name)) is not None:
                check_range(name, value, 0, None, low_open=True)
        check_range("stall_for_s", self.stall_for_s, 0, None, low_open=True)
        check_int("board_error_code", self.board_error_code, 0, 999)
        text = self.board_error_text
        if not text or any(c.isspace() for c in text) or not text.isascii():
            raise ConfigError(f"board_error_text must be one ASCII word (got {text!r})")
        check_range("glitch_rate", self.glitch_rate, 0, 1)
        unknown = set(self.glitch_kinds) - set(GLITCH_KINDS)
        if unknown or not self.glitch_kinds:
            raise ConfigError(
                f"glitch_kinds must be some of {', '.join(GLITCH_KINDS)} "
                f"(got {', '.join(self.glitch_kinds) or 'none'})"
            )


@dataclass(frozen=True)
class EmulatorSettings:
    """How the emulator runs, apart from its faults.

    Attributes:
        speed: simulated seconds per wall second for the subject and the clocks it reports.
        port: the cart's TCP port on 127.0.0.1; 0 picks a free one.
        mass_kg: body mass for the W/kg -> mL/min conversion; None takes the subject's.
        rer: the respiratory exchange ratio VCO2 / VO2 of every breath.
        decimals: round the cart's numbers to this many decimals, as a real cart does; None
            prints them exactly (``repr``), so nothing is lost in transport.
        minutes: stream breaths until the first one ending after this much cart time (it tells
            a host with the same session length that its session is over), then linger; None:
            until stopped.
        gate_timeout_s: wall time to wait for the host's reply to a breath before the subject
            takes its next breath anyway.
        linger_s: wall time the board keeps answering after the last breath (for the host's
            closing MODE); it stops sooner, shortly after acknowledging MODE OFF or UNPOWERED.
        gait_events: send ``EVT`` heel-strike and toe-off lines once the session has started.
        keep_log: keep every line in `RigEmulator.log` (tests); counts are kept regardless.
        breaths_file: also append the cart's lines to this file, flushed line by line (for a
            host reading ``file:PATH``, as from a cart's software that logs to disk).
    """

    speed: float = 1.0
    port: int = 0
    mass_kg: float | None = None
    rer: float = 0.85
    decimals: int | None = None
    minutes: float | None = None
    gate_timeout_s: float = 1.0
    linger_s: float = 2.0
    gait_events: bool = True
    keep_log: bool = True
    breaths_file: Path | None = None

    def __post_init__(self) -> None:
        check_range("speed", self.speed, 0, 1e6, low_open=True)
        check_int("port", self.port, 0, 65535)
        if self.mass_kg is not None:
            check_range("mass", self.mass_kg, 20, 250)
        check_range("rer", self.rer, 0.5, 1.5)
        if self.decimals is not None:
            check_int("decimals", self.decimals, 0, 17)
        if self.minutes is not None:
            check_range("minutes", self.minutes, 0, 24 * 60, low_open=True)
        check_range("gate_timeout_s", self.gate_timeout_s, 0, 60, low_open=True)
        check_range("linger_s", self.linger_s, 0, 600)


@dataclass(frozen=True)
class LogEntry:
    """One line through the emulator, or one thing it did.

    Attributes:
        wall_s: wall time since the emulator started.
        board_ms: the board's clock then.
        link: ``"board"`` (serial), ``"cart"`` (TCP) or ``"emulator"`` (its own events).
        direction: ``"in"`` (from the host), ``"out"`` (to the host) or ``"event"``.
        line: the line as sent or received (after any corruption), without its newline.
        fate: ``"ok"``, ``"dropped"``, ``"corrupted"``, ``"garbled"`` (a host line that does not
            parse), ``"ignored"`` (the board is silent), ``"withheld"`` (a stalled cart),
            ``"glitch:<kind>"``, or for events what happened.
    """

    wall_s: float
    board_ms: int
    link: str
    direction: str
    line: str
    fate: str


@dataclass(frozen=True)
class EmittedBreath:
    """A breath the subject took, and what became of its cart line.

    Attributes:
        t_s: cart time at its end (from the session's start).
        h_s: its length, as the backend reported it.
        y: the backend's measurement (W/kg).
        fate: ``"ok"``, ``"dropped"``, ``"corrupted"`` or ``"withheld"``.
    """

    t_s: float
    h_s: float
    y: float
    fate: str


class _State(enum.Enum):
    BOOTED = "booted"  # no MODE yet: the backend is untouched
    WAITING = "waiting"  # a breath was sent; waiting for the host's reply
    SCHEDULED = "scheduled"  # the next breath is computed and waits for its time
    ENDED = "ended"  # the last breath of `minutes` was sent


def corrupt_line(line: str, rng: np.random.Generator, separator: str) -> str:
    """`line` damaged so that it no longer parses: cut before its last field, or 1-3 characters
    replaced with junk. Keeps the newline (the receiver sees one bad line, not two merged)."""
    body = line.rstrip("\r\n")
    last = body.rfind(separator)
    if last > 0 and rng.random() < 0.5:
        return body[: int(rng.integers(0, last))] + "\n"
    if not body:
        return JUNK[int(rng.integers(len(JUNK)))] + "\n"
    chars = list(body)
    count = min(len(chars), int(rng.integers(1, 4)))
    for i in rng.choice(len(chars), size=count, replace=False):
        chars[int(i)] = JUNK[int(rng.integers(len(JUNK)))]
    return "".join(chars) + "\n"


class _Client:
    """One connection to the cart's stream, with what has not been sent to it yet."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.pending = bytearray()


class RigEmulator:
    """The rig, emulated: a board on a pseudo-terminal and a cart on a local TCP port, with
    `backend` as the subject. Runs its loop in a background thread between `start` and `stop`
    (or as a context manager); `device` and `url` are ready as soon as it has started.

    What a host must do for the breaths to be those of the direct loop: ``SET p`` before the
    first ``MODE POWERED`` (the direct loop's ``set_mode(POWERED, p)``), one ``SET`` per breath
    after reading it, and ``PING`` (never ``SET`` or ``MODE``) to keep the board's watchdog fed
    while it waits, since an applied ``SET`` or ``MODE`` lets the subject take its next breath.

    Attributes (besides `device`, `url`, `port`): `log`, `commands()`, `breaths`, `counts` (a
    Counter of everything that happened), `summary()`, `error` (what stopped the loop, if it
    failed; `__exit__` raises it as `RunError`).

    Example::

        with RigEmulator(backend, speed=50, faults=FaultPlan(cart_drop=0.1), rng=rng) as emu:
            port = serial.Serial(emu.device, 115200, timeout=0)
            ...  # read emu.url's breaths, send SET per breath
        assert protocol.SetMode(BoardMode.UNPOWERED) in emu.commands()
    """

    def __init__(
        self,
        backend: Backend,
        *,
        speed: float | None = None,
        faults: FaultPlan | None = None,
        rng: np.random.Generator | None = None,
        settings: EmulatorSettings | None = None,
    ) -> None:
        """`settings` gives every option (default `EmulatorSettings()`); `speed`, if given, replaces
        its speed. `rng` draws the faults (default: seed 0)."""
        self.backend = backend
        self.settings = settings if settings is not None else EmulatorSettings()
        if speed is not None:
            self.settings = dataclasses.replace(self.settings, speed=speed)
        self.faults = faults if faults is not None else FaultPlan()
        self.mass_kg = self.settings.mass_kg or backend.subject.mass_kg
        check_range("mass", self.mass_kg, 20, 250)
        streams = (rng if rng is not None else np.random.default_rng(0)).spawn(3)
        self._rng_cart, self._rng_in, self._rng_out = streams
        self._lock = threading.Lock()
        self._log: list[LogEntry] = []
        self._commands: list[protocol.HostCommand] = []
        self._breaths: list[EmittedBreath] = []
        self.counts: Counter[str] = Counter()
        self._stop = threading.Event()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        self._stopped_by = "running"
        self._t0 = 0.0
        self._wall_end_s = 0.0
        self.device = ""  # the board's serial device, once started
        self.url = ""  # the cart's stream, ``tcp://127.0.0.1:PORT``, once started
        self.port = 0
        self._master = self._slave = self._wake_r = self._wake_w = -1
        # Board.
        self._mode = BoardMode.OFF
        self._p = BOOT_P
        self._last_host_s: float | None = None
        self._watchdog_fired = False
        self._error_sent = False
        self._next_hb_s = 0.0
        self._next_gait = 0  # index into the endless sequence of gait events
        self._inbuf = bytearray()
        self._backend_mode: Mode | None = None
        # Cart.
        self._state = _State.BOOTED
        self._session_s = 0.0  # wall time of the session's start
        self._origin_s = 0.0  # the backend's time at the session's start
        self._pending: Breath | None = None
        self._gate_deadline_s = math.inf
        self._last_line: str | None = None
        self._last_t = 0.0
        self._end_s = math.inf
        self._clients: list[_Client] = []
        self._file: TextIO | None = None

    # -- lifecycle -------------------------------------------------------------------------

    def start(self) -> "RigEmulator":
        """Open the pty and the TCP port and start the loop; returns self."""
        if self._thread is not None:
            raise RunError("the rig emulator was already started")
        try:
            self._server = socket.create_server(("127.0.0.1", self.settings.port))
        except OSError as exc:
            raise RunError(
                f"the cart cannot listen on 127.0.0.1:{self.settings.port}: {exc}"
            ) from exc
        if self.settings.breaths_file is not None:
            try:
                self._file = self.settings.breaths_file.open("x", encoding="ascii")
            except OSError as exc:
                self._server.close()
                raise RunError(f"cannot create the breaths file: {exc}") from exc
            self._file.write(",".join(cart.HEADER) + "\n")
            self._file.flush()
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.device = os.ttyname(self._slave)
        self._server.setblocking(False)
        self.port = int(self._server.getsockname()[1])
        self.url = f"tcp://127.0.0.1:{self.port}"
        self._wake_r, self._wake_w = os.pipe()
        self._selector = selectors.DefaultSelector()
        self._selector.register(self._master, selectors.EVENT_READ, self._on_pty)
        self._selector.register(self._server, selectors.EVENT_READ, self._on_accept)
        self._selector.register(self._wake_r, selectors.EVENT_READ, self._on_wake)
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="rig-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the loop at once (like pulling the plug) and release the pty and the port."""
        if self._thread is None:
            return
        if not self._done.is_set():
            self._stopped_by = "stop"
        self._stop.set()
        if self._wake_w >= 0:
            with contextlib.suppress(OSError):
                os.write(self._wake_w, b"x")
        self._thread.join(timeout)
        if not self._thread.is_alive() and self._wake_w >= 0:
            # Closed here, not by the loop: a closed descriptor's number may be reused at once,
            # and a late wake-up byte must never land in someone else's file.
            os.close(self._wake_r)
            os.close(self._wake_w)
            self._wake_r = self._wake_w = -1

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until the loop has ended (`minutes` streamed, stopped, or failed)."""
        return self._done.wait(timeout)

    def __enter__(self) -> "RigEmulator":
        return self.start()

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.stop()
        if self.error is not None and exc_type is None:
            raise RunError(f"the rig emulator failed: {self.error}") from self.error

    @property
    def running(self) -> bool:
        return self._thread is not None and not self._done.is_set()

    # -- what tests look at ----------------------------------------------------------------

    @property
    def log(self) -> tuple[LogEntry, ...]:
        """Every line received and sent, and the emulator's events, in order."""
        with self._lock:
            return tuple(self._log)

    def commands(self) -> list[protocol.HostCommand]:
        """The host commands the board received and parsed, in order."""
        with self._lock:
            return list(self._commands)

    @property
    def breaths(self) -> tuple[EmittedBreath, ...]:
        """Every breath the subject took during the session, and the fate of its line."""
        with self._lock:
            return tuple(self._breaths)

    @property
    def board_mode(self) -> BoardMode:
        return self._mode

    @property
    def board_p(self) -> float:
        return self._p

    def board_time_s(self) -> float:
        """The board's clock now (simulated seconds since the emulator started)."""
        return self._now() * self.settings.speed

    def summary(self) -> dict[str, Any]:
        """Counts of what happened: breaths, lines, commands, faults."""
        c = self.counts
        return {
            "device": self.device,
            "breaths": self.url,
            "speed": self.settings.speed,
            "stopped_by": self._stopped_by,
            "breaths_taken": c["breaths_taken"],
            "breaths_sent": c["breath_ok"],
            "simulated_s": self._last_t,
            "wall_s": self._wall_end_s if self._done.is_set() else self._now(),
            "lines_received": c["host_lines"],
            "board_lines_sent": c["board_lines"],
            "cart_lines_sent": c["cart_lines"],
            "cart_clients": c["cart_clients"],
            "commands": {k: c[f"cmd_{k}"] for k in ("SET", "MODE", "PING")},
            "final_mode": self._mode.value,
            "faults": {
                "serial_in_dropped": c["serial_in_dropped"],
                "serial_in_corrupted": c["serial_in_corrupted"],
                "serial_out_dropped": c["serial_out_dropped"],
                "serial_out_corrupted": c["serial_out_corrupted"],
                "host_lines_garbled": c["host_garbled"],
                "host_lines_ignored": c["host_ignored"],
                "board_errors": c["board_errors"],
                "acks_lost": c["acks_lost"],
                "watchdog": c["watchdog"],
                "cart_dropped": c["breath_dropped"],
                "cart_corrupted": c["breath_corrupted"],
                "cart_withheld": c["breath_withheld"],
                "glitches": {k: c[f"glitch_{k}"] for k in GLITCH_KINDS},
                "gate_timeouts": c["gate_timeouts"],
            },
        }

    # -- the loop --------------------------------------------------------------------------

    def _now(self) -> float:
        return time.monotonic() - self._t0 if self._t0 else 0.0

    def _board_ms(self, now: float) -> int:
        return int(now * self.settings.speed * 1000.0)

    def _record(self, now: float, link: str, direction: str, line: str, fate: str) -> None:
        if self.settings.keep_log:
            entry = LogEntry(now, self._board_ms(now), link, direction, line.rstrip("\r\n"), fate)
            with self._lock:
                self._log.append(entry)

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                now = self._now()
                timeout = min(max(self._next_deadline(now) - now, 0.0), _IDLE_WAKE_S)
                for key, mask in self._selector.select(timeout):
                    handler: Callable[[int], None] = key.data
                    handler(mask)
                    if self._stop.is_set():
                        break
                now = self._now()
                self._tick(now)
                if now >= self._end_s:
                    self._stopped_by = "minutes"
                    break
        except Exception as exc:  # reported by stop/__exit__; the thread must not die silently
            self.error = exc
            self._stopped_by = "error"
        finally:
            self._close()
            self._wall_end_s = self._now()
            self._done.set()

    def _close(self) -> None:
        for client in self._clients:
            # What was sent must arrive before the stream ends (a bounded wait, then give up).
            with contextlib.suppress(OSError):
                client.sock.settimeout(1.0)
                client.sock.sendall(client.pending)
            client.sock.close()
        self._clients.clear()
        self._selector.close()
        self._server.close()
        if self._file is not None:
            self._file.close()
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)

    def _next_deadline(self, now: float) -> float:
        speed = self.settings.speed
        times = [self._next_hb_s, self._end_s, self._gate_deadline_s]
        if self._last_host_s is not None and not self._watchdog_fired:
            times.append(self._last_host_s + WATCHDOG_S)
        if self._pending is not None:
            times.append(self._session_s + (self._pending.t_s - self._origin_s) / speed)
        if self.settings.gait_events and self._state is not _State.BOOTED:
            # Sped up, steps come faster than the loop should wake: send them in batches.
            due = self._gait_event(self._next_gait)[0] / speed
            times.append(max(due, now + _GAIT_BATCH_S))
        f = self.faults
        for at in (f.board_error_at_s, f.board_silent_at_s):
            if at is not None:
                times.append(at / speed)
        if f.board_silent_at_s is not None and f.board_silent_for_s is not None:
            times.append((f.board_silent_at_s + f.board_silent_for_s) / speed)
        future = [t for t in times if t > now]
        return min(future) if future else now + _IDLE_WAKE_S

    def _tick(self, now: float) -> None:
        self._board_tick(now)
        self._cart_tick(now)

    def _on_wake(self, _mask: int) -> None:
        with contextlib.suppress(OSError):
            os.read(self._wake_r, 64)

    # -- the board -------------------------------------------------------------------------

    def _silent(self, now: float) -> bool:
        return self._within(now, self.faults.board_silent_at_s, self.faults.board_silent_for_s)

    def _within(self, now: float, at: float | None, length: float | None) -> bool:
        """Whether the board's clock is in a fault's window [at, at + length)."""
        if at is None:
            return False
        t = now * self.settings.speed
        return at <= t < at + (math.inf if length is None else length)

    def _board_tick(self, now: float) -> None:
        if self._silent(now):
            return
        f = self.faults
        if (
            f.board_error_at_s is not None
            and not self._error_sent
            and now * self.settings.speed >= f.board_error_at_s
        ):
            self._error_sent = True
            self.counts["board_errors"] += 1
            self._record(now, "emulator", "event", "", "board error injected")
            self._board_send(now, protocol.BoardError(f.board_error_code, f.board_error_text))
        if (
            self._last_host_s is not None
            and not self._watchdog_fired
            and now - self._last_host_s >= WATCHDOG_S
        ):
            self._watchdog_fired = True
            # Only a powered board steps down: from OFF (vented), UNPOWERED would pressurize
            # a device that nobody commands.
            if self._mode is BoardMode.POWERED:
                self.counts["watchdog"] += 1
                self._record(now, "emulator", "event", "", "watchdog: no host line for 2 s")
                self._set_board_mode(now, BoardMode.UNPOWERED)
        if self.settings.gait_events and self._state is not _State.BOOTED:
            self._send_gait(now)
        if now >= self._next_hb_s:
            self._board_send(now, protocol.Heartbeat(self._board_ms(now), self._mode, self._p))
            # Keep the 100 ms rhythm, but never burst to catch up after a stall or a silence.
            self._next_hb_s += HEARTBEAT_S
            if self._next_hb_s <= now:
                self._next_hb_s = now + HEARTBEAT_S

    def _gait_event(self, index: int) -> tuple[float, str, str]:
        stride, k = divmod(index, len(_GAIT))
        phase, leg, kind = _GAIT[k]
        return (stride + phase) * STRIDE_S, leg, kind

    def _send_gait(self, now: float) -> None:
        t_board = now * self.settings.speed
        # Due events beyond the last few (a loop held up, or a speed at which steps outpace
        # any host) are skipped, not burst: the links stay usable at any speed.
        due = int(t_board // STRIDE_S) * len(_GAIT)
        while self._gait_event(due)[0] <= t_board:
            due += 1
        first = max(self._next_gait, due - _GAIT_PER_TICK)
        self.counts["gait_skipped"] += first - self._next_gait
        for index in range(first, due):
            t, leg, kind = self._gait_event(index)
            self._board_send(now, protocol.GaitEvent(int(t * 1000.0), leg, kind))
        self._next_gait = max(self._next_gait, due)

    def _on_pty(self, _mask: int) -> None:
        try:
            data = os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: no slave open (cannot happen while we hold ours); nothing to read
            return
        self._inbuf += data
        now = self._now()
        while (cut := self._inbuf.find(b"\n")) >= 0:
            raw = bytes(self._inbuf[: cut + 1])
            del self._inbuf[: cut + 1]
            self._host_line(now, raw.decode("ascii", errors="replace"))
        if len(self._inbuf) > _MAX_LINE_BYTES:
            self._record(now, "board", "in", self._inbuf.decode("ascii", "replace"), "garbled")
            self.counts["host_garbled"] += 1
            self._inbuf.clear()

    def _host_line(self, now: float, line: str) -> None:
        self.counts["host_lines"] += 1
        if self._silent(now):
            self.counts["host_ignored"] += 1
            self._record(now, "board", "in", line, "ignored")
            return
        u = self._rng_in.random()
        if u < self.faults.serial_drop:
            self.counts["serial_in_dropped"] += 1
            self._record(now, "board", "in", line, "dropped")
            return
        fate = "ok"
        if u < self.faults.serial_drop + self.faults.serial_corrupt:
            line = corrupt_line(line, self._rng_in, " ")
            fate = "corrupted"
            self.counts["serial_in_corrupted"] += 1
        command = protocol.decode_host(line)
        if isinstance(command, protocol.Garbled):
            self.counts["host_garbled"] += 1
            self._record(now, "board", "in", line, "garbled" if fate == "ok" else fate)
            return
        self._record(now, "board", "in", line, fate)
        with self._lock:
            self._commands.append(command)
        self._last_host_s = now
        self._watchdog_fired = False
        match command:
            case protocol.Ping(n):
                self.counts["cmd_PING"] += 1
                self._board_send(now, protocol.Pong(n))
            case protocol.SetOnset(p):
                self.counts["cmd_SET"] += 1
                self._on_set(now, p)
            case protocol.SetMode(mode):
                self.counts["cmd_MODE"] += 1
                self._on_mode(now, mode)

    def _on_set(self, now: float, p: float) -> None:
        lo, hi = protocol.BOARD_SET_RANGE
        if not lo <= p <= hi:
            self._board_send(now, protocol.BoardError(protocol.ERR_OUT_OF_RANGE, "out-of-range"))
            return
        q = protocol.quantize(p)
        powered = self._mode is BoardMode.POWERED and self._state is not _State.BOOTED
        if powered and not self._drive(now, Mode.POWERED, q, apply=True):
            return
        self._p = q
        self._ack(now, protocol.AckSet(q))
        self._host_replied(now)

    def _on_mode(self, now: float, mode: BoardMode) -> None:
        target = Mode.POWERED if mode is BoardMode.POWERED else Mode.UNPOWERED
        first = self._state is _State.BOOTED
        if (first or target is not self._backend_mode) and not self._drive(now, target, self._p):
            return
        self._mode = mode
        self._ack(now, protocol.AckMode(mode))
        if first:
            self._start_session(now)
        else:
            self._host_replied(now)
        if self._state is _State.ENDED and mode is not BoardMode.POWERED:
            # The host closed its session safely: let the ACK reach it, then stop.
            self._end_s = min(self._end_s, now + _END_ACK_GRACE_S)

    def _ack(self, now: float, message: protocol.AckSet | protocol.AckMode) -> None:
        f = self.faults
        if self._within(now, f.acks_lost_at_s, f.acks_lost_for_s):
            self.counts["acks_lost"] += 1
            self._record(now, "board", "out", protocol.encode(message), "dropped")
            return
        self._board_send(now, message)

    def _drive(self, now: float, mode: Mode, p: float, *, apply: bool = False) -> bool:
        """Tell the backend; False (and ERR 2 to the host) if it refuses the setting."""
        setting = {"onset": p} if mode is Mode.POWERED else None
        try:
            if apply and setting is not None:
                self.backend.apply(setting)
            else:
                self.backend.set_mode(mode, setting)
        except ConfigError as exc:
            # The board would accept it, but this subject cannot walk there (e.g. outside an
            # analytic landscape's range): refuse it as out of range rather than crash.
            self._record(now, "emulator", "event", str(exc), "backend refused the setting")
            self._board_send(now, protocol.BoardError(protocol.ERR_OUT_OF_RANGE, "out-of-range"))
            return False
        self._backend_mode = mode
        return True

    def _set_board_mode(self, now: float, mode: BoardMode) -> None:
        """The board switches itself (watchdog): the subject follows."""
        self._mode = mode
        target = Mode.POWERED if mode is BoardMode.POWERED else Mode.UNPOWERED
        if self._state is not _State.BOOTED and target is not self._backend_mode:
            self._drive(now, target, self._p)

    def _board_send(self, now: float, message: protocol.BoardMessage) -> None:
        if self._silent(now):
            return
        line = protocol.encode(message)
        u = self._rng_out.random()
        if u < self.faults.serial_drop:
            self.counts["serial_out_dropped"] += 1
            self._record(now, "board", "out", line, "dropped")
            return
        fate = "ok"
        if u < self.faults.serial_drop + self.faults.serial_corrupt:
            line = corrupt_line(line, self._rng_out, " ")
            fate = "corrupted"
            self.counts["serial_out_corrupted"] += 1
        self.counts["board_lines"] += 1
        self._record(now, "board", "out", line, fate)
        data = line.encode("ascii", errors="replace")
        if self._pty_write(data) < len(data):
            # The pty is full: nobody has read the board for a while. Drop what waits unread
            # (whole lines, the cut end of this one included), as a board talking to an
            # unplugged cable would, so that a host reading again gets fresh lines.
            termios.tcflush(self._slave, termios.TCIFLUSH)
            self.counts["pty_flushes"] += 1
            self._record(now, "emulator", "event", "", "nobody reading the board: output flushed")
            if self._pty_write(data) < len(data):
                self.counts["pty_lost"] += 1
                self._record(now, "emulator", "event", line, "pty full: line lost")

    def _pty_write(self, data: bytes) -> int:
        try:
            return os.write(self._master, data)
        except BlockingIOError:
            return 0

    # -- the cart --------------------------------------------------------------------------

    def _on_accept(self, _mask: int) -> None:
        try:
            sock, _ = self._server.accept()
        except (BlockingIOError, InterruptedError):
            return
        sock.setblocking(False)
        client = _Client(sock)
        self._clients.append(client)
        self.counts["cart_clients"] += 1
        self._selector.register(sock, selectors.EVENT_READ, self._client_handler(client))
        self._record(self._now(), "emulator", "event", "", "cart client connected")
        self._queue(client, ",".join(cart.HEADER) + "\n")

    def _client_handler(self, client: _Client) -> Callable[[int], None]:
        return lambda mask: self._on_client(client, mask)

    def _on_client(self, client: _Client, mask: int) -> None:
        if mask & selectors.EVENT_WRITE:
            self._flush(client)
        if not mask & selectors.EVENT_READ or client not in self._clients:
            return
        try:
            data = client.sock.recv(4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop_client(client, "cart client disconnected")

    def _queue(self, client: _Client, line: str) -> None:
        client.pending += line.encode("ascii")
        self._flush(client)

    def _flush(self, client: _Client) -> None:
        try:
            sent = client.sock.send(client.pending) if client.pending else 0
        except (BlockingIOError, InterruptedError):
            sent = 0
        except OSError:
            self._drop_client(client, "cart client lost")
            return
        del client.pending[:sent]
        if len(client.pending) > _CART_BACKLOG_BYTES:
            self._drop_client(client, "cart client not reading: disconnected")
            return
        events = selectors.EVENT_READ | (selectors.EVENT_WRITE if client.pending else 0)
        if self._selector.get_key(client.sock).events != events:
            self._selector.modify(client.sock, events, self._client_handler(client))

    def _drop_client(self, client: _Client, why: str) -> None:
        if client in self._clients:
            self._clients.remove(client)
            self._selector.unregister(client.sock)
            client.sock.close()
            self._record(self._now(), "emulator", "event", "", why)

    def _cart_send(self, now: float, line: str, fate: str) -> None:
        self.counts["cart_lines"] += 1
        self._record(now, "cart", "out", line, fate)
        for client in list(self._clients):
            self._queue(client, line)
        if self._file is not None:
            self._file.write(line)
            self._file.flush()

    def _format(self, t: float, vo2: float, vco2: float) -> str:
        d = self.settings.decimals
        if d is None:
            return f"{float(t)!r},{float(vo2)!r},{float(vco2)!r}\n"
        return f"{t:.{d}f},{vo2:.{d}f},{vco2:.{d}f}\n"

    def _gas(self, y: float) -> tuple[float, float]:
        return cart.inverse_brockway(y * self.mass_kg, self.settings.rer)

    def _start_session(self, now: float) -> None:
        self._session_s = now
        # The subject steps on the treadmill: gait events from the next one on.
        t_board = now * self.settings.speed
        self._next_gait = int(t_board // STRIDE_S) * len(_GAIT)
        while self._gait_event(self._next_gait)[0] < t_board:
            self._next_gait += 1
        first = self._take_breath()
        self._origin_s = first.t_s - first.h_s
        truth = self.backend.subject.truth
        assert self._backend_mode is not None
        p = self._p if self._backend_mode is Mode.POWERED else None
        y0 = first.y if truth is None else truth.gross(self._backend_mode, p)
        self._record(now, "emulator", "event", "", "session started")
        line = self._format(0.0, *self._gas(y0))
        self._cart_send(now, line, "ok")
        self._last_line, self._last_t = line, 0.0
        self._pending = first
        self._state = _State.SCHEDULED

    def _take_breath(self) -> Breath:
        breath = self.backend.next_breath()
        self.counts["breaths_taken"] += 1
        return breath

    def _host_replied(self, now: float) -> None:
        """An applied SET or MODE: if the subject was waiting for it, it breathes on."""
        if self._state is _State.WAITING:
            self._schedule_next()

    def _schedule_next(self) -> None:
        self._gate_deadline_s = math.inf
        self._pending = self._take_breath()
        self._state = _State.SCHEDULED

    def _cart_tick(self, now: float) -> None:
        if self._state is _State.WAITING and now >= self._gate_deadline_s:
            self.counts["gate_timeouts"] += 1
            self._record(now, "emulator", "event", "", "no reply to the breath: breathing on")
            self._schedule_next()
        # A late host can leave several breaths due at once; send them in order.
        while (
            self._state is _State.SCHEDULED
            and self._pending is not None
            and now >= self._session_s + (self._pending.t_s - self._origin_s) / self.settings.speed
        ):
            self._emit(now, self._pending)

    def _stalled(self, t: float) -> bool:
        at = self.faults.stall_at_s
        return at is not None and at <= t < at + self.faults.stall_for_s

    def _emit(self, now: float, breath: Breath) -> None:
        t = breath.t_s - self._origin_s
        self._pending = None
        vo2, vco2 = self._gas(breath.y)
        line = self._format(t, vo2, vco2)
        glitch: tuple[str, str] | None = None
        if self._stalled(t):
            fate = "withheld"
        else:
            glitch = self._glitch(t, vo2, vco2, line)
            u = self._rng_cart.random()
            fate = "ok"
            if u < self.faults.cart_drop:
                fate = "dropped"
            elif u < self.faults.cart_drop + self.faults.cart_corrupt:
                fate = "corrupted"
                line = corrupt_line(line, self._rng_cart, ",")
        # Recorded before it is sent: whatever a host has read, the emulator's record holds.
        self.counts[f"breath_{fate}"] += 1
        with self._lock:
            self._breaths.append(EmittedBreath(t, breath.h_s, breath.y, fate))
        if glitch is not None:
            self._cart_send(now, glitch[1], f"glitch:{glitch[0]}")
        if fate in ("ok", "corrupted"):
            self._cart_send(now, line, fate)
        else:
            self._record(now, "cart", "out", line, fate)
        if fate == "ok":
            self._last_line = line
        self._last_t = t
        minutes = self.settings.minutes
        if minutes is not None and t > minutes * 60.0:
            self._state = _State.ENDED
            self._gate_deadline_s = math.inf
            self._end_s = now + self.settings.linger_s
            self._record(now, "emulator", "event", "", "session length streamed")
        elif fate == "ok":
            # Only a breath the host could read waits for its reply.
            self._state = _State.WAITING
            self._gate_deadline_s = now + self.settings.gate_timeout_s
        else:
            self._schedule_next()

    def _glitch(self, t: float, vo2: float, vco2: float, line: str) -> tuple[str, str] | None:
        """Maybe a glitch line to send before the breath's: (kind, line)."""
        f = self.faults
        if f.glitch_rate == 0 or self._rng_cart.random() >= f.glitch_rate:
            return None
        kind = f.glitch_kinds[int(self._rng_cart.integers(len(f.glitch_kinds)))]
        mid = 0.5 * (self._last_t + t)
        if kind == "repeat":
            text = self._last_line or line
        elif kind == "zero":
            text = self._format(mid, 0.0, 0.0)
        elif kind == "absurd":
            text = self._format(mid, ABSURD_FACTOR * vo2, ABSURD_FACTOR * vco2)
        elif kind == "out-of-order":
            text = self._format(self._last_t - 1.0, vo2, vco2)
        elif kind == "empty":
            text = "\n"
        else:  # partial
            text = line[: int(self._rng_cart.integers(1, line.rfind(",")))] + "\n"
        self.counts[f"glitch_{kind}"] += 1
        return kind, text
