"""The `hardware` backend: the same loop and optimizer, driving the lab rig.

Per breath the loop asks the optimizer for p, this backend sends ``SET p`` (clamped to the hard
limits, rounded to the protocol's 4 decimals) and waits for its ``ACK``, then reads the cart's
stream until a breath passes the glitch checks. h comes from the cart's timestamps only.

Safety. A board ``ERR``, a missing ``ACK``, a board heartbeat missing for `heartbeat_timeout_s`,
a heartbeat showing the board left POWERED (its own 2 s watchdog), or no breath for
`breath_timeout_s` is a fault: the board is commanded ``MODE UNPOWERED`` at once and breaths stop
reaching the optimizer. When the links have been healthy for `recovery_s`, the last p is sent
again and the board re-powered; the next breath (which began unpowered) is discarded and the one
after is flagged `resumed`, so the optimizer restarts its evaluation. A fault that lasts longer
than `fault_limit_s` stops the run cleanly (board unpowered, records complete). Closing the
backend (end of run, Ctrl-C, an error) always sends ``MODE UNPOWERED``.

Nothing lost. Every line sent and received on both links, with what became of it (parsed,
garbled, accepted, rejected and why) and every fault and recovery, is appended to ``rig.jsonl``
in the run's folder and flushed as it happens.
"""

import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bilo.backend import (
    Backend,
    BackendRequest,
    Breath,
    Mode,
    Setting,
    SubjectInfo,
    onset_of,
)
from bilo.errors import ConfigError, RunError
from bilo.hardware import protocol as proto
from bilo.hardware.cart import BreathParser, Rejected
from bilo.hardware.links import LineLink, SerialLink, open_breath_stream, wait
from bilo.parameters import require_parameters
from bilo.records import RecordWriter
from bilo.validation import check_range

RIG_LOG = "rig.jsonl"
HARD_LIMITS = (0.13, 0.58)


@dataclass(frozen=True)
class RigSettings:
    """Timing and safety limits of the rig connection (seconds of wall time).

    Attributes:
        hard_limits: every onset sent to the board is clamped to this range, whatever the
            optimizer asks (the seed's mapped range by default).
        ack_timeout_s: how long to wait for ``ACK`` after ``SET`` or ``MODE``.
        connect_timeout_s: how long to wait for the first ``PONG``.
        heartbeat_timeout_s: a board silent this long is lost (it beats every 0.1 s).
        breath_timeout_s: no breath for this long is a stalled cart stream.
        recovery_s: the links must be healthy this long before the board is re-powered.
        fault_limit_s: a fault longer than this stops the run.
        keepalive_s: the host pings the board this often (the board's watchdog is 2 s).
        fsync: force each record to disk (survives power loss, not just a crash).
    """

    hard_limits: tuple[float, float] = HARD_LIMITS
    ack_timeout_s: float = 0.5
    connect_timeout_s: float = 3.0
    heartbeat_timeout_s: float = 1.0
    breath_timeout_s: float = 30.0
    recovery_s: float = 3.0
    fault_limit_s: float = 300.0
    keepalive_s: float = 0.5
    fsync: bool = True

    def __post_init__(self) -> None:
        lo, hi = self.hard_limits
        check_range("hard_limits low", lo, *proto.BOARD_SET_RANGE)
        check_range("hard_limits high", hi, *proto.BOARD_SET_RANGE)
        if lo >= hi:
            raise ConfigError(f"hard limits must have low < high (got {lo} >= {hi})")
        check_range("ack_timeout_s", self.ack_timeout_s, 0, 10, low_open=True)
        check_range("connect_timeout_s", self.connect_timeout_s, 0, 60, low_open=True)
        check_range("heartbeat_timeout_s", self.heartbeat_timeout_s, 0.2, 60)
        check_range("breath_timeout_s", self.breath_timeout_s, 1, 600)
        check_range("recovery_s", self.recovery_s, 0, 600)
        check_range("fault_limit_s", self.fault_limit_s, 1, 24 * 3600)
        check_range("keepalive_s", self.keepalive_s, 0.05, 1.9)


def clamp(p: float, limits: tuple[float, float]) -> float:
    """The onset as sent: clamped to the hard limits, then rounded to 4 decimals."""
    lo, hi = limits
    if p != p:  # NaN: never send it; the safest onset is the latest one, the upper limit
        return proto.quantize(hi)
    return proto.quantize(min(max(p, lo), hi))


