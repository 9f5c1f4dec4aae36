"""The loops that drive a backend breath by breath: online optimization and fixed protocols.

Time in the records is the backend's clock relative to the loop's start. A loop ends at the first
breath that would end after `t_end_s`; that breath is not part of the session.
"""

import contextlib
import signal
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from bilo.backend import Backend, Mode
from bilo.errors import RunError
from bilo.optimizers.base import Optimizer
from bilo.progress import Progress
from bilo.records import RecordWriter
from bilo.sensor import FloatArray

# Fields the loop writes itself; an optimizer's state or decision must not reuse them.
_LOOP_KEYS = frozenset({"breath", "t_s", "t_backend_s", "h_s", "y", "p_i", "resumed", "evaluated"})


class _InterruptGuard:
    """Holds Ctrl-C while a breath is told, recorded and observed, then raises it.

    Without this, an interrupt between the optimizer's `tell` and the record's write would leave
    the optimizer a breath ahead of its records (and the summary off by one). Outside a breath,
    Ctrl-C interrupts at once. Signal handlers can only be set in the main thread; elsewhere
    (e.g. a Ray task) breaths are not protected, and nothing else changes.
    """

    def __init__(self) -> None:
        self._inside = False
        self._pending = False
        self._previous: Any = None
        self._installed = threading.current_thread() is threading.main_thread()

    def __enter__(self) -> "_InterruptGuard":
        if self._installed:
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._installed:
            previous = self._previous if self._previous is not None else signal.SIG_DFL
            signal.signal(signal.SIGINT, previous)

    def _handle(self, signum: int, frame: object) -> None:
        if not self._inside:
            raise KeyboardInterrupt
        self._pending = True

    @contextlib.contextmanager
    def breath(self) -> Iterator[None]:
        self._inside = True
        try:
            yield
        finally:
            self._inside = False
        if self._pending:
            raise KeyboardInterrupt


class RecordObserver(Protocol):
    """Anything that wants each breath's record as it is written."""

    def append(self, record: Mapping[str, Any]) -> None: ...


def _compact(values: FloatArray) -> float | list[float]:
    """A one-parameter setting as a number, a multi-parameter one as a list."""
    return float(values[0]) if values.size == 1 else [float(v) for v in values]


@dataclass(frozen=True)
class OptimizationResult:
    """How an online optimization went.

    Attributes:
        start: the recommendation before the first breath.
        final: the recommendation after the last breath (the seed's p_k at t_end).
        breaths: breaths measured.
        steps: updates of the recommendation.
        simulated_s: session time covered by this call (s).
        wall_s: wall-clock time the loop took (s).
    """

    start: FloatArray
    final: FloatArray
    breaths: int
    steps: int
    simulated_s: float
    wall_s: float


@dataclass(frozen=True)
class Resume:
    """Where an interrupted session stopped, from its records.

    Attributes:
        last_t_s: session time of the last recorded breath.
        last_backend_t_s: the backend's clock at that breath.
        origin_backend_s: the backend's clock when the session began.
    """

    last_t_s: float
    last_backend_t_s: float
    origin_backend_s: float

    def session_origin(self, breath_start_s: float) -> float:
        """The backend time of the session's start, for the first breath after resuming.

        A backend whose clock went on (a rig's cart) keeps the session's origin, so the gap
        counts as session time; one whose clock restarted (a new simulation) is placed right
        after the last recorded breath.
        """
        if breath_start_s >= self.last_backend_t_s:
            return self.origin_backend_s
        return breath_start_s - self.last_t_s


