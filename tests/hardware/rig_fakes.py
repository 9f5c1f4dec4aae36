"""An in-process fake rig on a fake clock: a scripted board and cart behind `LineLink`s."""

from collections.abc import Sequence
from dataclasses import dataclass, field

from bilo.hardware import protocol as proto
from bilo.hardware.cart import HEADER, inverse_brockway
from bilo.hardware.links import LineLink


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@dataclass
class FakeRig:
    """Board and cart whose behaviour a test scripts by fields; time only moves in `wait`.

    Breaths are given as (t_s, y_w_per_kg) and streamed when the clock passes t_s (cart time
    equals the fake wall clock), converted to VO2/VCO2 with `mass_kg` at RER 0.85.
    """

    mass_kg: float = 70.0
    breaths: list[tuple[float, float]] = field(default_factory=list)
    extra_cart_lines: dict[int, list[str]] = field(default_factory=dict)
    silent_between: tuple[float, float] = (-1.0, -1.0)
    ignore_set_between: tuple[float, float] = (-1.0, -1.0)
    error_at: float | None = None
    clock: FakeClock = field(default_factory=FakeClock)
    sent: list[tuple[float, str]] = field(default_factory=list)
    mode: proto.BoardMode = proto.BoardMode.OFF
    p: float = 0.5

    def __post_init__(self) -> None:
        self.board = _Link(self, self._board_lines, self._on_host_line)
        self.cart = _Link(self, self._cart_lines, None)
        self._replies: list[str] = []
        self._next_hb = 0.0
        self._next_breath = 0
        self._header_sent = False

    def wait(self, links: Sequence[LineLink], timeout_s: float) -> None:
        self.clock.t += timeout_s

    def _silent(self) -> bool:
        lo, hi = self.silent_between
        return lo <= self.clock.t < hi

    def _on_host_line(self, line: str) -> None:
        self.sent.append((self.clock.t, line))
        if self._silent():
            return
        cmd = proto.decode_host(line)
        if isinstance(cmd, proto.SetOnset):
            lo, hi = self.ignore_set_between
            if lo <= self.clock.t < hi:
                return
            self.p = cmd.p
            self._replies.append(proto.encode(proto.AckSet(cmd.p)))
        elif isinstance(cmd, proto.SetMode):
            # A heartbeat the board sent just before it read the command is still in flight.
            beat = proto.Heartbeat(int(self.clock.t * 1000), self.mode, self.p)
            self._replies.append(proto.encode(beat))
            self.mode = cmd.mode
            self._replies.append(proto.encode(proto.AckMode(cmd.mode)))
        elif isinstance(cmd, proto.Ping):
            self._replies.append(proto.encode(proto.Pong(cmd.n)))

    def _board_lines(self) -> list[str]:
        if self._silent():
            self._replies.clear()
            return []
        out, self._replies = self._replies, []
        while self._next_hb <= self.clock.t:
            out.append(proto.encode(proto.Heartbeat(int(self._next_hb * 1000), self.mode, self.p)))
            self._next_hb += 0.1
        if self.error_at is not None and self.clock.t >= self.error_at:
            out.append(proto.encode(proto.BoardError(3, "pressure-low")))
            self.error_at = None
        return out

    def _cart_lines(self) -> list[str]:
        out = []
        if not self._header_sent:
            out.append(",".join(HEADER) + "\n")
            self._header_sent = True
        while (
            self._next_breath < len(self.breaths)
            and self.breaths[self._next_breath][0] <= self.clock.t
        ):
            out.extend(self.extra_cart_lines.get(self._next_breath, []))
            t, y = self.breaths[self._next_breath]
            vo2, vco2 = inverse_brockway(y * self.mass_kg, 0.85)
            out.append(f"{t!r},{vo2!r},{vco2!r}\n")
            self._next_breath += 1
        return out

    def commands(self, head: str) -> list[tuple[float, str]]:
        return [(t, line.strip()) for t, line in self.sent if line.startswith(head)]


class _Link(LineLink):
    def __init__(self, rig: FakeRig, source, sink) -> None:
        super().__init__()
        self._source, self._sink = source, sink

    def _read_available(self) -> bytes:
        return "".join(self._source()).encode("ascii")

    def write(self, line: str) -> None:
        if self._sink is None:
            super().write(line)
        self._sink(line)