class HardwareBackend(Backend):
    """The rig behind the backend interface.

    Args:
        board: the controller board's serial link.
        cart: the cart's breath stream.
        mass_kg: the subject's body mass, for W/kg.
        subject: the subject number in the records.
        settings: timing and safety limits.
        log: where every line and event is recorded (None records nothing; tests only).
        clock: wall-clock seconds (monotonic); only watchdogs use it, never h.
        waiter: sleeps until a link may have data or a timeout passes (tests pass one that
            advances a fake clock).
    """

    def __init__(
        self,
        board: LineLink,
        cart: LineLink,
        mass_kg: float,
        subject: int = 0,
        settings: RigSettings | None = None,
        log: RecordWriter | None = None,
        clock: Callable[[], float] = time.monotonic,
        waiter: Callable[[Sequence[LineLink], float], None] = wait,
    ) -> None:
        self.settings = settings or RigSettings()
        self._board, self._cart = board, cart
        self._parser = BreathParser(mass_kg)
        self._info = SubjectInfo(index=subject, mass_kg=mass_kg)
        self._log = log
        self._clock = clock
        self._wait = waiter
        self._t0 = clock()
        self._breaths: deque[Breath] = deque()
        self._acks: deque[proto.AckSet | proto.AckMode | proto.Pong] = deque()
        self._ping = 0
        self._last_tx = self._last_hb = self._last_breath = self._t0
        self._last_error: float | None = None
        self._fault: str | None = None
        self._fault_since = 0.0
        self._p: float | None = None
        self._mode = proto.BoardMode.OFF
        self._confirmed = proto.BoardMode.OFF
        self._discard_next = False
        self._resumed = False
        self.faults: list[str] = []

    # -- the backend interface ---------------------------------------------------------------

    @property
    def subject(self) -> SubjectInfo:
        return self._info

    def connect(self) -> None:
        """Check that the board answers ``PING``; raises `RunError` if it does not."""
        self._ping += 1
        self._send(proto.Ping(self._ping))
        if not self._await(proto.Pong(self._ping), self.settings.connect_timeout_s):
            raise RunError(f"the board on {self._board} did not answer PING")
        self._last_hb = self._clock()

    def set_mode(self, mode: Mode, setting: Setting | None = None) -> Setting | None:
        applied = None
        if mode is Mode.POWERED:
            if setting is None:
                raise ConfigError("a powered condition needs a setting with 'onset'")
            applied = self.apply(setting)
        board_mode = {
            Mode.STANDING: proto.BoardMode.OFF,
            Mode.UNPOWERED: proto.BoardMode.UNPOWERED,
            Mode.POWERED: proto.BoardMode.POWERED,
        }[mode]
        self._command_mode(board_mode)
        return applied

    def apply(self, setting: Setting) -> Setting:
        self._p = clamp(onset_of(setting, "the rig"), self.settings.hard_limits)
        if self._fault is None:
            self._send(proto.SetOnset(self._p))
            if not self._await(proto.AckSet(self._p), self.settings.ack_timeout_s):
                self._enter_fault(f"no ACK for SET {self._p:.4f}")
        return {"onset": self._p}

    def next_breath(self) -> Breath:
        while not self._breaths:
            self._service()
            if not self._breaths:
                self._wait([self._board, self._cart], 0.01)
        return self._breaths.popleft()

    def close(self) -> None:
        try:
            self._send(proto.SetMode(proto.BoardMode.UNPOWERED))
            self._event("closed", "board commanded UNPOWERED")
        except RunError:
            self._event("closed", "board unreachable at close")
        finally:
            self._board.close()
            self._cart.close()
            if self._log is not None:
                self._log.close()

    # -- links ---------------------------------------------------------------------------------

    def _now(self) -> float:
        return self._clock() - self._t0

    def _record(self, link: str, direction: str, line: str, **what: Any) -> None:
        if self._log is not None:
            self._log.append(
                {
                    "wall_s": round(self._now(), 4),
                    "link": link,
                    "dir": direction,
                    "line": line.rstrip("\n"),
                    **what,
                }
            )

    def _event(self, kind: str, reason: str) -> None:
        self._record("host", "event", "", event=kind, reason=reason)

    def _send(self, message: proto.HostCommand) -> None:
        line = proto.encode(message)
        self._record("board", "tx", line)
        self._board.write(line)
        self._last_tx = self._clock()

    def _await(self, expected: proto.AckSet | proto.AckMode | proto.Pong, timeout_s: float) -> bool:
        deadline = self._clock() + timeout_s
        while True:
            self._service()
            while self._acks:
                if self._acks.popleft() == expected:
                    return True
            if self._clock() >= deadline:
                return False
            self._wait([self._board, self._cart], 0.005)

    def _command_mode(self, mode: proto.BoardMode) -> None:
        self._mode = mode
        if self._fault is not None:
            return
        self._send(proto.SetMode(mode))
        if not self._await(proto.AckMode(mode), self.settings.ack_timeout_s):
            self._enter_fault(f"no ACK for MODE {mode.value}")

    def _service(self) -> None:
        """Read both links, keep the board's watchdog fed, and check for faults and recovery."""
        for line in self._board.poll():
            self._on_board(line)
        for line in self._cart.poll():
            self._on_cart(line)
        now = self._clock()
        if now - self._last_tx >= self.settings.keepalive_s:
            self._ping += 1
            self._send(proto.Ping(self._ping))
        if now - self._last_hb > self.settings.heartbeat_timeout_s:
            self._enter_fault(f"no board heartbeat for {now - self._last_hb:.1f} s")
        if now - self._last_breath > self.settings.breath_timeout_s:
            self._enter_fault(f"no breath for {now - self._last_breath:.1f} s")
        if self._fault is not None:
            self._try_recover(now)

    def _on_board(self, line: str) -> None:
        message = proto.decode_board(line)
        if isinstance(message, proto.Garbled):
            self._record("board", "rx", line, garbled=message.reason)
            return
        self._record("board", "rx", line)
        if isinstance(message, proto.Heartbeat):
            self._last_hb = self._clock()
            if (
                # Only once the board has confirmed POWERED: a heartbeat it sent before it read
                # the MODE command rightly shows the old mode.
                self._fault is None
                and self._confirmed is proto.BoardMode.POWERED
                and (message.mode is not proto.BoardMode.POWERED)
            ):
                self._enter_fault(f"board reports mode {message.mode.value}")
        elif isinstance(message, proto.BoardError):
            self._last_error = self._clock()
            self._enter_fault(f"board error {message.code} {message.text}")
        elif isinstance(message, proto.AckSet | proto.AckMode | proto.Pong):
            if isinstance(message, proto.AckMode):
                self._confirmed = message.mode
            self._acks.append(message)

    def _on_cart(self, line: str) -> None:
        outcome = self._parser.feed(line)
        if outcome is None:
            self._record("cart", "rx", line, header=True)
            return
        if isinstance(outcome, Rejected):
            self._record("cart", "rx", line, rejected=outcome.reason)
            return
        self._last_breath = self._clock()
        if self._fault is not None:
            self._record("cart", "rx", line, rejected=f"paused: {self._fault}")
        elif self._discard_next:
            self._discard_next = False
            self._record("cart", "rx", line, rejected="began while the device was unpowered")
        else:
            self._record("cart", "rx", line, accepted=True, h_s=outcome.h_s, y=outcome.y)
            self._breaths.append(
                Breath(t_s=outcome.t_s, h_s=outcome.h_s, y=outcome.y, resumed=self._resumed)
            )
            self._resumed = False

    # -- faults ------------------------------------------------------------------------------

    def _enter_fault(self, reason: str) -> None:
        if self._fault is not None:
            return
        self._fault, self._fault_since = reason, self._clock()
        self.faults.append(reason)
        self._event("fault", reason)
        self._send(proto.SetMode(proto.BoardMode.UNPOWERED))

    def _try_recover(self, now: float) -> None:
        s = self.settings
        if now - self._fault_since > s.fault_limit_s:
            raise RunError(
                f"rig fault for over {s.fault_limit_s:g} s ({self._fault}); stopped with the "
                "board commanded UNPOWERED"
            )
        healthy = (
            now - self._fault_since >= s.recovery_s
            and now - self._last_hb <= s.heartbeat_timeout_s
            and now - self._last_breath <= s.breath_timeout_s
            and (self._last_error is None or now - self._last_error >= s.recovery_s)
        )
        if not healthy:
            return
        reason, self._fault = self._fault, None
        self._event("recovering", f"links healthy after: {reason}")
        if self._p is not None:
            self._send(proto.SetOnset(self._p))
            if not self._await(proto.AckSet(self._p), s.ack_timeout_s):
                self._enter_fault(f"no ACK for SET {self._p:.4f} while recovering")
                return
        self._command_mode(self._mode)
        if self._fault is None:
            self._discard_next = True
            self._resumed = True
            self._event("resumed", f"board re-powered after: {reason}")


