"""Fixtures for the rig's tests: an emulated rig with a recorded subject, and a test host."""

import socket
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import serial

from bilo.backend import Backend, Breath, Mode, Setting, SubjectInfo
from bilo.hardware.emulator import EmulatorSettings, FaultPlan, RigEmulator
from bilo.session import RunSpec, make_backend


class RecordingBackend(Backend):
    """A backend that passes everything to another and remembers the calls it got."""

    def __init__(self, inner: Backend) -> None:
        self.inner = inner
        self.calls: list[tuple[str, Mode | None, dict[str, float] | None]] = []

    @property
    def subject(self) -> SubjectInfo:
        return self.inner.subject

    def set_mode(self, mode: Mode, setting: Setting | None = None) -> Setting | None:
        self.calls.append(("set_mode", mode, None if setting is None else dict(setting)))
        return self.inner.set_mode(mode, setting)

    def apply(self, setting: Setting) -> Setting:
        self.calls.append(("apply", None, dict(setting)))
        return self.inner.apply(setting)

    def next_breath(self) -> Breath:
        self.calls.append(("next_breath", None, None))
        return self.inner.next_breath()

    def close(self) -> None:
        self.inner.close()


class RigHost:
    """A minimal host on the emulator's two links: the serial port and the breath stream."""

    def __init__(self, emu: RigEmulator, timeout_s: float = 5.0) -> None:
        self.serial = serial.Serial(emu.device, 115200, timeout=0)
        self.sock = socket.create_connection(("127.0.0.1", emu.port), timeout=timeout_s)
        self.timeout_s = timeout_s
        self._board = b""
        self._cart = b""
        # Wait for the header, so the emulator has registered this client before any MODE.
        self.header = self.cart_line()

    def send(self, line: str) -> None:
        self.serial.write((line + "\n").encode("ascii"))

    def board_lines(self, duration_s: float) -> list[tuple[float, str]]:
        """Everything the board sends during `duration_s`, with its arrival (monotonic) time."""
        end = time.monotonic() + duration_s
        lines: list[tuple[float, str]] = []
        while time.monotonic() < end:
            lines += [(time.monotonic(), line) for line in self._read_board()]
            time.sleep(0.002)
        return lines

    def drain(self) -> None:
        """Forget what the board sent so far."""
        self._read_board()
        self._board = b""

    def wait_board(self, predicate: Callable[[str], bool], timeout_s: float | None = None) -> str:
        """The first board line that satisfies `predicate`."""
        end = time.monotonic() + (timeout_s or self.timeout_s)
        while time.monotonic() < end:
            for line in self._read_board():
                if predicate(line):
                    return line
            time.sleep(0.001)
        raise AssertionError("no such board line in time")

    def _read_board(self) -> list[str]:
        self._board += self.serial.read(65536)
        *lines, self._board = self._board.split(b"\n")
        return [line.decode("ascii", "replace") + "\n" for line in lines]

    def cart_line(self, timeout_s: float | None = None) -> str:
        """The next line of the breath stream, with its newline."""
        self.sock.settimeout(timeout_s or self.timeout_s)
        while b"\n" not in self._cart:
            data = self.sock.recv(65536)
            if not data:
                raise EOFError("the cart closed the stream")
            self._cart += data
        line, _, self._cart = self._cart.partition(b"\n")
        return line.decode("ascii", "replace") + "\n"

    def close(self) -> None:
        self.serial.close()
        self.sock.close()


def simulated(backend: str, subject: int = 0, seed: int = 0) -> Backend:
    """The subject of `bilo run --backend B --subject N --seed S`."""
    return make_backend(RunSpec(backend=backend, subject=subject, seed=seed))


@pytest.fixture
def rig() -> Iterator[Callable[..., tuple[RigEmulator, RecordingBackend]]]:
    """Start an emulator: ``rig(subject=, seed=, faults=, fault_seed=, backend=, **settings)``.

    The subject behind it is analytic (fast, any subject number) unless `backend` names another.
    """
    started: list[RigEmulator] = []

    def start(
        subject: int = 0,
        seed: int = 0,
        faults: FaultPlan | None = None,
        fault_seed: int = 0,
        backend: str = "analytic",
        **settings: object,
    ) -> tuple[RigEmulator, RecordingBackend]:
        recording = RecordingBackend(simulated(backend, subject, seed))
        emu = RigEmulator(
            recording,
            faults=faults,
            rng=np.random.default_rng(fault_seed),
            settings=EmulatorSettings(**settings),
        )
        started.append(emu.start())
        return emu, recording

    yield start
    for emu in started:
        emu.stop()
        assert emu.error is None, emu.error


@pytest.fixture
def host() -> Iterator[Callable[[RigEmulator], RigHost]]:
    """Connect a `RigHost` to an emulator."""
    hosts: list[RigHost] = []

    def connect(emu: RigEmulator) -> RigHost:
        hosts.append(RigHost(emu))
        return hosts[-1]

    yield connect
    for h in hosts:
        h.close()
