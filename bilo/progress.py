"""A progress bar on stderr, so stdout stays clean for `--json`.

On a terminal it redraws one line; elsewhere (CI logs, pipes) it prints a line every 10% so that
logs stay short.
"""

import sys
import time
from typing import TextIO


class Progress:
    """Reports progress of a task measured in arbitrary units (simulated seconds, runs)."""

    def __init__(
        self, stream: TextIO | None = None, *, enabled: bool = True, width: int = 30
    ) -> None:
        self._stream = stream if stream is not None else sys.stderr
        self._enabled = enabled
        self._width = width
        self._total = 0.0
        self._label = ""
        self._unit = ""
        self._tty = bool(getattr(self._stream, "isatty", lambda: False)())
        self._last_decile = -1
        self._last_draw = 0.0

    def start(self, label: str, total: float, unit: str = "") -> None:
        """Begin a new task of `total` units."""
        self._label, self._total, self._unit = label, float(total), unit
        self._last_decile = -1
        self._last_draw = 0.0

    def update(self, done: float, detail: str = "") -> None:
        """Report that `done` of the total units are complete; `detail` is shown after the bar."""
        if not self._enabled or self._total <= 0:
            return
        fraction = min(max(done / self._total, 0.0), 1.0)
        if self._tty:
            now = time.monotonic()
            if now - self._last_draw < 0.05 and fraction < 1.0:
                return
            self._last_draw = now
            self._stream.write("\r" + self._line(fraction, done, detail) + "\x1b[K")
        else:
            decile = int(fraction * 10)
            if decile == self._last_decile:
                return
            self._last_decile = decile
            self._stream.write(self._line(fraction, done, detail) + "\n")
        self._stream.flush()

    def finish(self) -> None:
        """End the current task's line."""
        if self._enabled and self._tty and self._total > 0:
            self._stream.write("\n")
            self._stream.flush()

    def _line(self, fraction: float, done: float, detail: str) -> str:
        filled = round(fraction * self._width)
        bar = "#" * filled + "-" * (self._width - filled)
        amount = f"{done:.1f}/{self._total:.1f} {self._unit}".rstrip()
        text = f"{self._label} [{bar}] {fraction * 100:5.1f}% {amount}"
        return f"{text}  {detail}" if detail else text
