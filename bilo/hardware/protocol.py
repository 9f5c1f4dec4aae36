"""The controller board's serial line protocol, both directions, as pure functions.

115200 baud 8N1; ASCII lines ending in ``\\n`` (a ``\\r`` before it is tolerated); one space
between fields; ``.`` as decimal point. Host to board: ``SET <p>`` (4 decimals), ``MODE <mode>``,
``PING <n>``. Board to host: ``ACK SET <p>``, ``ACK MODE <mode>``, ``PONG <n>``,
``ERR <code> <text>``, ``EVT <t_ms> <L|R> <HS|TO>``, ``HB <t_ms> <mode> <p>``. Any line that
does not parse becomes a `Garbled` message with the reason, never an exception.
"""

import enum
import math
from dataclasses import dataclass

BAUD = 115200
SET_DECIMALS = 4
BOARD_SET_RANGE = (0.05, 0.95)
ERR_OUT_OF_RANGE = 2


class BoardMode(enum.Enum):
    OFF = "OFF"
    UNPOWERED = "UNPOWERED"
    POWERED = "POWERED"


# Host -> board


@dataclass(frozen=True)
class SetOnset:
    p: float


@dataclass(frozen=True)
class SetMode:
    mode: BoardMode


@dataclass(frozen=True)
class Ping:
    n: int


# Board -> host


@dataclass(frozen=True)
class AckSet:
    p: float


@dataclass(frozen=True)
class AckMode:
    mode: BoardMode


@dataclass(frozen=True)
class Pong:
    n: int


@dataclass(frozen=True)
class BoardError:
    code: int
    text: str


@dataclass(frozen=True)
class GaitEvent:
    t_ms: int
    leg: str
    kind: str


@dataclass(frozen=True)
class Heartbeat:
    t_ms: int
    mode: BoardMode
    p: float


@dataclass(frozen=True)
class Garbled:
    """A line that is not part of the protocol, with why."""

    line: str
    reason: str


HostCommand = SetOnset | SetMode | Ping
BoardMessage = AckSet | AckMode | Pong | BoardError | GaitEvent | Heartbeat


def quantize(p: float) -> float:
    """The onset as the board receives it: rounded to the protocol's 4 decimals."""
    return round(p, SET_DECIMALS)


def encode(message: HostCommand | BoardMessage) -> str:
    """The protocol line of a message, with its newline."""
    match message:
        case SetOnset(p):
            text = f"SET {p:.{SET_DECIMALS}f}"
        case SetMode(mode):
            text = f"MODE {mode.value}"
        case Ping(n):
            text = f"PING {n}"
        case AckSet(p):
            text = f"ACK SET {p:.{SET_DECIMALS}f}"
        case AckMode(mode):
            text = f"ACK MODE {mode.value}"
        case Pong(n):
            text = f"PONG {n}"
        case BoardError(code, err):
            text = f"ERR {code} {err}"
        case GaitEvent(t_ms, leg, kind):
            text = f"EVT {t_ms} {leg} {kind}"
        case Heartbeat(t_ms, mode, p):
            text = f"HB {t_ms} {mode.value} {p:.{SET_DECIMALS}f}"
        case _:
            raise TypeError(f"not a protocol message: {message!r}")
    return text + "\n"


def _fields(line: str) -> list[str] | None:
    text = line[:-1] if line.endswith("\n") else line
    text = text[:-1] if text.endswith("\r") else text
    if not text or text != text.strip() or "  " in text:
        return None
    return text.split(" ")


def _number(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) and "," not in text else None


def _integer(text: str) -> int | None:
    return int(text) if text.lstrip("-").isdigit() else None


def _mode(text: str) -> BoardMode | None:
    try:
        return BoardMode(text)
    except ValueError:
        return None


def decode_board(line: str) -> BoardMessage | Garbled:
    """Parse a line the board sent."""
    f = _fields(line)
    if f is None:
        return Garbled(line, "empty or badly spaced line")
    head, n = f[0], len(f)
    if head == "ACK" and n == 3 and f[1] == "SET" and (p := _number(f[2])) is not None:
        return AckSet(p)
    if head == "ACK" and n == 3 and f[1] == "MODE" and (mode := _mode(f[2])) is not None:
        return AckMode(mode)
    if head == "PONG" and n == 2 and (k := _integer(f[1])) is not None:
        return Pong(k)
    if head == "ERR" and n >= 3 and (code := _integer(f[1])) is not None:
        return BoardError(code, " ".join(f[2:]))
    if (
        head == "EVT"
        and n == 4
        and (t := _integer(f[1])) is not None
        and t >= 0
        and f[2] in ("L", "R")
        and f[3] in ("HS", "TO")
    ):
        return GaitEvent(t, f[2], f[3])
    if (
        head == "HB"
        and n == 4
        and (t := _integer(f[1])) is not None
        and t >= 0
        and (mode := _mode(f[2])) is not None
        and (p := _number(f[3])) is not None
    ):
        return Heartbeat(t, mode, p)
    return Garbled(line, f"not a board message: {line.strip()[:60]!r}")


def decode_host(line: str) -> HostCommand | Garbled:
    """Parse a line the host sent (the board's side, for the emulator)."""
    f = _fields(line)
    if f is None:
        return Garbled(line, "empty or badly spaced line")
    if f[0] == "SET" and len(f) == 2 and (p := _number(f[1])) is not None:
        return SetOnset(p)
    if f[0] == "MODE" and len(f) == 2 and (mode := _mode(f[1])) is not None:
        return SetMode(mode)
    if f[0] == "PING" and len(f) == 2 and (k := _integer(f[1])) is not None:
        return Ping(k)
    return Garbled(line, f"not a host command: {line.strip()[:60]!r}")