def optimize(
    optimizer: Optimizer,
    backend: Backend,
    t_end_s: float,
    writer: RecordWriter,
    progress: Progress | None = None,
    resume: Resume | None = None,
    observers: Sequence[RecordObserver] = (),
) -> OptimizationResult:
    """Run `optimizer` against `backend` until `t_end_s`, recording every breath to `writer`.

    With `resume`, the optimizer has been rebuilt from the records up to `resume.last_t_s`; the
    session goes on from there and its first new breath counts as after an interruption.
    Each record also goes to every observer (e.g. a rerun recording) after it is on disk.
    """
    wall0 = time.perf_counter()
    names = optimizer.parameters
    start = optimizer.recommendation.copy()
    empty_decision = dict.fromkeys(optimizer.decision_keys)
    clash = (set(optimizer.state()) | set(empty_decision)) & _LOOP_KEYS
    if clash:
        raise RunError(f"optimizer {optimizer.name!r} reports state under reserved names {clash}")
    if progress:
        progress.start(optimizer.name, t_end_s / 60.0, "min")
    t0: float | None = None
    t_begin = t_rel = 0.0 if resume is None else resume.last_t_s
    first = True
    with _InterruptGuard() as guard:
        while True:
            asked = optimizer.ask()
            named = dict(zip(names, (float(v) for v in asked), strict=True))
            applied = backend.set_mode(Mode.POWERED, named) if first else backend.apply(named)
            first = False
            if applied is None:
                raise RunError(
                    f"backend {type(backend).__name__} applied no setting in powered mode"
                )
            setting = np.array([applied[name] for name in names])
            breath = backend.next_breath()
            resumed = breath.resumed
            if t0 is None:
                began = breath.t_s - breath.h_s
                t0 = began if resume is None else resume.session_origin(began)
                resumed = resumed or resume is not None
            if breath.t_s - t0 > t_end_s:
                if progress:
                    progress.update(t_end_s / 60.0, f"done, steps={optimizer.steps}")
                break
            t_rel = breath.t_s - t0
            with guard.breath():
                if resumed:
                    optimizer.interrupted()
                decision = optimizer.tell(setting, breath.h_s, breath.y)
                state = optimizer.state()
                record = {
                    "breath": writer.count + 1,
                    "t_s": t_rel,
                    "t_backend_s": breath.t_s,
                    "h_s": breath.h_s,
                    "y": breath.y,
                    "p_i": _compact(setting),
                    "resumed": resumed,
                    **state,
                    "p_k": _compact(optimizer.recommendation),
                    "evaluated": decision is not None,
                    **empty_decision,
                    **(decision or {}),
                }
                writer.append(record)
                for observer in observers:
                    observer.append(record)
            if progress:
                best = " ".join(f"{v:.3f}" for v in optimizer.recommendation)
                progress.update(t_rel / 60.0, f"p_k={best} steps={optimizer.steps}")
    return OptimizationResult(
        start=start,
        final=optimizer.recommendation.copy(),
        breaths=writer.count,
        steps=optimizer.steps,
        simulated_s=t_rel - t_begin,
        wall_s=time.perf_counter() - wall0,
    )


@dataclass(frozen=True)
class Condition:
    """One block of a fixed protocol.

    Attributes:
        mode: standing, unpowered or powered.
        duration_s: how long it lasts (s).
        setting: the powered setting (None unless powered).
    """

    mode: Mode
    duration_s: float
    setting: dict[str, float] | None = None

    @property
    def label(self) -> str:
        if self.setting is None:
            return self.mode.value
        return self.mode.value + " " + " ".join(f"{k}={v:g}" for k, v in self.setting.items())


@dataclass(frozen=True)
class ProtocolData:
    """The breaths of a protocol, each tagged with the condition in effect while it was taken.

    Attributes:
        t_s, h_s, y: breath end times (from the protocol's start), intervals and measurements.
        condition: index into the schedule of each breath's condition.
        ends_s: when each condition actually ended (at the first breath ending past its nominal
            end, so no breath straddles two conditions).
    """

    t_s: FloatArray
    h_s: FloatArray
    y: FloatArray
    condition: np.ndarray
    ends_s: FloatArray


def run_protocol(
    backend: Backend,
    schedule: Sequence[Condition],
    writer: RecordWriter,
    progress: Progress | None = None,
) -> ProtocolData:
    """Walk `backend` through `schedule`, recording every breath to `writer`."""
    total = sum(c.duration_s for c in schedule)
    if progress:
        progress.start("protocol", total / 60.0, "min")
    t, h, y, cond, ends = [], [], [], [], []
    t0: float | None = None
    nominal_end = 0.0
    now = 0.0
    for index, condition in enumerate(schedule):
        backend.set_mode(condition.mode, condition.setting)
        nominal_end += condition.duration_s
        while now < nominal_end:
            breath = backend.next_breath()
            if t0 is None:
                t0 = breath.t_s - breath.h_s
            now = breath.t_s - t0
            t.append(now)
            h.append(breath.h_s)
            y.append(breath.y)
            cond.append(index)
            writer.append(
                {
                    "breath": writer.count + 1,
                    "t_s": now,
                    "h_s": breath.h_s,
                    "y": breath.y,
                    "condition": index,
                    "label": condition.label,
                }
            )
            if progress:
                progress.update(now / 60.0, condition.label)
        ends.append(now)
    return ProtocolData(
        t_s=np.asarray(t),
        h_s=np.asarray(h),
        y=np.asarray(y),
        condition=np.asarray(cond, dtype=int),
        ends_s=np.asarray(ends),
    )