def create(request: BackendRequest) -> HardwareBackend:
    """Entry point of group ``bilo.backends``: options `port`, `breaths`, `mass_kg`, and
    optionally `hard_limits` and the timeouts of `RigSettings`; the rig log goes to the
    request's `record_dir`."""
    # The board's protocol sets the onset alone (hardware-protocol.md).
    require_parameters(request.parameters, (("onset",),), "the rig")
    options = dict(request.options)
    missing = [k for k in ("port", "breaths", "mass_kg") if options.get(k) is None]
    if missing:
        flags = ", ".join("--" + k.replace("_kg", "") for k in missing)
        raise ConfigError(f"the hardware backend needs {flags}")
    port, url, mass = options.pop("port"), options.pop("breaths"), options.pop("mass_kg")
    known = set(RigSettings.__dataclass_fields__)
    unknown = sorted(set(options) - known)
    if unknown:
        raise ConfigError(f"unknown hardware option(s) {unknown} (known: {sorted(known)})")
    if "hard_limits" in options:  # a list after a round trip through the run's config.json
        options["hard_limits"] = tuple(options["hard_limits"])
    settings = RigSettings(**options)
    check_range("mass", mass, 20, 250)
    board = SerialLink(port)
    try:
        cart = open_breath_stream(url)
    except Exception:
        board.close()
        raise
    log = (
        RecordWriter(Path(request.record_dir) / RIG_LOG, fsync=settings.fsync)
        if request.record_dir is not None
        else None
    )
    backend = HardwareBackend(board, cart, mass, request.subject, settings, log)
    try:
        backend.connect()
    except RunError:
        backend.close()
        raise
    return backend
